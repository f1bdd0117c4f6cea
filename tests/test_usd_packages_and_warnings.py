"""Assets through USD's resolver (textures and dome maps inside a .usdz), and the loader's warnings that must be true.

Issue 28, items 2 and 5: a texture inside a package is read (its texels, not a
fallback); a texture missing from a package is one warning naming the prim and
the file, and the render goes on with the fallback; Omniverse materials'
``outputs:mdl:volume`` is no medium; a global fog says once that it hides the
distant and dome lights; light attributes as USD before 21.02 wrote them are
read; a ShapingAPI that changes nothing says nothing.
"""

import os
import sys

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade
from usd_stages import bind, lit_stage, load, preview_material, quad_mesh

from warpmedia.usd import assets

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "scenes"))
import make_gallery as mg  # noqa: E402

TEXELS = np.array([[[255, 0, 0], [0, 128, 0]], [[0, 0, 64], [200, 200, 200]]])


def srgb_decoded_mean(texels):
    c = texels.reshape(-1, 3) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).mean(axis=0)


def write_png(path, texels):
    import OpenImageIO as oiio

    h, w, c = texels.shape
    buf = oiio.ImageBuf(oiio.ImageSpec(w, h, c, oiio.UINT8))
    buf.set_pixels(oiio.ROI(0, w, 0, h), texels.astype(np.uint8))
    assert buf.write(str(path))


def packaged_stage(tmp_path, texture_name="tex.png", write_texture=True, dome=True):
    """A .usdz holding a card whose diffuseColor reads ./tex.png and a dome whose map is ./sky.png; its path."""
    folder = tmp_path / "src"
    folder.mkdir()
    if write_texture:
        write_png(folder / "tex.png", TEXELS)
    write_png(folder / "sky.png", np.full((2, 4, 3), 255))
    stage = Usd.Stage.CreateNew(str(folder / "card.usda"))
    UsdGeom.SetStageUpAxis(stage, "Y")
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 50))
    UsdLux.DistantLight.Define(stage, "/Sun")
    if dome:
        UsdLux.DomeLight.Define(stage, "/Env").CreateTextureFileAttr(Sdf.AssetPath("./sky.png"))
    m = quad_mesh(stage, "/World/Card")
    mat, surface = preview_material(stage, "/Looks/Tex")
    tex = UsdShade.Shader.Define(stage, "/Looks/Tex/Image")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath("./" + texture_name))
    tex.CreateInput("fallback", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(0.2, 0.4, 0.6, 1))
    tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surface.GetInput("diffuseColor").ConnectToSource(tex.ConnectableAPI(), "rgb")
    bind(m, mat)
    stage.Save()
    package = tmp_path / "card.usdz"
    zipped = Sdf.ZipFileWriter.CreateNew(str(package))  # as UsdUtils packs one, without its check that every asset exists
    for f in sorted(folder.iterdir(), key=lambda f: f.suffix != ".usda"):
        zipped.AddFile(str(f), f.name)
    zipped.Save()
    return package


def test_a_texture_and_a_dome_map_inside_a_usdz_are_read_through_the_resolver(tmp_path):
    pytest.importorskip("OpenImageIO")
    package = packaged_stage(tmp_path)
    for f in (tmp_path / "src").iterdir():
        f.unlink()  # only the package is left: nothing can be read beside it
    scene, warns = load(str(package))
    mesh = scene.meshes[0]
    np.testing.assert_allclose(mesh.albedo, srgb_decoded_mean(TEXELS), rtol=1e-6)
    assert "diffuseColor" in mesh.textures and open(mesh.textures["diffuseColor"].file, "rb").read(4) == b"\x89PNG"
    (dome,) = scene.dome_lights
    assert dome.texture_file is not None and open(dome.texture_file, "rb").read(4) == b"\x89PNG"
    assert not any("not found" in w or "cannot be read" in w for w in warns), warns


def test_a_texture_missing_from_a_package_is_one_warning_naming_prim_and_file_and_the_fallback_is_used(tmp_path):
    pytest.importorskip("OpenImageIO")
    package = packaged_stage(tmp_path, texture_name="missing.png", dome=False)
    scene, warns = load(str(package))
    np.testing.assert_allclose(scene.meshes[0].albedo, np.float32([0.2, 0.4, 0.6]))
    hits = [w for w in warns if "missing.png" in w]
    assert len(hits) == 1 and "/Looks/Tex/Image" in hits[0] and "card.usdz" in hits[0] and "its fallback" in hits[0], warns


