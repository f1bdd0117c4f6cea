"""Disk, sphere and distant lights over a Lambert plane, against closed forms and quadrature (no medium)."""

import numpy as np
import pytest
import warp as wp

import warpmedia as wm
from warpmedia.kernels import lights as render_lights
from render_reference import gauss, pixel_rays
from render_scenes import quad_mesh
from render_stats import assert_within, seeds_mean_and_error
from tiers import quick_and_full

EYE, TARGET, FOV, W, H = np.array([0.0, 3.0, 2.5]), np.array([0.0, 0.0, 0.0]), 40.0, 10, 8
ALBEDO = 0.5


def plane_radiance(irradiance):
    """Pixel averages of albedo/pi E(x) over the floor y = 0, for a function E of floor points."""
    dirs, pw = pixel_rays(EYE, TARGET, FOV, W, H, n=4)
    t = -EYE[1] / dirs[..., 1]
    x = EYE + t[..., None] * dirs
    e = irradiance(x.reshape(-1, 3)).reshape(t.shape)
    return ALBEDO / np.pi * e @ pw


def render_floor(lights, device, spp=32):
    cam = wm.Camera.look_at(EYE, TARGET, fov_x_deg=FOV, resolution=(W, H))
    floor = quad_mesh([0, 0, 0], [5, 0, 0], [0, 0, -5], albedo=(ALBEDO,) * 3)
    return seeds_mean_and_error(wm.Scene(camera=cam, meshes=[floor], lights=lights), range(16), spp, device=device)


# a small sphere far off: its cone of directions is 1e-8 of the sky, and a float32 intersection by
# b^2 - (|c|^2 - r^2) left its point to rounding (4e4 times the light; the cone's cosine at the light is now exact)
@pytest.mark.parametrize("c, r, L", [(np.array([0.4, 1.2, -0.3]), 0.3, 2.0), (np.array([0.4, 30.0, -0.3]), 0.003, 2e5)], ids=["near", "small and far"])
def test_sphere_light_closed_form(c, r, L, device):
    mean, se = render_floor([wm.SphereLight(c, r, [L, L, L])], device)

    def irradiance(x):
        d = c - x
        dist = np.linalg.norm(d, axis=1)
        # a uniform sphere wholly above the horizon: E = pi L (r/d)^2 cos(theta)
        return np.pi * L * (r / dist) ** 2 * d[:, 1] / dist

    # pixels that see the sphere itself are left out: their rays closest approach to it is under r plus a pixel
    dirs, _ = pixel_rays(EYE, TARGET, FOV, W, H, n=4)
    along = np.einsum("hwqk,k->hwq", dirs, c - EYE)
    miss = np.linalg.norm(EYE + along[..., None] * dirs - c, axis=-1) - r
    pixel_size = 2 * np.tan(np.radians(FOV) / 2) / W * np.linalg.norm(c - EYE)
    clear = miss.min(axis=-1) > 1.5 * pixel_size
    assert clear.sum() > 0.6 * clear.size
    ref = plane_radiance(irradiance)
    assert_within(mean[..., 0][clear], ref[clear], se[..., 0][clear], what="sphere light")


