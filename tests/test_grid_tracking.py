"""Grid media on the device: majorant bounds, the transmittance estimate and delta tracking against quadrature.

The references are independent of the code under test: densities come from
SciPy's trilinear ``map_coordinates`` on the same values, integrated along the
ray with the trapezoid rule on a fine lattice; means are compared within 4
standard errors.
"""

import numpy as np
import pytest
import warp as wp
from scipy.ndimage import map_coordinates

from warpmedia.io.vdb import DenseGrid
from warpmedia.device.grids import MAJORANT_BLOCK, grid_device, majorant_grid, minorant_grid
from warpmedia.device.structs import GridDevice
from warpmedia.kernels.grid import DEBIAS_MAX_ORDER, DEBIAS_RATIO, RATIO_TRACKING_ROULETTE, debias_order, grid_density, grid_flight, grid_transmittance, segment_control_depth
from warpmedia.scene import GridMedium

wp.config.quiet = True
DEVICES = ["cpu"] + (["cuda:0"] if wp.get_cuda_device_count() > 0 else [])


@wp.kernel(enable_backward=False)
def transmittance_kernel(
    g: GridDevice, majorants: wp.array(dtype=wp.float32), o: wp.vec3, d: wp.vec3, t0: float, t1: float, seed: int, out: wp.array(dtype=wp.vec3)
):
    i = wp.tid()
    rng = wp.rand_init(seed, i)
    tr = grid_transmittance(g, majorants, o, d, t0, t1, -1.0, rng)
    out[i] = tr


@wp.kernel(enable_backward=False)
def offset_transmittance_kernel(
    g: GridDevice, majorants: wp.array(dtype=wp.float32), o: wp.vec3, d: wp.vec3, t0: float, t1: float, seed: int, offsets: wp.array(dtype=wp.float32), out: wp.array(dtype=wp.vec3)
):
    i = wp.tid()
    rng = wp.rand_init(seed, i)
    out[i] = grid_transmittance(g, majorants, o, d, t0, t1, offsets[i], rng)


@wp.kernel(enable_backward=False)
def flight_kernel(
    g: GridDevice,
    majorants: wp.array(dtype=wp.float32),
    o: wp.vec3,
    d: wp.vec3,
    t0: float,
    t1: float,
    seed: int,
    first: wp.array(dtype=wp.float32),
    hit_t: wp.array(dtype=wp.float32),
    weight: wp.array(dtype=wp.vec3),
    by_base: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    rng = wp.rand_init(seed, i)
    scattered, t, w, emitted, base_lobe = grid_flight(g, majorants, o, d, t0, t1, first[i], rng)
    hit_t[i] = wp.where(scattered, t, -1.0)
    weight[i] = w
    by_base[i] = wp.where(base_lobe, 1, 0)


@wp.kernel(enable_backward=False)
def order_kernel(us: wp.array(dtype=float), order: wp.array(dtype=int), p: wp.array(dtype=float)):
    i = wp.tid()
    j, pj = debias_order(us[i])
    order[i] = j
    p[i] = pj


@wp.kernel(enable_backward=False)
def density_kernel(g: GridDevice, points: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.float32)):
    i = wp.tid()
    out[i] = grid_density(g, points[i])


@wp.kernel(enable_backward=False)
def majorant_depth_kernel(g: GridDevice, majorants: wp.array(dtype=wp.float32), o: wp.vec3, d: wp.vec3, t0: float, t1: float, out: wp.array(dtype=wp.float32)):
    out[0] = segment_control_depth(g, majorants, o, d, t0, t1)


