"""Distance sampling in grids (kernels/grid_sampling.py) and the light-side cache, against NumPy.

The sampler's density is checked through its weights: for any bin, E[weight 1{t in bin}]
is the integral of G over the bin's part of the grid's non-empty blocks (G = 1/r^2 for a
point light, 1 for a distant light), by quadrature; and weight x pdf is G at every sample,
G from NumPy. The cache is checked against SciPy's trilinear interpolation of its own
nodes (its lookup) and against a fine quadrature of its control (the blocks' mean density,
from the voxels) toward the light. Means are compared within 4 standard errors.
"""

import numpy as np
import pytest
import warp as wp
from scipy.ndimage import map_coordinates

import warpmedia as wm
from warpmedia.device.grids import MAJORANT_BLOCK, light_cache_nodes, majorant_grid
from warpmedia.device.structs import SceneData
from warpmedia.device.upload import DeviceScene
from warpmedia.io.vdb import DenseGrid
from warpmedia.kernels.grid_sampling import cached_light_transmittance, sample_grid_distance
from warpmedia.kernels.lights import sample_light
from warpmedia.kernels.medium import MediumSegment
from warpmedia.kernels.render_kernel import distance_choice
from warpmedia.kernels.scattering import medium_params
from warpmedia.renderer.techniques import resolve_technique
from warpmedia.scene import GridMedium

wp.config.quiet = True
DEVICES = ["cpu"] + (["cuda:0"] if wp.get_cuda_device_count() > 0 else [])
EDGE_U = (0.0, 1.0 - 2.0**-24)


def lumpy_medium(n=20, seed=4):
    """A lumpy density over [-1, 1]^3 (voxel 2/(n-1)), zero where x < -0.2 and y < 0.2 (empty blocks on the way)."""
    rng = np.random.default_rng(seed)
    x = np.linspace(-1, 1, n)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    v = 0.5 + 1.5 * (np.sin(3 * X + 1) * np.cos(2 * Y) + 1) * rng.uniform(0.5, 1.0, (n, n, n))
    v[(X < -0.2) & (Y < 0.2)] = 0.0
    m = np.eye(4)
    m[[0, 1, 2], [0, 1, 2]] = 2.0 / (n - 1)
    m[3, :3] = -1.0
    return GridMedium(sigma_a=(0.2, 0.3, 0.4), sigma_s=(1.0, 0.8, 0.6), g=0.4, density=DenseGrid(v.astype(np.float32), (0, 0, 0), m), name="lumpy")


def scene_with(light, medium):
    cam = wm.Camera.look_at([0, 0, 5], [0, 0, 0], fov_x_deg=40, resolution=(4, 4))
    return wm.Scene(camera=cam, meshes=[medium.boundary(0)], lights=[light], media=[medium])


def make_kernel(technique):
    """A kernel drawing distances on one ray with ``technique`` in grid 0, for light 0 sampled at (0.5, 0.5)."""
    segment_distance = distance_choice(*resolve_technique(technique)).segment_distance

    @wp.kernel(enable_backward=False, module="unique")
    def draw(
        scene: SceneData,
        o: wp.vec3,
        d: wp.vec3,
        lo: float,
        hi: float,
        us: wp.array(dtype=float),
        t: wp.array(dtype=float),
        pdf: wp.array(dtype=float),
        weight: wp.array(dtype=float),
    ):
        i = wp.tid()
        ls = sample_light(scene.lights[0], 0.5, 0.5)
        seg = MediumSegment()
        seg.medium = 0
        ds = sample_grid_distance(scene, 0, 0, o, d, lo, hi, ls, medium_params(scene, 0), seg, us[i], 0, segment_distance)
        t[i] = ds.t
        pdf[i] = ds.pdf
        weight[i] = ds.weight

    return draw


