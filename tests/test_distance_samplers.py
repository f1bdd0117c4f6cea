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

Each statistical test has two tiers (``tiers.py``): the default run checks every
technique on one configuration of each edge kind, with fewer samples; the slow
tier (``-m slow``) on the whole battery, with the full sample counts.
"""

import numpy as np
import pytest

import warpmedia.sampling as ws
from configs import EDGE_KINDS, config_battery
from reference import integrand, is_lit
from robust_configs import random_robustness_configs
from samplerstats import WHOLE_SEGMENT, chi_square_pvalue, estimate, float32_bias_bound, pdf_integral, reference
from tiers import quick_and_full

TECHNIQUES = ws.TECHNIQUES
BATTERY = config_battery(seed=2021, per_kind=3)
LIT = [c for c in BATTERY if is_lit(c)]
UNLIT = [c for c in BATTERY if not is_lit(c)]
# the battery holds 3 configurations of each edge kind in a row: the quick tier takes the first of each
ONE_PER_KIND = BATTERY[::3]


def test_battery_covers_every_edge_case():
    kinds = {c.label for c in BATTERY}
    assert kinds == set(EDGE_KINDS)
    assert UNLIT, "the battery needs configurations where nothing is lit"
    assert any(np.isinf(c.tmax) for c in LIT)


@pytest.mark.parametrize("configs", quick_and_full([c for c in ONE_PER_KIND if is_lit(c)], LIT))
@pytest.mark.parametrize("technique", TECHNIQUES)
def test_pdf_integrates_to_one(technique, configs, device):
    for cfg in configs:
        total = pdf_integral(technique, cfg, device)
        assert abs(total - 1.0) <= 1e-5, f"{technique} on {cfg.label}: integral of pdf = {total!r}"


@pytest.mark.parametrize("technique", TECHNIQUES)
def test_no_sample_only_where_nothing_is_lit(technique, device):
    for cfg in UNLIT:
        w, t, p = estimate(technique, cfg, 2000, seed=1, device=device)
        # the integrand is zero everywhere, so whatever the sampler returns must weigh 0
        assert np.all(w == 0.0), f"{technique} on {cfg.label}"
    if technique not in WHOLE_SEGMENT:
        for cfg in UNLIT:
            _, _, p = estimate(technique, cfg, 1000, seed=2, device=device)
            assert np.all(p == 0.0), f"{technique} should answer pdf 0 on unlit {cfg.label}"


# (configurations, samples per configuration, how many of them must have enough bins to test)
CHI_SQUARE = quick_and_full(([c for c in ONE_PER_KIND if is_lit(c)], 50_000, 4), (LIT[::2], 100_000, 5))


@pytest.mark.parametrize("settings", CHI_SQUARE)
@pytest.mark.parametrize("technique", TECHNIQUES)
def test_samples_follow_the_pdf(technique, settings, device):
    configs, n, enough = settings
    checked = 0
    for cfg in configs:
        pvalue, dof = chi_square_pvalue(technique, cfg, n, seed=7, device=device)
        assert pvalue >= 1e-4, f"{technique} on {cfg.label}: chi-square p = {pvalue:.2e} ({dof} bins)"
        checked += dof > 4
    assert checked >= enough


@pytest.mark.parametrize("settings", quick_and_full((ONE_PER_KIND, 50_000), (BATTERY, 200_000)))
@pytest.mark.parametrize("technique", TECHNIQUES)
def test_unbiased_against_quadrature(technique, settings, device):
    configs, n_base = settings
    for i, cfg in enumerate(configs):
        ref = reference(cfg)
        n = n_base
        w, t, p = estimate(technique, cfg, n, seed=100 + i, device=device)
        if np.count_nonzero(w) < 200 and ref > 0:
            n = 10 * n_base  # the lit part is small for this technique: look harder
            w, t, p = estimate(technique, cfg, n, seed=100 + i, device=device)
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
            # where the integrand is 1e-12 of its largest among the samples or less (the far end of a thick
            # segment, which u = 1 - 2^-24 reaches), the density underflows float32 with it: not a lit sample
            f = integrand(cfg, t[declined].astype(np.float64))
            largest = integrand(cfg, t[~declined].astype(np.float64)).max() if (~declined).any() else 0.0
            assert np.count_nonzero(f > 1e-12 * largest) <= 1e-5 * n, f"{technique} declined lit samples on {cfg.label}"


ROBUSTNESS_SETS = {}


def robustness_set(n):
    """n random configurations (seed 99), drawn once per size and shared by every technique."""
    if n not in ROBUSTNESS_SETS:
        ROBUSTNESS_SETS[n] = random_robustness_configs(n, seed=99)
    return ROBUSTNESS_SETS[n]


@pytest.mark.parametrize("n", quick_and_full(200_000, 1_000_000))  # a million in the slow tier
@pytest.mark.parametrize("technique", TECHNIQUES)
def test_robust_over_random_configurations(technique, n, device):
    arrays, u = robustness_set(n)
    t, p, w = ws.sample_distance(technique, u=u, device=device, weights=True, **arrays)
    tmin = arrays["tmin"].astype(np.float32)
    tmax = arrays["tmax"].astype(np.float32)
    assert np.all(np.isfinite(t)), f"{technique}: non-finite t"
    assert np.all(np.isfinite(p)), f"{technique}: non-finite pdf"
    assert np.all(np.isfinite(w)) and np.all(w >= 0), f"{technique}: a non-finite or negative weight"
    assert np.all((w > 0) <= (p > 0)), f"{technique}: a weight where there is no sample"
    assert np.all(p >= 0)
    assert np.all((t >= tmin) & (t <= tmax)), f"{technique}: t outside [tmin, tmax]"
    assert np.mean(p > 0) > 0.3, "most random configurations are lit"

    q = ws.pdf_distance(technique, t=t, device=device, **arrays)
    ok = p > 0
    rel = np.abs(q[ok].astype(np.float64) - p[ok]) / p[ok]
    assert np.quantile(rel, 0.999) <= 2e-3, f"{technique}: pdf(t) vs sampled pdf, 99.9th percentile {np.quantile(rel, 0.999):.2e}"
