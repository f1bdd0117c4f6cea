"""Statistics helpers for the distance-sampler tests: pdf integrals, chi-square, Monte Carlo estimates."""

import numpy as np
from scipy import stats

import warpmedia.sampling as ws
from configs import repeat_config
from reference import transport, adaptive_quad, closest_point, integrand, integrate_in_theta, lit_interval, theta_breakpoints

# Below this many float32 values in a segment, integrals of a pdf are exact sums
# over the float32 lattice: an adaptive rule cannot resolve a float32 staircase.
LATTICE_LIMIT = 2_000_000


TABLE_BINS = 64  # tabulated_product's table: its nodes are kinks of its pdf
FIT_BINS = 10  # fitted_product's pieces: their ends are kinks of its pdf
# fitted_product's nodes are even in tan(theta / 2); a point emitter's knots come from a
# polynomial atan (5e-6 relative). Each node is bracketed by breakpoints this far either
# side (radians), so that a kink falls in a tiny panel however the knot is rounded
FIT_NODE_SLACK = 1.5e-3


def kinks_of(technique, cfg):
    """Theta values where the technique's pdf has kinks that quadrature should not have to find."""
    if technique not in ("tabulated_product", "fitted_product", "fitted_product_adaptive"):
        return np.array([])
    lo, hi = lit_interval(cfg)
    if hi <= lo:
        return np.array([])
    delta, dist = closest_point(cfg)
    th_lo = np.arctan2(lo - delta, dist)
    th_hi = np.pi / 2 if np.isinf(hi) else np.arctan2(hi - delta, dist)
    if technique == "tabulated_product":
        return np.linspace(th_lo, th_hi, TABLE_BINS + 1)
    nodes = 2.0 * np.arctan(np.linspace(np.tan(th_lo / 2), np.tan(th_hi / 2), FIT_BINS + 1))[1:-1]
    return np.sort(np.concatenate([nodes - FIT_NODE_SLACK, nodes, nodes + FIT_NODE_SLACK]))


def pdf_of(technique, cfg, device="cpu", pdf_distance=None):
    """The technique's pdf on cfg as a function of float64 t, through the host API (or a stand-in with its signature)."""
    pdf_distance = pdf_distance or ws.pdf_distance

    def f(t):
        t32 = np.asarray(t, dtype=np.float32)
        return pdf_distance(technique, t=t32, device=device, **repeat_config(cfg, len(t32))).astype(np.float64)

    return f


def float32_count(lo, hi):
    """How many float32 values lie in [lo, hi], for 0 <= lo <= hi < inf."""
    a = np.array(lo, dtype=np.float32).view(np.int32)
    b = np.array(hi, dtype=np.float32).view(np.int32)
    return int(b) - int(a) + 1


def lattice(lo, hi):
    """Every float32 in [lo, hi] and the length of the interval that rounds to it."""
    a = np.array(lo, dtype=np.float32).view(np.int32)
    b = np.array(hi, dtype=np.float32).view(np.int32)
    t = np.arange(int(a), int(b) + 1, dtype=np.int32).view(np.float32).astype(np.float64)
    edges = np.concatenate([[lo], 0.5 * (t[1:] + t[:-1]), [hi]])
    return t, np.diff(edges)


def hot_zones(cfg, lo, hi):
    """Parts of [lo, hi] where a pdf may change faster than the float32 lattice resolves.

    They are the neighbourhood of the point closest to the light (a spike of width
    D) and a short lit range. Integrals there are exact sums over the lattice.
    """
    delta, dist = closest_point(cfg)
    lit_lo, lit_hi = lit_interval(cfg)
    zones = []
    for z_lo, z_hi in ((delta - 50 * dist, delta + 50 * dist), (lit_lo, lit_hi)):
        z_lo, z_hi = max(z_lo, lo), min(z_hi, hi)
        if z_hi > z_lo and z_lo >= 0 and np.isfinite(z_hi) and float32_count(z_lo, z_hi) <= LATTICE_LIMIT:
            zones.append((z_lo, z_hi))
    zones.sort()
    merged = []
    for z in zones:
        if merged and z[0] <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], z[1]))
        else:
            merged.append(z)
    return merged


