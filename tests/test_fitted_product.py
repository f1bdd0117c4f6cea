"""fitted_product beyond the generic sampler tests: its inverse CDF, and its variance against the paper's best.

The generic tests (test_distance_samplers.py) cover normalisation, chi-square,
bias, robustness and consistency for every technique, fitted_product included.

Tolerances:

- inverse CDF: the quadrature of the pdf from the lit range's start to t(u)
  equals u within 1e-5 (float32 t, quadrature to 1e-7);
- the sampled pdf: equal to the pdf function's at the sampled t within 1e-6
  relative (both are the density to 1e-12 before float32 rounding; the
  generic test allows 2e-3, for techniques with iterative inversions);
- variance: the issue's figures, exactly as stated (relative variances by
  quadrature of (f - I p)^2 / p, deterministic).
"""

import numpy as np
import pytest

import warpmedia.sampling as ws
from configs import repeat_config
from fitted_battery import PAPER_PRACTICAL, fitted_battery
from reference import lit_interval
from samplerstats import integrate_t, kinks_of, pdf_of, relative_variance_exact

BATTERY = fitted_battery()


def test_the_battery_spans_the_issue_ranges():
    sigma_t_d = np.array([c.sigma_t * np.linalg.norm(np.cross(c.light_position - c.origin, c.direction)) for c in BATTERY])
    g = np.array([c.g for c in BATTERY])
    facing = np.array([np.dot(c.light_normal, c.origin - c.light_position) for c in BATTERY])
    assert len(BATTERY) >= 40
    assert sigma_t_d.min() < 0.003 and sigma_t_d.max() > 5.0
    assert g.min() < -0.8 and g.max() > 0.8
    assert (facing > 0).any() and (facing < 0).any(), "lights facing the ray's origin and facing away"
    assert any(np.isinf(c.tmax) for c in BATTERY)


@pytest.mark.parametrize("index", [0, 2, 3, 9, 28, 47])
def test_sampled_t_is_the_inverse_cdf(index):
    cfg = BATTERY[index]
    lo, _ = lit_interval(cfg)
    u = np.array([0.03, 0.2, 0.5, 0.77, 0.96])
    t, p = ws.sample_distance("fitted_product", u=u, **repeat_config(cfg, len(u)))
    assert np.all(p > 0)
    pdf = pdf_of("fitted_product", cfg)
    kinks = kinks_of("fitted_product", cfg)
    cdf = np.array([integrate_t(cfg, pdf, lo, float(ti), kinks) for ti in t.astype(np.float64)])
    np.testing.assert_allclose(cdf, u, atol=1e-5, err_msg=cfg.label)


def test_sampled_pdf_is_the_pdf_function_at_the_sampled_t():
    # the sampler evaluates its density from the draw's own values (fitted_density_at's short path),
    # the pdf function from t alone
    for cfg in BATTERY:
        n = 4000
        u = np.random.default_rng(11).random(n)
        t, p = ws.sample_distance("fitted_product", u=u, **repeat_config(cfg, n))
        q = ws.pdf_distance("fitted_product", t=t, **repeat_config(cfg, n))
        assert np.all((p > 0) == (q > 0)), cfg.label
        ok = p > 0
        rel = np.abs(q[ok].astype(np.float64) - p[ok]) / p[ok]
        assert rel.max() <= 1e-6, (cfg.label, rel.max())


@pytest.fixture(scope="module")
def variance_ratios():
    ratios = []
    for cfg in BATTERY:
        fitted = relative_variance_exact("fitted_product", cfg)
        best = min(relative_variance_exact(t, cfg) for t in PAPER_PRACTICAL)
        ratios.append(fitted / best)
    return np.array(ratios)


def test_median_variance_is_at_most_half_the_best_paper_technique(variance_ratios):
    assert np.median(variance_ratios) <= 0.5, np.round(np.sort(variance_ratios), 3)


def test_90th_percentile_variance_is_at_most_the_best_paper_technique(variance_ratios):
    assert np.percentile(variance_ratios, 90) <= 1.0, np.round(np.sort(variance_ratios), 3)


def test_fitted_product_wins_every_thick_configuration(variance_ratios):
    # sigma_t D >= 1: where the paper's Taylor windows leave the tail to plain N
    thick = np.array([c.sigma_t * np.linalg.norm(np.cross(c.light_position - c.origin, c.direction)) >= 1.0 for c in BATTERY])
    assert thick.sum() >= 8
    assert np.all(variance_ratios[thick] < 1.0), np.round(variance_ratios[thick], 3)
    assert np.median(variance_ratios[thick]) <= 0.05, np.round(variance_ratios[thick], 3)
