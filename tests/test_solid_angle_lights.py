"""The solid-angle light samplers (warpmedia.sampling): uniform in the solid angle a light subtends, with exact densities.

Against independent computations: each cell of a grid over the light gets the share
of samples its own solid angle says (chi-square; the cells' solid angles from Van
Oosterom and Strackee's triangle formula, or Gauss quadrature of |cos| / r^2 over the
cell), the sampler's solid angle is the cells' sum, and each point's area density is
|cos| / (r^2 solid angle) computed here in float64. Reference points near, far, at
grazing angles and behind the light; the numbers' ends (0 and 1 - 2^-24).
"""

import numpy as np
import pytest
import warp as wp
from scipy import stats

import warpmedia as wm
import warpmedia.sampling as ws
from warpmedia.device.lights import upload_disk
from warpmedia.device.structs import Light
from warpmedia.kernels.lights import direction_to_light, light_geometry, sample_light_from

KIND_RECT, KIND_DISK, KIND_SPHERE = 0, 1, 2
CENTER = np.array([0.3, 1.2, -0.4])
AXIS_U = np.array([0.5, 0.0, 0.0])
AXIS_V = np.array([0.0, 0.3 * np.sqrt(0.5), 0.3 * np.sqrt(0.5)])
NORMAL = np.cross(AXIS_U, AXIS_V) / np.linalg.norm(np.cross(AXIS_U, AXIS_V))
RADIUS = 0.4
ONE_MINUS_EPSILON = 1.0 - 2.0**-24


@wp.kernel(enable_backward=False)
def solid_angle_kernel(
    kind: int,
    center: wp.vec3,
    axis_u: wp.vec3,
    axis_v: wp.vec3,
    normal: wp.vec3,
    radius: float,
    xs: wp.array(dtype=wp.vec3),
    us: wp.array(dtype=wp.vec2),
    out_p: wp.array(dtype=wp.vec3),
    out_n: wp.array(dtype=wp.vec3),
    out_pdf: wp.array(dtype=float),
    out_sa: wp.array(dtype=float),
):
    i = wp.tid()
    s = ws.SolidAngleSample()
    if kind == 0:
        s = ws.sample_rect_solid_angle(center, axis_u, axis_v, normal, xs[i], us[i][0], us[i][1])
    elif kind == 1:
        s = ws.sample_disk_solid_angle(center, normal, radius, xs[i], us[i][0], us[i][1])
    else:
        s = ws.sample_sphere_solid_angle(center, radius, xs[i], us[i][0], us[i][1])
    out_p[i] = s.position
    out_n[i] = s.normal
    out_pdf[i] = s.pdf
    out_sa[i] = s.solid_angle


def run(kind, xs, us, device):
    n = len(us)
    xs = np.broadcast_to(np.asarray(xs, dtype=np.float32), (n, 3))
    arrays = [wp.zeros(n, dtype=wp.vec3, device=device), wp.zeros(n, dtype=wp.vec3, device=device),
              wp.zeros(n, dtype=float, device=device), wp.zeros(n, dtype=float, device=device)]
    wp.launch(solid_angle_kernel, dim=n, device=device,
              inputs=[kind, wp.vec3(*CENTER), wp.vec3(*AXIS_U), wp.vec3(*AXIS_V), wp.vec3(*NORMAL), RADIUS,
                      wp.array(np.ascontiguousarray(xs), dtype=wp.vec3, device=device),
                      wp.array(np.asarray(us, dtype=np.float32), dtype=wp.vec2, device=device), *arrays])
    return [a.numpy().astype(np.float64) for a in arrays]


def triangle_solid_angle(x, a, b, c):
    """Van Oosterom and Strackee (1983): the solid angle of triangle abc seen from x (float64)."""
    a, b, c = a - x, b - x, c - x
    la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
    num = np.abs(np.einsum("...k,...k->...", a, np.cross(b, c)))
    den = la * lb * lc + np.einsum("...k,...k->...", a, b) * lc + np.einsum("...k,...k->...", a, c) * lb + np.einsum("...k,...k->...", b, c) * la
    return 2.0 * np.arctan2(num, den)


def rect_cells(x, n, center=CENTER, axis_u=AXIS_U, axis_v=AXIS_V):
    """Solid angles of an n x n grid of cells over the rect, cell (i, j) spanning s in [i, i+1] 2/n - 1, t likewise."""
    g = np.linspace(-1.0, 1.0, n + 1)
    corner = center + g[:, None, None] * axis_u + g[None, :, None] * axis_v
    p00, p10, p01, p11 = corner[:-1, :-1], corner[1:, :-1], corner[:-1, 1:], corner[1:, 1:]
    return triangle_solid_angle(x, p00, p10, p11) + triangle_solid_angle(x, p00, p11, p01)


