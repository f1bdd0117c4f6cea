"""The fixed configuration battery of the sampler benchmark: a lamp beside a camera ray, isotropic and g = 0.9."""

import numpy as np

from reference import Config


def lamp_battery(g, count=12, seed=2021):
    """Configurations like the slides': a one-sided light point 0.5 to 3 units off a camera ray, tilted at random."""
    rng = np.random.default_rng(seed)
    configs = []
    for i in range(count):
        off = float(rng.uniform(0.5, 3.0))
        along = float(rng.uniform(1.0, 6.0))
        tilt = float(rng.uniform(-75, 75))
        sigma_t = float([0.1, 0.7, 2.0][i % 3])
        tmax = np.inf if i % 4 == 3 else float(rng.uniform(6.0, 12.0))
        t = np.radians(tilt)
        normal = np.array([0.0, -np.cos(t), np.sin(t)])
        cfg = Config(np.zeros(3), np.array([0.0, 0.0, 1.0]), 0.0, tmax, np.array([0.0, off, along]), normal, sigma_t, g,
                     label=f"g={g} off={off:.2f} tilt={tilt:+.0f} sigma_t={sigma_t}")
        configs.append(cfg.as_float32())
    return configs


BATTERY = {"isotropic": lamp_battery(0.0), "anisotropic g=0.9": lamp_battery(0.9, seed=2022)}


def thin_lamp_battery(log_range=0.5):
    """The isotropic lamp battery with each segment's fog thinned until ln(rho . T) varies by ``log_range`` over its lit range
    (vacuum on open segments): where fitted_product samples N alone."""
    from dataclasses import replace

    from fitted_battery import log_range_bound

    configs = []
    for cfg in lamp_battery(0.0):
        unit = log_range_bound(replace(cfg, sigma_t=1.0))
        sigma_t = log_range / unit if np.isfinite(unit) else 0.0
        configs.append(replace(cfg, sigma_t=float(np.float32(sigma_t)), label=cfg.label + " thinned").as_float32())
    return configs
