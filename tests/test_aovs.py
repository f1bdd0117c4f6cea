"""AOVs on a test stage: a plane of known albedo and shading normal at a known depth, in vacuum and in fog.

In vacuum every sample of a pixel inside the plane sees the same albedo,
normal, depth and alpha: the AOVs are exact there (float32 rounding), and 0
(depth 1e10) outside it. In a homogeneous fog of albedo a = sigma_s / sigma_t,
a sample reaching the plane at distance t sees a (1 - e^(-sigma_t t)) +
e^(-sigma_t t) rho: the pixel's mean is checked against a Gauss rule over the
pixel's area, within 6 standard errors of 4 seeds.
"""

import numpy as np
import pytest

import warpmedia as wm
from render_reference import pixel_rays
from render_scenes import quad_mesh
from render_stats import assert_within

EYE, TARGET, FOV, W, H = np.zeros(3), np.array([0.0, 0.0, -1.0]), 40.0, 24, 16
DEPTH = 3.0
ALBEDO = np.array([0.2, 0.5, 0.7])
NORMAL = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])  # the shading normal, toward the camera's side
HALF = 0.6  # the plane spans |x|, |y| <= HALF at z = -DEPTH: the middle of the image
SIGMA_A, SIGMA_S = np.array([0.05, 0.1, 0.2]), np.array([0.15, 0.1, 0.05])


def plane_stage(fog=False):
    quad = quad_mesh([0.0, 0.0, -DEPTH], [HALF, 0.0, 0.0], [0.0, HALF, 0.0], albedo=ALBEDO)
    quad.normals, quad.normal_indices = np.tile(NORMAL, (4, 1)), quad.triangles.copy()
    cam = wm.Camera.look_at(EYE, TARGET, fov_x_deg=FOV, resolution=(W, H))
    light = wm.PointLight([0.0, 2.0, 0.0], [1.0, 1.0, 1.0])
    media = [wm.Medium(SIGMA_A, SIGMA_S)] if fog else []
    return wm.Scene(camera=cam, meshes=[quad], lights=[light], media=media, global_medium=0 if fog else None)


def pixel_coverage():
    """Per pixel: 1 inside the plane's image, 0 outside, NaN on its edge (from the pixel's corners)."""
    dirs, _ = pixel_rays(EYE, TARGET, FOV, W, H, n=8)
    hit = np.all(np.abs(dirs[..., :2] / -dirs[..., 2:3] * DEPTH) <= HALF, axis=-1)
    inside, outside = hit.all(axis=-1), (~hit).all(axis=-1)
    return np.where(inside, 1.0, np.where(outside, 0.0, np.nan))


def render_aovs(scene, seed=0, spp=16, sampler="sobol", aovs=("albedo", "normal", "depth", "alpha")):
    renderer = wm.Renderer(scene, seed=seed, threads=2, sampler=sampler, aovs=aovs)
    try:
        renderer.render(spp=spp)
        return renderer.image, renderer.aov_images
    finally:
        renderer.close()


@pytest.mark.parametrize("sampler", ["sobol", "independent"])
def test_aovs_are_exact_on_a_plane_in_vacuum(sampler):
    _, aov = render_aovs(plane_stage(), sampler=sampler)
    cover = pixel_coverage()
    inside, outside = cover == 1.0, cover == 0.0
    assert inside.sum() > 20 and outside.sum() > 100
    np.testing.assert_allclose(aov["albedo"][inside], np.broadcast_to(ALBEDO, (inside.sum(), 3)), rtol=1e-6)
    np.testing.assert_allclose(aov["normal"][inside], np.broadcast_to(NORMAL, (inside.sum(), 3)), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(aov["depth"][inside], DEPTH, rtol=1e-6)
    assert np.all(aov["alpha"][inside] == 1.0)
    assert np.all(aov["albedo"][outside] == 0.0) and np.all(aov["normal"][outside] == 0.0) and np.all(aov["alpha"][outside] == 0.0)
    assert np.all(aov["depth"][outside] == 1e10)  # Cycles' depth where nothing is hit
    edge = np.isnan(cover)
    assert np.all((aov["alpha"][edge] > 0.0) & (aov["alpha"][edge] < 1.0))  # partly covered: a mean over the samples
    np.testing.assert_allclose(aov["depth"][edge], DEPTH, rtol=1e-6)  # the mean over the samples that hit


def test_albedo_and_alpha_through_fog_match_the_closed_form():
    scene = plane_stage(fog=True)
    runs = [render_aovs(scene, seed=s, spp=32, aovs=("albedo", "alpha", "normal"))[1] for s in range(4)]
    albedo = np.array([r["albedo"] for r in runs], dtype=np.float64)
    dirs, weights = pixel_rays(EYE, TARGET, FOV, W, H, n=6)
    cos = -dirs[..., 2]
    t = DEPTH / cos
    hits = np.all(np.abs(dirs[..., :2] / cos[..., None] * DEPTH) <= HALF, axis=-1)
    sigma_t = SIGMA_A + SIGMA_S
    tr = np.exp(-sigma_t * t[..., None])
    per_ray = np.where(hits[..., None], SIGMA_S / sigma_t * (1.0 - tr) + tr * ALBEDO, SIGMA_S / sigma_t)
    expected = np.einsum("hwkc,k->hwc", per_ray, weights)
    cover = pixel_coverage()
    smooth = ~np.isnan(cover)  # the edge pixels' mean depends on the samples' coverage: left to the vacuum test
    se = albedo.std(axis=0, ddof=1) / 2.0
    assert_within(albedo.mean(axis=0)[smooth], expected[smooth], se[smooth], rel=1e-4, what="albedo through fog")
    for r in runs:
        assert np.all(r["alpha"] == 1.0)  # the fog fills the scene: nothing is seen through to the background
        normal_weight = np.linalg.norm(r["normal"], axis=-1)
        assert np.all(normal_weight[cover == 0.0] == 0.0) and np.all((normal_weight[cover == 1.0] > 0.0) & (normal_weight[cover == 1.0] < 1.0))


def test_the_beauty_is_the_same_with_and_without_aovs():
    scene = plane_stage(fog=True)
    with_aovs, _ = render_aovs(scene, spp=8)
    without, _ = render_aovs(scene, spp=8, aovs=())
    assert np.array_equal(with_aovs.view(np.uint32), without.view(np.uint32))


def test_unknown_aov_names_the_valid_ones():
    with pytest.raises(ValueError, match="valid AOVs: albedo, normal, depth, alpha"):
        wm.Renderer(plane_stage(), aovs="albedo,specular")
