"""Grid media: a density grid times a medium's coefficients, with a coarse majorant grid.

Host side, :class:`GridMedium` is a :class:`Medium` whose ``sigma_a`` and
``sigma_s`` are the coefficients at density 1 (the bound
``ND_anisotropic_vdf``'s), and ``density`` a :class:`DenseGrid`; optionally a
``temperature`` grid. :meth:`GridMedium.device` builds the ``wp.Volume``
(NanoVDB, sampled trilinearly) and :meth:`GridMedium.majorant_grid` the maximum
density over blocks of ``MAJORANT_BLOCK``^3 cells, as pbrt-v4's ``MajorantGrid``.

Device side, in the grid's box coordinates q (index space, shifted so that the
box is [0, n - 1]^3, the medium's boundary; outside it the density is zero):

- ``majorant_begin`` / ``majorant_next``: the ray's majorant segments, a 3-D DDA
  through the majorant grid (pbrt-v4's ``DDAMajorantIterator``); the ray
  parameter is the world ray's, since the map to box coordinates is affine;
- ``grid_transmittance``: residual ratio tracking against those segments (the
  block's minimum density as control, Novak et al. 2014), an unbiased estimate
  of the RGB transmittance;
- ``grid_flight``: delta tracking with one scalar majorant for the three
  channels (max over RGB of sigma_t times the block's density), and the
  null-collision weights that keep it unbiased for chromatic media;
- ``segment_control_depth``: the optical depth of the density midway between
  each block's bounds, from which camera segments take the control extinction
  their techniques sample against (any choice that depends on the ray alone
  keeps their pdf exact).
"""

from dataclasses import dataclass

import numpy as np
import warp as wp

from ..io.vdb import DenseGrid
from .scene import Medium, Mesh

# cells per majorant block along each axis (pbrt-v4 uses a 16^3 majorant grid over the whole medium;
# fixed-size blocks keep the bound tight for large grids too)
MAJORANT_BLOCK = 8
# ratio tracking stops (Russian roulette) once every channel's estimate is below this
RATIO_TRACKING_ROULETTE = wp.constant(0.1)
FLOAT_INF = wp.constant(float("inf"))