def test_the_resolver_gives_bytes_and_a_local_file_for_a_packaged_asset(tmp_path):
    pytest.importorskip("OpenImageIO")
    package = packaged_stage(tmp_path)
    resolved = assets.resolve("./tex.png", anchor=str(package))
    assert resolved.endswith("card.usdz[tex.png]") and assets.exists(resolved)
    data = assets.read_bytes(resolved)
    assert data == (tmp_path / "src" / "tex.png").read_bytes()
    local = assets.local_file(resolved)
    assert local != resolved and open(local, "rb").read() == data
    assert assets.local_file(assets.resolve("./nothing.png", anchor=str(package))) is None
    assert not assets.exists("")


def omniverse_stage():
    """A card bound to an OmniPBR material as Omniverse writes it: outputs:mdl:surface and outputs:mdl:volume on one shader."""
    stage = lit_stage()
    m = quad_mesh(stage, "/World/Card")
    mat = UsdShade.Material.Define(stage, "/Looks/OmniPBR")
    shader = UsdShade.Shader.Define(stage, "/Looks/OmniPBR/Shader")
    shader.SetSourceAsset(Sdf.AssetPath("OmniPBR.mdl"), "mdl")
    shader.SetSourceAssetSubIdentifier("OmniPBR", "mdl")
    shader.CreateInput("diffuse_color_constant", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.8, 0.1, 0.1))
    out = shader.CreateOutput("out", Sdf.ValueTypeNames.Token)
    for name in ("surface", "volume", "displacement"):
        mat.CreateOutput(f"mdl:{name}", Sdf.ValueTypeNames.Token).ConnectToSource(out)
    bind(m, mat)
    return stage


def test_an_omniverse_material_with_an_mdl_volume_output_loads_as_a_surface():
    scene, warns = load(omniverse_stage())
    assert not scene.media and scene.global_medium is None
    assert len(scene.meshes) == 1 and scene.meshes[0].interior_medium is None
    assert not any("volume" in w for w in warns), warns


def test_a_global_fog_says_once_that_it_hides_distant_and_dome_lights():
    stage = lit_stage()
    UsdLux.DomeLight.Define(stage, "/Env")
    quad_mesh(stage, "/World/Card")
    mg.global_fog(stage, (0.01, 0.01, 0.01), (0.1, 0.1, 0.1), 0.0)
    _, warns = load(stage)
    hits = [w for w in warns if "infinitely far" in w]
    assert len(hits) == 1 and "2 distant and dome light(s)" in hits[0], warns
    # without the infinite lights, nothing is said
    stage.RemovePrim("/Sun")
    stage.RemovePrim("/Env")
    UsdLux.SphereLight.Define(stage, "/Lamp")
    _, warns = load(stage)
    assert not any("infinitely far" in w for w in warns)


def test_light_attributes_without_the_inputs_prefix_are_read_and_said_once_with_a_count():
    stage = lit_stage(light=False)
    quad_mesh(stage, "/World/Card")
    light = UsdLux.SphereLight.Define(stage, "/Lamp").GetPrim()
    light.CreateAttribute("intensity", Sdf.ValueTypeNames.Float).Set(7.0)
    light.CreateAttribute("radius", Sdf.ValueTypeNames.Float).Set(0.25)
    scene, warns = load(stage)
    (lamp,) = scene.lights
    np.testing.assert_allclose(lamp.radius, 0.25)
    np.testing.assert_allclose(lamp.radiance, [7.0] * 3)
    hits = [w for w in warns if "inputs: prefix" in w]
    assert len(hits) == 1 and "2 attributes" in hits[0] and "/Lamp" in hits[0], warns
    # the inputs: attribute, where authored, wins
    UsdLux.SphereLight(light).CreateIntensityAttr(3.0)
    scene, _ = load(stage)
    np.testing.assert_allclose(scene.lights[0].radiance, [3.0] * 3)


def test_a_shaping_cone_of_180_degrees_on_a_distant_light_says_nothing():
    stage = lit_stage()
    quad_mesh(stage, "/World/Card")
    sun = stage.GetPrimAtPath("/Sun")
    shaping = UsdLux.ShapingAPI.Apply(sun)
    shaping.CreateShapingConeAngleAttr(180.0)
    _, warns = load(stage)
    assert not any("ShapingAPI" in w or "shaping" in w for w in warns), warns
    shaping.CreateShapingConeAngleAttr(30.0)
    _, warns = load(stage)
    assert sum("ShapingAPI cone" in w for w in warns) == 1, warns


