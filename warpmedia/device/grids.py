"""Grid media uploaded: each density grid as a ``wp.Volume``, with the (max, min, mean) density of its blocks.

The majorant grid is the maximum density over blocks of ``MAJORANT_BLOCK``^3
cells, as pbrt-v4's ``MajorantGrid``; the minorant grid the minimum; the mean
grid the block's mean density, the piecewise-constant control medium that
distance sampling in grids samples against; and the block's largest emitted
luminance. Every grid's blocks go into one shared array of BLOCK_FLOATS floats
per block that ``kernels/grid.py`` walks with a DDA. An emitting grid's
radiance per unit length (``scene.grid.emission_radiance``) is a vec3 ``wp.Volume``
on the density's voxels.
"""

import numpy as np
import warp as wp

from ..scene.grid import GridMedium, emission_radiance
from .structs import LIGHT_DISTANT, LIGHT_DOME, LIGHT_TRIANGLE, GridDevice

# the light-side cache: at most this many cells per axis over a grid's box, and the lights of most power
# it is built for, per grid (the others sample as if the light saw no medium: the pdf stays exact)
CACHE_MAX_CELLS = 32
CACHE_MAX_LIGHTS = 16

# floats per block in the shared block array: (max, min, mean) density and the largest emitted luminance
BLOCK_FLOATS = 4
# cells per majorant block along each axis (pbrt-v4 uses a 16^3 majorant grid over the whole medium;
# fixed-size blocks keep the bound tight for large grids too). The point techniques sample a block's mean
# density as a homogeneous control, so a block's spread of densities is their variance: 4^3 blocks gave
# them 0.53x-0.83x the variance of 8^3 at equal spp for 1.1x-1.3x the time (docs/decisions.md)
MAJORANT_BLOCK = 4


def majorant_grid(medium, block=MAJORANT_BLOCK):
    """Max density over each block of block^3 cells of ``medium``'s grid: (ceil((n-1)/block),) * 3 float32.

    A cell [i, i+1]^3 interpolates its 8 corner values, so a block's bound is the
    max over the index points of its cells, its upper faces included.
    """
    return _block_bound(medium.density.values, block, np.maximum)


def minorant_grid(medium, block=MAJORANT_BLOCK):
    """Min density over each block, the same way: the control medium of residual ratio tracking."""
    return _block_bound(medium.density.values, block, np.minimum)


