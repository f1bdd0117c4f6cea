"""Randomised single-scattering configurations, covering the edge cases of docs/sampling-math.md section 5."""

import numpy as np

from reference import Config
from warpmedia.sampling.host import segment_rows



def _unit(v):
    return v / np.linalg.norm(v)


def _random_unit(rng):
    return _unit(rng.normal(size=3))


def random_config(rng, kind="generic"):
    """One configuration of the given kind (see EDGE_KINDS)."""
    o = rng.uniform(-1, 1, 3)
    w = _random_unit(rng)
    tmin = float(rng.uniform(0.0, 0.5))
    length = float(np.exp(rng.uniform(np.log(0.05), np.log(20.0))))
    tmax = tmin + length
    sigma_t = float(np.exp(rng.uniform(np.log(0.01), np.log(3.0))))
    g = float(rng.uniform(-0.9, 0.9))
    along = rng.uniform(-0.5, 1.5) * length + tmin
    off = float(np.exp(rng.uniform(np.log(0.05), np.log(3.0))))
    perp = _unit(np.cross(w, _random_unit(rng)))
    p = o + along * w + off * perp
    n = _random_unit(rng)

    if kind == "behind_camera":
        # the light sits behind the camera, facing the segment or turned away from it
        p = o - (1.0 + rng.uniform(0, 2)) * w + 0.3 * perp
        n = _unit(rng.choice([-1, 1]) * w + 0.3 * rng.normal(size=3))
    elif kind == "crosses_plane":
        # the ray crosses the light's plane inside the segment
        t_cross = tmin + rng.uniform(0.2, 0.8) * length
        n = _unit(w * rng.choice([-1, 1]) + 0.5 * rng.normal(size=3))
        p = o + t_cross * w + off * _unit(np.cross(n, _random_unit(rng)))
        if abs(np.dot(n, w)) < 0.1:
            n = _unit(n + 0.3 * w)
    elif kind == "grazing":
        # tiny D: the ray passes very close to the light point
        off = float(np.exp(rng.uniform(np.log(1e-4), np.log(1e-2))))
        p = o + along * w + off * perp
    elif kind == "grazing_plane":
        # the ray runs almost inside the light's plane
        n = _unit(np.cross(w, perp) + rng.uniform(-1e-3, 1e-3) * w)
        n = n if rng.random() < 0.5 else -n
    elif kind == "thick":
        sigma_t = float(np.exp(rng.uniform(np.log(5.0), np.log(40.0)))) / max(off, 0.05)
    elif kind == "strong_g":
        g = float(rng.choice([-1, 1]) * rng.uniform(0.95, 0.99))
    elif kind == "tiny_lit":
        # the lit part of the segment is a sliver at its start
        t_cross = tmin + rng.uniform(1e-4, 1e-3) * length
        n = _unit(-w + 0.3 * rng.normal(size=3))
        p = o + t_cross * w + off * _unit(np.cross(n, _random_unit(rng)))
    elif kind == "unlit":
        # the segment ends before the light's plane, on its back side
        n = _unit(w + 0.3 * rng.normal(size=3))
        t_cross = tmax + rng.uniform(0.1, 1.0)
        p = o + t_cross * w + 0.5 * _unit(np.cross(n, _random_unit(rng)))
    elif kind == "point_light":
        n = np.zeros(3)
    elif kind == "open":
        tmax = np.inf
        sigma_t = float(np.exp(rng.uniform(np.log(0.05), np.log(2.0))))
    elif kind == "open_vacuum":
        tmax = np.inf
        sigma_t = 0.0
        n = np.zeros(3) if rng.random() < 0.5 else n
    elif kind == "short":
        tmax = tmin + float(np.exp(rng.uniform(np.log(1e-4), np.log(1e-2))))
    elif kind != "generic":
        raise ValueError(kind)
    return Config(o, w, tmin, float(tmax), p, n, sigma_t, g, kind).as_float32()


EDGE_KINDS = (
    "generic",
    "behind_camera",
    "crosses_plane",
    "grazing",
    "grazing_plane",
    "thick",
    "strong_g",
    "tiny_lit",
    "unlit",
    "point_light",
    "open",
    "open_vacuum",
    "short",
)


def config_battery(seed, per_kind=3, kinds=EDGE_KINDS):
    rng = np.random.default_rng(seed)
    return [random_config(rng, kind) for kind in kinds for _ in range(per_kind)]


def config_arrays(configs):
    """Stack configurations into the host API's keyword arrays."""
    return dict(
        origin=np.array([c.origin for c in configs]),
        direction=np.array([c.direction for c in configs]),
        tmin=np.array([c.tmin for c in configs]),
        tmax=np.array([c.tmax for c in configs]),
        light_position=np.array([c.light_position for c in configs]),
        light_normal=np.array([c.light_normal for c in configs]),
        sigma_t=np.array([c.sigma_t for c in configs]),
        g=np.array([c.g for c in configs]),
    )


def battery_inputs(configs, n, device="cpu"):
    """The configurations repeated to n rows, as a sampler kernel's ``SegmentRows`` (warpmedia/sampling/host.py)."""
    rows = np.arange(n) % len(configs)
    return segment_rows({k: v[rows] for k, v in config_arrays(configs).items()}, device)


def repeat_config(cfg, n):
    """The host API's keyword arrays for n copies of one configuration."""
    return dict(
        origin=cfg.origin, direction=cfg.direction, tmin=cfg.tmin, tmax=cfg.tmax,
        light_position=cfg.light_position, light_normal=cfg.light_normal,
        sigma_t=np.full(n, cfg.sigma_t), g=cfg.g,
    )
