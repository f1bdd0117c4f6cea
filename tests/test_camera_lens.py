"""The camera: the thin lens against the circle of confusion of a point, a moving camera against its streak, the auto camera.

A point's image through a thin lens of radius R focused at distance F is a
uniform disk of radius R |z - F| / z in the plane in focus, which the film
sees at the scale f / F: its second moment about its centre is rho^2 / 2 (in
pixels^2), added to the second moment of the focused image (the point's own
disk and the pixel's box). A camera translating by D across the view during the
shutter smears a point at depth z into a segment of length D f / z on the film,
of variance L^2 / 12 along the motion. Statistics: 8 seeds, tolerances in
standard errors of the seeds' figures.
"""

import math
import warnings

import numpy as np
import pytest
import warp as wp

import warpmedia as wm
from render_scenes import quad_mesh
from warpmedia.device.structs import SceneData
from warpmedia.device.upload import DeviceScene
from warpmedia.kernels.camera import camera_frame

W = H = 96
FOV = 30.0
POINT_DEPTH = 4.0
POINT_RADIUS = 0.1
SEEDS = tuple(range(1, 9))


def point_scene(lens_radius=0.0, focus_distance=1.0, motion=None):
    """A bright sphere on the optical axis at POINT_DEPTH, nothing else: its image is its disk convolved with the camera's spread."""
    cam = wm.Camera.look_at([0.0, 0.0, 0.0], [0.0, 0.0, -1.0], fov_x_deg=FOV, resolution=(W, H))
    cam.lens_radius, cam.focus_distance, cam.motion = lens_radius, focus_distance, motion
    light = wm.SphereLight([0.0, 0.0, -POINT_DEPTH], POINT_RADIUS, [100.0, 100.0, 100.0])
    return wm.Scene(camera=cam, lights=[light]), cam


def moments(img):
    """(flux, second moment about the centroid in x, in y), in pixels, of an image's first channel."""
    v = img[..., 0].astype(np.float64)
    ys, xs = np.mgrid[0:H, 0:W] + 0.5
    flux = v.sum()
    cx, cy = (v * xs).sum() / flux, (v * ys).sum() / flux
    return flux, (v * (xs - cx) ** 2).sum() / flux, (v * (ys - cy) ** 2).sum() / flux


def pixels_per_film_unit(cam):
    return W / cam.horizontal_aperture


def seed_figures(scene, spp, figure):
    values = np.array([figure(wm.render(scene, spp=spp, seed=s, threads=2)) for s in SEEDS])
    return values.mean(), values.std(ddof=1) / math.sqrt(len(values))


@pytest.mark.parametrize("focus", [2.0, 8.0], ids=["focused-nearer", "focused-farther"])
def test_thin_lens_blurs_a_point_into_its_circle_of_confusion(focus):
    lens = 0.2
    focused, cam = point_scene(lens, POINT_DEPTH)
    blurred, _ = point_scene(lens, focus)
    _, fx, fy = moments(wm.render(focused, spp=256, seed=0, threads=2))
    expected = lens * abs(POINT_DEPTH - focus) / POINT_DEPTH * cam.focal_length / focus * pixels_per_film_unit(cam)
    assert expected > 4.0  # a disk of several pixels (the point's own disk and the pixel box: the focused moments)

    def radius(img):
        _, mx, my = moments(img)
        return math.sqrt(2.0 * ((mx + my) - (fx + fy)))

    mean, se = seed_figures(blurred, 64, radius)
    assert abs(mean - expected) <= 6 * se + 0.005 * expected, f"circle of confusion {mean:.4f} px, closed form {expected:.4f} px (se {se:.2g})"


def test_defocus_keeps_the_flux():
    """The lens moves light on the film and loses none: the image's sum is the pinhole's."""
    pinhole, _ = point_scene()
    blurred, _ = point_scene(0.2, 2.0)
    p_mean, p_se = seed_figures(pinhole, 64, lambda img: moments(img)[0])
    b_mean, b_se = seed_figures(blurred, 64, lambda img: moments(img)[0])
    assert abs(b_mean - p_mean) <= 6 * math.hypot(p_se, b_se) + 1e-4 * p_mean


def test_a_lens_focused_on_a_plane_sees_it_as_the_pinhole_does():
    """Every lens point's ray through a film point meets the plane in focus where the pinhole ray does: same image."""
    cam = wm.Camera.look_at([0.0, 0.0, 0.0], [0.0, 0.0, -1.0], fov_x_deg=FOV, resolution=(32, 24))
    left = quad_mesh([-0.3, 0.0, -2.0], [0.3, 0.0, 0.0], [0.0, 1.0, 0.0], emission=[1.0, 0.5, 0.25])
    right = quad_mesh([0.3, 0.0, -2.0], [0.3, 0.0, 0.0], [0.0, 1.0, 0.0], emission=[0.25, 0.5, 1.0])
    pinhole = wm.render(wm.Scene(camera=cam, meshes=[left, right]), spp=8, seed=5)
    cam.lens_radius, cam.focus_distance = 0.3, 2.0
    lensed = wm.render(wm.Scene(camera=cam, meshes=[left, right]), spp=8, seed=5)
    differ = ~np.isclose(lensed, pinhole, rtol=1e-5, atol=1e-6).all(axis=-1)
    assert pinhole.max() > 0.9 and differ.sum() <= 2, f"{differ.sum()} pixels differ"  # a sample on an edge may round across it


