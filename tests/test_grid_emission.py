"""Emitting grids: the host's emission (blackbody colours, fields on the density's voxels) and the renderer's.

References: pxr's own blackbody table (UsdLux.BlackbodyTemperatureAsRgb), SciPy's trilinear
map_coordinates, the closed form of a constant emitting slab seen through itself, and a furnace
(an absorbing grid emitting sigma_a x 1 inside walls of radiance 1 has radiance 1 everywhere).
"""

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

import warpmedia as wm
from render_reference import pixel_rays
from render_scenes import icosphere
from render_stats import assert_within, seeds_mean_and_error
from warpmedia.io.vdb import DenseGrid
from warpmedia.scene import GridMedium
from warpmedia.scene.grid import BLACKBODY_SCALE, blackbody_rgb, emission_radiance, on_lattice


def box_grid(lo, hi, shape, values, **medium):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = np.eye(4)
    m[[0, 1, 2], [0, 1, 2]] = (hi - lo) / (np.array(shape) - 1)
    m[3, :3] = lo
    return DenseGrid(values.astype(np.float32), (0, 0, 0), m)


def test_blackbody_colours_match_pxr_and_have_luminance_1():
    from pxr import UsdLux

    kelvin = np.array([1000.0, 1500.0, 2500.0, 4000.0, 6500.0, 9000.0])
    ours = blackbody_rgb(kelvin)
    lum = ours @ np.array([0.2126, 0.7152, 0.0722])
    np.testing.assert_allclose(lum, 1.0, rtol=1e-9)
    for k, c in zip(kelvin, ours):
        ref = np.array(UsdLux.BlackbodyTemperatureAsRgb(float(k)))
        ref = ref / (ref @ np.array([0.2126, 0.7152, 0.0722]))
        np.testing.assert_allclose(c, ref, rtol=0.03, atol=0.01, err_msg=f"{k} K")
    assert np.all(blackbody_rgb(0.0) == 0.0)
    assert ours[0, 0] > ours[0, 2] and ours[-1, 2] > ours[-1, 0]  # red when cool, blue when hot


def test_fields_on_the_density_voxels_exact_or_trilinear():
    rng = np.random.default_rng(3)
    density = DenseGrid(rng.random((6, 5, 4)), (2, 0, 1), np.diag([0.1, 0.1, 0.1, 1.0]))
    # the same voxels, another active box: a copy of the overlap, 0 elsewhere
    field = DenseGrid(rng.random((4, 6, 3)), (4, -1, 2), np.diag([0.1, 0.1, 0.1, 1.0]))
    out = on_lattice(field, density)
    expected = np.zeros((6, 5, 4), np.float32)
    for i in range(6):
        for j in range(5):
            for k in range(4):
                p = np.array([i, j, k]) + density.index_origin - field.index_origin
                if np.all(p >= 0) and np.all(p < field.values.shape):
                    expected[i, j, k] = field.values[tuple(p)]
    np.testing.assert_array_equal(out, expected)
    # other voxels: trilinear, as SciPy interpolates
    coarse = DenseGrid(rng.random((5, 5, 5)), (0, 0, 0), np.diag([0.17, 0.13, 0.15, 1.0]))
    out = on_lattice(coarse, density)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in density.values.shape], indexing="ij"), -1).reshape(-1, 3) + density.index_origin
    world = idx * 0.1
    q = world / np.array([0.17, 0.13, 0.15])
    inside = np.all((q >= 0) & (q <= 4), axis=1)
    ref = np.where(inside, map_coordinates(coarse.values.astype(np.float64), q.T, order=1, mode="nearest"), 0.0)
    np.testing.assert_allclose(out.reshape(-1)[inside], ref[inside], rtol=1e-5, atol=1e-6)


def test_emission_radiance_is_field_times_colour_plus_blackbody():
    rng = np.random.default_rng(4)
    m = np.diag([0.1, 0.1, 0.1, 1.0])
    density = DenseGrid(np.ones((4, 4, 4)), (0, 0, 0), m)
    heat = DenseGrid(rng.random((4, 4, 4)), (0, 0, 0), m)
    temperature = DenseGrid(1000.0 + 2000.0 * rng.random((4, 4, 4)), (0, 0, 0), m)
    g = GridMedium(0.5, 1.0, density=density, emission=heat, emission_color=(2.0, 1.0, 0.5), temperature=temperature, name="fire")
    out = emission_radiance(g)
    t = temperature.values.astype(np.float64)
    expected = heat.values[..., None] * np.array([2.0, 1.0, 0.5]) + (BLACKBODY_SCALE * t**4)[..., None] * blackbody_rgb(t)
    np.testing.assert_allclose(out, expected, rtol=2e-3)
    assert emission_radiance(GridMedium(0.5, 1.0, density=density, name="smoke")) is None


EYE, TARGET, FOV, W, H = np.zeros(3), np.array([0.0, 0.0, -2.4]), 40.0, 8, 6
SLAB_LO, SLAB_HI = np.array([-0.6, -0.45, -3.0]), np.array([0.6, 0.45, -1.8])


def emitting_slab(sigma_a, sigma_s, le):
    """A constant grid of density 1 emitting ``le`` per unit length (an emission field of 1 times the colour)."""
    ones = np.ones((4, 4, 4))
    density = box_grid(SLAB_LO, SLAB_HI, ones.shape, ones)
    emission = box_grid(SLAB_LO, SLAB_HI, ones.shape, ones)
    return GridMedium(sigma_a, sigma_s, density=density, emission=emission, emission_color=le, name="glow")