@dataclass(eq=False)
class GridMedium(Medium):
    """A heterogeneous medium: sigma(x) = density(x) * (sigma_a, sigma_s), per scene unit."""

    density: DenseGrid = None
    temperature: DenseGrid = None

    def __post_init__(self):
        super().__post_init__()
        if not isinstance(self.density, DenseGrid):
            raise ValueError(f"{self.name}: a grid medium needs a density grid")

    @property
    def box_to_world(self):
        """Row-vector 4x4 map from box coordinates q (box = [0, n-1]^3) to world space."""
        shift = np.eye(4)
        shift[3, :3] = self.density.index_origin
        return shift @ self.density.index_to_world

    def world_bounds(self):
        """The world-space corners (8, 3) of the grid's box: the medium is zero outside them."""
        n = np.array(self.density.values.shape, dtype=np.float64) - 1.0
        corners = np.array([[x, y, z, 1.0] for x in (0, n[0]) for y in (0, n[1]) for z in (0, n[2])])
        return (corners @ self.box_to_world)[:, :3]

    def boundary(self, index):
        """The box's closed, outward-facing mesh: the medium boundary of ``scene.media[index]`` (this medium)."""
        triangles = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
        triangles = np.array(triangles)
        if np.linalg.det(self.box_to_world[:3, :3]) < 0:
            triangles = triangles[:, ::-1]  # a mirroring transform turns the winding over
        return Mesh(self.world_bounds(), triangles, interior_medium=index, name=self.name)

    def majorant_grid(self, block=MAJORANT_BLOCK):
        """Max density over each block of block^3 cells: (ceil((n-1)/block),) * 3 float32.

        A cell [i, i+1]^3 interpolates its 8 corner values, so a block's bound is the
        max over the index points of its cells, its upper faces included.
        """
        return self._block_bound(block, np.maximum)

    def minorant_grid(self, block=MAJORANT_BLOCK):
        """Min density over each block, the same way: the control medium of residual ratio tracking."""
        return self._block_bound(block, np.minimum)

    def _block_bound(self, block, pick):
        cell = self.density.values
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

    def volume(self, device="cpu"):
        """The density as a sparse ``wp.Volume`` in box coordinates: only 8^3 tiles holding a non-zero voxel.

        Unallocated voxels read as the background, 0, which is what they hold.
        """
        values = self.density.values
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

    def device(self, device="cpu", block=MAJORANT_BLOCK):
        """(GridDevice, majorant array, wp.Volume): keep the volume alive as long as the struct is used."""
        volume = self.volume(device)
        maj = self.majorant_grid(block)
        bounds = np.stack([maj, self.minorant_grid(block)], axis=-1)  # (max, min) per block
        g = GridDevice()
        g.volume = volume.id
        # column-vector world -> box: q = A p + b
        world_to_box = np.linalg.inv(self.box_to_world)
        g.world_to_box = wp.mat33(*world_to_box[:3, :3].T.reshape(-1).tolist())
        g.box_offset = wp.vec3(*world_to_box[3, :3].tolist())
        g.box_max = wp.vec3(*(np.array(self.density.values.shape, dtype=np.float64) - 1.0).tolist())
        g.res = wp.vec3i(*[int(r) for r in maj.shape])
        g.block = float(block)
        g.majorant_offset = 0
        g.sigma_t = wp.vec3(*self.sigma_t.tolist())
        g.sigma_s = wp.vec3(*self.sigma_s.tolist())
        majorants = wp.array(bounds.reshape(-1), dtype=wp.float32, device=device)
        return g, majorants, volume


def upload_grids(media, device="cpu", global_medium=None):
    """The device side of a scene's grid media: (grid index per medium, -1 for the others; the GridDevice array;
    the shared majorant array; the wp.Volumes, which must outlive the arrays).

    A grid medium is bounded by its box (``GridMedium.boundary``): it cannot be the global medium.
    """
    index, structs, majorants, volumes = [], [], [], []
    offset = 0
    for i, m in enumerate(media):
        if not isinstance(m, GridMedium):
            index.append(-1)
            continue
        if global_medium is not None and i == global_medium:
            raise ValueError(f"{m.name}: a grid medium cannot be the global medium: bound it by its box (GridMedium.boundary)")
        g, maj, volume = m.device(device)
        g.majorant_offset = offset
        offset += maj.shape[0] // 2
        index.append(len(structs))
        structs.append(g)
        majorants.append(maj.numpy())
        volumes.append(volume)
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


@wp.struct
class GridDevice:
    volume: wp.uint64
    world_to_box: wp.mat33  # q = world_to_box p + box_offset (column vectors)
    box_offset: wp.vec3
    box_max: wp.vec3  # n - 1 per axis: the box is [0, box_max]
    res: wp.vec3i  # majorant grid resolution
    block: wp.float32  # cells per majorant block
    majorant_offset: wp.int32  # this grid's first block in the shared array of (max, min) pairs
    sigma_t: wp.vec3  # coefficients at density 1
    sigma_s: wp.vec3


@wp.struct
class MajorantWalk:
    """A DDA through the majorant grid along a ray, in ray parameters (pbrt-v4's DDAMajorantIterator)."""

    t: wp.float32  # where the next segment starts
    t_end: wp.float32
    cell: wp.vec3i
    step: wp.vec3i
    next_t: wp.vec3  # the ray parameter of the next block face on each axis
    delta_t: wp.vec3  # the ray parameter between block faces on each axis
    alive: wp.int32


@wp.func
def to_box(g: GridDevice, p: wp.vec3) -> wp.vec3:
    return g.world_to_box * p + g.box_offset


