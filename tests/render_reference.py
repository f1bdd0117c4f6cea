"""Independent references for the renderer tests: Gauss-Legendre quadrature over pixels, lights and rays.

The camera model is re-derived here from the USD convention (docs/sampling-math.md
and docs/usd-conventions.md), not imported from the renderer.
"""

import numpy as np

from reference import hg


def gauss(n, a=0.0, b=1.0):
    x, w = np.polynomial.legendre.leggauss(n)
    return a + (b - a) * (x + 1) / 2, w * (b - a) / 2


def look_at_frame(eye, target, up=(0.0, 1.0, 0.0)):
    eye = np.asarray(eye, float)
    back = eye - np.asarray(target, float)
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    return right, np.cross(back, right), back


def pixel_rays(eye, target, fov_x_deg, width, height, n=3, up=(0.0, 1.0, 0.0)):
    """Directions of an n x n Gauss rule over every pixel's area: (H, W, n*n, 3) and weights (n*n,)."""
    right, true_up, back = look_at_frame(eye, target, up)
    h_ap = 2.0 * np.tan(np.radians(fov_x_deg) / 2.0)
    v_ap = h_ap * height / width
    xs, wx = gauss(n)
    i = np.arange(width)[None, :, None, None] + xs[None, None, :, None]
    j = np.arange(height)[:, None, None, None] + xs[None, None, None, :]
    x = (2 * i / width - 1) * h_ap / 2
    y = (1 - 2 * j / height) * v_ap / 2
    x, y = np.broadcast_arrays(x, y)
    d = x[..., None] * right + y[..., None] * true_up - back
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    weights = (wx[:, None] * wx[None, :]).reshape(-1)
    return d.reshape(height, width, n * n, 3), weights


def rect_points(center, axis_u, axis_v, n):
    """Gauss points over a rect light (half-axes axis_u, axis_v) and their area weights."""
    s, w = gauss(n, -1.0, 1.0)
    p = np.asarray(center) + s[:, None, None] * np.asarray(axis_u) + s[None, :, None] * np.asarray(axis_v)
    area = 4.0 * np.linalg.norm(np.cross(axis_u, axis_v))
    return p.reshape(-1, 3), (w[:, None] * w[None, :]).reshape(-1) * area / 4.0


def single_scatter_open_ray(origin, dirs, light_points, light_normal, sigma_t, sigma_s, g, n_theta=96):
    """L along open rays in an infinite medium: sum over light points (weights folded in later) of the t-integral.

    Returns (R, P) per channel-free factor: integral over t in [0, inf) of
    sigma_s rho T(o->x) T(x->p) G dt, for unit Le, scalar coefficients. The
    integral is done in theta (t = delta + D tan theta), split where the ray
    crosses the plane tangent to the light at the point, with n_theta Gauss nodes per piece.
    ``light_normal``: one emitting side's normal (3,) for a planar light, or one per point (P, 3).
    """
    o = np.asarray(origin, float)
    w = dirs[:, None, :]  # (R, 1, 3)
    p = light_points[None, :, :]  # (1, P, 3)
    n = np.broadcast_to(np.asarray(light_normal, float), light_points.shape)[None, :, :]  # (1, P, 3)
    delta = np.einsum("rpk,rpk->rp", np.broadcast_to(w, (w.shape[0], p.shape[1], 3)), p - o)
    c = o + delta[..., None] * w
    dist = np.linalg.norm(c - p, axis=-1)
    th0 = np.arctan2(-delta, dist)  # t = 0
    th1 = np.full_like(th0, np.pi / 2)
    # the plane crossing, where the light's cosine changes sign
    nw = np.einsum("rqk,qpk->rp", w, n)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_hit = np.einsum("qpk,qpk->qp", p - o, n) / nw
    th_hit = np.where(np.isfinite(t_hit) & (t_hit > 0), np.arctan2(t_hit - delta, dist), th0)
    total = np.zeros_like(delta)
    for a, b in ((th0, th_hit), (th_hit, th1)):
        x, wt = np.polynomial.legendre.leggauss(n_theta)
        th = (a[..., None] + b[..., None]) / 2 + (b - a)[..., None] / 2 * x
        jac_w = (b - a)[..., None] / 2 * wt
        t = delta[..., None] + dist[..., None] * np.tan(th)
        xpt = o + t[..., None] * w[:, :, None, :]
        d = xpt - p[:, :, None, :]
        r = np.linalg.norm(d, axis=-1)
        u = d / r[..., None]
        cos_l = np.maximum(np.einsum("rpqk,xpk->rpq", u, n), 0.0)
        cos_s = -np.einsum("rpqk,rk->rpq", u, dirs)
        f = sigma_s * hg(cos_s, g) * np.exp(-sigma_t * (t + r)) * cos_l / r**2
        dt = dist[..., None] / np.cos(th) ** 2
        total += np.sum(np.where(t > 0, f * dt, 0.0) * jac_w, axis=-1)
    return total


def rect_irradiance(points, normal, center, axis_u, axis_v, light_normal, n=24):
    """Irradiance at points on a surface of unit normal ``normal`` from a unit-radiance one-sided rect light."""
    lp, lw = rect_points(center, axis_u, axis_v, n)
    d = lp[None, :, :] - points[:, None, :]
    r2 = np.einsum("ijk,ijk->ij", d, d)
    r = np.sqrt(r2)
    cos_s = np.maximum((d @ normal) / r, 0.0)
    cos_l = np.maximum(-(d @ light_normal) / r, 0.0)
    return np.sum(cos_s * cos_l / r2 * lw, axis=1)
