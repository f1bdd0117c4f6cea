"""The render's guard against absurd samples: outliers counted (never altered), a clamp only when asked for.

A camera sample is an outlier when its luminance exceeds OUTLIER_FACTOR times its
pixel's mean before it (render_kernel.py). Checked on a stage where they are
certain (a tiny sphere light of enormous radiance that a pixel's camera rays hit
about once in a thousand samples) and on one where there are none; the clamp
against its definition (no sample keeps more than the clamp's luminance); and the
camera-segment estimates at the ends of u for rays that enter a lamp's lit side
(the slow tier: one kernel of the single-scattering step per technique), which
were 1e9 to 1e12 times the mean estimate before the techniques' weights.
"""

import warnings

import numpy as np
import pytest
import warp as wp

import warpmedia as wm
from render_scenes import quad_mesh
from warpmedia.constants import luminance
from warpmedia.kernels.render_kernel import OUTLIER_FACTOR

W, H = 4, 3


def rare_bright_scene():
    """A grey wall, and in front of it a speck of light that a pixel's camera rays hit about once in 400 samples.

    A pixel is 2 / 4 degrees wide: 8.7 cm at the speck, 10 m away, whose disc of radius 2.5 mm covers 1/400
    of it. The speck lights the wall too, so that the pixels' means before a hit are positive.
    """
    cam = wm.Camera.look_at([0, 0, 0], [0, 0, -1], fov_x_deg=2.0, resolution=(W, H))
    speck = wm.SphereLight([0.0, 0.0, -10.0], 0.0025, radiance=[1e9, 1e9, 1e9])
    wall = quad_mesh([0, 0, -20], [20, 0, 0], [0, 20, 0], albedo=(0.5, 0.5, 0.5))
    return wm.Scene(camera=cam, meshes=[wall], lights=[speck])


def test_rare_bright_samples_are_counted_as_outliers_and_left_in_the_image():
    r = wm.Renderer(rare_bright_scene(), seed=3, threads=2)
    image = r.render(spp=2048)
    assert r.outlier_samples >= 1
    # they are counted, not removed: the pixels the speck sits in keep its light
    assert luminance(image).max() > OUTLIER_FACTOR * 1e-3 * np.min(luminance(image)) > 0
    r.close()


def test_a_smooth_render_has_no_outliers():
    cam = wm.Camera.look_at([0, 0, 0], [0, 0, -1], fov_x_deg=40.0, resolution=(8, 6))
    lamp = wm.rect_light([0.3, 1.0, -3.0], 0.6, 0.4, [0.0, -1.0, 0.2], radiance=[4.0, 4.0, 4.0])
    floor = quad_mesh([0, -1, -3], [4, 0, 0], [0, 0, -4], albedo=(0.5, 0.5, 0.5))
    r = wm.Renderer(wm.Scene(camera=cam, meshes=[floor], lights=[lamp], media=[wm.Medium(0.1, 0.2, 0.3)], global_medium=0), seed=1, threads=2)
    r.render(spp=256)
    assert r.outlier_samples == 0
    r.close()


def test_the_clamp_caps_every_sample_and_only_when_asked():
    scene = rare_bright_scene()
    clamped = wm.Renderer(scene, seed=3, threads=2, clamp=2.0)
    image = clamped.render(spp=512)
    # a pixel's mean of samples that each keep at most luminance 2 is at most 2
    assert luminance(image).max() <= 2.0 * (1 + 1e-5)
    free = wm.Renderer(scene, seed=3, threads=2)
    assert luminance(free.render(spp=512)).max() > 2.0, "without the clamp the speck's samples keep their value"
    with pytest.raises(ValueError, match="clamp"):
        wm.Renderer(scene, clamp=0.0)
    clamped.close()
    free.close()