def mean_grid(medium, block=MAJORANT_BLOCK):
    """The mean density over each block (a trilinear cell's mean is its corners' mean; outside the box, 0)."""
    cell = medium.density.values.astype(np.float64)
    for axis in range(3):
        n = cell.shape[axis]
        cell = 0.5 * (np.take(cell, range(n - 1), axis=axis) + np.take(cell, range(1, n), axis=axis))
    cells = np.array(cell.shape)
    res = np.maximum(-(-cells // block), 1)
    padded = np.zeros(tuple(res * block), dtype=np.float64)
    padded[: cells[0], : cells[1], : cells[2]] = cell
    return padded.reshape(res[0], block, res[1], block, res[2], block).mean(axis=(1, 3, 5)).astype(np.float32)


def _block_bound(values, block, pick):
    cell = values
    for axis in range(3):
        lo = np.take(cell, range(cell.shape[axis] - 1), axis=axis)
        hi = np.take(cell, range(1, cell.shape[axis]), axis=axis)
        cell = pick(lo, hi)  # over each cell's corners, one axis at a time
    cells = np.array(cell.shape)
    res = np.maximum(-(-cells // block), 1)
    # blocks that stick out of the grid reach cells of density 0 there (outside the box)
    padded = np.zeros(tuple(res * block), dtype=np.float32)
    padded[: cells[0], : cells[1], : cells[2]] = cell
    blocks = padded.reshape(res[0], block, res[1], block, res[2], block)
    if pick is np.maximum:
        return blocks.max(axis=(1, 3, 5))
    full = np.full(tuple(res * block), np.inf, dtype=np.float32)
    full[: cells[0], : cells[1], : cells[2]] = cell
    return full.reshape(blocks.shape).min(axis=(1, 3, 5))


def grid_volume(medium, device="cpu", values=None):
    """The density (or ``values``, (nx, ny, nz) or (nx, ny, nz, 3) on its voxels) as a sparse ``wp.Volume`` in
    box coordinates: only 8^3 tiles holding a non-zero voxel.

    Unallocated voxels read as the background, 0, which is what they hold.
    """
    if values is None:
        values = medium.density.values
    if values.ndim == 4:
        return _vector_volume(values, device)
    padded = np.zeros(tuple(-(-np.array(values.shape) // 8) * 8), dtype=np.float32)
    padded[: values.shape[0], : values.shape[1], : values.shape[2]] = values
    r = np.array(padded.shape) // 8
    occupied = padded.reshape(r[0], 8, r[1], 8, r[2], 8).max(axis=(1, 3, 5)) > 0
    tiles = np.argwhere(occupied).astype(np.int32) * 8
    if len(tiles) == 0:
        tiles = np.zeros((1, 3), np.int32)
    volume = wp.Volume.allocate_by_tiles(wp.array(tiles, dtype=wp.int32, device=device), voxel_size=1.0, bg_value=0.0, device=device)
    dense = wp.array(values, dtype=wp.float32, device=device)
    wp.launch(_fill_tiles, dim=len(tiles) * 512, inputs=[volume.id, wp.array(tiles, dtype=wp.vec3i, device=device), dense], device=device)
    return volume


def _vector_volume(values, device):
    """An RGB grid on the density's voxels as a sparse vec3 ``wp.Volume`` (tiles holding a non-zero voxel)."""
    shape = np.array(values.shape[:3])
    padded = np.zeros(tuple(-(-shape // 8) * 8) + (3,), dtype=np.float32)
    padded[: shape[0], : shape[1], : shape[2]] = values
    r = np.array(padded.shape[:3]) // 8
    occupied = padded.reshape(r[0], 8, r[1], 8, r[2], 8, 3).max(axis=(1, 3, 5, 6)) > 0
    tiles = np.argwhere(occupied).astype(np.int32) * 8
    if len(tiles) == 0:
        tiles = np.zeros((1, 3), np.int32)
    volume = wp.Volume.allocate_by_tiles(wp.array(tiles, dtype=wp.int32, device=device), voxel_size=1.0, bg_value=wp.vec3(0.0, 0.0, 0.0), device=device)
    dense = wp.array(np.ascontiguousarray(values, dtype=np.float32), dtype=wp.vec3, device=device)
    wp.launch(_fill_vector_tiles, dim=len(tiles) * 512, inputs=[volume.id, wp.array(tiles, dtype=wp.vec3i, device=device), dense], device=device)
    return volume


def emission_bound(emitted, block=MAJORANT_BLOCK):
    """The largest emitted luminance over each block's cells (their corners), like the majorant."""
    lum = (emitted.astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722])).astype(np.float32)
    return _block_bound(lum, block, np.maximum)


def grid_device(medium, device="cpu", block=MAJORANT_BLOCK):
    """(GridDevice, block array, [wp.Volume...]) of a GridMedium: keep the volumes alive as long as the struct is used."""
    volume = grid_volume(medium, device)
    volumes = [volume]
    maj = majorant_grid(medium, block)
    emitted = emission_radiance(medium)
    emission_max = np.zeros_like(maj) if emitted is None else emission_bound(emitted, block)
    bounds = np.stack([maj, minorant_grid(medium, block), mean_grid(medium, block), emission_max], axis=-1)  # BLOCK_FLOATS per block
    g = GridDevice()
    g.volume = volume.id
    g.emissive = 0
    g.base_medium = -1
    if emitted is not None:
        emission = grid_volume(medium, device, emitted)
        volumes.append(emission)
        g.emission = emission.id
        g.emissive = 1
    # column-vector world -> box: q = A p + b
    world_to_box = np.linalg.inv(medium.box_to_world)
    g.world_to_box = wp.mat33(*world_to_box[:3, :3].T.reshape(-1).tolist())
    g.box_offset = wp.vec3(*world_to_box[3, :3].tolist())
    g.box_max = wp.vec3(*(np.array(medium.density.values.shape, dtype=np.float64) - 1.0).tolist())
    g.res = wp.vec3i(*[int(r) for r in maj.shape])
    g.block = float(block)
    g.majorant_offset = 0
    g.cache_cells = wp.vec3i(*cache_cells(maj.shape))
    g.sigma_t = wp.vec3(*medium.sigma_t.tolist())
    g.sigma_s = wp.vec3(*medium.sigma_s.tolist())
    majorants = wp.array(bounds.reshape(-1), dtype=wp.float32, device=device)
    return g, majorants, volumes


def cache_cells(block_shape):
    """The light-side cache's cells per axis for a grid of ``block_shape`` majorant blocks."""
    return [int(min(n, CACHE_MAX_CELLS)) for n in block_shape]


def light_cache_nodes(medium, cells):
    """The cache's nodes in box coordinates, (cx + 1, cy + 1, cz + 1, 3): a lattice over [0, n - 1]^3."""
    box_max = np.array(medium.density.values.shape, dtype=np.float64) - 1.0
    axes = [np.linspace(0.0, box_max[a], int(cells[a]) + 1) for a in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def control_transmittance(medium, means, block, sigma, nodes_q, target, distant):
    """exp(-sigma * depth) from each node (box coordinates, (N, 3)) toward a light, through the block means.

    ``target``: the light's point (world), or with ``distant`` the unit direction toward it. One step
    per block along the way, each block's mean density: a coarse control, used only inside pdfs.
    """
    m = np.asarray(medium.box_to_world, dtype=np.float64)
    w = np.linalg.inv(m)
    box_max = np.array(medium.density.values.shape, dtype=np.float64) - 1.0
    res = np.array(means.shape)
    p = nodes_q @ m[:3, :3] + m[3, :3]
    if distant:
        direction = np.broadcast_to(np.asarray(target, dtype=np.float64), p.shape)
        reach = np.full(len(p), np.inf)
    else:
        direction = np.asarray(target, dtype=np.float64) - p
        reach = np.linalg.norm(direction, axis=1)
        direction = direction / np.maximum(reach, 1e-30)[:, None]
    qd = direction @ w[:3, :3]
    with np.errstate(divide="ignore", invalid="ignore"):
        exit_t = np.where(qd > 0, (box_max - nodes_q) / qd, np.where(qd < 0, -nodes_q / qd, np.inf)).min(axis=1)
    length = np.minimum(exit_t, reach)
    length = np.where(np.isfinite(length), length, 0.0)
    steps = int(np.ceil(np.sqrt(3.0) * res.max())) + 1
    frac = (np.arange(steps) + 0.5) / steps
    depth = np.zeros(len(p))
    for lo in range(0, len(p), 4096):
        sl = slice(lo, lo + 4096)
        q = nodes_q[sl, None, :] + qd[sl, None, :] * (length[sl, None, None] * frac[None, :, None])
        b = np.clip(np.floor(q / block).astype(np.int64), 0, res - 1)
        depth[sl] = means[b[..., 0], b[..., 1], b[..., 2]].sum(axis=1) * (length[sl] / steps)
    return np.exp(-sigma * depth)


def light_point(light):
    """(point or direction toward the light, distant), from a device Light record; None for a dome."""
    if light.kind == LIGHT_DOME:
        return None
    if light.kind == LIGHT_DISTANT:
        return -np.array(light.normal, dtype=np.float64), True
    p = np.array(light.position, dtype=np.float64)
    if light.kind == LIGHT_TRIANGLE:
        p = p + (np.array(light.axis_u, dtype=np.float64) + np.array(light.axis_v, dtype=np.float64)) / 3.0
    return p, False


def light_caches(media, grid_index, lights, power, sigma_of, block=MAJORANT_BLOCK):
    """The light-side transmittance caches: (the flat cache array, the slot of each (grid, light) pair).

    For each grid and each of its CACHE_MAX_LIGHTS lights of most power (not a dome), the control
    transmittance toward the light's point (or direction) at a lattice of nodes over the grid's box
    (``cache_cells`` per axis, as ``GridDevice.cache_cells``); slot = the first node's index, -1 for none.
    ``sigma_of(medium)``: the scalar extinction the samplers see at density 1.
    """
    n_grids = max(sum(1 for gi in grid_index if gi >= 0), 1)
    slots = np.full(n_grids * max(len(lights), 1), -1, dtype=np.int32)
    values = [np.ones(1, np.float32)]
    size = 1
    order = np.argsort(-np.asarray(power, dtype=np.float64), kind="stable")[:CACHE_MAX_LIGHTS]
    for m, gi in zip(media, grid_index):
        if gi < 0:
            continue
        means = mean_grid(m, block)
        cells = cache_cells(means.shape)
        nodes = light_cache_nodes(m, cells).reshape(-1, 3)
        for li in order:
            target = light_point(lights[li])
            if target is None:
                continue
            tr = control_transmittance(m, means, block, sigma_of(m), nodes, target[0], target[1])
            slots[gi * len(lights) + li] = size
            values.append(tr.astype(np.float32))
            size += len(tr)
    return np.concatenate(values), slots


def upload_grids(media, device="cpu", global_medium=None):
    """The device side of a scene's grid media: (grid index per medium, -1 for the others; the GridDevice array;
    the shared array of (max, min, mean) blocks; the wp.Volumes, which must outlive the arrays).

    A grid medium is bounded by its box (``GridMedium.boundary``): it cannot be the global medium. A global
    medium fills the box too: its coefficients are each grid's base, which the kernels add to the grid's.
    """
    index, structs, majorants, volumes = [], [], [], []
    offset = 0
    for i, m in enumerate(media):
        if not isinstance(m, GridMedium):
            index.append(-1)
            continue
        if global_medium is not None and i == global_medium:
            raise ValueError(f"{m.name}: a grid medium cannot be the global medium: bound it by its box (GridMedium.boundary)")
        g, maj, volume = grid_device(m, device)
        if global_medium is not None:
            base = media[global_medium]
            g.base_sigma_t = wp.vec3(*np.asarray(base.sigma_t, dtype=np.float64).tolist())
            g.base_sigma_s = wp.vec3(*np.asarray(base.sigma_s, dtype=np.float64).tolist())
            g.base_medium = int(global_medium)
        g.majorant_offset = offset
        offset += maj.shape[0] // BLOCK_FLOATS
        index.append(len(structs))
        structs.append(g)
        majorants.append(maj.numpy())
        volumes += volume
    if not structs:
        structs, majorants = [GridDevice()], [np.zeros(1, np.float32)]
    grids = wp.array(structs, dtype=GridDevice, device=device)
    return index, grids, wp.array(np.concatenate(majorants), dtype=wp.float32, device=device), volumes


@wp.kernel(enable_backward=False)
def _fill_tiles(volume: wp.uint64, tiles: wp.array(dtype=wp.vec3i), values: wp.array3d(dtype=wp.float32)):
    n = wp.tid()
    corner = tiles[n // 512]
    local = n % 512
    i = corner[0] + local // 64
    j = corner[1] + (local // 8) % 8
    k = corner[2] + local % 8
    if i < values.shape[0] and j < values.shape[1] and k < values.shape[2]:
        wp.volume_store_f(volume, i, j, k, values[i, j, k])




@wp.kernel(enable_backward=False)
def _fill_vector_tiles(volume: wp.uint64, tiles: wp.array(dtype=wp.vec3i), values: wp.array3d(dtype=wp.vec3)):
    n = wp.tid()
    corner = tiles[n // 512]
    local = n % 512
    i = corner[0] + local // 64
    j = corner[1] + (local // 8) % 8
    k = corner[2] + local % 8
    if i < values.shape[0] and j < values.shape[1] and k < values.shape[2]:
        wp.volume_store_v(volume, i, j, k, values[i, j, k])