@pytest.mark.parametrize("absorbing_haze", [False, True])
def test_an_emitting_slab_matches_its_closed_form(absorbing_haze):
    """Le / sigma_t (1 - exp(-sigma_t l)) over each pixel's chords, l the chord: no light, no scattering.

    In an absorbing global haze (sigma_h), which fills the slab's box too: exp(-sigma_h t_in) times
    Le / (sigma_t + sigma_h) (1 - exp(-(sigma_t + sigma_h) l)), t_in where the chord begins.
    """
    sigma_a, le = np.array([0.6, 1.2, 2.4]), np.array([3.0, 2.0, 1.0])
    haze = np.array([0.3, 0.2, 0.5]) if absorbing_haze else np.zeros(3)
    g = emitting_slab(sigma_a, 0.0, le)
    cam = wm.Camera.look_at(EYE, TARGET, fov_x_deg=FOV, resolution=(W, H))
    media = [g] + ([wm.Medium(haze, 0.0, 0.0, "haze")] if absorbing_haze else [])
    scene = wm.Scene(camera=cam, meshes=[g.boundary(0)], media=media, global_medium=1 if absorbing_haze else None)
    dirs, pw = pixel_rays(EYE, TARGET, FOV, W, H, n=12)
    d = dirs.reshape(-1, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (SLAB_LO - EYE) / d, (SLAB_HI - EYE) / d
    t_in = np.maximum(np.nanmax(np.minimum(ta, tb), axis=1), 0.0)
    chord = np.maximum(np.nanmin(np.maximum(ta, tb), axis=1) - t_in, 0.0)
    sigma = sigma_a + haze
    per_ray = np.exp(-np.outer(t_in, haze)) * le / sigma * (1.0 - np.exp(-np.outer(chord, sigma)))
    ref = np.einsum("hwsc,s->hwc", per_ray.reshape(H, W, -1, 3), pw)
    assert ref.min() > 0.02 and ref[..., 2].max() < ref[..., 0].max()  # every pixel sees the slab
    mean, se = seeds_mean_and_error(scene, range(16), 32)
    assert_within(mean, ref, se, sigmas=4.0, rel=0.01, absolute=1e-6, what="emitting slab")


def furnace(sigma_s, max_depth, seeds, spp, haze=None):
    """Walls of radiance 1 around a lumpy grid that absorbs sigma_a rho and emits sigma_a rho: radiance 1 everywhere.

    ``haze``: a global medium that only scatters, which fills the grid's box too (radiance 1 still).
    """
    walls = icosphere(1.0, 2, inward=True, albedo=(0, 0, 0), emission=(1.0, 1.0, 1.0), name="walls")
    rng = np.random.default_rng(12)
    values = 0.3 + 3.0 * rng.random((9, 9, 9))
    sigma_a = np.array([0.8, 1.5, 3.0])
    density = box_grid([-0.5] * 3, [0.5] * 3, values.shape, values)
    grid = GridMedium(sigma_a, sigma_s, 0.3, density=density, emission=density, emission_color=sigma_a, name="grid")
    cam = wm.Camera.look_at([0.0, 0.0, 0.8], [0.0, 0.0, -1.0], fov_x_deg=70, resolution=(6, 4))
    media = [grid] + ([haze] if haze is not None else [])
    scene = wm.Scene(camera=cam, meshes=[walls, grid.boundary(0)], media=media, global_medium=1 if haze is not None else None)
    return seeds_mean_and_error(scene, seeds, spp, max_depth=max_depth)


def test_emission_furnace_of_an_absorbing_grid():
    mean, se = furnace(0.0, 1, range(16), 32)
    assert_within(mean, np.ones_like(mean), se, sigmas=4.0, rel=0.0, absolute=1e-6, what="absorbing furnace")


@pytest.mark.slow
def test_emission_furnace_of_a_scattering_grid_at_depth_64():
    """sigma_s adds in-scattering of the same radiance 1: paths of every length keep it 1 (path rays' emission included)."""
    mean, se = furnace(np.array([1.0, 0.5, 2.0]), 64, range(16), 64)
    assert_within(mean, np.ones_like(mean), se, sigmas=4.0, rel=0.0, absolute=1e-6, what="scattering furnace")
    single, _ = furnace(np.array([1.0, 0.5, 2.0]), 1, range(2), 32)
    assert single.mean() < 0.95  # single scattering misses the paths that scatter twice


@pytest.mark.slow
def test_emission_furnace_of_a_scattering_grid_in_a_scattering_haze_of_another_phase_at_depth_64():
    """The haze's collisions in the box and out, by its own phase (g -0.5 against the grid's 0.3): still radiance 1.

    Per pixel the estimates are heavy-tailed (paths through the grid's box carry ratio-tracking weights): over
    64 other seeds the pixels' means spread from 0.92 to 1.07 with the image's mean at 1.000-1.005, so a pixel
    gets 6 standard errors, as the depth-256 furnace of test_grid_render does, and the image's mean 4.
    """
    haze = wm.Medium(0.0, [0.8, 1.2, 0.5], -0.5, "haze")
    mean, se = furnace(np.array([1.0, 0.5, 2.0]), 64, range(16), 64, haze=haze)
    assert_within(mean, np.ones_like(mean), se, sigmas=6.0, rel=0.0, absolute=1e-6, what="scattering furnace in a haze")
    image_se = np.sqrt(np.sum(se**2, axis=(0, 1))) / (se.shape[0] * se.shape[1])
    assert_within(mean.mean(axis=(0, 1)), np.ones(3), image_se, sigmas=4.0, rel=0.0, absolute=1e-6, what="scattering furnace in a haze, whole image")