def smooth_grid(n=24, seed=3):
    """A lumpy, strictly non-negative density with zero padding, voxel size 0.1, origin (-1, -0.5, 0.2)."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 1, n)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    v = 1.0 + 0.8 * np.sin(7 * X + 1) * np.cos(5 * Y) * np.sin(3 * Z + 2) + 0.3 * rng.random((n, n, n))
    v[(X - 0.5) ** 2 + (Y - 0.5) ** 2 > 0.2] = 0.0  # a hole-free column with empty corners
    pad = np.zeros((n + 2,) * 3, np.float32)
    pad[1:-1, 1:-1, 1:-1] = v
    return DenseGrid.from_voxel_size(pad, 0.1, origin=(-1.0, -0.5, 0.2))


def medium(grid, sigma_a=(0.1, 0.3, 0.9), sigma_s=(1.2, 0.8, 0.2)):
    return GridMedium(sigma_a=sigma_a, sigma_s=sigma_s, density=grid, name="/grid")


def reference_density(m, points):
    q = np.c_[points, np.ones(len(points))] @ np.linalg.inv(m.box_to_world)
    return map_coordinates(m.density.values.astype(np.float64), q[:, :3].T, order=1, mode="constant", cval=0.0)


def reference_depth(m, o, d, t0, t1, steps=20001):
    t = np.linspace(t0, t1, steps)
    return np.trapezoid(reference_density(m, o + np.outer(t, d)), t)


RAYS = [
    (np.array([-1.5, 0.7, 1.3]), np.array([1.0, 0.1, 0.05]), 0.0, 4.0),
    (np.array([0.2, 0.7, -0.5]), np.array([0.1, 0.05, 1.0]), 0.3, 2.5),  # starts outside, ends inside
    (np.array([0.15, 0.66, 1.1]), np.array([0.6, -0.7, 0.4]), 0.0, 0.9),  # starts inside
]


def unit(d):
    return d / np.linalg.norm(d)


@pytest.mark.parametrize("device", DEVICES)
def test_density_matches_trilinear_reference(device):
    m = medium(smooth_grid())
    g, maj, vol = grid_device(m, device)
    rng = np.random.default_rng(0)
    corners = m.world_bounds()
    pts = rng.uniform(corners.min(0) - 0.2, corners.max(0) + 0.2, size=(5000, 3))
    out = wp.zeros(len(pts), dtype=wp.float32, device=device)
    wp.launch(density_kernel, len(pts), inputs=[g, wp.array(pts, dtype=wp.vec3, device=device), out], device=device)
    np.testing.assert_allclose(out.numpy(), reference_density(m, pts), atol=2e-5)


@pytest.mark.parametrize("device", DEVICES)
def test_majorant_and_minorant_bound_every_point_and_give_the_control_depth(device):
    m = medium(smooth_grid())
    g, maj, vol = grid_device(m, device)
    for o, d, t0, t1 in RAYS:
        d = unit(d)
        out = wp.zeros(1, dtype=wp.float32, device=device)
        wp.launch(majorant_depth_kernel, 1, inputs=[g, maj, wp.vec3(*o), wp.vec3(*d), t0, t1, out], device=device)
        # the majorant's depth, by brute force: every point's block majorant, from NumPy
        t = np.linspace(t0, t1, 200001)
        q = (np.c_[o + np.outer(t, d), np.ones(len(t))] @ np.linalg.inv(m.box_to_world))[:, :3]
        inside = np.all((q >= 0) & (q <= np.array(m.density.values.shape) - 1), axis=1)
        grid = majorant_grid(m)
        blocks = np.clip((q // MAJORANT_BLOCK).astype(int), 0, np.array(grid.shape) - 1)
        bound = np.where(inside, grid[blocks[:, 0], blocks[:, 1], blocks[:, 2]], 0.0)
        floor = np.where(inside, minorant_grid(m)[blocks[:, 0], blocks[:, 1], blocks[:, 2]], 0.0)
        density = reference_density(m, o + np.outer(t, d))
        assert np.all(bound + 1e-6 >= density) and np.all(floor - 1e-6 <= density)
        assert out.numpy()[0] == pytest.approx(np.trapezoid(0.5 * (bound + floor), t), rel=2e-3, abs=1e-5)


@pytest.mark.parametrize("device", DEVICES)
def test_the_transmittance_estimate_is_unbiased(device):
    m = medium(smooth_grid())
    g, maj, vol = grid_device(m, device)
    n = 1_000_000
    for k, (o, d, t0, t1) in enumerate(RAYS):
        d = unit(d)
        out = wp.zeros(n, dtype=wp.vec3, device=device)
        wp.launch(transmittance_kernel, n, inputs=[g, maj, wp.vec3(*o), wp.vec3(*d), t0, t1, 11 + k, out], device=device)
        est = out.numpy().astype(np.float64)
        expected = np.exp(-m.sigma_t * reference_depth(m, o, d, t0, t1))
        assert expected.min() > 1e-3 and expected.max() < 0.999  # the ray sees the medium
        se = est.std(axis=0) / np.sqrt(n)
        assert np.all(np.abs(est.mean(axis=0) - expected) <= 4 * se + 1e-6), (k, est.mean(axis=0), expected, se)


@pytest.mark.parametrize("device", DEVICES)
def test_a_given_first_offset_keeps_the_transmittance_unbiased(device):
    """The first march's offset from the caller (a Sobol' number; here stratified over the estimates, with
    u = 0 and 1 - 2^-24 among them), the rest from the stream: the mean within 4 SE of the quadrature."""
    m = medium(smooth_grid())
    g, maj, vol = grid_device(m, device)
    n = 1_000_000
    offsets = np.random.default_rng(4).permutation((np.arange(n) + 0.5) / n).astype(np.float32)
    offsets[:2] = [0.0, 1.0 - 2.0**-24]
    for k, (o, d, t0, t1) in enumerate(RAYS):
        d = unit(d)
        out = wp.zeros(n, dtype=wp.vec3, device=device)
        wp.launch(offset_transmittance_kernel, n, inputs=[g, maj, wp.vec3(*o), wp.vec3(*d), t0, t1, 21 + k, wp.array(offsets, dtype=wp.float32, device=device), out], device=device)
        est = out.numpy().astype(np.float64)
        assert np.all(np.isfinite(est[:2]))
        expected = np.exp(-m.sigma_t * reference_depth(m, o, d, t0, t1))
        se = est.std(axis=0) / np.sqrt(n)
        assert np.all(np.abs(est.mean(axis=0) - expected) <= 4 * se + 1e-6), (k, est.mean(axis=0), expected, se)


@pytest.mark.parametrize("device", DEVICES)
def test_a_deep_transmittance_stays_unbiased_with_a_bounded_weight(device):
    """Optical depths of 10 to 16 (T 1e-5 to 1e-7), where Russian roulette decides: the mean within 4 SE,
    no estimate above RATIO_TRACKING_ROULETTE (a survivor is set back to it, not to 1), and a relative
    variance near threshold / T - 1 (with survival m and survivors at 1 it would be near 1 / T)."""
    m = medium(smooth_grid(), sigma_a=(1.0, 2.0, 3.0), sigma_s=(4.0, 4.0, 4.0))
    g, maj, vol = grid_device(m, device)
    n = 1_000_000
    o, d, t0, t1 = RAYS[0]
    d = unit(d)
    out = wp.zeros(n, dtype=wp.vec3, device=device)
    wp.launch(transmittance_kernel, n, inputs=[g, maj, wp.vec3(*o), wp.vec3(*d), t0, t1, 5, out], device=device)
    est = out.numpy().astype(np.float64)
    expected = np.exp(-m.sigma_t * reference_depth(m, o, d, t0, t1))
    assert expected.max() < 0.2 * RATIO_TRACKING_ROULETTE  # the roulette's region
    se = est.std(axis=0) / np.sqrt(n)
    assert np.all(np.abs(est.mean(axis=0) - expected) <= 4 * se), (est.mean(axis=0), expected, se)
    assert est.max() <= RATIO_TRACKING_ROULETTE * (1 + 1e-5)
    rel_var = est[:, 0].var() / expected[0] ** 2
    assert rel_var <= 1.5 * RATIO_TRACKING_ROULETTE / expected[0], rel_var


def in_box(m, points):
    """1 where world points lie in the grid's box [0, n - 1]^3 (box coordinates), else 0."""
    q = (np.c_[points, np.ones(len(points))] @ np.linalg.inv(m.box_to_world))[:, :3]
    top = np.array(m.density.values.shape) - 1.0
    return np.all((q >= 0.0) & (q <= top), axis=1).astype(np.float64)


