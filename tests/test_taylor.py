"""The Taylor polynomials of T and rho: coefficients against an independent expansion, positivity on their windows."""

import numpy as np
import pytest
import warp as wp

from warpmedia.sampling import taylor

ORDER = 6


@wp.kernel
def coefficients_kernel(
    k: wp.array(dtype=wp.float64),
    g: wp.array(dtype=wp.float64),
    tr: wp.array2d(dtype=wp.float64),
    phase: wp.array2d(dtype=wp.float64),
    window: wp.array2d(dtype=wp.float64),
):
    i = wp.tid()
    ct = taylor.taylor_transmittance_coeffs(k[i])
    cp = taylor.taylor_phase_coeffs(g[i])
    for j in range(7):
        tr[i, j] = ct[j]
        phase[i, j] = cp[j]
    window[i, 0] = taylor.cutoff_transmittance(k[i])
    window[i, 1] = taylor.cutoff_phase(wp.abs(g[i]))


def warp_coefficients(k, g, device):
    n = len(k)
    tr = wp.zeros((n, 7), dtype=wp.float64, device=device)
    ph = wp.zeros((n, 7), dtype=wp.float64, device=device)
    win = wp.zeros((n, 2), dtype=wp.float64, device=device)
    inputs = [wp.array(k, dtype=wp.float64, device=device), wp.array(g, dtype=wp.float64, device=device), tr, ph, win]
    wp.launch(coefficients_kernel, dim=n, inputs=inputs, device=device)
    return tr.numpy(), ph.numpy(), win.numpy()


def cauchy_taylor(f, order, radius=0.5, points=256):
    """Taylor coefficients at 0 of an analytic f by the Cauchy integral on a circle (trapezoid rule)."""
    z = radius * np.exp(2j * np.pi * np.arange(points) / points)
    values = f(z)
    return np.array([np.mean(values / z**j).real for j in range(order + 1)])


@pytest.mark.parametrize("k", [0.0, 0.05, 0.7, 2.0, 5.0, 12.0])
def test_transmittance_coefficients_match_the_expansion(k, device):
    expected = cauchy_taylor(lambda z: np.exp(-k * (np.tan(z) + 1 / np.cos(z) - 1)), ORDER)
    got = warp_coefficients(np.array([k]), np.array([0.0]), device)[0][0]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12 * max(1.0, k**ORDER))


@pytest.mark.parametrize("g", [-0.95, -0.5, 0.0, 0.3, 0.9, 0.99])
def test_phase_coefficients_match_the_expansion(g, device):
    beta = 2 * g / (1 + g * g)
    # the nearest singularity is at |theta| ~ pi/2: a circle of radius 0.5 is inside the disc of convergence
    expected = cauchy_taylor(lambda z: (1 + beta * np.sin(z)) ** -1.5, ORDER)
    got = warp_coefficients(np.array([0.0]), np.array([g]), device)[1][0]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)


def test_polynomials_are_positive_on_their_windows(device):
    """P . N must be a density wherever the technique uses it: P > 0 on the whole window."""
    ks = np.concatenate([[0.0], np.geomspace(1e-4, 1e4, 4000)])
    gs = np.concatenate([np.linspace(-0.9999, 0.9999, 4001)])
    n = max(len(ks), len(gs))
    k = np.resize(ks, n)
    g = np.resize(gs, n)
    tr, ph, win = warp_coefficients(k, g, device)
    theta = np.linspace(-np.pi / 2, np.pi / 2, 2001)
    powers = theta[None, :] ** np.arange(7)[:, None]
    for i in range(n):
        hi = min(win[i, 0], np.pi / 2)
        inside = theta <= hi
        p = tr[i] @ powers[:, inside]
        assert p.min() > 0, f"T polynomial not positive for k = {k[i]}"
        # rho: window [-pi/2, theta_c(g)] for g >= 0, mirrored for g < 0
        hi = min(win[i, 1], np.pi / 2)
        inside = theta <= hi if g[i] >= 0 else theta >= -hi
        p = ph[i] @ powers[:, inside]
        assert p.min() > 0, f"rho polynomial not positive for g = {g[i]}"


def test_cutoffs_are_the_papers_fits(device):
    _, _, win = warp_coefficients(np.array([0.0, 1.0, 10.0]), np.array([0.0, 0.5, 0.9]), device)
    np.testing.assert_allclose(win[:, 0], np.exp(0.210824 - 0.15974 * np.array([0.0, 1.0, 10.0])), rtol=1e-12)
    g = np.array([0.0, 0.5, 0.9])
    fit = 18.8217 - 93.8831 * g + 184.173 * g**2 - 160.212 * g**3 + 51.7683 * g**4
    np.testing.assert_allclose(win[:, 1], fit, rtol=1e-12)
