"""Materials as Omniverse and MaterialX write them, mapped to the surface model (usd/materials.py).

OmniPBR, OmniGlass and OmniSurface stages are built here as Omniverse authors
them (ft-lab/sample_usd has no licence to ship its files); the MaterialX
documents are usd-wg's StandardShaderBall examples (tests/assets/usd-wg/).
Bad input: an unknown MDL material and a .mtlx that does not parse are one
warning each, naming the prim and the file, and the load goes on with the fallback.
"""

import os

import numpy as np
import pytest
from pxr import Gf, Sdf, UsdShade
from usd_stages import bind, lit_stage, load, quad_mesh

import warpmedia as wm

ASSETS = os.path.join(os.path.dirname(__file__), "assets", "usd-wg", "StandardShaderBall", "example_materials")


def mdl_material(stage, path, name, inputs, asset=None):
    """An Omniverse MDL material: one shader with info:mdl:sourceAsset, connected to outputs:mdl:surface and mdl:volume."""
    mat = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, path + "/Shader")
    shader.SetSourceAsset(Sdf.AssetPath(asset or f"{name}.mdl"), "mdl")
    shader.SetSourceAssetSubIdentifier(name, "mdl")
    for key, (type_name, value) in inputs.items():
        shader.CreateInput(key, type_name).Set(value)
    out = shader.CreateOutput("out", Sdf.ValueTypeNames.Token)
    for output in ("surface", "volume", "displacement"):
        mat.CreateOutput(f"mdl:{output}", Sdf.ValueTypeNames.Token).ConnectToSource(out)
    return mat, shader


def write_png(path, texels):
    import OpenImageIO as oiio

    h, w, c = texels.shape
    buf = oiio.ImageBuf(oiio.ImageSpec(w, h, c, oiio.UINT8))
    buf.set_pixels(oiio.ROI(0, w, 0, h), texels.astype(np.uint8))
    assert buf.write(str(path))


T = Sdf.ValueTypeNames


def test_omnipbr_by_its_documented_parameters(tmp_path):
    pytest.importorskip("OpenImageIO")
    write_png(tmp_path / "rough.png", np.full((2, 2, 3), 255))
    stage = lit_stage()
    mat, shader = mdl_material(stage, "/Looks/Paint", "OmniPBR", {
        "diffuse_color_constant": (T.Color3f, Gf.Vec3f(0.5, 0.25, 0.1)),
        "diffuse_tint": (T.Color3f, Gf.Vec3f(1.0, 0.5, 1.0)),
        "reflection_roughness_constant": (T.Float, 0.2),
        "reflection_roughness_texture_influence": (T.Float, 0.5),
        "reflectionroughness_texture": (T.Asset, Sdf.AssetPath(str(tmp_path / "rough.png"))),
        "metallic_constant": (T.Float, 0.75),
        "specular_level": (T.Float, 0.25),
        "enable_emission": (T.Bool, True),
        "emissive_color": (T.Color3f, Gf.Vec3f(1.0, 0.5, 0.0)),
        "emissive_intensity": (T.Float, 4.0),
        "albedo_add": (T.Float, 0.3),
    })
    shader.GetInput("reflectionroughness_texture").GetAttr().SetColorSpace("raw")
    bind(quad_mesh(stage, "/World/Card"), mat)
    scene, warns = load(stage)
    mesh = scene.meshes[0]
    np.testing.assert_allclose(mesh.albedo, [0.5, 0.125, 0.1], rtol=1e-6)
    np.testing.assert_allclose(mesh.emission, [4.0, 2.0, 0.0], rtol=1e-6)
    s = mesh.surface
    assert s.specular and s.workflow == "metallic"
    np.testing.assert_allclose([s.metallic, s.transmission], [0.75, 0.0])
    np.testing.assert_allclose(s.specular_color, [0.5] * 3)  # specular_level 0.25 is half the default's F0
    # the roughness texture mixed with the constant by its influence: texel x 0.5 + 0.2 x 0.5
    rough = mesh.textures["roughness"]
    np.testing.assert_allclose(rough.scale[0], 0.5) and np.testing.assert_allclose(rough.bias[0], 0.1)
    np.testing.assert_allclose(s.roughness, 1.0 * 0.5 + 0.1, rtol=1e-6)
    assert rough.source_color_space == "raw"
    hits = [w for w in warns if "inputs not rendered" in w]
    assert len(hits) == 1 and "albedo_add" in hits[0] and "/Looks/Paint/Shader" in hits[0], warns


