"""Every technique's sample weight G / pdf at the ends of [0, 1) and at the edges of the lit range.

The renderer multiplies a sample's transport by ``DistanceSample.weight`` instead of
recomputing the light's cosine over r^2 at the float32 t and dividing by the pdf
(where the cosine vanishes, at a lit range's end, that ratio of two rounding errors
had no bound: samples of 1e9 times their pixel). Checked here against NumPy:

- weight x pdf equals G(t) computed in float64 at the sampled t, within 1e-4
  relative wherever G is not itself a rounding residue (under 1e-3 of the
  configuration's largest G among the samples);
- at u = 0, 2^-24, 1e-7, 1 - 1e-7 and 1 - 2^-24 the sample's f / p (its transport times its
  weight) is at most the technique's own bound: the supremum of f / pdf over the lit range,
  with the pdf function's density, on 4001 angles spread evenly over the lit range's interior
  and 8 more toward each end, down to 1e-9 of the range from it (1 + 1e-2 of that supremum:
  the limit at an end lies within the gap to the nearest angle). The weight
  alone may grow toward an end where the technique's density falls faster than G (a warp
  fitted to T at the far end of a thick segment), as the transport falls with it;
- the returned pdf is the pdf function's at the returned t (1e-5 relative).

Configurations: the edge battery's lit ones, and rays that enter a light's lit side
through its plane, where a lit range starts at a plane crossing inside the segment
(u = 0 then lands on a zero of the cosine).
"""

import numpy as np
import pytest

import warpmedia.sampling as ws
from configs import config_battery, repeat_config
from reference import Config, closest_point, geometry, is_lit, lit_interval, transport

EDGE_U = np.array([0.0, 2.0**-24, 1e-7, 1.0 - 1e-7, 1.0 - 2.0**-24], dtype=np.float32)
INTERIOR_ANGLES = 4001