def test_usd_preview_surface_is_read_in_full_into_the_surface_model(tmp_path):
    pytest.importorskip("OpenImageIO")
    stage = lit_stage()
    F = Sdf.ValueTypeNames.Float
    gold, _ = preview_material(stage, "/Looks/Gold", (1.0, 0.8, 0.3), metallic=(F, 1.0), roughness=(F, 0.2), clearcoat=(F, 0.5), clearcoatRoughness=(F, 0.1), ior=(F, 1.4))
    spec, _ = preview_material(
        stage, "/Looks/Spec", (0.2, 0.2, 0.2), useSpecularWorkflow=(Sdf.ValueTypeNames.Int, 1), specularColor=(Sdf.ValueTypeNames.Color3f, Gf.Vec3f(0.9, 0.5, 0.1))
    )
    glass, glass_shader = preview_material(stage, "/Looks/Glass", (1, 1, 1), opacity=(F, 0.25), occlusion=(F, 0.5), displacement=(F, 0.1))
    for name, mat in (("Gold", gold), ("Spec", spec), ("Glass", glass)):
        bind(quad_mesh(stage, f"/World/{name}"), mat)
    UsdGeom.Mesh(stage.GetPrimAtPath("/World/Glass")).CreateDoubleSidedAttr(True)
    # a roughness map, read per hit (raw, though its colour space is auto)
    write_png(tmp_path / "rough.png", np.full((2, 2, 3), 128))
    _, gold_shader = gold, UsdShade.Shader(stage.GetPrimAtPath("/Looks/Gold/Surface"))
    tex = UsdShade.Shader.Define(stage, "/Looks/Gold/Rough")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(tmp_path / "rough.png"))
    gold_shader.GetInput("roughness").ConnectToSource(tex.ConnectableAPI(), "r")
    scene, warns = load(stage)
    by_name = {m.name: m for m in scene.meshes}
    g = by_name["/World/Gold"].surface
    assert g.specular and g.workflow == "metallic" and g.metallic == 1.0 and g.coat == 0.5
    np.testing.assert_allclose([g.coat_roughness, g.ior], [0.1, 1.4], rtol=1e-6)
    rough = by_name["/World/Gold"].textures["roughness"]
    assert rough.source_color_space == "raw" and rough.channels == "r"
    np.testing.assert_allclose(g.roughness, 128 / 255, rtol=1e-6)  # the raw mean stands in for light selection
    s = by_name["/World/Spec"].surface
    assert s.workflow == "specular"
    np.testing.assert_allclose(s.specular_color, [0.9, 0.5, 0.1], rtol=1e-6)
    gl = by_name["/World/Glass"].surface
    np.testing.assert_allclose(gl.transmission, 0.75)
    assert gl.thin  # doubleSided: a thin sheet
    assert sum("inputs:occlusion is ignored" in w for w in warns) == 1
    assert sum("inputs:displacement is not rendered" in w for w in warns) == 1
    assert not any("partial opacity" in w or "not supported" in w for w in warns), warns


def test_an_unsupported_source_names_the_default_when_the_input_has_no_value_of_its_own():
    stage = lit_stage()
    mat, shader = preview_material(stage, "/Looks/Odd")
    odd = UsdShade.Shader.Define(stage, "/Looks/Odd/Noise")
    odd.CreateIdAttr("ND_noise2d_float")
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).ConnectToSource(odd.ConnectableAPI(), "out")
    bind(quad_mesh(stage, "/World/Card"), mat)
    scene, warns = load(stage)
    hits = [w for w in warns if "inputs:roughness" in w]
    assert len(hits) == 1 and "the default 0.5 is used" in hits[0] and "own value" not in hits[0], warns
    assert scene.meshes[0].surface.roughness == 0.5


def test_inputs_a_usd_preview_surface_does_not_have_are_named_once_with_a_count():
    stage = lit_stage()
    F = Sdf.ValueTypeNames.Float
    mat, _ = preview_material(stage, "/Looks/Odd", sheen=(F, 0.5), anisotropy=(F, 0.2))
    for k in range(2):
        bind(quad_mesh(stage, f"/World/Card{k}"), mat)
    other, _ = preview_material(stage, "/Looks/Odd2", sheen=(F, 0.1))
    bind(quad_mesh(stage, "/World/Card9"), other)
    _, warns = load(stage)
    hits = [w for w in warns if "not in its spec" in w]
    assert len(hits) == 2 and any("anisotropy, sheen" in w for w in hits), warns