def test_a_camera_moving_during_the_shutter_smears_a_point_into_its_streak():
    shift = 0.4
    still, cam = point_scene()
    motion = np.stack([cam.to_world, cam.to_world])
    motion[1, 3, 0] += shift  # shutter close: moved along the camera's +X
    moving, _ = point_scene(motion=motion)
    _, sx, sy = moments(wm.render(still, spp=256, seed=0, threads=2))
    length = shift * cam.focal_length / POINT_DEPTH * pixels_per_film_unit(cam)
    mean, se = seed_figures(moving, 64, lambda img: math.sqrt(12.0 * (moments(img)[1] - sx)))
    assert abs(mean - length) <= 6 * se + 0.005 * length, f"streak {mean:.4f} px, closed form {length:.4f} px (se {se:.2g})"
    _, _, my = moments(wm.render(moving, spp=256, seed=0, threads=2))
    assert abs(my - sy) <= 0.05 * sy  # nothing across the motion


@wp.kernel(enable_backward=False)
def frame_kernel(scene: SceneData, times: wp.array(dtype=float), out: wp.array(dtype=wp.vec3)):
    k = wp.tid()
    f = camera_frame(scene.camera, times[k])
    out[4 * k + 0] = f.origin
    out[4 * k + 1] = f.right
    out[4 * k + 2] = f.up
    out[4 * k + 3] = f.back


def test_moving_camera_frames_follow_usd_between_its_keys(tmp_path):
    """A camera that turns 90 degrees and travels over the shutter: the kernel's frame at any time is USD's transform."""
    path = tmp_path / "turning.usda"
    path.write_text(
        """#usda 1.0
(
    startTimeCode = 1
    endTimeCode = 3
)
def Camera "Cam"
{
    float shutter:open = -0.5
    float shutter:close = 0.5
    double3 xformOp:translate.timeSamples = { 1: (0, 0, 0), 3: (4, 2, 0) }
    float xformOp:rotateY.timeSamples = { 1: 0, 3: 180 }
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateY"]
}
def SphereLight "Lamp"
{
    float inputs:radius = 0.1
}
"""
    )
    scene = wm.load_usd(path, time=2.0)
    assert scene.camera.motion is not None and len(scene.camera.motion) >= 33
    times = np.array([0.0, 0.13, 0.5, 0.77, 1.0])
    ds = DeviceScene(scene, resolution=(4, 4))
    out = wp.zeros(4 * len(times), dtype=wp.vec3)
    wp.launch(frame_kernel, dim=len(times), inputs=[ds.data, wp.array(times, dtype=float), out])
    got = out.numpy().reshape(len(times), 4, 3)
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    for t, frame in zip(times, got):
        m = np.array(UsdGeom.XformCache(Usd.TimeCode(1.5 + t)).GetLocalToWorldTransform(stage.GetPrimAtPath("/Cam")), dtype=np.float64).reshape(4, 4)
        np.testing.assert_allclose(frame, np.array([m[3, :3], m[0, :3], m[1, :3], m[2, :3]]), atol=2e-5, err_msg=f"shutter fraction {t}")


