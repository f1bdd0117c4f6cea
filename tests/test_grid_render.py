"""Grid media in the renderer, against homogeneous media, a per-pixel quadrature, and a furnace.

Statistics as in test_render_correctness: K independent seeds, the per-pixel
standard error is their spread over sqrt(K).
"""

import numpy as np
import pytest

import warpmedia as wm
from reference import hg
from render_reference import pixel_rays
from render_scenes import box_mesh, icosphere, quad_mesh
from warpmedia.io.vdb import DenseGrid
from render_stats import assert_within, seeds_mean_and_error
from warpmedia.scene import GridMedium


def box_grid(lo, hi, shape, values=None, **medium):
    """A GridMedium whose box is exactly [lo, hi] (constant density 1 unless ``values``)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = np.eye(4)
    m[[0, 1, 2], [0, 1, 2]] = (hi - lo) / (np.array(shape) - 1)
    m[3, :3] = lo
    v = np.ones(shape, np.float32) if values is None else values
    return GridMedium(density=DenseGrid(v, (0, 0, 0), m), **medium)


# ---------------------------------------------------------------------------
# 1. a constant grid renders like the homogeneous medium
# ---------------------------------------------------------------------------

BOX_LO, BOX_HI = [-0.6, 0.0, -0.8], [0.4, 1.0, 0.2]
SMOKE = dict(sigma_a=[0.1, 0.1, 0.1], sigma_s=[0.8, 0.6, 0.5], g=0.6)
# the global medium, which fills the box too and adds to the smoke there; its g is the smoke's, so that
# the sum inside the box is one homogeneous medium
HAZE = dict(sigma_a=[0.02, 0.03, 0.04], sigma_s=[0.1, 0.12, 0.15], g=0.6)


def smoke_box(grid, index, **coefficients):
    """The box of smoke as ``scene.media[index]``: a constant grid or the homogeneous medium, and its boundary mesh."""
    coefficients = coefficients or SMOKE
    if grid:
        medium = box_grid(BOX_LO, BOX_HI, (5, 4, 6), name="smoke grid", **coefficients)
        return medium, medium.boundary(index)
    return wm.Medium(name="smoke", **coefficients), box_mesh(BOX_LO, BOX_HI, interior_medium=index, name="fog box")


def summed(a, b):
    """The coefficients of media a and b in one place, which share their anisotropy: their sum."""
    assert a["g"] == b["g"]
    return dict(sigma_a=np.add(a["sigma_a"], b["sigma_a"]), sigma_s=np.add(a["sigma_s"], b["sigma_s"]), g=a["g"])


def lit_box_scene(grid, haze=HAZE, box=None):
    """The smoke box inside the global ``haze``, lit by a rect, a point, a sphere and a disk lamp and a sun.

    A grid's box holds the haze too (the renderer adds the two); a homogeneous box holds only its own
    coefficients, ``box`` (the sum of smoke and haze unless given).
    """
    cam = wm.Camera.look_at([0.0, 1.0, 4.0], [0.0, 0.6, 0.0], fov_x_deg=50, resolution=(12, 8))
    floor = quad_mesh([0, 0, 0], [3, 0, 0], [0, 0, -3], albedo=(0.6, 0.5, 0.4), name="floor")
    medium, fog_box = smoke_box(grid, 1, **(SMOKE if grid else box or summed(SMOKE, haze)))
    media = [wm.Medium(name="haze", **haze), medium]
    lights = [
        wm.rect_light([0.5, 2.0, -0.5], 0.6, 0.4, [-0.3, -1.0, 0.2], radiance=[6.0, 5.0, 4.0]),
        wm.PointLight([-0.1, 0.5, -0.3], [0.8, 0.9, 1.0]),  # inside the box
        wm.SphereLight([0.15, 0.35, -0.45], 0.08, [4.0, 4.0, 4.0]),  # inside the box: its point drawn after the distance
        wm.DistantLight([0.3, -1.0, -0.4], [1.0, 1.0, 1.0], angle_deg=3.0),
        # beside the box, facing into it: near segments draw the distance first and then its point by solid angle
        wm.DiskLight(np.array([-0.75, 0.6, -0.3]), np.array([1.0, 0.0, 0.0]), 0.12, np.array([6.0, 6.0, 6.0])),
    ]
    return wm.Scene(camera=cam, meshes=[floor, fog_box], lights=lights, media=media, global_medium=0)


@pytest.fixture(scope="module")
def homogeneous_images():
    # the default technique in the homogeneous medium's own code (closed-form transmittance), the grid's cases against it
    return {depth: seeds_mean_and_error(lit_box_scene(False), range(100, 116), 16, technique="fitted_product_adaptive", max_depth=depth) for depth in (1, 3)}


@pytest.mark.parametrize(
    "technique,max_depth",
    # the default tier renders with its one shared kernel (tests/precompile.py); the rest are slow
    [
        pytest.param("equiangular", 1, marks=pytest.mark.slow),
        pytest.param("transmittance", 1, marks=pytest.mark.slow),
        pytest.param("product", 1, marks=pytest.mark.slow),
        pytest.param("mis:product", 1, marks=pytest.mark.slow),
        pytest.param("point_normal", 1, marks=pytest.mark.slow),
        ("fitted_product_adaptive", 1),
        ("fitted_product_adaptive", 3),
        pytest.param("product", 3, marks=pytest.mark.slow),
    ],
)
def test_a_constant_grid_in_the_global_medium_renders_like_their_sum(technique, max_depth, homogeneous_images):
    """The grid's box holds the global haze too: like one homogeneous box of the two's summed coefficients."""
    ref, ref_se = homogeneous_images[max_depth]
    images = np.array([wm.render(lit_box_scene(True), spp=16, seed=s, technique=technique, max_depth=max_depth) for s in range(200, 216)], dtype=np.float64)
    mean, se = images.mean(axis=0), images.std(axis=0, ddof=1) / 4.0
    # delta tracking's pixel beside the point lamp in the box is heavy-tailed (its 1/r^2 along the camera ray is
    # what free-flight distances do not follow): over 256 seeds its 16-seed means ranged from 0.46 to 0.91, its
    # largest sample 8 times its median, so 16 seeds' spread understates its error; per pixel it gets 6 SE, and
    # the image's sum, which that one pixel does not dominate, keeps 4
    sigmas = 6.0 if technique == "transmittance" else 4.0
    assert_within(mean, ref, np.sqrt(se**2 + ref_se**2), sigmas=sigmas, rel=0.0, absolute=1e-6, what=f"{technique}, max_depth {max_depth}")
    sums = images.sum(axis=(1, 2, 3))
    total_se = np.hypot(sums.std(ddof=1) / 4.0, np.sqrt(np.sum(ref_se**2)))
    assert abs(sums.mean() - ref.sum()) <= 4.0 * total_se, f"{technique}: image sum {sums.mean():.6g} vs {ref.sum():.6g} (se {total_se:.3g})"
    assert ref.max() > 0


# a haze of its own anisotropy, unlike the smoke's, and of its own colour
BACKWARD_HAZE = dict(sigma_a=[0.05, 0.02, 0.04], sigma_s=[0.3, 0.2, 0.1], g=-0.4)


@pytest.mark.parametrize("technique", [pytest.param("transmittance", marks=pytest.mark.slow), "fitted_product_adaptive"])
def test_single_scattering_in_a_grid_and_a_global_medium_of_other_phases_is_the_sum_of_the_two(technique):
    """Single scattering is linear in sigma_s at fixed sigma_t: with the haze's g unlike the smoke's, the grid
    in the haze renders like (a) the haze scattering everywhere and the box adding only extinction, plus
    (b) the box's smoke scattering and the haze only absorbing, less (c) nothing scattering (the floor and
    the lamps seen, which (a) and (b) both hold); all homogeneous, each of one phase function."""
    haze, smoke = BACKWARD_HAZE, SMOKE
    extinction = np.add(haze["sigma_a"], haze["sigma_s"])
    box_t = np.add(extinction, np.add(smoke["sigma_a"], smoke["sigma_s"]))
    absorbing_haze = dict(sigma_a=extinction, sigma_s=[0.0, 0.0, 0.0], g=0.0)

    def box_scattering(part):
        return dict(sigma_a=box_t - np.asarray(part["sigma_s"]), sigma_s=part["sigma_s"], g=part["g"])

    haze_part = lit_box_scene(False, haze, box_scattering(haze))
    smoke_part = lit_box_scene(False, absorbing_haze, box_scattering(smoke))
    no_part = lit_box_scene(False, absorbing_haze, box_scattering(absorbing_haze))
    parts = [seeds_mean_and_error(scene, range(500, 516), 16, technique="fitted_product_adaptive") for scene in (haze_part, smoke_part, no_part)]
    ref = parts[0][0] + parts[1][0] - parts[2][0]
    ref_se = np.sqrt(sum(part[1] ** 2 for part in parts))
    mean, se = seeds_mean_and_error(lit_box_scene(True, haze), range(600, 616), 16, technique=technique)
    assert_within(mean, ref, np.sqrt(se**2 + ref_se**2), sigmas=4.0, rel=0.0, absolute=1e-6, what=technique)
    # the haze's part inside the box is no small share of what the box's pixels see
    assert parts[0][0].sum() - parts[2][0].sum() > 0.2 * (ref.sum() - parts[2][0].sum())


def sphere_lamp_box_scene(grid):
    """A sphere lamp inside the box of smoke, the only light: in a grid, the distance first, then the point in its cone."""
    cam = wm.Camera.look_at([0.0, 1.0, 4.0], [0.0, 0.6, 0.0], fov_x_deg=50, resolution=(12, 8))
    medium, box = smoke_box(grid, 0)
    lamp = wm.SphereLight([0.15, 0.35, -0.45], 0.08, [20.0, 20.0, 20.0], name="lamp")
    # a black card hides the lamp itself from the camera, whose pixels' coverage of it would dominate the image's noise
    card = quad_mesh([0.15, 0.35, -0.3], [0.12, 0, 0], [0, 0.12, 0], albedo=(0.0, 0.0, 0.0), name="card")
    return wm.Scene(camera=cam, meshes=[box, card], lights=[lamp], media=[medium])


@pytest.mark.parametrize("technique", [pytest.param("transmittance", marks=pytest.mark.slow), "fitted_product_adaptive"])
def test_a_sphere_lamp_in_a_constant_grid_renders_like_the_homogeneous_medium(technique):
    """Per pixel, and the image's sum, whose standard error (under 1%) lets it see a 4% error in the lamp's weight."""
    ref, ref_se = seeds_mean_and_error(sphere_lamp_box_scene(False), range(300, 316), 512, technique="fitted_product_adaptive")
    mean, se = seeds_mean_and_error(sphere_lamp_box_scene(True), range(400, 416), 512, technique=technique)
    # delta tracking's pixels at the box's silhouette collide rarely: some are all 0 over the seeds, their spread none
    absolute = 1e-4 if technique == "transmittance" else 1e-6
    assert_within(mean, ref, np.sqrt(se**2 + ref_se**2), sigmas=4.0, rel=0.0, absolute=absolute, what=technique)
    total_se = np.sqrt(np.sum(se**2) + np.sum(ref_se**2))
    assert abs(mean.sum() - ref.sum()) <= 4.0 * total_se, f"{technique}: image sum {mean.sum():.6g} vs {ref.sum():.6g} (se {total_se:.3g})"
    assert total_se < 0.0125 * ref.sum()


# ---------------------------------------------------------------------------
# 2. two slabs of density, split by a plane, against a per-pixel quadrature
# ---------------------------------------------------------------------------

SLAB_LO, SLAB_HI = np.array([-0.9, -0.6, -3.0]), np.array([0.9, 0.6, -1.8])
SLAB_DENSITY = (0.4, 2.0)  # x < 0, x > 0; the grid's index points are 0.2 apart, so it ramps over x in [-0.1, 0.1]
SLAB_SIGMA_A, SLAB_SIGMA_S, SLAB_G = np.array([0.1, 0.2, 0.4]), np.array([0.9, 0.7, 0.5]), 0.3
LAMP, LAMP_I = np.array([0.2, 0.9, -2.2]), np.array([3.0, 3.0, 3.0])
EYE, TARGET, FOV, W, H = np.zeros(3), np.array([0.0, 0.0, -2.4]), 40.0, 8, 6


def slab_density(p):
    """The grid's trilinear density, written from its definition: 0 outside the box, piecewise linear in x."""
    inside = np.all((p >= SLAB_LO - 1e-12) & (p <= SLAB_HI + 1e-12), axis=-1)
    a, b = SLAB_DENSITY
    ramp = np.clip((p[..., 0] + 0.1) / 0.2, 0.0, 1.0)
    return np.where(inside, a + (b - a) * ramp, 0.0)


