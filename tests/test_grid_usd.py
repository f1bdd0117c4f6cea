"""UsdVol.Volume prims with OpenVDBAsset fields: grid media as other USD renderers read them, and bad grids named by prim."""

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
import warp as wp
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, UsdVol

from warpmedia.device.grids import upload_grids
from warpmedia.io.vdb import DenseGrid, save_named_volume, write_nvdb
from warpmedia.scene import GridMedium
from warpmedia.usd import SceneError, SceneWarning, load_usd

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "scenes"))
import make_gallery as mg  # noqa: E402
import make_grids as mgrid  # noqa: E402

wp.config.quiet = True
FIXTURES = os.path.join(os.path.dirname(__file__), "assets", "openvdb")
ROOT = os.path.join(os.path.dirname(__file__), "..")


def stage_with_grid(tmp_path, file_name="d.nvdb", field_name="density", values=None, mpu=1.0, extra_fields=None, material="default"):
    stage = Usd.Stage.CreateNew(str(tmp_path / "scene.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.CreateFocalLengthAttr(35.0)
    UsdLux.SphereLight.Define(stage, "/Lamp").CreateIntensityAttr(10.0)
    if values is not None:
        write_nvdb(tmp_path / "d.nvdb", DenseGrid.from_voxel_size(values, 0.5, origin=(1.0, 0.0, 0.0)))
    if material == "default":
        material = mg.medium_material(stage, "/Mat", (0.5, 1.0, 1.5), (2.0, 3.0, 4.0), 0.25)
    fields = {"density": (file_name if os.path.isabs(file_name) else "./" + file_name, field_name), **(extra_fields or {})}
    vol = mgrid.grid_volume(stage, "/Smoke", material, fields, transform=Gf.Matrix4d(1.0).SetScale(2.0).SetTranslateOnly(Gf.Vec3d(0.0, 3.0, 0.0)))
    stage.GetRootLayer().Save()
    return stage, vol


def load(stage):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = load_usd(stage)
    return scene, [str(w.message) for w in caught if issubclass(w.category, SceneWarning)]


def the_grid(scene):
    grids = [m for m in scene.media if isinstance(m, GridMedium)]
    assert len(grids) == 1
    return grids[0]


def lumpy(shape=(6, 5, 4)):
    return np.random.default_rng(2).random(shape).astype(np.float32)


def bare_stage(tmp_path, mpu=1.0):
    stage = Usd.Stage.CreateNew(str(tmp_path / "scene.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    mg.set_transform(cam.GetPrim(), Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(0.0, 0.0, 50.0)))
    UsdLux.SphereLight.Define(stage, "/Lamp")
    return stage


def shader_material(stage, path, shader_id, inputs, context=""):
    """A material whose volume output (in ``context``) is one shader of ``shader_id`` with ``inputs``: {name: (type, value)}."""
    mat = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, path + "/Volume")
    shader.CreateIdAttr(shader_id)
    for name, (kind, value) in inputs.items():
        shader.CreateInput(name, kind).Set(value)
    (mat.CreateVolumeOutput(context) if context else mat.CreateVolumeOutput()).ConnectToSource(shader.ConnectableAPI(), "volume")
    return mat, shader


def test_a_volume_with_a_density_field_becomes_a_grid_medium_in_its_box(tmp_path):
    values = lumpy()
    stage, _ = stage_with_grid(tmp_path, values=values, mpu=0.01)
    scene, warned = load(stage)
    assert warned == []
    grid = the_grid(scene)
    assert grid.name == "/Smoke" and grid.g == 0.25
    np.testing.assert_allclose(grid.sigma_a, [0.005, 0.01, 0.015], rtol=1e-6)  # per metre -> per scene unit
    np.testing.assert_allclose(grid.sigma_s, [0.02, 0.03, 0.04], rtol=1e-6)
    # written index point (a, b, c) lies at (1 + 0.5 a, 0.5 b, 0.5 c) in the grid's space, then x2 and +3 in y
    point = np.array([2.0, 3.0, 1.0])
    a = point.astype(int) - grid.density.index_origin
    assert grid.density.values[a[0], a[1], a[2]] == values[2, 3, 1]
    world = np.r_[point, 1.0] @ grid.density.index_to_world
    np.testing.assert_allclose(world[:3], [2.0 * (1.0 + 1.0), 2.0 * 1.5 + 3.0, 2.0 * 0.5])
    boundary = [m for m in scene.meshes if m.interior_medium == scene.media.index(grid)]
    assert len(boundary) == 1 and len(boundary[0].triangles) == 12
    corners = grid.world_bounds()
    np.testing.assert_allclose(boundary[0].vertices.min(0), corners.min(0))
    np.testing.assert_allclose(boundary[0].vertices.max(0), corners.max(0))


def test_a_grid_inside_the_global_medium_adds_to_it_without_a_warning(tmp_path):
    """The global medium fills the grid's box too: uploaded as the grid's base (its coefficients, its index)."""
    stage, _ = stage_with_grid(tmp_path, values=lumpy())
    mg.global_fog(stage, (0.1, 0.1, 0.1), (0.2, 0.3, 0.4), 0.0)
    stage.GetRootLayer().Save()
    scene, warned = load(stage)
    assert scene.global_medium is not None and isinstance(the_grid(scene), GridMedium)
    assert not [w for w in warned if "global medium" in w], warned
    index, grids, majorants, volumes = upload_grids(scene.media, "cpu", scene.global_medium)
    g = grids.numpy()[index[scene.media.index(the_grid(scene))]]
    fog = scene.media[scene.global_medium]
    assert g["base_medium"] == scene.global_medium
    np.testing.assert_allclose(g["base_sigma_t"], fog.sigma_t, rtol=1e-6)
    np.testing.assert_allclose(g["base_sigma_s"], fog.sigma_s, rtol=1e-6)


def test_without_a_material_the_default_medium_is_hydras_fallback_and_warned_once(tmp_path):
    stage, _ = stage_with_grid(tmp_path, values=lumpy(), mpu=0.01, material=None)
    scene, warned = load(stage)
    grid = the_grid(scene)
    # fallbackVolume.glslfx: extinction = density per scene unit (no metersPerUnit), albedo 0.18, isotropic
    np.testing.assert_allclose(grid.sigma_t, [1.0, 1.0, 1.0])
    np.testing.assert_allclose(grid.sigma_s, [0.18, 0.18, 0.18])
    assert grid.g == 0.0
    assert len(warned) == 1 and "/Smoke: a Volume with no bound material: rendered with the default medium: extinction = the density field per scene unit, albedo 0.18, isotropic" in warned[0]


def test_a_volume_shader_we_do_not_read_falls_back_to_the_default_medium_naming_it(tmp_path):
    stage = bare_stage(tmp_path)
    material, _ = shader_material(stage, "/Mat", "karma:pyro", {"density": (Sdf.ValueTypeNames.Float, 5.0)}, context="karma")
    write_nvdb(tmp_path / "d.nvdb", DenseGrid.from_voxel_size(lumpy(), 0.5))
    mgrid.grid_volume(stage, "/Smoke", material, {"density": ("./d.nvdb", "density")})
    stage.GetRootLayer().Save()
    scene, warned = load(stage)
    np.testing.assert_allclose(the_grid(scene).sigma_s, [0.18] * 3)
    assert any("/Smoke: a Volume with volume shader karma:pyro is not read: rendered with the default medium" in w for w in warned), warned


def test_materialx_volume_nodes(tmp_path):
    """ND_volume holding an ND_anisotropic_vdf in its vdf input; ND_absorption_vdf alone."""
    stage = bare_stage(tmp_path, 0.5)
    mat = UsdShade.Material.Define(stage, "/Mat")
    vdf = UsdShade.Shader.Define(stage, "/Mat/Vdf")
    vdf.CreateIdAttr("ND_anisotropic_vdf")
    vdf.CreateInput("absorption", Sdf.ValueTypeNames.Vector3f).Set(Gf.Vec3f(1.0, 2.0, 3.0))
    vdf.CreateInput("scattering", Sdf.ValueTypeNames.Vector3f).Set(Gf.Vec3f(4.0, 4.0, 4.0))
    vdf.CreateInput("anisotropy", Sdf.ValueTypeNames.Float).Set(-0.4)
    vdf_out = vdf.CreateOutput("out", Sdf.ValueTypeNames.Token)
    volume = UsdShade.Shader.Define(stage, "/Mat/VolumeShader")
    volume.CreateIdAttr("ND_volume")
    volume.CreateInput("vdf", Sdf.ValueTypeNames.Token).ConnectToSource(vdf_out)
    mat.CreateVolumeOutput("mtlx").ConnectToSource(volume.ConnectableAPI(), "out")
    write_nvdb(tmp_path / "d.nvdb", DenseGrid.from_voxel_size(lumpy(), 0.5))
    mgrid.grid_volume(stage, "/Smoke", mat, {"density": ("./d.nvdb", "density")})
    absorbing, _ = shader_material(stage, "/InkMaterial", "ND_absorption_vdf", {"absorption": (Sdf.ValueTypeNames.Vector3f, Gf.Vec3f(2.0, 2.0, 2.0))})
    mgrid.grid_volume(stage, "/Ink", absorbing, {"density": ("./d.nvdb", "density")}, transform=Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(10.0, 0.0, 0.0)))
    stage.GetRootLayer().Save()
    scene, warned = load(stage)
    assert warned == []
    smoke, ink = (m for m in scene.media if isinstance(m, GridMedium))
    np.testing.assert_allclose(smoke.sigma_a, [0.5, 1.0, 1.5])
    np.testing.assert_allclose(smoke.sigma_s, [2.0, 2.0, 2.0])
    assert smoke.g == pytest.approx(-0.4)
    np.testing.assert_allclose(ink.sigma_a, [1.0, 1.0, 1.0])
    np.testing.assert_allclose(ink.sigma_s, [0.0, 0.0, 0.0])


def test_renderman_pxrvolume_with_its_density_primvar(tmp_path):
    stage = bare_stage(tmp_path, 0.01)  # PxrVolume is per scene unit: no conversion
    material, _ = shader_material(
        stage, "/Mat", "PxrVolume",
        {
            "densityFloat": (Sdf.ValueTypeNames.Float, 2.0), "densityColor": (Sdf.ValueTypeNames.Color3f, Gf.Vec3f(1.0, 0.5, 1.0)),
            "diffuseColor": (Sdf.ValueTypeNames.Color3f, Gf.Vec3f(0.5, 0.25, 1.0)), "anisotropy": (Sdf.ValueTypeNames.Float, 0.3),
            "densityFloatPrimVar": (Sdf.ValueTypeNames.String, "smoke"), "emitColor": (Sdf.ValueTypeNames.Color3f, Gf.Vec3f(0.0, 0.0, 0.0)),
        },
        context="ri",
    )
    values = lumpy()
    write_nvdb(tmp_path / "s.nvdb", DenseGrid.from_voxel_size(values, 0.5, name="smoke"))
    mgrid.grid_volume(stage, "/Smoke", material, {"smoke": ("./s.nvdb", "smoke")})
    stage.GetRootLayer().Save()
    scene, warned = load(stage)
    assert warned == []
    grid = the_grid(scene)
    np.testing.assert_allclose(grid.sigma_t, [2.0, 1.0, 2.0])
    np.testing.assert_allclose(grid.sigma_s, [1.0, 0.25, 2.0])
    assert grid.g == pytest.approx(0.3) and grid.density.values.max() == pytest.approx(values.max())


def test_arnold_standard_volume_with_its_density_channel(tmp_path):
    stage = bare_stage(tmp_path)
    material, _ = shader_material(
        stage, "/Mat", "arnold:standard_volume",
        {
            "density": (Sdf.ValueTypeNames.Float, 3.0), "density_channel": (Sdf.ValueTypeNames.String, "dens"),
            "scatter": (Sdf.ValueTypeNames.Float, 0.5), "scatter_color": (Sdf.ValueTypeNames.Color3f, Gf.Vec3f(1.0, 0.8, 0.2)),
            "scatter_anisotropy": (Sdf.ValueTypeNames.Float, 0.6),
        },
        context="arnold",
    )
    write_nvdb(tmp_path / "d.nvdb", DenseGrid.from_voxel_size(lumpy(), 0.5, name="dens"))
    mgrid.grid_volume(stage, "/Smoke", material, {"dens": ("./d.nvdb", "dens")})
    stage.GetRootLayer().Save()
    scene, warned = load(stage)
    grid = the_grid(scene)
    np.testing.assert_allclose(grid.sigma_t, [3.0, 3.0, 3.0])
    np.testing.assert_allclose(grid.sigma_s, [1.5, 1.2, 0.3])
    assert grid.g == pytest.approx(0.6)
    assert len(warned) == 1 and "transparent and transparent_depth are not modelled" in warned[0]


def test_primvar_readers_take_the_volumes_constant_primvars_and_its_fields(tmp_path):
    """scattering from a UsdPrimvarReader of primvars:albedo on the Volume; the density from a reader of field 'smoke'."""
    stage = bare_stage(tmp_path)
    material, shader = shader_material(stage, "/Mat", "ND_anisotropic_vdf", {"absorption": (Sdf.ValueTypeNames.Color3f, Gf.Vec3f(9.0, 9.0, 9.0))})
    albedo = UsdShade.Shader.Define(stage, "/Mat/Albedo")
    albedo.CreateIdAttr("UsdPrimvarReader_float3")
    albedo.CreateInput("varname", Sdf.ValueTypeNames.String).Set("albedo")
    albedo.CreateInput("fallback", Sdf.ValueTypeNames.Float3).Set(Gf.Vec3f(7.0, 7.0, 7.0))
    shader.CreateInput("scattering", Sdf.ValueTypeNames.Color3f).ConnectToSource(albedo.CreateOutput("result", Sdf.ValueTypeNames.Float3))
    smoke = UsdShade.Shader.Define(stage, "/Mat/Smoke")
    smoke.CreateIdAttr("ND_geompropvalue_vector3")
    smoke.CreateInput("geomprop", Sdf.ValueTypeNames.String).Set("smoke")
    shader.GetInput("absorption").ConnectToSource(smoke.CreateOutput("out", Sdf.ValueTypeNames.Float3))
    write_nvdb(tmp_path / "d.nvdb", DenseGrid.from_voxel_size(lumpy(), 0.5, name="smoke"))
    vol = mgrid.grid_volume(stage, "/Smoke", material, {"smoke": ("./d.nvdb", "smoke")})
    UsdGeom.PrimvarsAPI(vol).CreatePrimvar("albedo", Sdf.ValueTypeNames.Float3Array, UsdGeom.Tokens.constant).Set([Gf.Vec3f(0.5, 0.6, 0.7)])
    stage.GetRootLayer().Save()
    scene, warned = load(stage)
    assert warned == []
    grid = the_grid(scene)
    np.testing.assert_allclose(grid.sigma_s, [0.5, 0.6, 0.7], rtol=1e-6)
    np.testing.assert_allclose(grid.sigma_a, [1.0, 1.0, 1.0])  # the field's value itself, times 1 per metre
    assert grid.density.name == "smoke"


def test_field_index_picks_among_grids_of_the_same_name(tmp_path):
    stage, vol = stage_with_grid(tmp_path, file_name=os.path.join(FIXTURES, "multi.vdb"))
    UsdVol.OpenVDBAsset(stage.GetPrimAtPath("/Smoke/density")).CreateFieldIndexAttr(1)
    stage.GetRootLayer().Save()
    expected = np.load(os.path.join(FIXTURES, "expected.npz"))["multi.vdb:density:1:values"]
    scene, _ = load(stage)
    assert the_grid(scene).density.values.sum() == pytest.approx(expected.sum(), rel=1e-6)


def test_a_time_sampled_file_path_is_a_frame_sequence(tmp_path):
    for frame in (1, 2):
        write_nvdb(tmp_path / f"smoke.{frame:04d}.nvdb", DenseGrid.from_voxel_size(lumpy() * frame, 0.5))
    stage, _ = stage_with_grid(tmp_path)
    attr = UsdVol.OpenVDBAsset(stage.GetPrimAtPath("/Smoke/density")).GetFilePathAttr()
    attr.Set(Sdf.AssetPath("./smoke.0001.nvdb"), 1.0)
    attr.Set(Sdf.AssetPath("./smoke.0002.nvdb"), 2.0)
    stage.SetStartTimeCode(1.0)
    stage.GetRootLayer().Save()
    first, second = (the_grid(load_usd(str(tmp_path / "scene.usda"), time=t)).density for t in (1, 2))
    assert second.values.max() == pytest.approx(2.0 * first.values.max())
    assert the_grid(load_usd(str(tmp_path / "scene.usda"))).density.values.max() == first.values.max()  # the start time


def test_emission_fields_are_read_into_the_grid_medium_and_warned_about_and_other_fields_counted(tmp_path):
    values = lumpy()
    write_nvdb(tmp_path / "t.nvdb", DenseGrid.from_voxel_size(values * 1500.0, 0.5, name="temperature"))
    write_nvdb(tmp_path / "h.nvdb", DenseGrid.from_voxel_size(values * 4.0, 0.5, name="heat"))
    extra = {"temperature": ("./t.nvdb", "temperature"), "heat": ("./h.nvdb", "heat"), "velocity": ("./t.nvdb", "vel"), "color": ("./t.nvdb", "c")}
    stage, _ = stage_with_grid(tmp_path, values=values, extra_fields=extra)
    scene, warned = load(stage)
    grid = the_grid(scene)
    assert grid.temperature.values.max() == pytest.approx(1500.0 * values.max())
    assert grid.emission.values.max() == pytest.approx(4.0 * values.max())
    assert len(warned) == 2
    assert "/Smoke: 2 field(s) not read, skipped: color, velocity" in warned[0]
    assert "/Smoke: 2 emission field(s) with voxels other than the density's, resampled (trilinear) onto the density's voxels: temperature, heat" in warned[1]


def _bad_cases(tmp_path):
    negative = lumpy() - 0.5
    save_named_volume(wp.Volume.load_from_numpy(negative, bg_value=0.0, device="cpu"), tmp_path / "neg.nvdb", "density")
    save_named_volume(wp.Volume.load_from_numpy(np.ones((4, 4, 4), np.int32), bg_value=0, device="cpu"), tmp_path / "int.nvdb", "density")
    write_nvdb(tmp_path / "ok.nvdb", DenseGrid.from_voxel_size(lumpy(), 1.0, name="density"))
    # issue 27: `head -c 30000` of the gallery's plume grid
    (tmp_path / "gtrunc.nvdb").write_bytes(open(os.path.join(ROOT, "scenes", "smoke_plume_density.nvdb"), "rb").read()[:30000])
    (tmp_path / "empty.nvdb").write_bytes(b"")
    multi = os.path.join(FIXTURES, "multi.vdb")
    return {
        "missing file": ("gone.nvdb", "density", "gone.nvdb: grid file not found"),
        "missing field": ("ok.nvdb", "smoke", "ok.nvdb: no grid named 'smoke' (the file has: 'density')"),
        "negative": ("neg.nvdb", "density", "neg.nvdb: grid 'density' has negative values"),
        "not float": ("int.nvdb", "density", "int.nvdb: grid 'density' holds int32 values, not float"),
        "truncated": ("gtrunc.nvdb", "density", "gtrunc.nvdb: truncated NanoVDB file"),
        "empty file": ("empty.nvdb", "density", "empty.nvdb: the file is empty"),
        "level set": (multi, "surface", "multi.vdb: grid 'surface' is a level set (signed distances to a surface), not a density"),
        "vec3": (multi, "vel", "multi.vdb: grid 'vel' holds vec3 float values, not float"),
        "empty grid": (multi, "empty", "multi.vdb: grid 'empty' is empty (no voxels)"),
    }


BAD = ["missing file", "missing field", "negative", "not float", "truncated", "empty file", "level set", "vec3", "empty grid"]


@pytest.mark.parametrize("case", BAD)
def test_bad_grids_are_one_line_errors_naming_the_prim_the_file_and_the_grid(tmp_path, case):
    file_name, field, message = _bad_cases(tmp_path)[case]
    stage, _ = stage_with_grid(tmp_path, file_name=file_name, field_name=field)
    with pytest.raises(SceneError) as err:
        load_usd(stage)
    text = str(err.value)
    assert "\n" not in text
    assert ": /Smoke: field 'density': " in text and message in text, text


def test_a_field_that_is_not_an_openvdb_asset_is_named(tmp_path):
    stage, vol = stage_with_grid(tmp_path, values=lumpy())
    UsdVol.Field3DAsset.Define(stage, "/Smoke/f3d")
    vol.CreateFieldRelationship("density", "/Smoke/f3d")
    with pytest.raises(SceneError, match=r"/Smoke: field 'density' \(/Smoke/f3d\) is Field3DAsset, not an OpenVDBAsset"):
        load_usd(stage)


@pytest.mark.parametrize("case", ["negative", "truncated"])
def test_a_bad_grid_through_the_command_line_is_exit_2_and_one_line(tmp_path, case):
    file_name, _, message = _bad_cases(tmp_path)[case]
    stage_with_grid(tmp_path, file_name=file_name)
    r = subprocess.run(
        [sys.executable, "-m", "warpmedia.cli.main", "render", str(tmp_path / "scene.usda"), "-o", str(tmp_path / "o.exr")],
        capture_output=True, text=True, timeout=300,
    )
    assert r.returncode == 2, r.stderr
    lines = [line for line in r.stderr.strip().splitlines() if not line.startswith("warpmedia: warning:")]
    assert len(lines) == 1 and "/Smoke" in lines[0] and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "o.exr").exists()


def test_a_volume_with_fields_but_no_density_is_an_error(tmp_path):
    write_nvdb(tmp_path / "ok.nvdb", DenseGrid.from_voxel_size(lumpy(), 1.0, name="density"))
    stage = Usd.Stage.CreateInMemory()
    material = mg.medium_material(stage, "/Mat", (0.5, 0.5, 0.5), (1.0, 1.0, 1.0), 0.0)
    mgrid.grid_volume(stage, "/Smoke", material, {"heat": (str(tmp_path / "ok.nvdb"), "density")})
    UsdGeom.Camera.Define(stage, "/Cam")
    with pytest.raises(SceneError, match=r"/Smoke: a Volume with fields needs a 'density' field for its density \(it has: heat\)"):
        load_usd(stage)


def test_the_gallery_grid_scenes_are_small_and_load_without_warnings(tmp_path):
    paths = mgrid.write_grid_scenes(folder=str(tmp_path))
    assert sorted(os.path.basename(p) for p in paths) == ["cloud_sun.usda", "smoke_plume.usda"]
    for name in os.listdir(tmp_path):
        assert os.path.getsize(tmp_path / name) <= 5 * 2**20, name
    for p in paths:
        scene, warned = load(Usd.Stage.Open(p))
        assert warned == []
        assert sum(isinstance(m, GridMedium) for m in scene.media) == 1


def test_the_gallery_third_party_volume_scenes_load_without_warnings(tmp_path):
    import make_volumes

    os.symlink(os.path.join(ROOT, "scenes", "third_party"), tmp_path / "third_party")
    paths = make_volumes.write_volume_scenes(folder=str(tmp_path))
    assert sorted(os.path.basename(p) for p in paths) == ["houdini_smoke.usda", "wdas_cloud.usda"]
    for p in paths:
        scene, warned = load(Usd.Stage.Open(p))
        assert warned == []
        grid = the_grid(scene)
        assert grid.density.values.max() > 0 and grid.sigma_s.min() > 0