def uniform_numbers(n, seed):
    return np.random.default_rng(seed).random((n, 2))


def check_density(x, p, pdf, solid_angle, normal_at, rtol):
    w = p - x
    r2 = np.einsum("ik,ik->i", w, w)
    cos = np.abs(np.einsum("ik,ik->i", normal_at, w)) / np.sqrt(r2)
    np.testing.assert_allclose(pdf, cos / (r2 * solid_angle), rtol=rtol)


# reference points of the rect: close above its centre, far, grazing (barely above the plane, off to the side),
# behind it, and beside a corner
RECT_POINTS = {
    "close": CENTER + 0.05 * NORMAL,
    "far": CENTER + 40.0 * NORMAL + np.array([3.0, -2.0, 1.0]),
    "grazing": CENTER + 0.02 * NORMAL + 1.5 * AXIS_U / np.linalg.norm(AXIS_U),
    "behind": CENTER - 0.3 * NORMAL + 0.2 * AXIS_V,
    "corner": CENTER + AXIS_U + AXIS_V + 0.1 * NORMAL + 0.05 * AXIS_U,
}


@pytest.mark.parametrize("where", list(RECT_POINTS))
def test_rect_is_uniform_in_solid_angle(where, device):
    x = RECT_POINTS[where]
    n, cells = 200_000, 8
    p, nrm, pdf, sa = run(KIND_RECT, x, uniform_numbers(n, 5), device)
    omega = rect_cells(x, cells)
    np.testing.assert_allclose(sa, omega.sum(), rtol=2e-5)
    # the points are on the rect, and each cell gets its solid angle's share
    s = (p - CENTER) @ AXIS_U / (AXIS_U @ AXIS_U)
    t = (p - CENTER) @ AXIS_V / (AXIS_V @ AXIS_V)
    assert np.all(np.abs(s) <= 1 + 1e-5) and np.all(np.abs(t) <= 1 + 1e-5)
    assert np.allclose((p - CENTER) @ NORMAL, 0.0, atol=1e-5)
    i = np.clip(((s + 1) / 2 * cells).astype(int), 0, cells - 1)
    j = np.clip(((t + 1) / 2 * cells).astype(int), 0, cells - 1)
    counts = np.bincount(i * cells + j, minlength=cells * cells)
    expected = n * (omega / omega.sum()).reshape(-1)
    assert stats.chisquare(counts, expected).pvalue > 1e-3
    check_density(x, p, pdf, omega.sum(), np.broadcast_to(NORMAL, p.shape), rtol=2e-4)


def test_rect_numbers_at_their_ends_give_its_corners(device):
    us = np.array([[0.0, 0.0], [0.0, ONE_MINUS_EPSILON], [ONE_MINUS_EPSILON, 0.0], [ONE_MINUS_EPSILON, ONE_MINUS_EPSILON]])
    for where, x in RECT_POINTS.items():
        p, _, pdf, sa = run(KIND_RECT, x, us, device)
        assert np.all(np.isfinite(p)) and np.all(pdf > 0) and np.all(sa > 0), where
        s = (p - CENTER) @ AXIS_U / (AXIS_U @ AXIS_U)
        t = (p - CENTER) @ AXIS_V / (AXIS_V @ AXIS_V)
        # u1 sweeps one axis of the rect, u2 the other: the four ends of the numbers are its four corners
        corners = {(round(a), round(b)) for a, b in zip(s, t)}
        assert len(corners) == 4 and np.allclose(np.abs(s), 1.0, atol=2e-3) and np.allclose(np.abs(t), 1.0, atol=2e-3), where


def test_rect_in_its_own_plane_subtends_nothing(device):
    # in float32 the point is in the plane up to rounding: the solid angle is that rounding's, and stays finite
    x = CENTER + 2.0 * AXIS_U
    p, _, pdf, sa = run(KIND_RECT, x, uniform_numbers(16, 1), device)
    assert np.all(sa < 1e-6) and np.all(np.isfinite(p)) and np.all(np.isfinite(pdf))