def integrate_bins(cfg, f, edges_t, kinks=()):
    """The integrals of f(t) dt between consecutive edges (all inside the segment).

    Exact float32-lattice sums in the hot zones, adaptive quadrature in theta elsewhere.
    """
    edges_t = np.asarray(edges_t, dtype=np.float64)
    lo, hi = edges_t[0], edges_t[-1]
    nbins = len(edges_t) - 1
    result = np.zeros(nbins)
    if hi <= lo:
        return result
    zones = hot_zones(cfg, lo, hi)
    for z_lo, z_hi in zones:
        t, w = lattice(z_lo, z_hi)
        which = np.clip(np.searchsorted(edges_t, t, side="right") - 1, 0, nbins - 1)
        result += np.bincount(which, weights=f(t) * w, minlength=nbins)
    # a lattice cell that straddles a bin edge counts wholly in one bin: a tiny error, far below chi-square noise

    delta, dist, kinks_t = theta_breakpoints(cfg)

    def theta(t):
        return np.pi / 2 if np.isinf(t) else np.arctan2(t - delta, dist)

    def in_zone(t):
        mask = np.zeros(t.shape, dtype=bool)
        for z_lo, z_hi in zones:
            mask |= (t >= z_lo) & (t <= z_hi)
        return mask

    def g(th):
        t = delta + dist * np.tan(th)
        jac = dist / np.cos(th) ** 2
        t = np.clip(t, lo, hi)
        val = np.where(in_zone(t), 0.0, f(t) * jac)
        return np.where(np.isfinite(val), val, 0.0)

    th_edges = np.array([theta(t) for t in edges_t])
    cuts = [theta(t) for z in zones for t in z]
    inner = [k for k in np.concatenate([kinks_t, np.asarray(kinks, dtype=np.float64), cuts]) if th_edges[0] < k < th_edges[-1]]
    points = np.unique(np.concatenate([th_edges, inner]))
    parts = adaptive_quad(g, points, rtol=1e-7, noise=1e-6, per_interval=True)
    which = np.clip(np.searchsorted(th_edges, points[:-1], side="right") - 1, 0, nbins - 1)
    return result + np.bincount(which, weights=parts, minlength=nbins)


def integrate_t(cfg, f, lo, hi, kinks=()):
    """The integral of f(t) dt over [lo, hi] in the configuration's segment."""
    return float(integrate_bins(cfg, f, np.array([lo, hi], dtype=np.float64), kinks)[0])


# techniques whose support is the whole segment; the others sample only its lit part
WHOLE_SEGMENT = ("uniform", "transmittance", "equiangular")


def support_of(technique, cfg):
    """The interval a technique samples: the lit part of the segment, or all of it."""
    if technique in WHOLE_SEGMENT:
        return cfg.tmin, cfg.tmax
    return lit_interval(cfg)


def pdf_integral(technique, cfg, device="cpu"):
    """The integral of the pdf over the technique's support.

    The support's ends are exact here: a float32 t that rounds across an end
    carries the density of the end, which a staircase integral would count
    over a whole float32 step.
    """
    lo, hi = support_of(technique, cfg)
    return integrate_t(cfg, pdf_of(technique, cfg, device), lo, hi, kinks_of(technique, cfg))


# the ends of [0, 1) that a float32 uniform number takes (the first two of every seeded batch)
EDGE_U = (0.0, 1.0 - 2.0**-24)


def seeded_u(n, seed):
    """n uniform numbers from ``seed``, the first two of them the ends of [0, 1) (EDGE_U)."""
    u = np.random.default_rng(seed).random(n)
    u[: min(n, len(EDGE_U))] = EDGE_U[: min(n, len(EDGE_U))]
    return u


def sample(technique, cfg, n, seed, device="cpu", u=None, weights=False):
    """n distances drawn with uniform numbers ``u`` (default: ``seeded_u(n, seed)``), their pdfs (and weights)."""
    u = seeded_u(n, seed) if u is None else u
    return ws.sample_distance(technique, u=u, device=device, weights=weights, **repeat_config(cfg, n))


