"""load_usd against hand-built stages: every schema, transforms, units, and the errors it must raise."""

import math
import os
import sys

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdShade, UsdVol

import warpmedia as wm
from usd_stages import load
from warpmedia.usd import SceneError

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "scenes"))
import make_gallery as mg  # noqa: E402


def stage_with_camera(mpu=1.0, up="Y", resolution=(64, 48)):
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    UsdGeom.SetStageUpAxis(stage, up)
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.CreateFocalLengthAttr(35.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(24.0)
    settings = UsdRender.Settings.Define(stage, "/Render/Settings")
    settings.CreateResolutionAttr(Gf.Vec2i(*resolution))
    return stage


def xform(prim, translate=(0, 0, 0), rotate=(0, 0, 0), scale=(1, 1, 1)):
    x = UsdGeom.Xformable(prim)
    x.AddTranslateOp().Set(Gf.Vec3d(*translate))
    x.AddRotateXYZOp().Set(Gf.Vec3f(*rotate))
    x.AddScaleOp().Set(Gf.Vec3f(*scale))


# ---------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------


def test_mesh_is_fan_triangulated_and_transformed_with_rotation_and_non_uniform_scale():
    stage = stage_with_camera()
    m = UsdGeom.Mesh.Define(stage, "/Quad")
    m.CreateSubdivisionSchemeAttr("none")  # a flat mesh: no refinement
    m.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0.5, 1.5, 0)])
    m.CreateFaceVertexCountsAttr([5])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 4, 3])
    xform(m.GetPrim(), translate=(1, 2, 3), rotate=(0, 0, 90), scale=(2, 3, 1))
    scene, _ = load(stage)
    mesh = scene.meshes[0]
    assert mesh.triangles.shape == (3, 3)
    # USD applies scale, then rotation, then translation: (1, 0, 0) -> (2, 0, 0) -> (0, 2, 0) -> (1, 4, 3)
    np.testing.assert_allclose(mesh.vertices[1], [1, 4, 3], atol=1e-6)
    np.testing.assert_allclose(mesh.vertices[3], [-2, 2, 3], atol=1e-6)
    # the polygon's area scales by 2 x 3
    assert math.isclose(mesh.triangle_areas().sum(), 6 * 1.25, rel_tol=1e-6)
    np.testing.assert_allclose(mesh.albedo, 0.5)


def test_left_handed_orientation_flips_the_winding():
    stage = stage_with_camera()
    for name, orient in (("/R", "rightHanded"), ("/L", "leftHanded")):
        m = UsdGeom.Mesh.Define(stage, name)
        m.CreateSubdivisionSchemeAttr("none")
        m.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
        m.CreateFaceVertexCountsAttr([3])
        m.CreateFaceVertexIndicesAttr([0, 1, 2])
        m.CreateOrientationAttr(orient)
    scene, _ = load(stage)
    normals = []
    for mesh in scene.meshes:
        v = mesh.vertices[mesh.triangles[0]]
        normals.append(np.cross(v[1] - v[0], v[2] - v[0]))
    assert normals[0][2] > 0 and normals[1][2] < 0


def test_cube_sphere_plane_cylinder_cone_are_tessellated_to_size():
    stage = stage_with_camera()
    UsdGeom.Cube.Define(stage, "/Cube").CreateSizeAttr(3.0)
    UsdGeom.Sphere.Define(stage, "/Sphere").CreateRadiusAttr(0.5)
    UsdGeom.Plane.Define(stage, "/Plane")
    UsdGeom.Cylinder.Define(stage, "/Cylinder").CreateAxisAttr("Y")
    UsdGeom.Cone.Define(stage, "/Cone")
    scene, _ = load(stage)
    by_name = {m.name: m for m in scene.meshes}
    np.testing.assert_allclose(np.ptp(by_name["/Cube"].vertices, axis=0), [3, 3, 3])
    np.testing.assert_allclose(np.linalg.norm(by_name["/Sphere"].vertices, axis=1), 0.5, rtol=1e-9)
    np.testing.assert_allclose(np.ptp(by_name["/Plane"].vertices, axis=0), [2, 2, 0])
    np.testing.assert_allclose(np.ptp(by_name["/Cylinder"].vertices, axis=0), [2, 2, 2], rtol=1e-3)
    cyl = by_name["/Cylinder"].vertices
    assert np.isclose(cyl[:, 1].max(), 1.0) and np.isclose(cyl[:, 1].min(), -1.0)
    for name in ("/Cube", "/Sphere", "/Cylinder", "/Cone"):
        m = by_name[name]
        v = m.vertices[m.triangles]
        volume = np.sum(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2]))) / 6
        assert volume > 0, f"{name} faces outward"