# a global medium that fills the box too (GridDevice.base_*): chromatic, its albedo unlike the grid's
BASE_SIGMA_A = np.array([0.3, 0.1, 0.05])
BASE_SIGMA_S = np.array([0.2, 0.5, 0.9])


def with_base(g):
    g.base_sigma_t = wp.vec3(*(BASE_SIGMA_A + BASE_SIGMA_S).tolist())
    g.base_sigma_s = wp.vec3(*BASE_SIGMA_S.tolist())
    g.base_medium = 0
    return g


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("first, base", [("stream", False), ("given", False), ("stream", True)])
def test_delta_tracking_is_unbiased(device, first, base):
    """E[w 1{escape}] = T, and E[w 1{t in bin}] = integral of T sigma_s over the bin, per channel.

    ``given``: the first tentative collision from a number of the caller's (uniform here), carried
    over block ends as the exponential's residual, as a Sobol' number is. ``base``: a global medium
    fills the box too: T is the two's, and the collisions that scatter by its phase carry its part
    of sigma_s, the others the grid's, each bin checked for each part.
    """
    m = medium(smooth_grid())
    g, maj, vol = grid_device(m, device)
    base_s = BASE_SIGMA_S if base else np.zeros(3)
    base_t = BASE_SIGMA_A + BASE_SIGMA_S if base else np.zeros(3)
    if base:
        g = with_base(g)
    n = 1_000_000
    o, d, t0, t1 = RAYS[0]
    d = unit(d)
    hit = wp.zeros(n, dtype=wp.float32, device=device)
    weight = wp.zeros(n, dtype=wp.vec3, device=device)
    by_base = wp.zeros(n, dtype=wp.int32, device=device)
    us = np.random.default_rng(6).random(n).astype(np.float32) if first == "given" else np.full(n, -1.0, np.float32)
    wp.launch(flight_kernel, n, inputs=[g, maj, wp.vec3(*o), wp.vec3(*d), t0, t1, 5, wp.array(us, dtype=wp.float32, device=device), hit, weight, by_base], device=device)
    t_hit, w, lobe = hit.numpy(), weight.numpy().astype(np.float64), by_base.numpy()
    assert base or not lobe.any()
    t = np.linspace(t0, t1, 40001)
    points = o + np.outer(t, d)
    sigma = reference_density(m, points)
    inside = in_box(m, points)
    assert 0.3 < inside.mean() < 0.9  # the ray enters the box and leaves it
    edges = np.linspace(t0, t1, 9)
    for c in range(3):
        extinction = m.sigma_t[c] * sigma + base_t[c] * inside
        depth = np.concatenate([[0.0], np.cumsum(0.5 * (extinction[1:] + extinction[:-1]) * np.diff(t))])
        escaped = np.where(t_hit < 0, w[:, c], 0.0)
        expected = np.exp(-depth[-1])
        assert abs(escaped.mean() - expected) <= 4 * escaped.std() / np.sqrt(n) + 1e-6
        parts = [(m.sigma_s[c] * sigma, lobe == 0), (base_s[c] * inside, lobe == 1)]
        for scattering, of_part in parts[: 2 if base else 1]:
            integrand = np.exp(-depth) * scattering
            for a, b in zip(edges[:-1], edges[1:]):
                span = (t >= a) & (t <= b)
                expected = np.trapezoid(integrand[span], t[span])
                est = np.where((t_hit >= a) & (t_hit < b) & of_part, w[:, c], 0.0)
                assert abs(est.mean() - expected) <= 4 * est.std() / np.sqrt(n) + 1e-5, (c, a, est.mean(), expected)