def estimate(technique, cfg, n, seed, device="cpu", u=None):
    """Samples of f(t)/p(t) as the renderer forms them (0 where p = 0), with the t and p they came from.

    f / p = (rho . T)(t) times the sample's own G / p (``DistanceSample.weight``): the renderer multiplies
    its transport by that weight, so that is what must average to the integral.
    """
    t, p, w = sample(technique, cfg, n, seed, device, u, weights=True)
    f_over_p = np.where(p > 0, transport(cfg, t.astype(np.float64)) * w.astype(np.float64), 0.0)
    return f_over_p, t, p


def reference(cfg):
    return integrate_in_theta(cfg, lambda t: integrand(cfg, t))[0]


def float32_bias_bound(cfg):
    """The relative bias that float32 arithmetic may leave in an estimate.

    Rounding t to float32 moves each sample by half a step: up to (ulp(t) / lit
    length)^2 relative. Normalising constants are differences that lose digits
    when the lit range is a sliver next to the light's plane; the samplers work
    in float64 there, which keeps the loss to a few float32 ulps: 1e-6.
    """
    lo, hi = lit_interval(cfg)
    if not np.isfinite(hi):
        return 1e-6
    ulp = float(np.spacing(np.float32(max(abs(lo), abs(hi)))))
    return (ulp / max(hi - lo, 1e-30)) ** 2 + 1e-6


def chi_square_pvalue(technique, cfg, n, seed, bins=40, device="cpu", u=None):
    """Chi-square p-value of n samples against the technique's own pdf, on bins equal in theta."""
    t, p = sample(technique, cfg, n, seed, device, u)
    t = t.astype(np.float64)[p > 0]
    delta, dist, _ = theta_breakpoints(cfg)
    th_lo = np.arctan2(cfg.tmin - delta, dist)
    th_hi = np.pi / 2 if np.isinf(cfg.tmax) else np.arctan2(cfg.tmax - delta, dist)
    edges_t = delta + dist * np.tan(np.linspace(th_lo, th_hi, bins + 1))
    edges_t[0], edges_t[-1] = cfg.tmin, cfg.tmax
    f = pdf_of(technique, cfg, device)
    expected = integrate_bins(cfg, f, edges_t, kinks_of(technique, cfg))
    observed = np.histogram(t, bins=edges_t)[0].astype(np.float64)
    expected = expected / expected.sum() * len(t)
    # merge neighbouring bins until each expects at least 20 samples
    obs_m, exp_m = [], []
    acc_o = acc_e = 0.0
    for o, e in zip(observed, expected):
        acc_o += o
        acc_e += e
        if acc_e >= 20:
            obs_m.append(acc_o)
            exp_m.append(acc_e)
            acc_o = acc_e = 0.0
    if acc_e > 0 and exp_m:
        obs_m[-1] += acc_o
        exp_m[-1] += acc_e
    obs_m, exp_m = np.array(obs_m), np.array(exp_m)
    if len(obs_m) < 2:
        return 1.0, len(obs_m)
    chi2 = float(np.sum((obs_m - exp_m) ** 2 / exp_m))
    return float(stats.chi2.sf(chi2, len(obs_m) - 1)), len(obs_m)


def relative_variance_exact(technique, cfg, device="cpu", pdf_distance=None):
    """Var[f/p] / E[f/p]^2 by quadrature of (f - I p)^2 / p, which has no cancellation. inf if p = 0 where f > 0."""
    pdf = pdf_of(technique, cfg, device, pdf_distance)
    ref = reference(cfg)

    def spread(t):
        f = integrand(cfg, t)
        p = pdf(t)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where((f > 0) | (p > 0), (f - ref * p) ** 2 / p, 0.0)

    # float32 pdfs make (f - I p)^2 noisy where p follows f closely (relative noise 1e-4 at a
    # relative variance of 1e-6): resolve the variance to 1e-9 absolute
    total = integrate_in_theta(cfg, spread, rtol=1e-6, atol=1e-9 * ref**2, noise=1e-4, extra_theta=kinks_of(technique, cfg))[0]
    return total / ref**2