def disk_cells(x, rings, sectors, normal=NORMAL, n_gauss=24):
    """Solid angles of the disk's cells (equal-area rings x sectors) by Gauss quadrature of |cos| / r^2 dA (float64)."""
    wx, wy = frame(normal)
    edges = RADIUS * np.sqrt(np.arange(rings + 1) / rings)
    phis = np.linspace(0.0, 2 * np.pi, sectors + 1)
    gx, gw = np.polynomial.legendre.leggauss(n_gauss)
    out = np.zeros((rings, sectors))
    for a in range(rings):
        r = (edges[a] + edges[a + 1]) / 2 + (edges[a + 1] - edges[a]) / 2 * gx
        wr = (edges[a + 1] - edges[a]) / 2 * gw * r
        for b in range(sectors):
            phi = (phis[b] + phis[b + 1]) / 2 + (phis[b + 1] - phis[b]) / 2 * gx
            wphi = (phis[b + 1] - phis[b]) / 2 * gw
            pts = CENTER + r[:, None, None] * (np.cos(phi)[None, :, None] * wx + np.sin(phi)[None, :, None] * wy)
            w = pts - x
            r2 = np.einsum("...k,...k->...", w, w)
            f = np.abs(w @ normal) / r2**1.5
            out[a, b] = np.sum(f * wr[:, None] * wphi[None, :])
    return out


def frame(n):
    """The frame of ws.frame_from (Duff et al. 2017), in float64."""
    sign = 1.0 if n[2] >= 0 else -1.0
    k = -1.0 / (sign + n[2])
    b = n[0] * n[1] * k
    return np.array([1 + sign * n[0] ** 2 * k, sign * b, -sign * n[0]]), np.array([b, sign + n[1] ** 2 * k, -n[1]])


DISK_POINTS = {
    "close": CENTER + 0.04 * NORMAL + 0.1 * frame(NORMAL)[0],
    "far": CENTER + 12.0 * NORMAL + np.array([1.0, 2.0, 0.5]),
    "grazing": CENTER + 0.03 * NORMAL + 0.9 * frame(NORMAL)[1],
    "behind": CENTER - 0.5 * NORMAL,
}


@pytest.mark.parametrize("where", list(DISK_POINTS))
def test_disk_is_uniform_in_its_squares_solid_angle(where, device):
    x = DISK_POINTS[where]
    n, rings, sectors = 200_000, 4, 8
    p, _, pdf, sa = run(KIND_DISK, x, uniform_numbers(n, 9), device)
    wx, wy = frame(NORMAL)
    square = rect_cells(x, 1, CENTER, wx * RADIUS, wy * RADIUS).sum()
    np.testing.assert_allclose(sa, square, rtol=2e-5)
    omega = disk_cells(x, rings, sectors)
    hit = pdf > 0
    off = p[hit] - CENTER
    assert np.allclose(off @ NORMAL, 0.0, atol=1e-5) and np.all(np.linalg.norm(off, axis=1) <= RADIUS * (1 + 1e-6))
    # every cell of the disk gets its solid angle over the square's; the rest of the square's directions miss
    ring = np.clip((np.linalg.norm(off, axis=1) ** 2 / RADIUS**2 * rings).astype(int), 0, rings - 1)
    phi = np.mod(np.arctan2(off @ wy, off @ wx), 2 * np.pi)
    sector = np.clip((phi / (2 * np.pi) * sectors).astype(int), 0, sectors - 1)
    counts = np.append(np.bincount(ring * sectors + sector, minlength=rings * sectors), n - hit.sum())
    share = np.append(omega.reshape(-1), square - omega.sum()) / square
    assert share[-1] > 0
    assert stats.chisquare(counts, n * share).pvalue > 1e-3
    check_density(x, p[hit], pdf[hit], square, np.broadcast_to(NORMAL, p[hit].shape), rtol=2e-4)


SPHERE_POINTS = {
    "close": CENTER + np.array([0.0, 0.0, RADIUS * 1.05]),
    "mid": CENTER + np.array([1.0, -0.5, 0.3]),
    "small and far": CENTER + np.array([300.0, 120.0, -80.0]),
}


