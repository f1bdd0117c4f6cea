"""The variance orderings that the paper reports, on configurations that favour each technique.

Relative variances Var[f/p] / E[f/p]^2 are computed exactly, by quadrature of
f^2 / p against the independent integrand (the sampling tests establish that
each technique draws from its pdf). The configuration is the slides' kind: a
ray through a homogeneous medium past a tilted one-sided light point.
"""

import numpy as np
import pytest

import warpmedia.sampling as ws
from reference import Config
from samplerstats import relative_variance_exact


def lamp_config(g, tilt_deg, sigma_t=0.7, tmax=10.0):
    """A camera ray along +z; a light point 1.5 to the side at z = 3, facing the ray, tilted along it."""
    tilt = np.radians(tilt_deg)
    normal = np.array([0.0, -np.cos(tilt), np.sin(tilt)])
    return Config(np.zeros(3), np.array([0.0, 0.0, 1.0]), 0.0, tmax, np.array([0.0, 1.5, 3.0]), normal, sigma_t, g).as_float32()


# the light's cosine runs from 0 to 1 and back down along the segment
ISOTROPIC = lamp_config(0.0, -60.0)
FORWARD = lamp_config(0.9, 60.0)
FORWARD_OPEN = lamp_config(0.9, 60.0, tmax=np.inf)


CASES = {"isotropic": ISOTROPIC, "forward": FORWARD, "forward_open": FORWARD_OPEN}


@pytest.fixture(scope="module")
def variance(device):
    """variance(case, technique): the exact relative variance, computed once, when a test first asks."""
    cache = {}

    def of(case, technique):
        if (case, technique) not in cache:
            cache[case, technique] = relative_variance_exact(technique, CASES[case], device)
        return cache[case, technique]

    return of


def test_point_normal_beats_equiangular_when_the_cosine_varies(variance):
    assert variance("isotropic", "point_normal") < 0.5 * variance("isotropic", "equiangular")


def test_taylor_transmittance_beats_point_normal(variance):
    assert variance("isotropic", "taylor_tr_normal") < 0.5 * variance("isotropic", "point_normal")


def test_taylor_phase_beats_point_normal_forward_scattering(variance):
    for case in ("forward", "forward_open"):
        assert variance(case, "taylor_phase_normal") < 0.5 * variance(case, "point_normal"), case


def test_bezier_transmittance_warp_of_taylor_phase_is_at_most_0_7_equiangular(variance):
    for case in ("forward", "forward_open"):
        assert variance(case, "bezier_tr_taylor_phase_normal") <= 0.7 * variance(case, "equiangular"), case


@pytest.mark.slow  # the oracle's pdf costs 64 integrand evaluations, and its quadrature has 64 kinks
def test_the_oracle_is_lowest(variance):
    for case in CASES:
        # among the paper's techniques: fitted_product goes beyond the paper, and may beat a 64-bin table
        others = {t: variance(case, t) for t in ws.PAPER_TECHNIQUES if t != "tabulated_product"}
        best = min(others, key=others.get)
        oracle = variance(case, "tabulated_product")
        assert oracle < others[best], f"{case}: {best} has {others[best]:.3g}"
        assert np.isfinite(oracle) and oracle >= 0