def entering_configs(n, seed):
    """Rays from the unlit side of a light's plane into its lit side: the lit range starts at the crossing."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        w = rng.normal(size=3)
        w /= np.linalg.norm(w)
        t_cross = rng.uniform(0.2, 3.0)
        normal = w + rng.uniform(0.05, 2.0) * rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        if np.dot(normal, w) < 0.05:
            continue  # lit beyond the crossing: n . w > 0
        # the light point on the plane through the crossing point, off the ray
        side = np.cross(normal, rng.normal(size=3))
        light = t_cross * w + rng.uniform(0.05, 2.0) * side / np.linalg.norm(side)
        tmax = np.inf if rng.random() < 0.25 else t_cross + rng.uniform(0.1, 8.0)
        cfg = Config(np.zeros(3), w, 0.0, tmax, light, normal, float(np.exp(rng.uniform(np.log(0.01), np.log(4.0)))),
                     float(rng.uniform(-0.9, 0.9)), "enters the lit side").as_float32()
        lo, hi = lit_interval(cfg)
        if lo > 0.1 and hi > lo:
            out.append(cfg)
    return out


CONFIGS = [c for c in config_battery(seed=2021, per_kind=1) if is_lit(c)] + entering_configs(12, seed=7)


def interior_sup(technique, cfg):
    """sup of f / pdf over the lit range's interior: the pdf function's density at 4001 angles, and toward the ends."""
    lo, hi = lit_interval(cfg)
    delta, dist = closest_point(cfg)
    th_lo = np.arctan2(lo - delta, dist)
    th_hi = np.pi / 2 if np.isinf(hi) else np.arctan2(hi - delta, dist)
    ends = 10.0 ** -np.arange(2.0, 10.0)
    fractions = np.concatenate([np.arange(1, INTERIOR_ANGLES + 1) / (INTERIOR_ANGLES + 1), ends, 1.0 - ends])
    th = th_lo + (th_hi - th_lo) * fractions
    t = (delta + dist * np.tan(th)).astype(np.float32)
    t = t[np.isfinite(t) & (t > lo) & (t < hi)]
    pdf = ws.pdf_distance(technique, t=t, **repeat_config(cfg, len(t))).astype(np.float64)
    f = geometry(cfg, t.astype(np.float64)) * transport(cfg, t.astype(np.float64))
    ok = pdf > 0
    return float(np.max(f[ok] / pdf[ok])) if ok.any() else 0.0


@pytest.mark.parametrize("technique", ws.TECHNIQUES)
def test_samples_stay_within_the_techniques_bound_at_the_ends_of_u(technique):
    for cfg in CONFIGS:
        t, p, w = ws.sample_distance(technique, u=EDGE_U, weights=True, **repeat_config(cfg, len(EDGE_U)))
        assert np.all(np.isfinite(w)) and np.all(w >= 0), (cfg.label, w)
        f_over_p = transport(cfg, t.astype(np.float64)) * w
        bound = interior_sup(technique, cfg)
        assert np.all(f_over_p <= bound * (1.0 + 1e-2)), f"{technique} on {cfg.label}: f/p {f_over_p} against the bound {bound:.4g} (u = {EDGE_U})"
        q = ws.pdf_distance(technique, t=t, **repeat_config(cfg, len(t)))
        both = (p > 0) | (q > 0)
        np.testing.assert_allclose(q[both], p[both], rtol=1e-5, err_msg=f"{technique} on {cfg.label}: pdf(t) against the sampled pdf")


@pytest.mark.parametrize("technique", ws.TECHNIQUES)
def test_weight_times_pdf_is_g_at_the_sampled_point(technique):
    u = np.concatenate([EDGE_U, np.linspace(0.01, 0.99, 59, dtype=np.float32)])
    for cfg in CONFIGS:
        t, p, w = ws.sample_distance(technique, u=u, weights=True, **repeat_config(cfg, len(u)))
        g = geometry(cfg, t.astype(np.float64))
        ok = (p > 0) & (g > 1e-3 * g.max())
        assert ok.sum() >= 3, cfg.label
        np.testing.assert_allclose(w[ok].astype(np.float64) * p[ok], g[ok], rtol=1e-4, err_msg=f"{technique} on {cfg.label}")
        assert np.all(w[p == 0] == 0), f"{technique} on {cfg.label}: a weight without a sample"


def test_point_normal_and_equiangular_weights_are_their_closed_forms():
    """N's weight is its mass over D; equi-angular's the cosine times its angle span over D."""
    for cfg in [c for c in CONFIGS if np.dot(c.light_normal, c.light_normal) > 0]:
        lo, hi = lit_interval(cfg)
        delta, dist = closest_point(cfg)
        th = [np.arctan2(lo - delta, dist), np.pi / 2 if np.isinf(hi) else np.arctan2(hi - delta, dist)]
        # N(theta) = a cos(theta) + b sin(theta), a = n . (c - p) / D, b = n . w
        c = cfg.origin + delta * cfg.direction
        a = np.dot(cfg.light_normal, c - cfg.light_position) / dist
        b = np.dot(cfg.light_normal, cfg.direction)
        mass = a * (np.sin(th[1]) - np.sin(th[0])) - b * (np.cos(th[1]) - np.cos(th[0]))
        t, p, w = ws.sample_distance("point_normal", u=EDGE_U, weights=True, **repeat_config(cfg, len(EDGE_U)))
        np.testing.assert_allclose(w[p > 0], mass / dist, rtol=2e-5, err_msg=cfg.label)
        t, p, w = ws.sample_distance("equiangular_clamped", u=EDGE_U, weights=True, **repeat_config(cfg, len(EDGE_U)))
        cosine = geometry(cfg, t.astype(np.float64)) * ((t - delta) ** 2 + dist**2)
        np.testing.assert_allclose(w[p > 0], (cosine * (th[1] - th[0]) / dist)[p > 0], rtol=1e-4, atol=1e-6 * (th[1] - th[0]) / dist, err_msg=cfg.label)
