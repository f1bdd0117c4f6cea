"""The backward pass's long checks (the slow tier): other techniques, paths of three vertices, grids by delta tracking.

Each technique's backward kernel is a compile of its own. Paths past the first
vertex are checked in an infinite medium lit by a sphere lamp: there the forward
renderer's image moves smoothly with the coefficients (no flight leaves the
medium, the lamp's cone sampling has no 1/r^2 singularity), so finite differences
with the same random numbers stay precise. Tolerances in standard errors.
"""

import os

import numpy as np
import pytest

import warpmedia as wm
from gradient_checks import check_directional, gradient_samples
from test_gradients import LAMP_SIZES, H, W, emission_check, emitting_grid_scene, grid_check, grid_scene, open_medium_scene, quadrature_derivatives

pytestmark = pytest.mark.slow

FOG = os.path.join(os.path.dirname(__file__), "..", "examples", "fog.usda")


@pytest.mark.parametrize("size", LAMP_SIZES)
@pytest.mark.parametrize("technique", ["product", "transmittance", "mis:point_normal", "equiangular"])
def test_every_technique_gives_the_quadrature_derivative(technique, size, device):
    """Sampling is held, whatever the technique: each one's gradient is the same derivative."""
    w = np.random.default_rng(17).random((H, W, 3))
    ref = quadrature_derivatives(w, size=size)
    grads = gradient_samples(lambda: open_medium_scene(size), list(ref), w, range(16), 64, technique=technique, device=device)
    for path, expected in ref.items():
        g = np.array([np.atleast_1d(x[path]) for x in grads])
        mean, se = g.mean(axis=0), g.std(axis=0, ddof=1) / np.sqrt(len(g))
        assert np.all(np.abs(mean - np.atleast_1d(expected)) <= 5.0 * se + 1e-4 * np.abs(expected)), f"{technique} {path}: {mean} vs {expected} (se {se})"


def test_the_anisotropy_gradient_is_stratified_at_its_sign_change(device):
    """g's gradient on examples/fog.usda: at equal spp, at most 0.17x free flight's variance over 48 seeds.

    d log HG / dg changes sign along a camera ray. One distance for the whole segment gave 0.36x here;
    one on each side of that point (the default technique) gives 0.08x. The bound is their geometric mean.
    """
    path = "/World/Materials/FogMedium/Medium.inputs:anisotropy"
    w = np.random.default_rng(5).random((12, 16, 3))
    variances = {}
    for technique in ("fitted_product_adaptive", "transmittance"):
        grads = gradient_samples(lambda: wm.load_usd(FOG), [path], w, range(48), 16, technique=technique, resolution=(16, 12), device=device)
        g = np.array([float(x[path]) for x in grads])
        variances[technique] = g.var(ddof=1)
    ratio = variances["fitted_product_adaptive"] / variances["transmittance"]
    assert ratio <= 0.17, f"g's gradient variance {ratio:.3f}x free flight's"


def infinite_fog():
    cam = wm.Camera.look_at([0, 0, 0], [0, 0, -1], fov_x_deg=40, resolution=(8, 6))
    return wm.Scene(
        camera=cam, lights=[wm.SphereLight([1.2, 0.6, -2.5], 0.4, [4, 4, 4], name="lamp")], media=[wm.Medium([0.2, 0.25, 0.3], [0.6, 0.5, 0.4], 0.4, name="fog")], global_medium=0
    )


@pytest.mark.parametrize("max_depth", [2, 3])
def test_paths_of_several_vertices_match_finite_differences(max_depth, device):
    w = np.random.default_rng(1).random((6, 8, 3))
    directions = {"fog.inputs:scattering": np.array([1.0, 0.5, 0.2]), "fog.inputs:absorption": np.array([0.3, 1.0, 0.6]), "fog.inputs:anisotropy": np.array(1.0)}
    check_directional(infinite_fog, directions, w, range(16), 256, 4096, 0.03, max_depth=max_depth, device=device)


def test_grid_by_delta_tracking_matches_finite_differences(device):
    """Free-flight distances in a grid: delta tracking, with its collision floor in a trainable grid."""
    w, directions = grid_check()
    check_directional(grid_scene, directions, w, range(12), 64, 512, 0.02, technique="transmittance", device=device)


def test_grid_paths_of_three_vertices_match_finite_differences(device):
    rng = np.random.default_rng(7)
    w = rng.random((8, 10, 3))
    directions = {"smoke.inputs:scattering": np.array([1.0, 0.5, 0.2]), "smoke.inputs:absorption": np.array([0.3, 1.0, 0.6])}
    check_directional(grid_scene, directions, w, range(12), 128, 1024, 0.05, max_depth=3, min_snr=3.0, device=device)


def test_emitting_grid_paths_of_three_vertices_match_finite_differences(device):
    """Path rays gather the grid's emission by delta tracking: its fields' gradients and the density's through it."""
    w, directions = emission_check(seed=8)
    check_directional(emitting_grid_scene, directions, w, range(16), 64, 256, 0.02, max_depth=3, device=device)