def test_omniglass_refracts_at_its_ior_and_omnisurface_maps_like_standard_surface():
    stage = lit_stage()
    glass, _ = mdl_material(stage, "/Looks/Glass", "OmniGlass", {"glass_ior": (T.Float, 1.33), "thin_walled": (T.Bool, True)})
    surface, _ = mdl_material(stage, "/Looks/Surf", "OmniSurface", {
        "diffuse_reflection_weight": (T.Float, 0.5), "diffuse_reflection_color": (T.Color3f, Gf.Vec3f(1.0, 0.5, 0.5)),
        "specular_reflection_roughness": (T.Float, 0.4), "coat_weight": (T.Float, 0.3), "coat_roughness": (T.Float, 0.2),
        "sheen_weight": (T.Float, 0.5),
    }, asset="OmniSurface.mdl")
    bind(quad_mesh(stage, "/World/Glass"), glass)
    bind(quad_mesh(stage, "/World/Surf"), surface)
    scene, warns = load(stage)
    by_name = {m.name: m for m in scene.meshes}
    g = by_name["/World/Glass"].surface
    assert g.transmission == 1.0 and g.thin and g.metallic == 0.0
    np.testing.assert_allclose(g.ior, 1.33, rtol=1e-6)
    s = by_name["/World/Surf"]
    np.testing.assert_allclose(s.albedo, [0.5, 0.25, 0.25])
    np.testing.assert_allclose([s.surface.roughness, s.surface.coat, s.surface.coat_roughness], [0.4, 0.3, 0.2], rtol=1e-6)
    assert any("sheen_weight" in w and "/Looks/Surf/Shader" in w for w in warns), warns


def test_an_unknown_mdl_material_is_one_warning_naming_prim_and_file_and_renders_grey():
    stage = lit_stage()
    mat, _ = mdl_material(stage, "/Looks/Custom", "MyFancyCarPaint", {"tint": (T.Color3f, Gf.Vec3f(1, 0, 0))}, asset="vendor/car_paints.mdl")
    for k in range(3):
        bind(quad_mesh(stage, f"/World/Card{k}"), mat)
    scene, warns = load(stage)
    hits = [w for w in warns if "MyFancyCarPaint" in w]
    assert len(hits) == 1 and "vendor/car_paints.mdl" in hits[0] and "/Looks/Custom/Shader" in hits[0] and "0.5 grey" in hits[0], warns
    assert all(tuple(m.albedo) == (0.5, 0.5, 0.5) for m in scene.meshes)
    image = wm.render(scene, spp=1, resolution=(4, 3))
    assert np.all(np.isfinite(image))