def load_with_warnings(path, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = wm.load_usd(path, **kwargs)
    return scene, [str(w.message) for w in caught]


CAMERA_STAGE = """#usda 1.0
(
    metersPerUnit = 1
    startTimeCode = 1
    endTimeCode = 2
)
def Camera "Cam"
{{
    float focalLength = 35
    {lens}
    double3 xformOp:translate = (0, 0, 5)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
def Cube "Box"
{{
    double3 xformOp:translate.timeSamples = {{ 1: (0, 0, 0), 2: (1, 0, 0) }}
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
def SphereLight "Lamp"
{{
    float inputs:radius = 0.1
}}
{settings}
"""


@pytest.mark.parametrize(
    "lens, radius, focus, warned",
    [
        ("float fStop = 2\n    float focusDistance = 4", 0.1 * 35 / 4, 4.0, False),  # focalLength in tenths of a scene unit
        ("float fStop = 0\n    float focusDistance = 4", 0.0, 1.0, False),  # USD's "no depth of field"
        ("float fStop = 2", 0.0, 1.0, True),  # focusDistance's fallback 0: nothing would be in focus
    ],
    ids=["lens", "fstop-0", "no-focus-distance"],
)
def test_loader_reads_the_lens_in_usd_units(tmp_path, lens, radius, focus, warned):
    path = tmp_path / "lens.usda"
    path.write_text(CAMERA_STAGE.format(lens=lens, settings=""))
    scene, warns = load_with_warnings(path)
    assert scene.camera.lens_radius == pytest.approx(radius) and scene.camera.focus_distance == pytest.approx(focus)
    assert any("focusDistance" in w and "pinhole" in w for w in warns) == warned


def test_render_settings_turn_depth_of_field_and_motion_blur_off(tmp_path):
    path = tmp_path / "off.usda"
    lens = "float fStop = 2\n    float focusDistance = 4\n    float shutter:close = 0.5"
    settings = 'def RenderSettings "Settings"\n{\n    uniform bool disableDepthOfField = 1\n    uniform bool disableMotionBlur = 1\n}'
    path.write_text(CAMERA_STAGE.format(lens=lens, settings=settings))
    scene, warns = load_with_warnings(path, time=1)
    assert scene.camera.lens_radius == 0.0 and scene.camera.motion is None
    assert not any("shutter" in w for w in warns)  # motion blur is off: nothing to warn about


def test_motion_that_is_not_blurred_is_named_with_a_count(tmp_path):
    """The camera stands still and the cube moves while the shutter is open: the cube is drawn at the frame's time, warned."""
    path = tmp_path / "moving_box.usda"
    path.write_text(CAMERA_STAGE.format(lens="float shutter:close = 0.5", settings=""))
    scene, warns = load_with_warnings(path, time=1)
    assert scene.camera.motion is None  # the camera itself does not move
    assert any("/Box" in w and "moving during the shutter interval, not blurred" in w and "time code 1" in w for w in warns), warns


@pytest.mark.parametrize("up_axis", ["Y", "Z"])
def test_a_stage_without_a_camera_is_framed_whole(tmp_path, up_axis):
    """No camera: a note, and a camera from usdview's direction that sees every corner of the bounds, with a margin."""
    path = tmp_path / "no_camera.usda"
    path.write_text(
        f"""#usda 1.0
(
    upAxis = "{up_axis}"
)
def Cube "Box"
{{
    double size = 2
    double3 xformOp:translate = (3, -1, 2)
    double3 xformOp:scale = (1, 0.5, 2)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:scale"]
}}
def SphereLight "Lamp"
{{
    float inputs:radius = 0.1
}}
"""
    )
    scene, warns = load_with_warnings(path)
    assert any("no camera" in w and "--camera auto" in w for w in warns)
    cam = scene.camera
    m = cam.to_world
    up = np.array([0.0, 0.0, 1.0]) if up_axis == "Z" else np.array([0.0, 1.0, 0.0])
    assert np.allclose(m[1, :3], up) and np.allclose(m[2, :3], [0.0, -1.0, 0.0] if up_axis == "Z" else [0.0, 0.0, 1.0])
    corners = np.array([[x, y, z] for x in (2, 4) for y in (-1.5, -0.5) for z in (0, 4)], dtype=np.float64)
    rel = corners - m[3, :3]
    depth = -(rel @ m[2, :3])
    film_x = (rel @ m[0, :3]) / depth * cam.focal_length / (cam.horizontal_aperture / 2)
    film_y = (rel @ m[1, :3]) / depth * cam.focal_length / (cam.vertical_aperture / 2)
    extent = np.maximum(np.abs(film_x), np.abs(film_y))
    assert np.all(depth > 0) and extent.max() == pytest.approx(1 / 1.1)  # inside the frame, the nearest corner at the margin
    assert cam.horizontal_aperture / cam.vertical_aperture == pytest.approx(cam.resolution[0] / cam.resolution[1])
    assert 2 * math.degrees(math.atan(cam.vertical_aperture / 2 / cam.focal_length)) == pytest.approx(60.0)
    _, named = load_with_warnings(path, camera="auto")
    assert not any("no camera" in w for w in named)


def test_deforming_points_and_instancers_are_counted_unblurred():
    from pxr import Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateInMemory()
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.AddTranslateOp().Set((0, 0, 5))
    cam.GetShutterCloseAttr().Set(0.5)
    mesh = UsdGeom.Mesh.Define(stage, "/Flag")
    mesh.GetFaceVertexCountsAttr().Set([3])
    mesh.GetFaceVertexIndicesAttr().Set([0, 1, 2])
    mesh.GetPointsAttr().Set(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0), (0, 1, 0)]), 1)
    mesh.GetPointsAttr().Set(Vt.Vec3fArray([(0, 0, 0), (2, 0, 0), (0, 1, 0)]), 2)
    instancer = UsdGeom.PointInstancer.Define(stage, "/Swarm")
    instancer.GetPrototypesRel().SetTargets([UsdGeom.Sphere.Define(stage, "/Swarm/Ball").GetPath()])
    instancer.GetProtoIndicesAttr().Set([0])
    instancer.GetPositionsAttr().Set(Vt.Vec3fArray([(0, 0, 0)]), 1)
    instancer.GetPositionsAttr().Set(Vt.Vec3fArray([(1, 0, 0)]), 2)
    _, warns = load_with_warnings(stage, time=1)
    assert any(w.startswith(f"{stage.GetRootLayer().identifier}: 2 prims: deforming during the shutter interval") and "/Flag" in w for w in warns), warns
