"""Every distance sampler against independent quadrature: normalisation, distribution, bias, robustness.

Tolerances:

- normalisation: |integral of pdf - 1| <= 1e-5 (quadrature of a float32 pdf, and
  exact sums over the float32 lattice where it is coarse);
- distribution: chi-square p-value >= 1e-4 with a fixed seed;
- bias: |mean - reference| <= 6 standard errors plus a float32 floor of
  (ulp(t) / lit length)^2 + 1e-6 relative (see ``float32_bias_bound``), which
  matters only where the estimate is nearly free of noise;
- consistency: pdf(t) at the sampled t matches the sampled pdf within 2e-3
  relative at the 99.9th percentile.
"""

import numpy as np
import pytest

import warpmedia.sampling as ws
from configs import EDGE_KINDS, config_battery
from reference import integrand, is_lit
from robust_configs import random_robustness_configs
from samplerstats import WHOLE_SEGMENT, chi_square_pvalue, estimate, float32_bias_bound, pdf_integral, reference

TECHNIQUES = ws.TECHNIQUES
BATTERY = config_battery(seed=2021, per_kind=3)
LIT = [c for c in BATTERY if is_lit(c)]
UNLIT = [c for c in BATTERY if not is_lit(c)]


def test_battery_covers_every_edge_case():
    kinds = {c.label for c in BATTERY}
    assert kinds == set(EDGE_KINDS)
    assert UNLIT, "the battery needs configurations where nothing is lit"
    assert any(np.isinf(c.tmax) for c in LIT)


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_pdf_integrates_to_one(technique):
    for cfg in LIT:
        total = pdf_integral(technique, cfg)
        assert abs(total - 1.0) <= 1e-5, f"{technique} on {cfg.label}: integral of pdf = {total!r}"


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_no_sample_only_where_nothing_is_lit(technique):
    for cfg in UNLIT:
        w, t, p = estimate(technique, cfg, 2000, seed=1)
        # the integrand is zero everywhere, so whatever the sampler returns must weigh 0
        assert np.all(w == 0.0), f"{technique} on {cfg.label}"
    if technique not in WHOLE_SEGMENT:
        for cfg in UNLIT:
            _, _, p = estimate(technique, cfg, 1000, seed=2)
            assert np.all(p == 0.0), f"{technique} should answer pdf 0 on unlit {cfg.label}"


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_samples_follow_the_pdf(technique):
    checked = 0
    for cfg in LIT[::2]:
        pvalue, dof = chi_square_pvalue(technique, cfg, 100_000, seed=7)
        assert pvalue >= 1e-4, f"{technique} on {cfg.label}: chi-square p = {pvalue:.2e} ({dof} bins)"
        checked += dof > 4
    assert checked >= 5


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_unbiased_against_quadrature(technique):
    for i, cfg in enumerate(BATTERY):
        ref = reference(cfg)
        n = 200_000
        w, t, p = estimate(technique, cfg, n, seed=100 + i)
        if np.count_nonzero(w) < 200 and ref > 0:
            n = 2_000_000  # the lit part is small for this technique: look harder
            w, t, p = estimate(technique, cfg, n, seed=100 + i)
        mean = w.mean()
        se = w.std(ddof=1) / np.sqrt(n)
        tol = 6.0 * se + float32_bias_bound(cfg) * ref
        assert abs(mean - ref) <= tol, (
            f"{technique} on {cfg.label}: mean {mean:.9g}, reference {ref:.9g}, "
            f"{abs(mean - ref) / max(se, 1e-300):.1f} standard errors"
        )
        # a sample that the technique declines (pdf 0) must sit where the integrand vanishes
        declined = p == 0
        if ref > 0 and declined.any():
            f = integrand(cfg, t[declined].astype(np.float64))
            assert np.count_nonzero(f) <= 1e-5 * n, f"{technique} declined lit samples on {cfg.label}"


@pytest.fixture(scope="module")
def robustness_set():
    return random_robustness_configs(1_000_000, seed=99)


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_robust_over_a_million_configurations(technique, robustness_set):
    arrays, u = robustness_set
    t, p = ws.sample_distance(technique, u=u, **arrays)
    tmin = arrays["tmin"].astype(np.float32)
    tmax = arrays["tmax"].astype(np.float32)
    assert np.all(np.isfinite(t)), f"{technique}: non-finite t"
    assert np.all(np.isfinite(p)), f"{technique}: non-finite pdf"
    assert np.all(p >= 0)
    assert np.all((t >= tmin) & (t <= tmax)), f"{technique}: t outside [tmin, tmax]"
    assert np.mean(p > 0) > 0.3, "most random configurations are lit"

    q = ws.pdf_distance(technique, t=t, **arrays)
    ok = p > 0
    rel = np.abs(q[ok].astype(np.float64) - p[ok]) / p[ok]
    assert np.quantile(rel, 0.999) <= 2e-3, f"{technique}: pdf(t) vs sampled pdf, 99.9th percentile {np.quantile(rel, 0.999):.2e}"