@wp.func
def grid_density(g: GridDevice, p: wp.vec3) -> float:
    """The trilinear density at world point p (0 outside the box)."""
    return wp.volume_sample_f(g.volume, to_box(g, p), wp.Volume.LINEAR)


@wp.func
def majorant_begin(g: GridDevice, o: wp.vec3, d: wp.vec3, t0: float, t1: float) -> MajorantWalk:
    """The DDA over [t0, t1] of the ray o + t d, clipped to the grid's box."""
    w = MajorantWalk()
    w.alive = 0
    qo = to_box(g, o)
    qd = g.world_to_box * d
    lo = t0
    hi = t1
    for a in range(3):
        if qd[a] == 0.0:
            if qo[a] < 0.0 or qo[a] > g.box_max[a]:
                return w
        else:
            inv = 1.0 / qd[a]
            ta = (0.0 - qo[a]) * inv
            tb = (g.box_max[a] - qo[a]) * inv
            lo = wp.max(lo, wp.min(ta, tb))
            hi = wp.min(hi, wp.max(ta, tb))
    if not (hi > lo):
        return w
    w.alive = 1
    w.t = lo
    w.t_end = hi
    u = (qo + qd * lo) / g.block  # the entry point in block units
    for a in range(3):
        c = wp.clamp(int(wp.floor(u[a])), 0, g.res[a] - 1)
        w.cell[a] = c
        if qd[a] == 0.0:
            w.step[a] = 0
            w.next_t[a] = FLOAT_INF
            w.delta_t[a] = FLOAT_INF
        else:
            dv = qd[a] / g.block  # blocks per unit of t
            face = float(c)
            if dv > 0.0:
                face = float(c + 1)
                w.step[a] = 1
            else:
                w.step[a] = -1
            w.next_t[a] = lo + (face - u[a]) / dv
            w.delta_t[a] = wp.abs(1.0 / dv)
    return w



@wp.func
def majorant_next(g: GridDevice, majorants: wp.array(dtype=wp.float32), w: MajorantWalk):
    """(alive, t0, t1, max and min density on [t0, t1], the walk advanced)."""
    nxt = w
    if w.alive == 0 or not (w.t < w.t_end):
        nxt.alive = 0
        return False, 0.0, 0.0, 0.0, 0.0, nxt
    axis = 0
    if w.next_t[1] < w.next_t[axis]:
        axis = 1
    if w.next_t[2] < w.next_t[axis]:
        axis = 2
    t1 = wp.min(w.next_t[axis], w.t_end)
    index = g.majorant_offset + (w.cell[0] * g.res[1] + w.cell[1]) * g.res[2] + w.cell[2]
    dmax = majorants[2 * index]
    dmin = majorants[2 * index + 1]
    nxt.t = t1
    c = w.cell[axis] + w.step[axis]
    nxt.next_t[axis] = w.next_t[axis] + w.delta_t[axis]
    nxt.cell[axis] = c
    if c < 0 or c >= g.res[axis]:
        nxt.alive = 0  # out of the grid: this is the last segment
        nxt.t_end = t1
    return True, w.t, t1, dmax, dmin, nxt


@wp.func
def segment_control_depth(g: GridDevice, majorants: wp.array(dtype=wp.float32), o: wp.vec3, d: wp.vec3, t0: float, t1: float) -> float:
    """The optical depth over [t0, t1] of the density midway between each block's minorant and majorant."""
    w = majorant_begin(g, o, d, t0, t1)
    depth = float(0.0)
    alive = w.alive != 0
    while alive:
        alive, s0, s1, dmax, dmin, w = majorant_next(g, majorants, w)
        if alive:
            depth = depth + 0.5 * (dmax + dmin) * (s1 - s0)
    return depth


@wp.func
def max3f(v: wp.vec3) -> float:
    return wp.max(v[0], wp.max(v[1], v[2]))


