"""Time codes, dome lights, stages without light, the near plane in fog, and messages as authored."""

import numpy as np
import pytest
from pxr import Gf, Sdf, UsdGeom, UsdLux, UsdShade, UsdVol
from usd_stages import bind, lit_stage, load, quad_mesh

from warpmedia.usd import SceneError, SceneWarning, load_usd


def animated_stage(start=None):
    stage = lit_stage()
    m = quad_mesh(stage, "/World/Mover")
    points = m.GetPointsAttr()
    base = np.array(points.Get())
    points.Clear()  # only time samples: no default value
    for t in (0.0, 10.0, 20.0):
        points.Set([Gf.Vec3f(*(p + (t, 0, 0))) for p in base], t)
    if start is not None:
        stage.SetStartTimeCode(start)
    return stage, base


def test_time_samples_are_read_at_the_start_time_code_or_the_time_asked_for():
    stage, base = animated_stage(start=10.0)
    scene, _ = load(stage)
    assert scene.time == 10.0
    np.testing.assert_allclose(scene.meshes[0].vertices.min(axis=0), base.min(axis=0) + (10, 0, 0))
    scene, _ = load(stage, time=15.0)  # linear interpolation between the samples at 10 and 20
    assert scene.time == 15.0
    np.testing.assert_allclose(scene.meshes[0].vertices.min(axis=0), base.min(axis=0) + (15, 0, 0))


def test_without_a_start_time_the_first_sample_is_used_and_a_static_stage_reads_the_default():
    stage, base = animated_stage()
    scene, _ = load(stage)
    assert scene.time == 0.0
    np.testing.assert_allclose(scene.meshes[0].vertices.min(axis=0), base.min(axis=0))
    static = lit_stage()
    quad_mesh(static, "/World/Still")
    assert load(static)[0].time is None


def test_a_repeated_warning_is_given_once_with_its_count():
    stage = lit_stage()
    for k in range(7):
        UsdGeom.BasisCurves.Define(stage, f"/World/Hair{k}")
    with pytest.warns(SceneWarning) as record:
        load_usd(stage)
    hair = [str(w.message) for w in record if "BasisCurves" in str(w.message)]
    assert hair == [f"{stage.GetRootLayer().identifier}: 7 prims: BasisCurves geometry is not supported: skipped (e.g. /World/Hair0)"]


def test_a_stage_without_light_warns_and_one_lit_only_by_a_dome_says_so():
    stage = lit_stage(light=False)
    quad_mesh(stage, "/World/Card")
    _, warns = load(stage)
    assert any("no lights" in w and "black" in w for w in warns)
    dome = UsdLux.DomeLight.Define(stage, "/Env")
    dome.CreateIntensityAttr(2.0)
    dome.CreateExposureAttr(1.0)
    dome.CreateColorAttr(Gf.Vec3f(1.0, 0.5, 0.25))
    dome.CreateTextureFileAttr(Sdf.AssetPath("sky.exr"))
    dome.CreateTextureFormatAttr(UsdLux.Tokens.latlong)
    dome.AddRotateXOp().Set(-90.0)
    scene, warns = load(stage)
    (record,) = scene.dome_lights
    np.testing.assert_allclose(record.radiance, [4.0, 2.0, 1.0])
    assert record.texture_file is None and record.texture_format == "latlong"
    np.testing.assert_allclose(record.to_world[1, :3], [0, 0, -1], atol=1e-6)  # +Y turned to -Z
    assert any("/Env" in w and "sky.exr not found" in w for w in warns)  # the dome is uniform, and rendered
    assert not any("not rendered" in w for w in warns)
    assert not any("no lights" in w for w in warns)
    assert scene.lights == []


def fog_stage(clipping=None, global_fog=True):
    stage = lit_stage()
    if clipping is not None:
        UsdGeom.Camera(stage.GetPrimAtPath("/Cam")).CreateClippingRangeAttr(Gf.Vec2f(*clipping))
    mat = UsdShade.Material.Define(stage, "/Fog/Medium")
    shader = UsdShade.Shader.Define(stage, "/Fog/Medium/Vdf")
    shader.CreateIdAttr("ND_anisotropic_vdf")
    shader.CreateInput("absorption", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.05, 0.05, 0.05))
    shader.CreateInput("scattering", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.2, 0.2, 0.2))
    mat.CreateVolumeOutput().ConnectToSource(shader.ConnectableAPI(), "volume")
    if global_fog:
        bind(UsdVol.Volume.Define(stage, "/Fog/Volume"), mat)
    else:  # a fog box far from the camera
        box = UsdGeom.Cube.Define(stage, "/Fog/Box")
        box.AddTranslateOp().Set(Gf.Vec3d(0, 0, -100))
        bind(box, mat)
    return stage, shader


def test_a_camera_in_fog_without_a_clipping_range_starts_the_fog_at_the_lens_and_warns():
    scene, warns = load(fog_stage()[0])
    assert scene.camera.near == 0.0
    near = [w for w in warns if "near plane" in w]
    assert len(near) == 1 and "/Cam" in near[0]


def test_an_authored_near_plane_is_honoured_and_a_camera_outside_the_fog_keeps_the_fallback():
    scene, warns = load(fog_stage(clipping=(0.5, 1000.0))[0])
    assert scene.camera.near == pytest.approx(0.5) and not any("near plane" in w for w in warns)
    scene, warns = load(fog_stage(global_fog=False)[0])
    assert scene.camera.near == 1.0 and not any("near plane" in w for w in warns)


def test_inside_a_bounded_medium_the_camera_is_found_by_its_winding_number():
    stage, _ = fog_stage(global_fog=False)
    UsdGeom.Xformable(stage.GetPrimAtPath("/Fog/Box")).GetOrderedXformOps()[0].Set(Gf.Vec3d(0, 0, 50))
    scene, warns = load(stage)
    assert scene.camera.near == 0.0 and any("near plane" in w for w in warns)


def test_bad_coefficients_are_reported_as_authored():
    stage, shader = fog_stage()
    shader.GetInput("absorption").Set(Gf.Vec3f(-0.05, 0.1, 0.0))
    with pytest.raises(SceneError) as e:
        load(stage)
    assert "absorption (-0.05, 0.1, 0)" in str(e.value) and "scattering (0.2, 0.2, 0.2)" in str(e.value)
