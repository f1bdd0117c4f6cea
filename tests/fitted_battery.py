"""The battery of the fitted_product issue: random lamps beside random segments.

sigma_t D log-uniform in [0.001, 10] (D: the light's distance to the ray's line), g uniform in
[-0.9, 0.9], the light's normal uniform on the sphere (facing the ray, away from it, or
edge-on), the closest point before, inside or beyond the segment, and one segment in four open.
"""

import numpy as np

import warpmedia.sampling as ws
from reference import Config, is_lit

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