def test_invisible_and_guide_prims_are_skipped():
    stage = stage_with_camera()
    UsdGeom.Cube.Define(stage, "/Seen")
    hidden = UsdGeom.Cube.Define(stage, "/Hidden")
    hidden.CreateVisibilityAttr("invisible")
    guide = UsdGeom.Cube.Define(stage, "/Guide")
    guide.CreatePurposeAttr("guide")
    scene, _ = load(stage)
    assert [m.name for m in scene.meshes] == ["/Seen"]


def test_unsupported_geometry_is_named_in_a_warning():
    stage = stage_with_camera()
    UsdGeom.BasisCurves.Define(stage, "/Hair")
    scene, warns = load(stage)
    assert any("/Hair" in w and "skipped" in w for w in warns)


def test_preview_surface_colours_and_the_default_grey():
    stage = stage_with_camera()
    UsdGeom.Cube.Define(stage, "/Plain")
    lit = UsdGeom.Cube.Define(stage, "/Lit")
    mg.bind(lit, mg.surface_material(stage, "/Mat", (0.2, 0.4, 0.6), emissive=(3.0, 2.0, 1.0)))
    scene, _ = load(stage)
    plain, glowing = scene.meshes
    np.testing.assert_allclose(plain.albedo, 0.5)
    np.testing.assert_allclose(glowing.albedo, [0.2, 0.4, 0.6], rtol=1e-6)
    np.testing.assert_allclose(glowing.emission, [3, 2, 1], rtol=1e-6)
    assert glowing.is_emissive and not plain.is_emissive


# ---------------------------------------------------------------------------
# lights
# ---------------------------------------------------------------------------


def test_rect_light_geometry_emission_and_normalize():
    stage = stage_with_camera()
    light = UsdLux.RectLight.Define(stage, "/Lamp")
    light.CreateWidthAttr(2.0)
    light.CreateHeightAttr(0.5)
    light.CreateIntensityAttr(3.0)
    light.CreateExposureAttr(1.0)
    light.CreateColorAttr(Gf.Vec3f(1.0, 0.5, 0.25))
    xform(light.GetPrim(), translate=(0, 2, 0), rotate=(-90, 0, 0), scale=(2, 1, 1))
    scene, _ = load(stage)
    rect = scene.lights[0]
    np.testing.assert_allclose(rect.center, [0, 2, 0], atol=1e-9)
    np.testing.assert_allclose(rect.normal, [0, -1, 0], atol=1e-6)  # local -Z, turned down
    area = 4 * np.linalg.norm(np.cross(rect.axis_u, rect.axis_v))
    assert math.isclose(area, 2.0 * 2 * 0.5, rel_tol=1e-6)
    np.testing.assert_allclose(rect.radiance, 3.0 * 2.0 * np.array([1.0, 0.5, 0.25]), rtol=1e-6)
    light.CreateNormalizeAttr(True)
    scene, _ = load(stage)
    np.testing.assert_allclose(scene.lights[0].radiance, 6.0 * np.array([1.0, 0.5, 0.25]) / area, rtol=1e-6)


def test_disk_sphere_point_and_distant_lights():
    stage = stage_with_camera()
    disk = UsdLux.DiskLight.Define(stage, "/Disk")
    disk.CreateRadiusAttr(0.25)
    sphere = UsdLux.SphereLight.Define(stage, "/Sphere")
    sphere.CreateRadiusAttr(0.2)
    sphere.CreateIntensityAttr(10.0)
    point = UsdLux.SphereLight.Define(stage, "/Point")
    point.CreateRadiusAttr(0.2)
    point.CreateIntensityAttr(10.0)
    point.CreateTreatAsPointAttr(True)
    sun = UsdLux.DistantLight.Define(stage, "/Sun")
    sun.CreateAngleAttr(1.0)
    sun.CreateNormalizeAttr(True)
    sun.CreateIntensityAttr(2.0)
    scene, _ = load(stage)
    d, s, p, sun_light = scene.lights
    assert isinstance(d, wm.DiskLight) and math.isclose(d.radius, 0.25, rel_tol=1e-6)
    np.testing.assert_allclose(d.normal, [0, 0, -1])
    assert isinstance(s, wm.SphereLight) and math.isclose(s.radius, 0.2, rel_tol=1e-6)
    # the same power: 4 pi I = pi * (4 pi r^2) * L
    assert isinstance(p, wm.PointLight)
    np.testing.assert_allclose(4 * np.pi * p.intensity, np.pi * 4 * np.pi * 0.04 * 10.0, rtol=1e-5)
    assert isinstance(sun_light, wm.DistantLight)
    half = math.radians(0.5)
    np.testing.assert_allclose(sun_light.radiance, 2.0 / (math.pi * math.sin(half) ** 2), rtol=1e-6)
    np.testing.assert_allclose(sun_light.direction, [0, 0, -1])


