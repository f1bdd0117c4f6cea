"""The renderer against independent computations: quadrature, closed forms, a furnace.

Statistics: every test renders K independent seeds; the per-pixel standard
error is the spread of the K estimates over sqrt(K). Tolerances are stated in
those standard errors (6, with K = 16 unless the estimator is noise-free).
"""

import numpy as np
import pytest

import warpmedia as wm
from reference import Config
from render_stats import assert_within, seeds_mean_and_error
from render_reference import gauss, pixel_rays, rect_irradiance, rect_points, single_scatter_open_ray
from render_scenes import box_mesh, icosphere, quad_mesh
from samplerstats import reference as adaptive_reference
from warpmedia.device.upload import medium_at


# ---------------------------------------------------------------------------
# 1. a rect light in an infinite medium, pixel by pixel against quadrature
# ---------------------------------------------------------------------------

EYE, TARGET, FOV, W, H = np.zeros(3), np.array([0.0, 0.0, -1.0]), 40.0, 8, 6
# just outside the view, lighting the fog in it; the camera is behind its emitting side
LIGHT_CENTER = np.array([1.6, 1.1, -3.2])
LIGHT_NORMAL = np.array([-0.5, -0.4, -1.0]) / np.linalg.norm([-0.5, -0.4, -1.0])
SIGMA_S, SIGMA_A = 0.3, 0.2


def open_medium_scene(g):
    light = wm.rect_light(LIGHT_CENTER, 0.5, 0.5, LIGHT_NORMAL, radiance=[4.0, 4.0, 4.0])
    cam = wm.Camera.look_at(EYE, TARGET, fov_x_deg=FOV, resolution=(W, H))
    return wm.Scene(camera=cam, lights=[light], media=[wm.Medium(SIGMA_A, SIGMA_S, g)], global_medium=0), light


def open_medium_reference(light, g, n_pixel=3, n_light=8):
    dirs, pw = pixel_rays(EYE, TARGET, FOV, W, H, n=n_pixel)
    lp, lw = rect_points(light.center, light.axis_u, light.axis_v, n_light)
    per_ray = single_scatter_open_ray(EYE, dirs.reshape(-1, 3), lp, LIGHT_NORMAL, SIGMA_S + SIGMA_A, SIGMA_S, g) @ lw
    return 4.0 * (per_ray.reshape(H, W, -1) @ pw)


@pytest.mark.slow  # a check of the test's own quadrature, not of the renderer
def test_open_medium_reference_is_converged():
    """The quadrature reference itself: finer rules agree, and so does the adaptive 1-D rule."""
    _, light = open_medium_scene(0.7)
    coarse = open_medium_reference(light, 0.7)
    fine = open_medium_reference(light, 0.7, n_pixel=4, n_light=12)
    np.testing.assert_allclose(coarse, fine, rtol=1e-5)
    d = np.array([0.1, 0.05, -1.0]) / np.linalg.norm([0.1, 0.05, -1.0])
    p = np.array([0.7, 0.5, -3.0])
    ours = single_scatter_open_ray(EYE, d[None, :], p[None, :], LIGHT_NORMAL, 0.5, 0.3, 0.7)[0, 0]
    cfg = Config(EYE, d, 0.0, np.inf, p, LIGHT_NORMAL, 0.5, 0.7)
    assert abs(ours - 0.3 * adaptive_reference(cfg)) <= 1e-9 * abs(ours)


@pytest.mark.parametrize("technique", ["fitted_product_adaptive", pytest.param("product", marks=pytest.mark.slow)])
@pytest.mark.parametrize("g", [0.0, 0.7, -0.7])
def test_rect_light_in_infinite_medium_matches_quadrature(g, technique, device):
    scene, light = open_medium_scene(g)
    ref = open_medium_reference(light, g)
    mean, se = seeds_mean_and_error(scene, range(16), 64, technique=technique, device=device)
    for c in range(3):
        assert_within(mean[..., c], ref, se[..., c], what=f"{technique}, g={g}")
    assert np.all(ref > 0)


def sphere_points(center, radius, n):
    """Gauss points over a sphere (in cos theta and phi), their outward normals and area weights."""
    c, cw = gauss(n, -1.0, 1.0)
    phi, pw = gauss(2 * n, 0.0, 2 * np.pi)
    s = np.sqrt(1 - c**2)
    normals = np.stack([s[:, None] * np.cos(phi)[None, :], s[:, None] * np.sin(phi)[None, :], np.broadcast_to(c[:, None], (n, 2 * n))], axis=-1).reshape(-1, 3)
    return np.asarray(center) + radius * normals, normals, (cw[:, None] * pw[None, :]).reshape(-1) * radius**2


