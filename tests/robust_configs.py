"""A million random configurations, drawn with NumPy, wide enough to reach every corner case."""

import numpy as np


def _unit(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def random_robustness_configs(n, seed):
    """Host-API keyword arrays for n random configurations, and n uniform numbers.

    Scales span many decades; 10% of the rays are open (tmax = inf), 10% of the
    lights are point emitters, 10% pass within 1e-6 of the light point, 10% run
    inside the light's plane, and some segments have zero length.
    """
    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.uniform(-3, 3, n)
    origin = rng.normal(size=(n, 3)) * scale[:, None]
    direction = _unit(rng.normal(size=(n, 3)))
    tmin = rng.uniform(0, 1, n) * scale * (rng.random(n) < 0.7)
    length = 10.0 ** rng.uniform(-6, 3, n) * scale
    length[rng.random(n) < 0.02] = 0.0
    tmax = tmin + length
    tmax[rng.random(n) < 0.1] = np.inf

    along = tmin + rng.uniform(-1, 2, n) * np.where(np.isfinite(tmax), length, scale)
    off = 10.0 ** rng.uniform(-4, 1, n) * scale
    near = rng.random(n) < 0.1
    off[near] = 10.0 ** rng.uniform(-9, -6, near.sum()) * scale[near]
    perp = _unit(np.cross(direction, rng.normal(size=(n, 3))))
    light_position = origin + along[:, None] * direction + off[:, None] * perp

    light_normal = _unit(rng.normal(size=(n, 3)))
    in_plane = rng.random(n) < 0.1
    light_normal[in_plane] = _unit(np.cross(direction[in_plane], perp[in_plane]))
    light_normal[rng.random(n) < 0.1] = 0.0

    sigma_t = 10.0 ** rng.uniform(-6, 3, n) / scale
    sigma_t[rng.random(n) < 0.05] = 0.0
    g = rng.uniform(-0.999, 0.999, n)
    g[rng.random(n) < 0.2] = 0.0
    u = rng.random(n)
    # one row in 32 takes u = 0 and one u = 1 - 2^-24: the ends of [0, 1) that float32 numbers reach
    u[0::32] = 0.0
    u[1::32] = 1.0 - 2.0**-24
    u[rng.random(n) < 0.01] = 0.0
    arrays = dict(
        origin=origin, direction=direction, tmin=tmin, tmax=tmax, light_position=light_position,
        light_normal=light_normal, sigma_t=sigma_t, g=g,
    )
    # the samplers see float32: keep the direction unit after rounding
    arrays = {k: np.asarray(v, dtype=np.float32) for k, v in arrays.items()}
    arrays["direction"] = (arrays["direction"] / np.linalg.norm(arrays["direction"].astype(np.float64), axis=1, keepdims=True)).astype(np.float32)
    arrays["tmax"] = np.maximum(arrays["tmax"], arrays["tmin"])
    return arrays, u.astype(np.float32)