def test_color_temperature_multiplies_the_colour():
    stage = stage_with_camera()
    light = UsdLux.SphereLight.Define(stage, "/Warm")
    light.CreateEnableColorTemperatureAttr(True)
    light.CreateColorTemperatureAttr(3000.0)
    scene, _ = load(stage)
    np.testing.assert_allclose(scene.lights[0].radiance, np.array(UsdLux.BlackbodyTemperatureAsRgb(3000.0)), rtol=1e-6)


def test_mesh_light_api_emits_from_the_mesh():
    stage = stage_with_camera()
    m = UsdGeom.Mesh.Define(stage, "/Panel")
    m.CreateSubdivisionSchemeAttr("none")  # a flat mesh: no refinement
    m.CreatePointsAttr([(0, 0, 0), (2, 0, 0), (2, 1, 0), (0, 1, 0)])
    m.CreateFaceVertexCountsAttr([4])
    m.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    api = UsdLux.MeshLightAPI.Apply(m.GetPrim())
    light = UsdLux.LightAPI(m.GetPrim())
    light.CreateIntensityAttr(5.0)
    light.CreateNormalizeAttr(True)
    scene, _ = load(stage)
    assert api and scene.meshes[0].is_emissive
    np.testing.assert_allclose(scene.meshes[0].emission, 5.0 / 2.0, rtol=1e-6)


def test_shaping_cone_makes_a_spot():
    stage = stage_with_camera()
    light = UsdLux.SphereLight.Define(stage, "/Spot")
    shaping = UsdLux.ShapingAPI.Apply(light.GetPrim())
    shaping.CreateShapingConeAngleAttr(30.0)
    shaping.CreateShapingConeSoftnessAttr(0.5)
    scene, _ = load(stage)
    spot = scene.lights[0].spot
    assert spot is not None and spot.cone_angle_deg == 30.0 and spot.softness == 0.5
    np.testing.assert_allclose(spot.axis, [0, 0, -1])


def test_zero_area_light_is_an_error_naming_the_prim():
    stage = stage_with_camera()
    UsdLux.RectLight.Define(stage, "/Flat").CreateWidthAttr(0.0)
    with pytest.raises(SceneError, match="/Flat.*zero area"):
        load(stage)


# ---------------------------------------------------------------------------
# cameras and render settings
# ---------------------------------------------------------------------------


def test_camera_from_render_settings_with_resolution_and_policy():
    stage = stage_with_camera(resolution=(100, 50))
    other = UsdGeom.Camera.Define(stage, "/Other")
    other.CreateFocalLengthAttr(10.0)
    settings = UsdRender.Settings(stage.GetPrimAtPath("/Render/Settings"))
    settings.CreateCameraRel().SetTargets([Sdf.Path("/Other")])
    settings.CreateAspectRatioConformPolicyAttr("cropAperture")
    scene, _ = load(stage)
    assert scene.camera.name == "/Other" and scene.camera.resolution == (100, 50)
    assert scene.camera.conform == "cropAperture" and scene.camera.focal_length == 10.0
    scene, _ = load(stage, camera="/Cam")
    assert scene.camera.name == "/Cam"


def test_camera_errors():
    stage = Usd.Stage.CreateInMemory()
    scene, warns = load(stage)  # no camera: the auto camera, with a note (tests/test_camera_lens.py frames it)
    assert scene.camera.name == "auto" and any("no camera" in w for w in warns)
    cam = UsdGeom.Camera.Define(stage, "/Ortho")
    cam.CreateProjectionAttr("orthographic")
    with pytest.raises(SceneError, match="/Ortho.*orthographic"):
        load(stage)
    with pytest.raises(SceneError, match="/Nope"):
        load(stage_with_camera(), camera="/Nope")


def test_camera_projection_puts_a_point_on_the_expected_pixel():
    """An emissive speck straight down the camera's -Z shows at the image centre, shifted by the aperture offset."""
    stage = stage_with_camera(resolution=(21, 15))
    cam = UsdGeom.Camera(stage.GetPrimAtPath("/Cam"))
    xform(cam.GetPrim(), translate=(1, 2, 3), rotate=(0, 30, 0))
    cam.CreateHorizontalApertureOffsetAttr(36.0 / 21 * 4)  # four pixels to the right
    speck = UsdGeom.Sphere.Define(stage, "/Speck")
    speck.CreateRadiusAttr(0.05)
    mg.bind(speck, mg.surface_material(stage, "/Glow", (0, 0, 0), emissive=(1, 1, 1)))
    m = UsdGeom.Xformable(cam.GetPrim()).ComputeLocalToWorldTransform(Usd.TimeCode.Default())
    forward = np.array(m.TransformDir(Gf.Vec3d(0, 0, -1)))
    xform(speck.GetPrim(), translate=tuple(np.array(m.ExtractTranslation()) + 5 * forward))
    scene, _ = load(stage)
    img = wm.render(scene, spp=16)
    j, i = np.unravel_index(np.argmax(img[..., 0]), img.shape[:2])
    # the offset moves the aperture window right, so the speck moves left by four pixels
    assert (j, i) == (7, 10 - 4)


