"""Independent reference computations for the sampler tests.

Nothing here imports warpmedia. The single-scattering integrand is written from
its definition in ``docs/sampling-math.md`` section 1, with plain
vector algebra in float64, and integrated by an adaptive, vectorised
Gauss-Kronrod (7, 15) rule in the angle theta, where every integrand of these
tests is bounded.
"""

from dataclasses import dataclass

import numpy as np

# Gauss-Kronrod 7-15 nodes and weights on [-1, 1]
_XGK = np.array(
    [
        0.991455371120812639206854697526329,
        0.949107912342758524526189684047851,
        0.864864423359769072789712788640926,
        0.741531185599394439863864773280788,
        0.586087235467691130294144845693013,
        0.405845151377397166906606412076961,
        0.207784955007898467600689403773245,
        0.000000000000000000000000000000000,
    ]
)
_WGK = np.array(
    [
        0.022935322010529224963732008058970,
        0.063092092629978553290700663189204,
        0.104790010322250183839876322541518,
        0.140653259715525918745189590510238,
        0.169004726639267902826583426598550,
        0.190350578064785409913256402421014,
        0.204432940075298892414161999234649,
        0.209482141084727828012999174891714,
    ]
)
_WG = np.array([0.129484966168869693270611432679082, 0.279705391489276667901467771423780, 0.381830050505118944950369775488975, 0.417959183673469387755102040816327])
_NODES = np.concatenate([-_XGK[:-1], _XGK[::-1]])
_WEIGHTS_K = np.concatenate([_WGK[:-1], _WGK[::-1]])
# Gauss nodes are the odd-indexed Kronrod nodes (1, 3, 5, 7 from each end) and the centre
_WEIGHTS_G = np.zeros(15)
_WEIGHTS_G[[1, 3, 5]] = _WG[:3]
_WEIGHTS_G[[9, 11, 13]] = _WG[2::-1]
_WEIGHTS_G[7] = _WG[3]


def adaptive_quad(f, breakpoints, rtol=1e-10, atol=0.0, noise=1e-12, max_panels=200000, per_interval=False):
    """Integrate the vectorised f over [breakpoints[0], breakpoints[-1]], splitting where needed.

    Returns (integral, error estimate), or with ``per_interval`` the array of the
    integrals between consecutive breakpoints. f takes a 1-D array of abscissae. A
    panel also counts as converged when its error estimate is below ``noise``
    times its largest value: the rounding noise of f (1e-6 for a float32 f).
    """
    edges = np.unique(np.asarray(breakpoints, dtype=np.float64))
    a, b = edges[:-1], edges[1:]
    owner = np.arange(len(a))
    sums = np.zeros(len(a))
    done_err = 0.0
    width = edges[-1] - edges[0]
    while True:
        mid = 0.5 * (a + b)
        half = 0.5 * (b - a)
        x = mid[:, None] + half[:, None] * _NODES[None, :]
        fx = f(x.ravel()).reshape(x.shape)
        k = half * (fx @ _WEIGHTS_K)
        g = half * (fx @ _WEIGHTS_G)
        err = np.abs(k - g)
        total = sums.sum() + k.sum()
        tol = max(atol, rtol * abs(total))
        # a panel is done when its error is small against its share of the tolerance ...
        share = tol * (b - a) / width
        # ... or when what is left is rounding noise of the panel's own integrand
        floor = noise * half * np.abs(fx).max(axis=1)
        ok = (err <= np.maximum(share, floor)) | (half < 1e-15 * np.maximum(1.0, np.abs(mid)))
        np.add.at(sums, owner[ok], k[ok])
        done_err += err[ok].sum()
        if ok.all():
            return sums if per_interval else (sums.sum(), done_err)
        a, b, owner = a[~ok], b[~ok], owner[~ok]
        if len(a) > max_panels:
            raise RuntimeError("adaptive_quad did not converge")
        m = 0.5 * (a + b)
        a, b, owner = np.concatenate([a, m]), np.concatenate([m, b]), np.concatenate([owner, owner])


@dataclass
class Config:
    """One single-scattering configuration, in float64."""

    origin: np.ndarray
    direction: np.ndarray
    tmin: float
    tmax: float
    light_position: np.ndarray
    light_normal: np.ndarray
    sigma_t: float
    g: float
    label: str = ""

    def as_float32(self):
        """The same configuration with every value rounded to float32, as the samplers see it."""
        f = lambda v: np.asarray(v, dtype=np.float32).astype(np.float64)  # noqa: E731
        return Config(f(self.origin), f(self.direction), float(f(self.tmin)), float(f(self.tmax)), f(self.light_position), f(self.light_normal), float(f(self.sigma_t)), float(f(self.g)), self.label)


def hg(cos_theta, g):
    return (1.0 - g * g) / (4.0 * np.pi * (1.0 + g * g - 2.0 * g * cos_theta) ** 1.5)


def transport(cfg: Config, t):
    """rho . T(o -> x) . T(x -> p) at t: the integrand's factors other than G (Le = sigma_s = 1)."""
    t = np.asarray(t, dtype=np.float64)
    x = cfg.origin[None, :] + t[:, None] * cfg.direction[None, :]
    d = x - cfg.light_position[None, :]
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_scatter = -((d / r[:, None]) @ cfg.direction)
        f = hg(cos_scatter, cfg.g) * np.exp(-cfg.sigma_t * (t - cfg.tmin + r))
    return np.where(np.isfinite(f), f, 0.0)


