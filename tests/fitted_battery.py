"""The battery of the fitted_product issue: random lamps beside random segments.

sigma_t D log-uniform in [0.001, 10] (D: the light's distance to the ray's line), g uniform in
[-0.9, 0.9], the light's normal uniform on the sphere (facing the ray, away from it, or
edge-on), the closest point before, inside or beyond the segment, and one segment in four open.
"""

import numpy as np

import warpmedia.sampling as ws
from reference import Config, closest_point, hg, is_lit, lit_interval

# the paper's practical techniques: its oracle is the yardstick, not a contender
PAPER_PRACTICAL = tuple(t for t in ws.PAPER_TECHNIQUES if t != "tabulated_product")


def fitted_battery(count=48, seed=2026):
    """``count`` lit configurations (unlit draws are skipped: every technique's variance is 0 there)."""
    rng = np.random.default_rng(seed)
    configs = []
    while len(configs) < count:
        dist = float(np.exp(rng.uniform(np.log(0.2), np.log(3.0))))
        sigma_t = float(np.exp(rng.uniform(np.log(1e-3), np.log(10.0)))) / dist
        g = float(rng.uniform(-0.9, 0.9))
        length = float(np.exp(rng.uniform(np.log(0.5), np.log(20.0))))
        tmax = np.inf if len(configs) % 4 == 3 else length
        along = float(rng.uniform(-0.3, 1.3) * min(length, 10.0))
        normal = rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        cfg = Config(np.zeros(3), np.array([0.0, 0.0, 1.0]), 0.0, tmax, np.array([0.0, dist, along]), normal, sigma_t, g,
                     label=f"sigma_t D={sigma_t * dist:.3g} g={g:+.2f} n=({normal[0]:+.2f},{normal[1]:+.2f},{normal[2]:+.2f})")
        cfg = cfg.as_float32()
        if is_lit(cfg):
            configs.append(cfg)
    return configs


def log_range_bound(cfg):
    """The bound on the variation of ln(rho . T) over the lit range that fitted_product tests (docs/sampling-math.md 3.6), in NumPy.

    sigma_t times the growth of s + r, plus 1.5 |ln(q_hi / q_lo)| <= 0.75 |x - 1/x| for the phase
    function's q = 1 + g^2 + 2 g sin theta; inf on an open segment with sigma_t > 0.
    """
    lo, hi = lit_interval(cfg)
    delta, dist = closest_point(cfg)
    s_lo, s_hi = lo - delta, hi - delta
    r_lo = np.hypot(dist, s_lo)
    if np.isinf(s_hi):
        depth, sin_hi = (np.inf if cfg.sigma_t > 0 else 0.0), 1.0
    else:
        r_hi = np.hypot(dist, s_hi)
        depth, sin_hi = cfg.sigma_t * ((s_hi - s_lo) + (r_hi - r_lo)), s_hi / r_hi
    q_lo = 1.0 + cfg.g**2 + 2.0 * cfg.g * s_lo / r_lo
    q_hi = 1.0 + cfg.g**2 + 2.0 * cfg.g * sin_hi
    x = q_hi / q_lo
    return depth + 0.75 * abs(x - 1.0 / x)


def log_range(cfg, points=20001):
    """max - min of ln(rho . T) over the lit range, on a dense grid in theta: what ``log_range_bound`` bounds."""
    lo, hi = lit_interval(cfg)
    delta, dist = closest_point(cfg)
    theta = np.linspace(np.arctan2(lo - delta, dist), np.pi / 2 if np.isinf(hi) else np.arctan2(hi - delta, dist), points)
    if np.isinf(hi):
        if cfg.sigma_t > 0:
            return np.inf
        theta = theta[:-1]
    s = dist * np.tan(theta)
    r = np.hypot(dist, s)
    log_rho_t = np.log(hg(-s / r, cfg.g)) - cfg.sigma_t * (s + r)
    return float(log_rho_t.max() - log_rho_t.min())