@wp.func
def grid_transmittance(g: GridDevice, majorants: wp.array(dtype=wp.float32), o: wp.vec3, d: wp.vec3, t0: float, t1: float, rng: wp.uint32):
    """Residual ratio tracking: an unbiased estimate of the RGB transmittance over [t0, t1]; returns it and the RNG.

    In each majorant segment the block's minimum density is a control medium, whose
    transmittance is exact; tentative collisions come from the residual's scalar
    majorant sigma_bar = (dmax - dmin) max(sigma_t), and each multiplies channel c by
    1 - sigma_t[c] (density(x) - dmin) / sigma_bar, in [0, 1]. Once all channels are
    below RATIO_TRACKING_ROULETTE, Russian roulette (survival = max channel) goes on.
    """
    state = rng
    tr = wp.vec3(1.0, 1.0, 1.0)
    st_max = max3f(g.sigma_t)
    w = majorant_begin(g, o, d, t0, t1)
    alive = w.alive != 0 and st_max > 0.0
    while alive:
        alive, s0, s1, dmax, dmin, w = majorant_next(g, majorants, w)
        if alive:
            control = g.sigma_t * (dmin * (s1 - s0))
            tr = wp.cw_mul(tr, wp.vec3(wp.exp(-control[0]), wp.exp(-control[1]), wp.exp(-control[2])))
            sbar = (dmax - dmin) * st_max
            if sbar > 0.0:
                t = s0 - wp.log(1.0 - wp.randf(state)) / sbar
                while t < s1:
                    residual = grid_density(g, o + d * t) - dmin
                    tr = wp.cw_mul(tr, wp.vec3(1.0, 1.0, 1.0) - g.sigma_t * (residual / sbar))
                    t = t - wp.log(1.0 - wp.randf(state)) / sbar
            m = max3f(tr)
            if m < RATIO_TRACKING_ROULETTE:
                if m <= 0.0 or wp.randf(state) >= m:
                    return wp.vec3(0.0, 0.0, 0.0), state
                tr = tr / m
    return tr, state


@wp.func
def grid_flight(g: GridDevice, majorants: wp.array(dtype=wp.float32), o: wp.vec3, d: wp.vec3, t0: float, t1: float, rng: wp.uint32):
    """Delta tracking over [t0, t1]: (scattered, t, weight, rng).

    At a tentative collision x (rate sigma_bar), it scatters with probability
    P = mean(sigma_t(x)) / sigma_bar, weight sigma_s(x) / mean(sigma_t(x)), else it
    goes on with weight (sigma_bar - sigma_t(x)) / (sigma_bar - mean(sigma_t(x))):
    the null-collision estimator's weights, which are 1 and the albedo for grey media.
    With no collision before t1, the weight is the product of the null weights.
    """
    state = rng
    weight = wp.vec3(1.0, 1.0, 1.0)
    st_max = max3f(g.sigma_t)
    st_mean = (g.sigma_t[0] + g.sigma_t[1] + g.sigma_t[2]) / 3.0
    w = majorant_begin(g, o, d, t0, t1)
    alive = w.alive != 0 and st_max > 0.0
    while alive:
        alive, s0, s1, dmax, dmin, w = majorant_next(g, majorants, w)
        sbar = dmax * st_max
        if alive and sbar > 0.0:
            t = s0 - wp.log(1.0 - wp.randf(state)) / sbar
            while t < s1:
                dens = grid_density(g, o + d * t)
                p_real = dens * st_mean / sbar
                if wp.randf(state) < p_real:
                    return True, t, wp.cw_mul(weight, g.sigma_s) / st_mean, state
                weight = wp.cw_mul(weight, wp.vec3(sbar, sbar, sbar) - g.sigma_t * dens) / (sbar - dens * st_mean)
                t = t - wp.log(1.0 - wp.randf(state)) / sbar
    return False, t1, weight, state