def test_a_materialx_standard_surface_authored_in_usd_with_an_image_node(tmp_path):
    pytest.importorskip("OpenImageIO")
    write_png(tmp_path / "base.png", np.full((2, 2, 3), 255))
    stage = lit_stage()
    mat = UsdShade.Material.Define(stage, "/Looks/Mtlx")
    shader = UsdShade.Shader.Define(stage, "/Looks/Mtlx/Surface")
    shader.CreateIdAttr("ND_standard_surface_surfaceshader")
    shader.CreateInput("base", T.Float).Set(0.5)
    shader.CreateInput("metalness", T.Float).Set(1.0)
    shader.CreateInput("specular_roughness", T.Float).Set(0.3)
    shader.CreateInput("coat", T.Float).Set(0.25)
    image = UsdShade.Shader.Define(stage, "/Looks/Mtlx/Image")
    image.CreateIdAttr("ND_image_color3")
    image.CreateInput("file", T.Asset).Set(Sdf.AssetPath(str(tmp_path / "base.png")))
    image.CreateInput("uaddressmode", T.String).Set("clamp")
    image.CreateOutput("out", T.Color3f)
    shader.CreateInput("base_color", T.Color3f).ConnectToSource(image.ConnectableAPI(), "out")
    mat.CreateSurfaceOutput("mtlx").ConnectToSource(shader.ConnectableAPI(), "out")
    bind(quad_mesh(stage, "/World/Card"), mat)
    scene, warns = load(stage)
    mesh = scene.meshes[0]
    tex = mesh.textures["diffuseColor"]
    np.testing.assert_allclose(tex.scale[:3], [0.5] * 3)  # base x base_color: the texture scaled by base
    assert tex.wrap_s == "clamp"
    np.testing.assert_allclose(mesh.albedo, [0.5] * 3, rtol=1e-6)
    s = mesh.surface
    np.testing.assert_allclose([s.metallic, s.roughness, s.coat], [1.0, 0.3, 0.25], rtol=1e-6)
    assert not any("not supported" in w for w in warns), warns


def mtlx_stage(documents, target):
    """A card bound to ``target`` under /Looks/mtlx, a prim that references the .mtlx documents as usdMtlx composes them."""
    stage = lit_stage()
    scope = stage.DefinePrim("/Looks/mtlx", "Scope")
    for doc in documents:
        scope.GetReferences().AddReference(doc, "/MaterialX/Materials")
    card = quad_mesh(stage, "/World/Card")
    UsdShade.MaterialBindingAPI.Apply(card.GetPrim()).GetDirectBindingRel().SetTargets([f"/Looks/mtlx/{target}"])
    return stage


@pytest.mark.filterwarnings("ignore")
def test_mtlx_documents_referenced_from_usd_are_read_with_materialx():
    pytest.importorskip("MaterialX")
    docs = [os.path.join(ASSETS, f) for f in ("plastic.mtlx", "gold.mtlx", "glass_openpbr.mtlx")]
    scene, warns = load(mtlx_stage(docs, "gold"))
    mesh = scene.meshes[0]
    np.testing.assert_allclose(mesh.albedo, [0.910751, 0.793992, 0.405919], rtol=1e-6)
    np.testing.assert_allclose([mesh.surface.metallic, mesh.surface.roughness], [1.0, 0.01], rtol=1e-6)
    assert not any("does not exist" in w for w in warns), warns
    scene, _ = load(mtlx_stage(docs, "glass"))  # open_pbr_surface
    g = scene.meshes[0].surface
    assert g.transmission == 1.0
    np.testing.assert_allclose([g.ior, g.roughness], [1.54107, 0.01625], rtol=1e-5)
    np.testing.assert_allclose(g.tint, [0.942, 1.0, 0.9884], rtol=1e-6)
    np.testing.assert_allclose(scene.meshes[0].albedo, 0.0)  # base_weight 0


@pytest.mark.filterwarnings("ignore")
def test_a_mtlx_that_does_not_parse_is_one_warning_naming_prim_and_file(tmp_path):
    pytest.importorskip("MaterialX")
    broken = tmp_path / "broken.mtlx"
    broken.write_text('<?xml version="1.0"?>\n<materialx version="1.38">\n  <standard_surface name="s" type="surfaceshader">\n')
    scene, warns = load(mtlx_stage([str(broken)], "gold"))
    hits = [w for w in warns if "broken.mtlx" in w]
    assert len(hits) == 1 and "/World/Card" in hits[0] and "does not parse" in hits[0], warns
    assert scene.meshes[0].surface is None  # shaded as if unbound