@pytest.mark.parametrize("device", DEVICES)
def test_a_global_medium_in_the_box_multiplies_the_transmittance_by_its_closed_form(device):
    """Over the part of the ray in the box, and over nothing on a ray that misses it."""
    n = 12
    v = np.full((n, n, n), 1.7, np.float32)
    m = medium(DenseGrid.from_voxel_size(v, 0.1, origin=(0.0, 0.0, 0.0)))
    g, maj, vol = grid_device(m, device)
    g = with_base(g)
    for o, d, inside in ((np.array([-0.5, 0.52, 0.41]), unit(np.array([1.0, 0.1, 0.05])), True), (np.array([-0.5, 3.0, 0.41]), np.array([1.0, 0.0, 0.0]), False)):
        out = wp.zeros(100, dtype=wp.vec3, device=device)
        wp.launch(transmittance_kernel, 100, inputs=[g, maj, wp.vec3(*o), wp.vec3(*d), 0.0, 3.0, 3, out], device=device)
        t = np.linspace(0.0, 3.0, 30001)
        length = np.trapezoid(in_box(m, o + np.outer(t, d)), t)
        assert (length > 0.5) == inside
        expected = np.exp(-m.sigma_t * reference_depth(m, o, d, 0.0, 3.0) - (BASE_SIGMA_A + BASE_SIGMA_S) * length)
        np.testing.assert_allclose(out.numpy(), np.broadcast_to(expected, (100, 3)), rtol=2e-3)


@pytest.mark.parametrize("device", DEVICES)
def test_the_transmittance_is_exact_where_the_density_is_constant_or_zero(device):
    """Blocks with max = min need no lookup: a constant grid gives exp(-sigma_t rho L) at every sample; an empty one, 1."""
    n = 12
    for value in (0.0, 1.7):
        v = np.full((n, n, n), value, np.float32)
        m = medium(DenseGrid.from_voxel_size(v, 0.1, origin=(0.0, 0.0, 0.0)))
        g, maj, vol = grid_device(m, device)
        o, d = np.array([-0.5, 0.52, 0.41]), unit(np.array([1.0, 0.1, 0.05]))
        out = wp.zeros(1000, dtype=wp.vec3, device=device)
        wp.launch(transmittance_kernel, 1000, inputs=[g, maj, wp.vec3(*o), wp.vec3(*d), 0.0, 3.0, 3, out], device=device)
        expected = np.exp(-m.sigma_t * reference_depth(m, o, d, 0.0, 3.0))
        np.testing.assert_allclose(out.numpy(), np.broadcast_to(expected, (1000, 3)), rtol=2e-5)