def test_disk_light_matches_quadrature(device):
    c, n, radius, L = np.array([-0.3, 1.0, 0.2]), np.array([0.2, -1.0, 0.1]), 0.4, 3.0
    n = n / np.linalg.norm(n)
    mean, se = render_floor([wm.DiskLight(c, n, radius, [L, L, L])], device)
    # polar Gauss points on the disk
    rs, rw = gauss(16, 0.0, radius)
    ph, pwt = gauss(32, 0.0, 2 * np.pi)
    a = np.cross(n, [1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    pts = c + (rs[:, None, None] * (np.cos(ph)[None, :, None] * a + np.sin(ph)[None, :, None] * b)).reshape(-1, 3)
    wts = (rw[:, None] * rs[:, None] * pwt[None, :]).reshape(-1)

    def irradiance(x):
        d = pts[None, :, :] - x[:, None, :]
        r2 = np.einsum("ijk,ijk->ij", d, d)
        r = np.sqrt(r2)
        cos_s = np.maximum(d[..., 1] / r, 0)
        cos_l = np.maximum(-(d @ n) / r, 0)
        return L * np.sum(cos_s * cos_l / r2 * wts, axis=1)

    assert_within(mean[..., 0], plane_radiance(irradiance), se[..., 0], what="disk light")


def test_distant_light_closed_form(device):
    direction = np.array([0.3, -1.0, -0.2])
    direction /= np.linalg.norm(direction)
    angle, L = 10.0, 5.0
    mean, se = render_floor([wm.DistantLight(direction, [L, L, L], angle_deg=angle)], device, spp=16)
    half = np.radians(angle / 2)
    # a cone of half-angle a, fully above the horizon, at theta0 from the normal: E = L pi sin^2(a) cos(theta0)
    e = L * np.pi * np.sin(half) ** 2 * (-direction[1])
    assert_within(mean[..., 0], plane_radiance(lambda x: np.full(len(x), e)), se[..., 0], rel=1e-5, what="distant light")


def test_spot_cone_cuts_the_plane_lighting_at_its_angle(device):
    """A point light whose cone of 35 degrees points straight down lights only the disc beneath it."""
    p, intensity, cone = np.array([0.0, 1.5, 0.0]), 4.0, 35.0
    spot = wm.Spot(axis=[0.0, -1.0, 0.0], cone_angle_deg=cone)
    mean, se = render_floor([wm.PointLight(p, [intensity] * 3, spot=spot)], device, spp=16)

    def irradiance(x):
        d = p - x
        dist = np.linalg.norm(d, axis=1)
        inside = d[:, 1] / dist >= np.cos(np.radians(cone))
        return np.where(inside, intensity * d[:, 1] / dist**3, 0.0)

    ref = plane_radiance(irradiance)
    # pixels straddling the cone's edge are left out: only whole-in or whole-out pixels have a smooth reference
    dirs, _ = pixel_rays(EYE, TARGET, FOV, W, H, n=4)
    t = -EYE[1] / dirs[..., 1]
    x = EYE + t[..., None] * dirs
    d = p - x
    inside = d[..., 1] / np.linalg.norm(d, axis=-1) >= np.cos(np.radians(cone))
    whole = inside.all(axis=-1) | (~inside).all(axis=-1)
    assert (ref[whole] > 0).any() and (ref[whole] == 0).any()
    assert_within(mean[..., 0][whole], ref[whole], se[..., 0][whole], rel=1e-6, what="spot")


@wp.kernel
def cone_interval_kernel(o: wp.array(dtype=wp.vec3), d: wp.array(dtype=wp.vec3), apex: wp.array(dtype=wp.vec3),
                         axis: wp.array(dtype=wp.vec3), angle: wp.array(dtype=float), out: wp.array(dtype=wp.vec2)):
    i = wp.tid()
    out[i] = render_lights.cone_interval(o[i], d[i], apex[i], axis[i], angle[i], 0.0, 10.0)


@pytest.mark.parametrize("n", quick_and_full(1000, 4000))  # random rays and cones
def test_cone_interval_matches_a_brute_force_scan(n, device):
    rng = np.random.default_rng(4)
    unit = lambda v: v / np.linalg.norm(v, axis=1, keepdims=True)  # noqa: E731
    o = rng.normal(size=(n, 3))
    d = unit(rng.normal(size=(n, 3)))
    apex = rng.normal(size=(n, 3)) * 0.5
    axis = unit(rng.normal(size=(n, 3)))
    angle = rng.uniform(0.05, 1.5, n)
    out = wp.zeros(n, dtype=wp.vec2, device=device)
    arr = lambda a: wp.array(a.astype(np.float32), dtype=wp.vec3, device=device)  # noqa: E731
    inputs = [arr(o), arr(d), arr(apex), arr(axis), wp.array(angle.astype(np.float32), device=device), out]
    wp.launch(cone_interval_kernel, dim=n, inputs=inputs, device=device)
    got = out.numpy()
    t = np.linspace(0, 10, 20001)
    step = t[1] - t[0]
    # x(t) - apex = q + t d: its component along the axis and its squared length are polynomials in t
    q = o - apex
    for rows in np.array_split(np.arange(n), n // 250):  # 250 rows x 20001 points at a time
        qa, da, qq, qd = (np.einsum("nk,nk->n", a[rows], b[rows])[:, None] for a, b in ((q, axis), (d, axis), (q, q), (q, d)))
        inside = qa + t * da >= np.sqrt(qq + t * (2.0 * qd + t)) * np.cos(angle[rows])[:, None]
        count = inside.sum(axis=1)
        first = t[np.argmax(inside, axis=1)]
        last = t[len(t) - 1 - np.argmax(inside[:, ::-1], axis=1)]
        lo, hi = got[rows, 0], got[rows, 1]
        few = count <= 2
        assert not np.any(few & (hi - lo > 2 * step)), rows[few & (hi - lo > 2 * step)]
        bad = ~few & ((np.abs(first - lo) > 2 * step) | (np.abs(last - hi) > 2 * step))
        assert not bad.any(), [(i, f, la, a, b) for i, f, la, a, b in zip(rows[bad], first[bad], last[bad], lo[bad], hi[bad])][:5]