# ---------------------------------------------------------------------------
# media
# ---------------------------------------------------------------------------


def test_global_medium_from_a_volume_prim_converted_by_meters_per_unit():
    stage = stage_with_camera(mpu=0.01)
    vol = UsdVol.Volume.Define(stage, "/Fog")
    mg.bind(vol, mg.medium_material(stage, "/FogMat", (1.0, 2.0, 3.0), (4.0, 5.0, 6.0), 0.5))
    scene, _ = load(stage)
    assert scene.global_medium == 0
    medium = scene.media[0]
    np.testing.assert_allclose(medium.sigma_a, [0.01, 0.02, 0.03], rtol=1e-6)
    np.testing.assert_allclose(medium.sigma_s, [0.04, 0.05, 0.06], rtol=1e-6)
    assert medium.g == 0.5


def test_bounded_medium_on_a_gprim_and_the_boundary_warnings():
    stage = stage_with_camera()
    cube = UsdGeom.Cube.Define(stage, "/Box")
    mat = mg.medium_material(stage, "/Smoke", (0.1, 0.1, 0.1), (1, 1, 1), 0.0)
    mg.bind(cube, mat)
    sheet = UsdGeom.Mesh.Define(stage, "/Sheet")
    sheet.CreateSubdivisionSchemeAttr("none")  # a flat mesh: no refinement
    sheet.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
    sheet.CreateFaceVertexCountsAttr([3])
    sheet.CreateFaceVertexIndicesAttr([0, 1, 2])
    mg.bind(sheet, mat)
    inward = mg.box(stage, "/Inward", (2, 0, 0), (3, 1, 1), inward=True)
    mg.bind(inward, mat)
    scene, warns = load(stage)
    boundaries = [m for m in scene.meshes if m.interior_medium is not None]
    assert len(boundaries) == 3 and len(scene.media) == 1
    assert any("/Sheet" in w and "not a closed mesh" in w for w in warns)
    assert any("/Inward" in w and "inward" in w for w in warns)
    flipped = boundaries[2]
    v = flipped.vertices[flipped.triangles]
    assert np.sum(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2]))) > 0


@pytest.mark.parametrize(
    "absorption, scattering, g, message",
    [((-0.1, 0, 0), (1, 1, 1), 0.0, "negative medium coefficients"), ((0, 0, 0), (1, 1, 1), 1.0, "anisotropy"), ((0, 0, 0), (1, 1, 1), -1.2, "anisotropy")],
)
def test_bad_media_are_errors_naming_the_shader(absorption, scattering, g, message):
    stage = stage_with_camera()
    vol = UsdVol.Volume.Define(stage, "/Fog")
    mg.bind(vol, mg.medium_material(stage, "/FogMat", absorption, scattering, g))
    with pytest.raises(SceneError, match=f"/FogMat/Medium.*{message}"):
        load(stage)


def test_a_volume_shader_of_another_id_is_warned_and_the_material_is_no_medium():
    stage = stage_with_camera()
    mat = UsdShade.Material.Define(stage, "/Odd")
    shader = UsdShade.Shader.Define(stage, "/Odd/Shader")
    shader.CreateIdAttr("PxrVolume")
    mat.CreateVolumeOutput().ConnectToSource(shader.ConnectableAPI(), "volume")
    vol = UsdVol.Volume.Define(stage, "/Fog")
    mg.bind(vol, mat)
    scene, messages = load(stage)
    assert scene.global_medium is None and not scene.media
    assert sum("/Odd" in m and "PxrVolume" in m and "surface only" in m for m in messages) == 1, messages


def test_z_up_stages_keep_world_positions():
    positions = []
    for up in ("Y", "Z"):
        stage = stage_with_camera(up=up)
        UsdGeom.Xformable(UsdGeom.Cube.Define(stage, "/Box").GetPrim()).AddTranslateOp().Set(Gf.Vec3d(0, 0, 5))
        scene, _ = load(stage)
        assert scene.up_axis == up
        positions.append(scene.meshes[0].vertices.mean(axis=0))
    np.testing.assert_allclose(positions[0], positions[1])
    np.testing.assert_allclose(positions[0], [0, 0, 5])


def test_every_gallery_scene_loads_without_warnings():
    for name in mg.GALLERY:
        path = os.path.join(os.path.dirname(__file__), "..", "scenes", f"{name}.usda")
        scene, warns = load(path)
        assert not warns, (name, warns)
        assert scene.lights or scene.dome_lights or any(m.is_emissive for m in scene.meshes)