@pytest.mark.parametrize("device", DEVICES)
def test_a_given_first_number_is_the_inverse_cdf_across_blocks(device):
    """In a constant grey grid every tentative collision is real: the flight's t is t_in - log(1 - u) / sigma,
    a function of u alone, also where it lies blocks beyond the first (the number carried as the residual)."""
    n = 40  # 5 blocks of 8 cells along x
    v = np.full((n, 4, 4), 2.0, np.float32)
    m = GridMedium(sigma_a=0.3, sigma_s=0.2, density=DenseGrid.from_voxel_size(v, 0.1, origin=(0.0, 0.0, 0.0)), name="/grey")
    g, maj, vol = grid_device(m, device)
    o, d = np.array([-0.5, 0.15, 0.15]), np.array([1.0, 0.0, 0.0])
    us = np.array([0.0, 0.1, 0.5, 0.8, 0.9, 0.95, 0.99, 0.999], np.float32)
    hit = wp.zeros(len(us), dtype=wp.float32, device=device)
    weight = wp.zeros(len(us), dtype=wp.vec3, device=device)
    by_base = wp.zeros(len(us), dtype=wp.int32, device=device)
    wp.launch(flight_kernel, len(us), inputs=[g, maj, wp.vec3(*o), wp.vec3(*d), 0.0, 10.0, 1, wp.array(us, dtype=wp.float32, device=device), hit, weight, by_base], device=device)
    expected = 0.5 - np.log1p(-us.astype(np.float64)) / (0.5 * 2.0)
    expected = np.where(expected < 0.5 + 3.9, expected, -1.0)  # beyond the box: no collision
    np.testing.assert_allclose(hit.numpy(), expected, rtol=1e-5, atol=1e-5)
    assert np.sum(expected > 0.5 + 0.8) >= 3 and np.sum(expected < 0) >= 1  # past the first block, and out of the box


@pytest.mark.parametrize("device", DEVICES)
def test_debiasing_order_is_geometric_and_stays_in_range_at_the_ends_of_u(device):
    """P(j) = (1 - r) r^j below the cut, the tail's mass at it; u = 0 and 1 - 2^-24 give orders in range."""
    u = np.concatenate([np.random.default_rng(8).random(400_000), [0.0, 1.0 - 2.0**-24]]).astype(np.float32)
    order = wp.zeros(len(u), dtype=int, device=device)
    p = wp.zeros(len(u), dtype=float, device=device)
    wp.launch(order_kernel, len(u), inputs=[wp.array(u, dtype=float, device=device), order, p], device=device)
    j, pj = order.numpy(), p.numpy()
    assert j[-2] == 0 and 0 <= j[-1] <= DEBIAS_MAX_ORDER
    r = float(DEBIAS_RATIO)
    for k in range(4):
        expected = (1 - r) * r**k
        share = np.mean(j[:-2] == k)
        assert abs(share - expected) <= 4 * np.sqrt(expected * (1 - expected) / (len(j) - 2)), (k, share, expected)
        np.testing.assert_allclose(pj[j == k], expected, rtol=1e-5)
    assert np.all(j <= DEBIAS_MAX_ORDER)


def test_majorant_grid_is_a_block_max():
    v = np.zeros((17, 9, 9), np.float32)
    v[8, 3, 3] = 2.0  # on the face shared by blocks 0 and 1 along x: both must see it
    v[16, 8, 8] = 1.0
    m = GridMedium(sigma_a=0.0, sigma_s=1.0, density=DenseGrid.from_voxel_size(v, 1.0))
    maj = majorant_grid(m, 8)
    assert maj.shape == (2, 1, 1)
    assert maj[0, 0, 0] == 2.0 and maj[1, 0, 0] == 2.0
    v[8, 3, 3] = 0.0
    maj = majorant_grid(GridMedium(sigma_a=0.0, sigma_s=1.0, density=DenseGrid.from_voxel_size(v, 1.0)), 8)
    assert maj[0, 0, 0] == 0.0 and maj[1, 0, 0] == 1.0
    v[:] = 3.0
    v[12, 4, 4] = 0.5
    low = minorant_grid(GridMedium(sigma_a=0.0, sigma_s=1.0, density=DenseGrid.from_voxel_size(v, 1.0)), 8)
    assert low[0, 0, 0] == 3.0 and low[1, 0, 0] == 0.5