def clip_to_box(o, d):
    """(t_in, t_out) of rays o + t d (t >= 0) in the box; t_out <= t_in when missed."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (SLAB_LO - o) / d, (SLAB_HI - o) / d
    t_in = np.maximum(np.nanmax(np.minimum(ta, tb), axis=-1), 0.0)
    t_out = np.nanmin(np.maximum(ta, tb), axis=-1)
    return t_in, t_out


def pieces(o, d, t_in, t_out):
    """Split [t_in, t_out] where x = -0.1 and x = 0.1 (the density's kinks): (..., 3) starts and ends."""
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.sort(np.stack([(-0.1 - o[..., 0]) / d[..., 0], (0.1 - o[..., 0]) / d[..., 0]], axis=-1), axis=-1)
    k = np.nan_to_num(k, nan=-1.0, posinf=-1.0, neginf=-1.0)
    cuts = np.clip(k, t_in[..., None], np.maximum(t_out, t_in)[..., None])
    edges = np.concatenate([t_in[..., None], cuts, np.maximum(t_out, t_in)[..., None]], axis=-1)
    return edges[..., :-1], edges[..., 1:]


def optical_depth(o, d, t_end):
    """The integral of the density over [0, t_end] of o + t d: exact (Gauss on each linear piece)."""
    t_in, t_out = clip_to_box(o, d)
    t_out = np.minimum(t_out, t_end)
    a, b = pieces(o, d, t_in, t_out)
    x, w = np.polynomial.legendre.leggauss(4)
    t = (a[..., None] + b[..., None]) / 2 + (b - a)[..., None] / 2 * x
    p = o[..., None, None, :] + t[..., None] * d[..., None, None, :]
    return np.sum(slab_density(p) * (b - a)[..., None] / 2 * w, axis=(-1, -2))


def slab_reference(n_pixel=12, n_t=32):
    dirs, pw = pixel_rays(EYE, TARGET, FOV, W, H, n=n_pixel)
    d = dirs.reshape(-1, 3)
    o = np.broadcast_to(EYE, d.shape)
    t_in, t_out = clip_to_box(o, d)
    a, b = pieces(o, d, t_in, t_out)
    x, w = np.polynomial.legendre.leggauss(n_t)
    t = (a[..., None] + b[..., None]) / 2 + (b - a)[..., None] / 2 * x  # (R, 3, n_t)
    jac = (b - a)[..., None] / 2 * w
    p = EYE + t[..., None] * d[:, None, None, :]
    to_lamp = LAMP - p
    r = np.linalg.norm(to_lamp, axis=-1)
    u = to_lamp / r[..., None]
    depth_cam = optical_depth(np.broadcast_to(EYE, p.shape), np.broadcast_to(d[:, None, None, :], p.shape), t)
    depth_lamp = optical_depth(p, u, r)
    cos_s = np.einsum("rpqk,rk->rpq", u, d)  # photon from the lamp (along -u) on toward the camera (along -d)
    image = np.zeros((H * W * n_pixel * n_pixel, 3))
    for c in range(3):
        st = SLAB_SIGMA_A[c] + SLAB_SIGMA_S[c]
        f = SLAB_SIGMA_S[c] * slab_density(p) * hg(cos_s, SLAB_G) * np.exp(-st * (depth_cam + depth_lamp)) * LAMP_I[c] / r**2
        image[:, c] = np.sum(f * jac, axis=(-1, -2))
    return np.einsum("hwsc,s->hwc", image.reshape(H, W, -1, 3), pw)


def slab_scene():
    nx = 10  # index points at x = -0.9, -0.7, ..., 0.9
    values = np.empty((nx, 2, 2), np.float32)
    values[: nx // 2], values[nx // 2 :] = SLAB_DENSITY
    grid = box_grid(SLAB_LO, SLAB_HI, values.shape, values, sigma_a=SLAB_SIGMA_A, sigma_s=SLAB_SIGMA_S, g=SLAB_G, name="slabs")
    cam = wm.Camera.look_at(EYE, TARGET, fov_x_deg=FOV, resolution=(W, H))
    return wm.Scene(camera=cam, meshes=[grid.boundary(0)], lights=[wm.PointLight(LAMP, LAMP_I)], media=[grid])


@pytest.mark.slow  # a finer quadrature than the tests use: a check of their reference, not of the renderer
def test_slab_reference_is_converged_and_sees_both_slabs():
    coarse, fine = slab_reference(), slab_reference(n_pixel=16, n_t=48)
    np.testing.assert_allclose(coarse, fine, rtol=1e-3)  # the pixels that hold the density's ramp converge slowest
    assert coarse.min() > 0 and coarse[..., 0].max() > 0


@pytest.mark.parametrize("technique", [pytest.param("equiangular", marks=pytest.mark.slow), pytest.param("transmittance", marks=pytest.mark.slow), pytest.param("product", marks=pytest.mark.slow), "fitted_product_adaptive"])
def test_two_slab_grid_matches_a_per_pixel_quadrature(technique):
    ref = slab_reference()
    # 48 seeds: delta tracking's per-pixel estimates are heavy-tailed, and with 16 seeds the standard error
    # misjudged their spread (free flight with Sobol' points: 4.6 sigma at seeds 0-15, 2.4 at 48 seeds)
    mean, se = seeds_mean_and_error(slab_scene(), range(48), 32, technique=technique)
    assert_within(mean, ref, se, sigmas=4.0, rel=0.01, absolute=1e-6, what=technique)


# ---------------------------------------------------------------------------
# 2b. a random lumpy grid, against a brute-force per-pixel quadrature
# ---------------------------------------------------------------------------

LUMPY_LO, LUMPY_HI, LUMPY_N = np.array([-0.7, -0.5, -3.0]), np.array([0.7, 1.0, -1.8]), (8, 9, 7)
LUMPY_LAMP = np.array([0.25, 0.8, -2.3])  # inside the grid, out of the camera's view (no pixel holds its singularity)


def lumpy_values():
    return (0.2 + 2.5 * np.random.default_rng(21).random(LUMPY_N) ** 2).astype(np.float32)


def lumpy_density(p):
    """The trilinear density from SciPy (0 outside the box): independent of the renderer's NanoVDB lookup."""
    from scipy.ndimage import map_coordinates

    q = (p - LUMPY_LO) / (LUMPY_HI - LUMPY_LO) * (np.array(LUMPY_N) - 1)
    flat = q.reshape(-1, 3).T
    inside = np.all((flat >= -1e-9) & (flat <= (np.array(LUMPY_N) - 1)[:, None] + 1e-9), axis=0)
    rho = map_coordinates(lumpy_values().astype(np.float64), flat, order=1, mode="nearest")
    return np.where(inside, rho, 0.0).reshape(p.shape[:-1])


def lumpy_depth(o, d, t_end, n):
    """The optical depth over [0, t_end] of o + t d by the midpoint rule on n points (clipped to the box)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (LUMPY_LO - o) / d, (LUMPY_HI - o) / d
    t_in = np.clip(np.nanmax(np.minimum(ta, tb), axis=-1), 0.0, t_end)
    t_out = np.clip(np.nanmin(np.maximum(ta, tb), axis=-1), t_in, t_end)
    s = t_in[..., None] + (t_out - t_in)[..., None] * (np.arange(n) + 0.5) / n
    return lumpy_density(o[..., None, :] + s[..., None] * d[..., None, :]).sum(axis=-1) * (t_out - t_in) / n


def lumpy_reference(n_pixel=6, n_t=160, n_light=96):
    dirs, pw = pixel_rays(EYE, TARGET, FOV, W, H, n=n_pixel)
    d = dirs.reshape(-1, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (LUMPY_LO - EYE) / d, (LUMPY_HI - EYE) / d
    t_in = np.maximum(np.nanmax(np.minimum(ta, tb), axis=-1), 0.0)
    t_out = np.maximum(np.nanmin(np.maximum(ta, tb), axis=-1), t_in)
    t = t_in[:, None] + (t_out - t_in)[:, None] * (np.arange(n_t) + 0.5) / n_t  # (R, n_t)
    dt = (t_out - t_in) / n_t
    p = EYE + t[..., None] * d[:, None, :]
    rho = lumpy_density(p)
    depth_cam = np.cumsum(rho * dt[:, None], axis=1) - 0.5 * rho * dt[:, None]  # the midpoint sums up to each point
    to_lamp = LUMPY_LAMP - p
    r = np.linalg.norm(to_lamp, axis=-1)
    u = to_lamp / r[..., None]
    depth_lamp = lumpy_depth(p, u, r, n_light)
    cos_s = np.einsum("rqk,rk->rq", u, d)
    image = np.zeros((len(d), 3))
    for c in range(3):
        st = SLAB_SIGMA_A[c] + SLAB_SIGMA_S[c]
        f = SLAB_SIGMA_S[c] * rho * hg(cos_s, SLAB_G) * np.exp(-st * (depth_cam + depth_lamp)) * LAMP_I[c] / r**2
        image[:, c] = np.sum(f, axis=1) * dt
    return np.einsum("hwsc,s->hwc", image.reshape(H, W, -1, 3), pw)


def lumpy_scene():
    grid = box_grid(LUMPY_LO, LUMPY_HI, LUMPY_N, lumpy_values(), sigma_a=SLAB_SIGMA_A, sigma_s=SLAB_SIGMA_S, g=SLAB_G, name="lumpy")
    cam = wm.Camera.look_at(EYE, TARGET, fov_x_deg=FOV, resolution=(W, H))
    return wm.Scene(camera=cam, meshes=[grid.boundary(0)], lights=[wm.PointLight(LUMPY_LAMP, LAMP_I)], media=[grid])


@pytest.mark.slow
def test_lumpy_reference_is_converged():
    coarse, fine = lumpy_reference(), lumpy_reference(n_pixel=8, n_t=320, n_light=192)
    np.testing.assert_allclose(coarse, fine, rtol=3e-3)
    assert coarse.min() > 0


@pytest.mark.parametrize("technique", [pytest.param("equiangular", marks=pytest.mark.slow), pytest.param("transmittance", marks=pytest.mark.slow), pytest.param("mis:point_normal", marks=pytest.mark.slow), "fitted_product_adaptive"])
def test_lumpy_grid_matches_a_per_pixel_quadrature(technique):
    """A random lumpy grid around a lamp: every technique within 4 SE + 1% of the brute-force quadrature."""
    ref = lumpy_reference()
    mean, se = seeds_mean_and_error(lumpy_scene(), range(32), 32, technique=technique)
    assert_within(mean, ref, se, sigmas=4.0, rel=0.01, absolute=1e-6, what=technique)


# ---------------------------------------------------------------------------
# 3. furnace: a non-absorbing grid inside emitting walls
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_furnace_non_absorbing_grid_at_max_depth_256():
    """Walls of radiance 1 around a lumpy non-absorbing grid filling them: the radiance is 1 everywhere."""
    walls = icosphere(1.0, 2, inward=True, albedo=(0, 0, 0), emission=(1.0, 1.0, 1.0), name="walls")
    rng = np.random.default_rng(9)
    values = (0.5 + 4.0 * rng.random((9, 9, 9))).astype(np.float32)
    grid = box_grid([-0.5, -0.5, -0.5], [0.5, 0.5, 0.5], values.shape, values, sigma_a=0.0, sigma_s=[1.5, 1.0, 0.6], g=0.5, name="grid")
    cam = wm.Camera.look_at([0.0, 0.0, 0.0], [0.0, 0.0, -1.0], fov_x_deg=60, resolution=(6, 4))
    scene = wm.Scene(camera=cam, meshes=[walls, grid.boundary(0)], media=[grid])
    images = np.array([wm.render(scene, spp=256, seed=s, max_depth=256) for s in range(16)], dtype=np.float64)
    mean, se = images.mean(axis=0), images.std(axis=0, ddof=1) / 4.0
    # ratio tracking's estimates are nearly binary in the channel with the largest sigma: heavy-tailed per pixel
    assert_within(mean, np.ones_like(mean), se, sigmas=6.0, rel=0.0, absolute=1e-6, what="furnace")
    per_seed = images.mean(axis=(1, 2))
    assert_within(per_seed.mean(axis=0), np.ones(3), per_seed.std(axis=0, ddof=1) / 4.0, sigmas=4.0, rel=0.0, absolute=1e-6, what="furnace, whole image")
    single = wm.render(scene, spp=128, max_depth=1)
    assert single[..., 0].mean() < 0.95


def test_a_grid_cannot_be_the_global_medium():
    grid = box_grid([-0.5, -0.5, -0.5], [0.5, 0.5, 0.5], (3, 3, 3), sigma_a=0.1, sigma_s=0.5, name="loose grid")
    cam = wm.Camera.look_at([0.0, 0.0, 3.0], [0.0, 0.0, 0.0], resolution=(4, 3))
    scene = wm.Scene(camera=cam, lights=[wm.PointLight([0.0, 1.0, 0.0], [1.0, 1.0, 1.0])], media=[grid], global_medium=0)
    with pytest.raises(ValueError, match="loose grid: a grid medium cannot be the global medium"):
        wm.render(scene, spp=1)