def geometry(cfg: Config, t):
    """G(t): the light's cosine toward x(t) (1 for an isotropic point) over the squared distance."""
    t = np.asarray(t, dtype=np.float64)
    x = cfg.origin[None, :] + t[:, None] * cfg.direction[None, :]
    d = x - cfg.light_position[None, :]
    r2 = np.einsum("ij,ij->i", d, d)
    with np.errstate(invalid="ignore", divide="ignore"):
        cosine = np.ones_like(r2) if np.dot(cfg.light_normal, cfg.light_normal) == 0.0 else np.maximum((d / np.sqrt(r2)[:, None]) @ cfg.light_normal, 0.0)
        g = cosine / r2
    return np.where(np.isfinite(g) & np.isfinite(t), g, 0.0)


def integrand(cfg: Config, t):
    """f(t) = rho . T(o -> x) . T(x -> p) . G(x, p), with Le = sigma_s = 1."""
    t = np.asarray(t, dtype=np.float64)
    x = cfg.origin[None, :] + t[:, None] * cfg.direction[None, :]
    d = x - cfg.light_position[None, :]
    r2 = np.einsum("ij,ij->i", d, d)
    r = np.sqrt(r2)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = d / r[:, None]  # direction the light travels
        if np.dot(cfg.light_normal, cfg.light_normal) == 0.0:
            cosine = np.ones_like(r)
        else:
            cosine = np.maximum(u @ cfg.light_normal, 0.0)
        cos_scatter = -(u @ cfg.direction)  # light leaves x toward the camera, along -w
        f = hg(cos_scatter, cfg.g) * np.exp(-cfg.sigma_t * (t - cfg.tmin + r)) * cosine / r2
    f = np.where(np.isfinite(t), f, 0.0)
    return np.where(r2 > 0, f, 0.0)


def closest_point(cfg: Config):
    """(delta, D): the ray parameter of the point closest to the light, and the distance there."""
    delta = float(np.dot(cfg.direction, cfg.light_position - cfg.origin))
    dist = float(np.linalg.norm(cfg.origin + delta * cfg.direction - cfg.light_position))
    return delta, dist


def plane_crossing(cfg: Config):
    """The t where the ray crosses the light's plane, or None."""
    nw = float(np.dot(cfg.light_normal, cfg.direction))
    if nw == 0.0:
        return None
    return float(np.dot(cfg.light_position - cfg.origin, cfg.light_normal)) / nw


def theta_breakpoints(cfg: Config):
    delta, dist = closest_point(cfg)
    th = lambda t: np.arctan2(t - delta, dist)  # noqa: E731
    hi = np.pi / 2 if np.isinf(cfg.tmax) else th(cfg.tmax)
    points = [th(cfg.tmin), hi]
    for t in (delta, plane_crossing(cfg)):
        if t is not None and cfg.tmin < t < cfg.tmax:
            points.append(th(t))
    return delta, dist, np.array(sorted(points))


def integrate_in_theta(cfg: Config, f_of_t, rtol=1e-10, atol=0.0, noise=1e-12, extra_t=(), extra_theta=()):
    """The integral over [tmin, tmax] of f_of_t(t) dt, computed in theta."""
    delta, dist, points = theta_breakpoints(cfg)
    extra = [np.arctan2(t - delta, dist) for t in extra_t if cfg.tmin < t < cfg.tmax]
    inner = [th for th in extra_theta if points[0] < th < points[-1]]
    points = np.unique(np.concatenate([points, extra, inner]))
    if points[-1] <= points[0]:
        return 0.0, 0.0

    def g(theta):
        cos_t = np.cos(theta)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = delta + dist * np.tan(theta)
            jac = dist / (cos_t * cos_t)
            val = f_of_t(np.clip(t, cfg.tmin, cfg.tmax)) * jac
        return np.where(np.isfinite(val), val, 0.0)

    return adaptive_quad(g, points, rtol=rtol, atol=atol, noise=noise)


def reference_integral(cfg: Config):
    return integrate_in_theta(cfg, lambda t: integrand(cfg, t))[0]


def is_lit(cfg: Config):
    """Whether any point of the segment sees the emitting side of the light."""
    lo, hi = lit_interval(cfg)
    return hi > lo


def lit_interval(cfg: Config):
    """The part [lo, hi] of the segment on the emitting side of the light (lo >= hi: none)."""
    lo, hi = cfg.tmin, cfg.tmax
    if np.dot(cfg.light_normal, cfg.light_normal) == 0.0:
        return lo, hi
    nw = float(np.dot(cfg.light_normal, cfg.direction))
    c0 = float(np.dot(cfg.origin - cfg.light_position, cfg.light_normal))  # n.(x - p) at t = 0
    # n.(x(t) - p) = c0 + nw t > 0
    if nw > 0:
        lo = max(lo, -c0 / nw)
    elif nw < 0:
        hi = min(hi, -c0 / nw)
    elif c0 <= 0:
        return lo, lo
    return lo, hi