@pytest.mark.parametrize("where", list(SPHERE_POINTS))
def test_sphere_is_uniform_in_its_cone(where, device):
    x = SPHERE_POINTS[where]
    n, bands, sectors = 200_000, 6, 6
    p, nrm, pdf, sa = run(KIND_SPHERE, x, uniform_numbers(n, 13), device)
    dist = np.linalg.norm(CENTER - x)
    cos_max = np.sqrt(1 - (RADIUS / dist) ** 2)
    np.testing.assert_allclose(sa, 2 * np.pi * (1 - cos_max), rtol=1e-4)
    # float32 positions: a point some 800 radii away is on the sphere to a few ulps of its coordinates (6e-7 of its distance)
    np.testing.assert_allclose(np.linalg.norm(p - CENTER, axis=1), RADIUS, atol=1e-5 + 6e-7 * dist)
    np.testing.assert_allclose(nrm, (p - CENTER) / np.linalg.norm(p - CENTER, axis=1)[:, None], atol=2e-3)
    w = p - x
    r = np.linalg.norm(w, axis=1)
    assert np.all(np.einsum("ik,ik->i", nrm, -w) / r >= -1e-3)  # on the cap that x sees
    axis = (CENTER - x) / dist
    c = (w / r[:, None]) @ axis
    ref = frame(axis)
    phi = np.mod(np.arctan2((w / r[:, None]) @ ref[1], (w / r[:, None]) @ ref[0]), 2 * np.pi)
    band = np.clip(((1 - c) / (1 - cos_max) * bands).astype(int), 0, bands - 1)
    sector = np.clip((phi / (2 * np.pi) * sectors).astype(int), 0, sectors - 1)
    if where != "small and far":  # a cone of 1e-6 sr: its directions' float32 angles are too coarse to bin
        counts = np.bincount(band * sectors + sector, minlength=bands * sectors)
        assert stats.chisquare(counts, np.full(bands * sectors, n / (bands * sectors))).pvalue > 1e-3
    assert np.all(pdf > 0)  # every direction of the cone meets the sphere
    limb = pdf > 1e-4 * np.median(pdf)  # at the limb the cosine is a rounding error of float32 positions
    check_density(x, p[limb], pdf[limb], 2 * np.pi * (1 - cos_max), ((p - CENTER) / RADIUS)[limb], rtol=2e-3 if where != "small and far" else 0.05)


def test_sphere_from_inside_gives_no_point(device):
    _, _, pdf, sa = run(KIND_SPHERE, CENTER + np.array([0.0, RADIUS * 0.5, 0.0]), uniform_numbers(8, 2), device)
    assert np.all(pdf == 0.0)


# ---------------------------------------------------------------------------
# the renderer's rule: next-event estimation samples a disk by its square's solid angle only where that pays
# ---------------------------------------------------------------------------


@wp.kernel(enable_backward=False)
def nee_geometry_kernel(light: Light, x: wp.vec3, us: wp.array(dtype=wp.vec2), out: wp.array(dtype=float)):
    i = wp.tid()
    ls = sample_light_from(light, x, us[i][0], us[i][1])
    d, dist = direction_to_light(ls, x)
    out[i] = light_geometry(ls, d, dist)  # G / pdf, no cosine at x (a medium point)


@pytest.mark.parametrize("height", [0.3, 0.7, 1.5, 3.0, 6.0])
def test_disk_next_event_is_never_much_noisier_than_area_sampling(height, device):
    """On the disk's axis, ``height`` radii below it: G / pdf has the disk's solid angle for mean, and a relative
    variance at most area sampling's (computed here) plus 10%; within one radius it is lower than area sampling's."""
    light = upload_disk(wm.DiskLight(CENTER, NORMAL, RADIUS, [1.0, 1.0, 1.0]), 10.0)[0]
    x = CENTER + height * RADIUS * NORMAL
    n = 200_000
    out = wp.zeros(n, dtype=float, device=device)
    us = wp.array(uniform_numbers(n, 11).astype(np.float32), dtype=wp.vec2, device=device)
    wp.launch(nee_geometry_kernel, dim=n, inputs=[light, wp.vec3(*x), us, out], device=device)
    g = out.numpy().astype(np.float64)
    h = height * RADIUS
    solid_angle = 2.0 * np.pi * (1.0 - h / np.hypot(h, RADIUS))
    assert abs(g.mean() - solid_angle) <= 5.0 * g.std() / np.sqrt(n) + 1e-6 * solid_angle
    # area sampling's G / pdf = A cos / r^2 on the axis, for points uniform on the disk (rho^2 uniform)
    rho2 = RADIUS**2 * np.random.default_rng(12).random(n)
    area_g = np.pi * RADIUS**2 * h / (h * h + rho2) ** 1.5
    relvar, area_relvar = g.var() / g.mean() ** 2, area_g.var() / area_g.mean() ** 2
    assert relvar <= 1.1 * area_relvar + 1e-3, f"{relvar:.4f} against area sampling's {area_relvar:.4f}"
    if height < 1.0:
        assert relvar < area_relvar