@wp.kernel(enable_backward=False)
def lookup_kernel(scene: SceneData, slot: int, points: wp.array(dtype=wp.vec3), out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = cached_light_transmittance(scene, 0, slot, points[i])


_KERNELS = {}


def draws(scene_data, technique, o, d, lo, hi, us, device):
    if technique not in _KERNELS:
        _KERNELS[technique] = make_kernel(technique)
    n = len(us)
    t, pdf, w = (wp.zeros(n, dtype=float, device=device) for _ in range(3))
    inputs = [scene_data, wp.vec3(*o), wp.vec3(*d), float(lo), float(hi), wp.array(np.asarray(us, np.float32), dtype=float, device=device), t, pdf, w]
    wp.launch(_KERNELS[technique], n, inputs=inputs, device=device)
    return t.numpy().astype(np.float64), pdf.numpy().astype(np.float64), w.numpy().astype(np.float64)


def dense_mask(m, o, d, t):
    """Whether o + t d lies in a block of non-zero maximum density (the blocks the sampler draws from)."""
    q = (np.c_[o + np.outer(t, d), np.ones(len(t))] @ np.linalg.inv(m.box_to_world))[:, :3]
    inside = np.all((q >= 0) & (q <= np.array(m.density.values.shape) - 1), axis=1)
    grid = majorant_grid(m)
    b = np.clip((q // MAJORANT_BLOCK).astype(int), 0, np.array(grid.shape) - 1)
    return inside & (grid[b[:, 0], b[:, 1], b[:, 2]] > 0)


def check_bins(m, t, w, ok, g_of_t, n):
    """E[w 1{t in bin}] against the quadrature of G over each bin's non-empty blocks."""
    grid_t = np.linspace(RAY_LO, RAY_HI, 200001)
    mask = dense_mask(m, RAY_O, RAY_D, grid_t)
    assert 0.2 < mask.mean() < 0.9  # the ray crosses empty blocks and dense ones
    f = np.where(mask, g_of_t(grid_t), 0.0)
    edges = np.linspace(RAY_LO, RAY_HI, 13)
    for a, b in zip(edges[:-1], edges[1:]):
        inside = (grid_t >= a) & (grid_t <= b)
        expected = np.trapezoid(f[inside], grid_t[inside])
        est = np.where((t >= a) & (t < b) & ok, w, 0.0)
        assert abs(est.mean() - expected) <= 4 * est.std() / np.sqrt(n) + 1e-6 * max(expected, 1.0), (a, est.mean(), expected)


RAY_O, RAY_D = np.array([-1.6, -0.7, 0.3]), np.array([1.0, 0.35, -0.1]) / np.linalg.norm([1.0, 0.35, -0.1])
RAY_LO, RAY_HI = 0.0, 3.6
LAMP = np.array([0.1, 0.15, 0.05])  # inside the grid, near the ray


def inverse_square(t):
    return 1.0 / np.sum((RAY_O + np.outer(t, RAY_D) - LAMP) ** 2, axis=1)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("technique", ["equiangular", "fitted_product_adaptive", "mis:point_normal"])
def test_point_light_density_is_what_the_weights_say(technique, device):
    """E[w 1{t in bin}] = integral of 1/r^2 over the bin's non-empty blocks; w pdf = 1/r^2 at each sample."""
    m = lumpy_medium()
    scene = DeviceScene(scene_with(wm.PointLight(LAMP, [1.0, 1.0, 1.0]), m), device=device)
    n = 400_000
    us = np.random.default_rng(1).random(n)
    t, pdf, w = draws(scene.data, technique, RAY_O, RAY_D, RAY_LO, RAY_HI, us, device)
    ok = pdf > 0
    assert ok.mean() > 0.999
    assert np.all((t[ok] >= RAY_LO) & (t[ok] <= RAY_HI)) and np.all(np.isfinite(w[ok]))
    np.testing.assert_allclose((w * pdf)[ok], inverse_square(t[ok]), rtol=2e-4)
    check_bins(m, t, w, ok, inverse_square, n)
    t, pdf, w = draws(scene.data, technique, RAY_O, RAY_D, RAY_LO, RAY_HI, EDGE_U, device)
    assert np.all(pdf > 0) and np.all(np.isfinite(w)) and np.all((t >= RAY_LO) & (t <= RAY_HI))


@pytest.mark.parametrize("device", DEVICES)
def test_distant_light_density_is_what_the_weights_say(device):
    """A distant light: the blocks by the cache's product, free flight in each; E[w 1{bin}] = the bin's dense length."""
    m = lumpy_medium()
    scene = DeviceScene(scene_with(wm.DistantLight([0.2, -1.0, 0.1], [1.0, 1.0, 1.0]), m), device=device)
    n = 400_000
    us = np.random.default_rng(2).random(n)
    t, pdf, w = draws(scene.data, "fitted_product_adaptive", RAY_O, RAY_D, RAY_LO, RAY_HI, us, device)
    ok = pdf > 0
    assert ok.all() and np.all(np.isfinite(w)) and np.all((t >= RAY_LO) & (t <= RAY_HI))
    np.testing.assert_allclose(w * pdf, 1.0, rtol=1e-5)
    check_bins(m, t, w, ok, np.ones_like, n)
    t, pdf, w = draws(scene.data, "fitted_product_adaptive", RAY_O, RAY_D, RAY_LO, RAY_HI, EDGE_U, device)
    assert np.all(pdf > 0) and np.all(np.isfinite(w)) and np.all((t >= RAY_LO) & (t <= RAY_HI))


@pytest.mark.parametrize("device", DEVICES)
def test_an_empty_grid_gives_no_sample(device):
    m = lumpy_medium()
    m = GridMedium(sigma_a=m.sigma_a, sigma_s=m.sigma_s, g=m.g, density=DenseGrid(np.zeros((20, 20, 20), np.float32), (0, 0, 0), m.box_to_world), name="empty")
    scene = DeviceScene(scene_with(wm.PointLight(LAMP, [1.0, 1.0, 1.0]), m), device=device)
    t, pdf, w = draws(scene.data, "equiangular", RAY_O, RAY_D, RAY_LO, RAY_HI, [0.0, 0.5, EDGE_U[1]], device)
    assert np.all(pdf == 0) and np.all(w == 0)


def block_means(m, block=MAJORANT_BLOCK):
    """Each block's mean density (MAJORANT_BLOCK^3 cells), from the voxels: a trilinear cell's mean is its 8 corners' mean."""
    v = m.density.values.astype(np.float64)
    cell = (v[:-1, :-1, :-1] + v[1:, :-1, :-1] + v[:-1, 1:, :-1] + v[:-1, :-1, 1:] + v[1:, 1:, :-1] + v[1:, :-1, 1:] + v[:-1, 1:, 1:] + v[1:, 1:, 1:]) / 8
    res = -(-np.array(cell.shape) // block)
    padded = np.zeros(tuple(res * block))
    padded[: cell.shape[0], : cell.shape[1], : cell.shape[2]] = cell
    return padded.reshape(res[0], block, res[1], block, res[2], block).mean(axis=(1, 3, 5))


def control_transmittance_by_quadrature(m, points, target, distant, sigma):
    """exp(-sigma * the optical depth of the blocks' mean density) from each point toward the light, finely."""
    means = block_means(m)
    w = np.linalg.inv(m.box_to_world)
    box_max = np.array(m.density.values.shape) - 1.0
    out = []
    for p in points:
        if distant:
            direction, reach = target, 10.0
        else:
            direction = target - p
            reach = np.linalg.norm(direction)
            direction = direction / reach
        s = np.linspace(0.0, reach, 8001)
        q = (np.c_[p + np.outer(s, direction), np.ones(len(s))] @ w)[:, :3]
        inside = np.all((q >= 0) & (q <= box_max), axis=1)
        b = np.clip((q // MAJORANT_BLOCK).astype(int), 0, np.array(means.shape) - 1)
        out.append(np.exp(-sigma * np.trapezoid(np.where(inside, means[b[:, 0], b[:, 1], b[:, 2]], 0.0), s)))
    return np.array(out)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("light", ["point", "distant"])
def test_light_cache_is_a_trilinear_lattice_near_the_true_transmittance(light, device):
    m = lumpy_medium(n=33)
    if light == "point":
        target, distant, host = LAMP, False, wm.PointLight(LAMP, [1.0, 1.0, 1.0])
    else:
        target, distant, host = np.array([-0.2, 1.0, -0.1]) / np.linalg.norm([-0.2, 1.0, -0.1]), True, wm.DistantLight([0.2, -1.0, 0.1], [1.0] * 3)
    scene = DeviceScene(scene_with(host, m), device=device)
    slot = int(scene.data.cache_slot.numpy()[0])
    assert slot >= 0
    cells = np.array(scene.data.grids.numpy()[0]["cache_cells"])
    nodes_q = light_cache_nodes(m, cells)
    values = scene.data.light_cache.numpy()[slot : slot + nodes_q[..., 0].size].reshape(nodes_q.shape[:3])
    rng = np.random.default_rng(5)
    pts = rng.uniform(-1.2, 1.2, (3000, 3))  # some outside the box: the lookup clamps to it
    out = wp.zeros(len(pts), dtype=float, device=device)
    wp.launch(lookup_kernel, len(pts), inputs=[scene.data, slot, wp.array(pts, dtype=wp.vec3, device=device), out], device=device)
    q = (np.c_[pts, np.ones(len(pts))] @ np.linalg.inv(m.box_to_world))[:, :3]
    box_max = np.array(m.density.values.shape) - 1.0
    f = np.clip(q / box_max, 0, 1) * cells
    expected = map_coordinates(values.astype(np.float64), f.T, order=1, mode="nearest")
    np.testing.assert_allclose(out.numpy(), expected, rtol=1e-5, atol=1e-6)
    # the lattice's values: the control depth toward the light (the blocks' mean density) at the nodes, which
    # the cache marches one step per block: within 0.1 + 5% of a fine quadrature of the same control
    sigma = float(np.mean(m.sigma_t))
    sample = rng.choice(nodes_q.reshape(-1, 3).shape[0], 80, replace=False)
    nodes_w = nodes_q.reshape(-1, 3)[sample] @ m.box_to_world[:3, :3] + m.box_to_world[3, :3]
    depth_ref = -np.log(control_transmittance_by_quadrature(m, nodes_w, target, distant, sigma))
    depth_got = -np.log(values.reshape(-1)[sample].astype(np.float64))
    assert depth_ref.max() > 1.0  # the light is seen through the medium
    assert np.all(np.abs(depth_got - depth_ref) <= 0.05 * depth_ref + 0.1), np.c_[depth_ref, depth_got]
    # no cache for a grid's dome: the lookup is 1
    out = wp.zeros(1, dtype=float, device=device)
    wp.launch(lookup_kernel, 1, inputs=[scene.data, -1, wp.array(pts[:1], dtype=wp.vec3, device=device), out], device=device)
    assert out.numpy()[0] == 1.0