def test_the_command_line_records_the_outlier_count_and_the_clamp(tmp_path):
    from pxr import Gf, Usd, UsdGeom, UsdLux

    from warpmedia.cli.main import main
    from warpmedia.io import read_exr

    stage = Usd.Stage.CreateNew(str(tmp_path / "speck.usda"))
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.CreateFocalLengthAttr(50.0)
    light = UsdLux.SphereLight.Define(stage, "/Speck")
    light.CreateRadiusAttr(0.001)
    light.CreateIntensityAttr(1e9)
    light.AddTranslateOp().Set(Gf.Vec3d(0, 0, -10))
    stage.Save()
    out = tmp_path / "o.exr"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["render", str(tmp_path / "speck.usda"), "-o", str(out), "--spp", "128", "--resolution", "4x3", "--quiet", "--clamp", "3"]) == 0
    _, header = read_exr(out)
    assert header["warpmedia:clamp"] == 3.0 and "warpmedia:outlier_samples" in header


# --- camera-segment estimates at the ends of u (slow: a kernel per technique) ------------------------

EDGE_U = [0.0, 2.0**-24, 1e-7, 1.0 - 1e-7, 1.0 - 2.0**-24]


def entering_scene():
    """A camera on the unlit side of a tilted rect lamp in fog: its rays enter the lit side through the lamp's plane."""
    normal = np.array([0.0, -np.cos(np.radians(60.0)), -np.sin(np.radians(60.0))])
    lamp = wm.rect_light([0.3, 1.2, -2.0], 0.6, 0.4, normal, radiance=[10.0, 7.0, 4.0])
    cam = wm.Camera.look_at([0, 0.5, 2.0], [0, 0.8, -2], fov_x_deg=60, resolution=(96, 64))
    return wm.Scene(camera=cam, lights=[lamp], media=[wm.Medium([0.05, 0.1, 0.2], 0.3, 0.5)], global_medium=0), lamp


def segment_estimate_kernel(technique):
    from warpmedia.device.structs import SceneData
    from warpmedia.kernels import integrator, medium
    from warpmedia.kernels.render_kernel import distance_choice
    from warpmedia.renderer.techniques import resolve_technique

    segment_distance, segment_pdf, tracks_distance, samples_distant_product = distance_choice(*resolve_technique(technique))

    @wp.kernel(enable_backward=False, module="unique")
    def estimate(scene: SceneData, o: wp.array(dtype=wp.vec3), d: wp.array(dtype=wp.vec3), u: wp.array(dtype=wp.vec4), out: wp.array(dtype=wp.vec3)):
        i = wp.tid()
        walk = medium.walk_begin(o[i], d[i], 0.0, 1.0e30, scene.camera_medium, 0)
        seg, walk = medium.walk_next_segment(scene, walk)
        rng = wp.rand_init(7, i)
        out[i] = integrator.single_scatter(scene, o[i], d[i], seg, u[i], wp.vec2(-1.0, -1.0), 0, rng, segment_distance, segment_pdf, tracks_distance, samples_distant_product)

    return estimate


@pytest.mark.slow
@pytest.mark.parametrize("technique", ["fitted_product_adaptive", "fitted_product", "point_normal", "product", "taylor_tr_normal", "bezier_phase_taylor_tr_normal", "tabulated_product", "mis:point_normal"])
def test_camera_segment_estimates_at_the_ends_of_u_stay_among_the_others(technique):
    """At each edge value of the distance's number, the largest estimate over 20000 rays is at most 4x the largest with random numbers."""
    scene, lamp = entering_scene()
    r = wm.Renderer(scene, technique=technique, threads=1)
    rng = np.random.default_rng(1)
    n = 20000
    target = lamp.center + rng.normal(size=(n, 3)) * 0.8
    o = np.tile(scene.camera.to_world[3, :3], (n, 1))
    d = target - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    kernel = segment_estimate_kernel(technique)

    def largest(u_dist):
        u = rng.random((n, 4)).astype(np.float32)
        if u_dist is not None:
            u[:, 3] = np.float32(u_dist)
        out = wp.zeros(n, dtype=wp.vec3)
        wp.launch(kernel, n, inputs=[r.scene.data, wp.array(o, dtype=wp.vec3), wp.array(d, dtype=wp.vec3), wp.array(u, dtype=wp.vec4), out])
        values = luminance(out.numpy())
        assert np.all(np.isfinite(values))
        return values.max()

    random_max = largest(None)
    assert random_max > 0
    for u_dist in EDGE_U:
        assert largest(u_dist) <= 4.0 * random_max, f"{technique}: u = {u_dist!r}"
    r.close()