def disk_points(center, normal, radius, n):
    """Polar Gauss points over a disk and their area weights."""
    rs, rw = gauss(n, 0.0, radius)
    ph, pwt = gauss(2 * n, 0.0, 2 * np.pi)
    a = np.cross(normal, [1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    pts = np.asarray(center) + (rs[:, None, None] * (np.cos(ph)[None, :, None] * a + np.sin(ph)[None, :, None] * b)).reshape(-1, 3)
    return pts, (rw[:, None] * rs[:, None] * pwt[None, :]).reshape(-1)


def open_medium_points_reference(points, normals, weights, g, n_pixel=2):
    """Pixel averages of single scattering from unit-radiance light points (per-point normals), by chunks of rays."""
    dirs, pw = pixel_rays(EYE, TARGET, FOV, W, H, n=n_pixel)
    flat = dirs.reshape(-1, 3)
    per_ray = np.concatenate([single_scatter_open_ray(EYE, flat[k : k + 8], points, normals, SIGMA_S + SIGMA_A, SIGMA_S, g, n_theta=48) @ weights
                              for k in range(0, len(flat), 8)])
    return per_ray.reshape(H, W, -1) @ pw


# just outside the view, as the rect above; the camera's rays pass within one to two radii of the sphere
SPHERE_CENTER, SPHERE_RADIUS = np.array([1.6, 1.1, -3.2]), 0.3
DISK_CENTER, DISK_RADIUS = np.array([1.5, 1.0, -3.0]), 0.45
DISK_NORMAL = LIGHT_NORMAL


@pytest.mark.parametrize("g", [0.0, 0.7])
@pytest.mark.parametrize("kind", ["sphere", "disk"])
def test_sphere_and_disk_lights_in_infinite_medium_match_quadrature(kind, g, device):
    """The camera segments near a sphere or disk light (their points by solid angle, in two orders with MIS) against quadrature."""
    if kind == "sphere":
        light = wm.SphereLight(SPHERE_CENTER, SPHERE_RADIUS, [4.0, 4.0, 4.0])
        pts, nrm, wts = sphere_points(SPHERE_CENTER, SPHERE_RADIUS, 24)
        coarse_pts, coarse_nrm, coarse_wts = sphere_points(SPHERE_CENTER, SPHERE_RADIUS, 16)
    else:
        light = wm.DiskLight(DISK_CENTER, DISK_NORMAL, DISK_RADIUS, [4.0, 4.0, 4.0])
        pts, wts = disk_points(DISK_CENTER, DISK_NORMAL, DISK_RADIUS, 16)
        coarse_pts, coarse_wts = disk_points(DISK_CENTER, DISK_NORMAL, DISK_RADIUS, 10)
        nrm = coarse_nrm = DISK_NORMAL
    ref = 4.0 * open_medium_points_reference(pts, nrm, wts, g)
    coarse = 4.0 * open_medium_points_reference(coarse_pts, coarse_nrm, coarse_wts, g)
    np.testing.assert_allclose(coarse, ref, rtol=2e-3)  # the reference is converged to well under the tolerance below
    cam = wm.Camera.look_at(EYE, TARGET, fov_x_deg=FOV, resolution=(W, H))
    scene = wm.Scene(camera=cam, lights=[light], media=[wm.Medium(SIGMA_A, SIGMA_S, g)], global_medium=0)
    mean, se = seeds_mean_and_error(scene, range(16), 64, device=device)
    assert np.all(ref > 0)
    assert_within(mean[..., 1], ref, se[..., 1], rel=2e-3, what=f"{kind}, g={g}")


# ---------------------------------------------------------------------------
# 2. every technique converges to the same image
# ---------------------------------------------------------------------------


def mixed_scene():
    cam = wm.Camera.look_at([0.0, 1.0, 4.0], [0.0, 0.6, 0.0], fov_x_deg=50, resolution=(12, 8))
    floor = quad_mesh([0, 0, 0], [3, 0, 0], [0, 0, -3], albedo=(0.6, 0.5, 0.4), name="floor")
    fog_box = box_mesh([-0.6, 0.0, -0.8], [0.4, 1.0, 0.2], interior_medium=1, name="fog box")
    media = [wm.Medium([0.02, 0.03, 0.04], [0.1, 0.12, 0.15], 0.0, "haze"), wm.Medium([0.1, 0.1, 0.1], [0.8, 0.6, 0.5], 0.6, "smoke")]
    lights = [
        wm.rect_light([0.5, 2.0, -0.5], 0.6, 0.4, [-0.3, -1.0, 0.2], radiance=[6.0, 5.0, 4.0]),
        wm.PointLight([-1.2, 0.8, 0.8], [0.8, 0.9, 1.0]),
        wm.SphereLight([0.9, 1.4, 0.3], 0.1, [20.0, 20.0, 20.0], spot=wm.Spot([-0.3, -1.0, -0.2], 25.0, 0.3)),
    ]
    return wm.Scene(camera=cam, meshes=[floor, fog_box], lights=lights, media=media, global_medium=0)


# every render technique is a Warp module of its own (about a minute of one core to compile), and the default
# tier compiles one (tests/precompile.py): this comparison of every technique with equi-angular is slow-tier,
# while the default technique meets its quadratures in the default tier
TECHNIQUES_TO_COMPARE = ()
SLOW_TECHNIQUES = ("fitted_product_adaptive", "mis:product", "mis:equiangular", "mis:point_normal") + tuple(
    t for t in wm.sampling.TECHNIQUES if t not in ("equiangular",) + TECHNIQUES_TO_COMPARE
)


@pytest.fixture(scope="module")
def equiangular_image(device):
    return seeds_mean_and_error(mixed_scene(), range(100, 116), 16, technique="equiangular", device=device)


@pytest.mark.parametrize("technique", [*TECHNIQUES_TO_COMPARE, *(pytest.param(t, marks=pytest.mark.slow) for t in SLOW_TECHNIQUES)])
def test_every_technique_converges_to_the_same_image(technique, equiangular_image, device):
    ref, ref_se = equiangular_image
    mean, se = seeds_mean_and_error(mixed_scene(), range(200, 216), 16, technique=technique, device=device)
    assert_within(mean, ref, np.sqrt(se**2 + ref_se**2), what=technique)


# ---------------------------------------------------------------------------
# 3. closed form: an emitter seen through a slab of medium
# ---------------------------------------------------------------------------

SLAB_SIGMA_A = np.array([0.3, 0.6, 1.2])


def pixel_average(f, eye, target, fov, width, height):
    dirs, pw = pixel_rays(eye, target, fov, width, height, n=4)
    return f(dirs) @ pw


def test_emitter_through_a_slab(device):
    cam = wm.Camera.look_at([0, 0, 0], [0, 0, -1], fov_x_deg=30, resolution=(8, 6))
    emitter = quad_mesh([0, 0, -4], [5, 0, 0], [0, 5, 0], emission=(2.0, 2.0, 2.0), albedo=(0, 0, 0), name="emitter")
    slab = box_mesh([-5, -5, -2.5], [5, 5, -1.5], interior_medium=0, name="slab")
    scene = wm.Scene(camera=cam, meshes=[emitter, slab], media=[wm.Medium(SLAB_SIGMA_A, 0.0)])
    mean, se = seeds_mean_and_error(scene, range(4), 64, device=device)
    for c in range(3):
        ref = pixel_average(lambda d: 2.0 * np.exp(-SLAB_SIGMA_A[c] / np.abs(d[..., 2])), [0, 0, 0], [0, 0, -1], 30, 8, 6)
        assert_within(mean[..., c], ref, se[..., c], rel=1e-5, what=f"channel {c}")


# ---------------------------------------------------------------------------
# 4. no medium: a Lambert plane under a rect light
# ---------------------------------------------------------------------------


def test_lambert_plane_under_rect_light_matches_irradiance_quadrature(device):
    eye, target = np.array([0.0, 3.0, 2.0]), np.array([0.0, 0.0, 0.0])
    cam = wm.Camera.look_at(eye, target, fov_x_deg=40, resolution=(10, 8))
    floor = quad_mesh([0, 0, 0], [4, 0, 0], [0, 0, -4], albedo=(0.5, 0.5, 0.5))
    light = wm.rect_light([0.3, 1.0, -0.2], 0.8, 0.5, [0.2, -1.0, 0.1], radiance=[3.0, 3.0, 3.0])
    scene = wm.Scene(camera=cam, meshes=[floor], lights=[light])
    mean, se = seeds_mean_and_error(scene, range(16), 32, device=device)

    def radiance(dirs):
        t = -eye[1] / dirs[..., 1]
        x = eye + t[..., None] * dirs
        e = rect_irradiance(x.reshape(-1, 3), np.array([0.0, 1.0, 0.0]), light.center, light.axis_u, light.axis_v, light.normal)
        return 0.5 / np.pi * 3.0 * e.reshape(t.shape)

    ref = pixel_average(radiance, eye, target, 40, 10, 8)
    assert_within(mean[..., 1], ref, se[..., 1], what="Lambert plane")


# ---------------------------------------------------------------------------
# 5. threads do not change the image
# ---------------------------------------------------------------------------


def test_one_and_two_threads_give_identical_images(device):
    one = wm.render(mixed_scene(), spp=8, seed=3, threads=1, max_depth=3, device=device)
    two = wm.render(mixed_scene(), spp=8, seed=3, threads=2, max_depth=3, device=device)
    assert np.array_equal(one, two)
    assert one.max() > 0


# ---------------------------------------------------------------------------
# 6. max_depth > 1: a furnace
# ---------------------------------------------------------------------------


def test_furnace_albedo_one_medium_in_an_emitting_enclosure(device):
    """Black walls of radiance 1 around a non-absorbing medium: the radiance is 1 everywhere."""
    walls = icosphere(1.0, 2, inward=True, albedo=(0, 0, 0), emission=(1.0, 1.0, 1.0), name="walls")
    cam = wm.Camera.look_at([0.0, 0.0, 0.0], [0.0, 0.0, -1.0], fov_x_deg=60, resolution=(6, 4))
    scene = wm.Scene(camera=cam, meshes=[walls], media=[wm.Medium(0.0, [1.5, 1.0, 0.6], 0.5)], global_medium=0)
    # independent numbers: near the emitting walls next-event estimates have a heavy tail, and where Sobol' points
    # shrink the rest of the spread, 16 seeds' spread understates the error (tests/test_qmc.py: the Sobol' furnace)
    mean, se = seeds_mean_and_error(scene, range(16), 32, max_depth=200, device=device, sampler="independent")
    assert_within(mean, np.ones_like(mean), se, what="furnace")
    # single scattering alone misses part of it: the test can tell max_depth apart
    single = wm.render(scene, spp=128, max_depth=1, device=device)
    assert single[..., 0].mean() < 0.95


# ---------------------------------------------------------------------------
# 7. bounded media
# ---------------------------------------------------------------------------


def absorbing(sigma):
    return wm.Medium(sigma, 0.0)


def test_two_disjoint_boxes_in_front_of_an_emitter(device):
    cam = wm.Camera.look_at([0, 0, 0], [0, 0, -1], fov_x_deg=20, resolution=(6, 4))
    emitter = quad_mesh([0, 0, -6], [5, 0, 0], [0, 5, 0], emission=(1.0, 1.0, 1.0), albedo=(0, 0, 0))
    near = box_mesh([-3, -3, -2.0], [3, 3, -1.5], interior_medium=0)
    far = box_mesh([-3, -3, -4.5], [3, 3, -3.5], interior_medium=1)
    scene = wm.Scene(camera=cam, meshes=[emitter, near, far], media=[absorbing([0.5, 1.0, 2.0]), absorbing([0.25, 0.25, 0.25])])
    mean, se = seeds_mean_and_error(scene, range(4), 32, device=device)
    for c, s in enumerate([0.5, 1.0, 2.0]):
        ref = pixel_average(lambda d: np.exp(-(s * 0.5 + 0.25 * 1.0) / np.abs(d[..., 2])), [0, 0, 0], [0, 0, -1], 20, 6, 4)
        assert_within(mean[..., c], ref, se[..., c], rel=1e-5, what=f"channel {c}")


def test_camera_inside_a_bounded_medium(device):
    cam = wm.Camera.look_at([0, 0, 0], [0, 0, -1], fov_x_deg=20, resolution=(6, 4))
    emitter = quad_mesh([0, 0, -6], [5, 0, 0], [0, 5, 0], emission=(1.0, 1.0, 1.0), albedo=(0, 0, 0))
    around = box_mesh([-2, -2, -2], [2, 2, 2], interior_medium=0)
    scene = wm.Scene(camera=cam, meshes=[emitter, around], media=[absorbing(0.4)])
    assert medium_at(scene, [0, 0, 0]) == 0
    mean, se = seeds_mean_and_error(scene, range(4), 32, device=device)
    ref = pixel_average(lambda d: np.exp(-0.4 * 2.0 / np.abs(d[..., 2])), [0, 0, 0], [0, 0, -1], 20, 6, 4)
    assert_within(mean[..., 0], ref, se[..., 0], rel=1e-5, what="camera inside")


def test_scattering_box_seen_from_outside_and_inside_agree_with_a_global_medium_of_the_same_extent(device):
    """A camera inside a box of fog that encloses everything sees what a global medium shows."""
    lights = [wm.rect_light([0.0, 1.0, -2.0], 0.5, 0.5, [0.0, -1.0, 0.0], radiance=[5.0, 5.0, 5.0])]
    cam = wm.Camera.look_at([0, 0, 0], [0, 0, -1], fov_x_deg=40, resolution=(8, 6))
    fog = wm.Medium(0.1, 0.4, 0.3)
    bounded = wm.Scene(camera=cam, meshes=[box_mesh([-50, -50, -50], [50, 50, 50], interior_medium=0)], lights=lights, media=[fog])
    glob = wm.Scene(camera=cam, lights=lights, media=[fog], global_medium=0)
    a, sa = seeds_mean_and_error(bounded, range(16), 32, device=device)
    b, sb = seeds_mean_and_error(glob, range(16, 32), 32, device=device)
    assert_within(a, b, np.sqrt(sa**2 + sb**2), what="bounded vs global")
