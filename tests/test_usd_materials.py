"""Materials as authored: GeomSubset bindings and strength, displayColor, primvars by interpolation, textures."""

import numpy as np
import pytest
from pxr import Gf, Sdf, UsdGeom, UsdShade, Vt
from usd_stages import bind, lit_stage, load, preview_material, quad_mesh

from warpmedia.usd import shading


def f32(v):
    return np.array(v, dtype=np.float32).astype(np.float64)


def test_geom_subsets_bind_one_material_per_face_and_binding_strength_overrides_them():
    stage = lit_stage()
    m = quad_mesh(stage, "/World/Strip", faces=3)
    red, _ = preview_material(stage, "/Looks/Red", (1, 0, 0))
    green, _ = preview_material(stage, "/Looks/Green", (0, 1, 0))
    grey, _ = preview_material(stage, "/Looks/Grey", (0.3, 0.3, 0.3))
    bind(m, grey)
    for name, faces, mat in (("A", [2], red), ("B", [0], green)):
        subset = UsdGeom.Subset.CreateGeomSubset(m, name, UsdGeom.Tokens.face, Vt.IntArray(faces), "materialBind")
        bind(subset, mat)
    scene, _ = load(stage)
    by_colour = {tuple(mesh.albedo): mesh for mesh in scene.meshes}
    assert set(by_colour) == {(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), tuple(f32([0.3] * 3))}
    # each part holds exactly its face's two triangles, at that face's place (face f spans x in [f, f+1])
    for colour, face in (((1.0, 0.0, 0.0), 2), ((0.0, 1.0, 0.0), 0), (tuple(f32([0.3] * 3)), 1)):
        part = by_colour[colour]
        assert len(part.triangles) == 2
        np.testing.assert_allclose(part.vertices[part.triangles].reshape(-1, 3)[:, 0].min(), face)
        np.testing.assert_allclose(part.vertices[part.triangles].reshape(-1, 3)[:, 0].max(), face + 1)
    # strongerThanDescendants on an ancestor wins over the subsets' own bindings
    blue, _ = preview_material(stage, "/Looks/Blue", (0, 0, 1))
    bind(stage.GetPrimAtPath("/World"), blue, UsdShade.Tokens.strongerThanDescendants)
    scene, _ = load(stage)
    assert len(scene.meshes) == 1 and tuple(scene.meshes[0].albedo) == (0.0, 0.0, 1.0)
    assert len(scene.meshes[0].triangles) == 6


def test_constant_display_color_is_the_albedo_exactly_and_is_inherited():
    stage = lit_stage()
    m = quad_mesh(stage, "/World/Lime")
    m.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set([Gf.Vec3f(0.2, 0.8, 0.1)])
    UsdGeom.Xform.Define(stage, "/World/Group")
    UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/World/Group")).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.constant).Set([Gf.Vec3f(0.7, 0.1, 0.4)])
    quad_mesh(stage, "/World/Group/Child")
    quad_mesh(stage, "/World/Plain")
    scene, warns = load(stage)
    albedo = {mesh.name: mesh.albedo for mesh in scene.meshes}
    np.testing.assert_array_equal(albedo["/World/Lime"], f32([0.2, 0.8, 0.1]))
    np.testing.assert_array_equal(albedo["/World/Group/Child"], f32([0.7, 0.1, 0.4]))
    np.testing.assert_array_equal(albedo["/World/Plain"], [0.5, 0.5, 0.5])
    assert not warns


def test_vertex_display_color_is_kept_per_corner_and_shaded_so_without_a_warning():
    stage = lit_stage()
    colours = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)]
    for name in ("A", "B"):
        m = quad_mesh(stage, f"/World/{name}")
        m.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex).Set([Gf.Vec3f(*c) for c in colours])
    scene, warns = load(stage)
    mesh = scene.meshes[0]
    # the quad's points are 0 (0,0) 1 (0,1) 2 (1,0) 3 (1,1), its face (0, 2, 3, 1): a fan of (0, 2, 3) and (0, 3, 1)
    corner_points = [[0, 2, 3], [0, 3, 1]]
    expected_corners = np.array(colours, dtype=np.float64)[corner_points]
    np.testing.assert_array_equal(mesh.colors[mesh.color_indices], expected_corners)
    np.testing.assert_allclose(mesh.albedo, expected_corners.reshape(-1, 3).mean(axis=0))
    # the kernels interpolate the corners' colours (tests/test_shading_surfaces.py); the mean is only the stand-in
    # that light selection and the host see
    assert not any("averaged" in w for w in warns)


@pytest.mark.parametrize("interpolation", ["constant", "uniform", "vertex", "faceVarying"])
def test_indexed_st_primvar_of_every_interpolation_comes_back_per_corner(interpolation):
    stage = lit_stage()
    m = quad_mesh(stage, "/World/Strip", faces=2)  # 6 points, 2 faces, 8 corners
    n = {"constant": 1, "uniform": 2, "vertex": 6, "faceVarying": 8}[interpolation]
    values = [Gf.Vec2f(0.1 * k, 0.05 * k) for k in range(5)]
    indices = [(3 * k + 1) % 5 for k in range(n)]
    pv = UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, interpolation)
    pv.Set(values)
    pv.SetIndices(Vt.IntArray(indices))
    scene, _ = load(stage)
    mesh = scene.meshes[0]
    # triangles (face, fan corners): face 0 is corners 0..3 on points (0,2,3,1); face 1 corners 4..7 on (2,4,5,3)
    tri_face = [0, 0, 1, 1]
    tri_corners = [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]]
    face_points = [0, 2, 3, 1, 2, 4, 5, 3]
    element = {
        "constant": lambda t, c: 0,
        "uniform": lambda t, c: tri_face[t],
        "vertex": lambda t, c: face_points[c],
        "faceVarying": lambda t, c: c,
    }[interpolation]
    expected = np.array([[values[indices[element(t, c)]] for c in tri_corners[t]] for t in range(4)], dtype=np.float64)
    np.testing.assert_array_equal(mesh.uvs[mesh.uv_indices], expected)


def test_authored_normals_are_transformed_to_world_by_the_inverse_transpose():
    stage = lit_stage()
    m = quad_mesh(stage, "/World/Tilted")
    n = np.array([[0.0, 0.6, 0.8]] * 4)
    m.CreateNormalsAttr([Gf.Vec3f(*v) for v in n])
    m.SetNormalsInterpolation(UsdGeom.Tokens.faceVarying)
    UsdGeom.Xformable(m).AddScaleOp().Set(Gf.Vec3f(1, 3, 1))
    scene, _ = load(stage)
    mesh = scene.meshes[0]
    expected = n[0] / np.array([1, 3, 1])
    expected /= np.linalg.norm(expected)
    np.testing.assert_allclose(mesh.normals[mesh.normal_indices].reshape(-1, 3), np.tile(expected, (6, 1)), atol=1e-6)


def test_subdivision_meshes_are_refined_with_smooth_normals_and_one_counted_warning():
    stage = lit_stage()
    for k in range(5):
        m = quad_mesh(stage, f"/World/S{k}", scheme=None)  # unauthored: catmullClark, USD's fallback
        pv = UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
        pv.Set([Gf.Vec2f(0, 0), Gf.Vec2f(1, 0), Gf.Vec2f(1, 1), Gf.Vec2f(0, 1)])
    scene, warns = load(stage)
    mesh = scene.meshes[0]
    assert all(m.subdivision == "catmullClark" and m.normals is not None for m in scene.meshes)
    # two levels: 16 quads, 32 triangles; a flat quad stays flat, its corners stay put (edgeAndCorner)
    assert len(mesh.triangles) == 32
    np.testing.assert_allclose(mesh.vertices[:, 2], 0.0)
    np.testing.assert_allclose(mesh.vertices.min(axis=0), [0, 0, 0])
    np.testing.assert_allclose(mesh.vertices.max(axis=0), [1, 1, 0])
    np.testing.assert_allclose(mesh.normals[mesh.normal_indices].reshape(-1, 3), np.tile([0, 0, 1], (96, 1)))
    # the face-varying uvs refine bilinearly: on this unit quad they equal the positions' (x, y)
    corners = mesh.vertices[mesh.triangles].reshape(-1, 3)[:, :2]
    np.testing.assert_allclose(mesh.uvs[mesh.uv_indices].reshape(-1, 2), corners, atol=1e-7)
    sub = [w for w in warns if "subdivision" in w]
    assert len(sub) == 1 and "5 meshes" in sub[0] and "/World/S0" in sub[0] and "refined 2 levels" in sub[0]


def test_loop_subdivision_says_it_is_refined_by_catmull_clark_rules():
    stage = lit_stage()
    quad_mesh(stage, "/World/Tri", scheme="loop")
    quad_mesh(stage, "/World/Quad", scheme=None)
    _, warns = load(stage)
    loop = [w for w in warns if "loop subdivision" in w]
    assert len(loop) == 1 and "/World/Tri" in loop[0] and "Catmull-Clark" in loop[0]


def test_catmull_clark_moves_a_cube_s_corners_to_five_ninths():
    """One level on a closed cube of half-size 1: each corner goes to (F + 2R + (n - 3) P) / n = 5/9 of the way."""
    from warpmedia.usd.geometry import catmull_clark

    points = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    faces = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    new, counts, indices, _, parent = catmull_clark(points, [4] * 6, sum(faces, []))
    np.testing.assert_allclose(new[:8], points * 5 / 9)
    assert len(new) == 8 + 12 + 6 and len(counts) == 24 and np.all(np.bincount(parent) == 4)
    # edge points of a closed cube: (a + b + f0 + f1) / 4, e.g. the edge (0, 1) along z at x = y = -1
    np.testing.assert_allclose(new[8:20][np.all(np.isclose(new[8:20][:, :2], [-0.75, -0.75]), axis=1)], [[-0.75, -0.75, 0.0]])


def test_subdivision_beyond_the_face_budget_keeps_the_control_mesh(monkeypatch):
    monkeypatch.setattr("warpmedia.usd.meshes.SUBDIVISION_FACE_BUDGET", 3)
    stage = lit_stage()
    quad_mesh(stage, "/World/Big", scheme="catmullClark")
    scene, warns = load(stage)
    assert len(scene.meshes[0].triangles) == 2
    assert any("too large to refine" in w for w in warns)


def textured_stage(tmp_path, texels, file_name="tex.png", fallback=None, emissive_value=None, transform=False):
    """A quad whose diffuseColor (or emissiveColor, if ``emissive_value``) reads a UsdUVTexture of ``texels``."""
    stage = lit_stage()
    m = quad_mesh(stage, "/World/Card")
    path = tmp_path / file_name
    if texels is not None:
        import OpenImageIO as oiio

        h, w, c = texels.shape
        buf = oiio.ImageBuf(oiio.ImageSpec(w, h, c, oiio.UINT8))
        buf.set_pixels(oiio.ROI(0, w, 0, h), texels.astype(np.uint8))
        assert buf.write(str(path))
    mat, surface = preview_material(stage, "/Looks/Tex")
    tex = UsdShade.Shader.Define(stage, "/Looks/Tex/Image")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(path))
    tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("clamp")
    tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(0.5, 0.5, 0.5, 1))
    tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(0.1, 0, 0, 0))
    if fallback is not None:
        tex.CreateInput("fallback", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*fallback))
    reader = UsdShade.Shader.Define(stage, "/Looks/Tex/St")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("uv")
    st_source = reader.ConnectableAPI(), "result"
    if transform:
        xf = UsdShade.Shader.Define(stage, "/Looks/Tex/Xf")
        xf.CreateIdAttr("UsdTransform2d")
        xf.CreateInput("in", Sdf.ValueTypeNames.Float2).ConnectToSource(*st_source)
        xf.CreateInput("scale", Sdf.ValueTypeNames.Float2).Set(Gf.Vec2f(2, 3))
        xf.CreateInput("rotation", Sdf.ValueTypeNames.Float).Set(90.0)
        xf.CreateInput("translation", Sdf.ValueTypeNames.Float2).Set(Gf.Vec2f(0.5, 0.25))
        st_source = xf.ConnectableAPI(), "result"
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(*st_source)
    tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    if emissive_value is not None:
        surface.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*emissive_value))
        surface.GetInput("emissiveColor").ConnectToSource(tex.ConnectableAPI(), "rgb")
    else:
        surface.GetInput("diffuseColor").ConnectToSource(tex.ConnectableAPI(), "rgb")
    bind(m, mat)
    return stage


TEXELS = np.array([[[255, 0, 0], [0, 128, 0]], [[0, 0, 64], [200, 200, 200]]])


def srgb_decoded_mean(texels):
    c = texels.reshape(-1, 3) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).mean(axis=0)


def test_texture_stand_in_is_its_srgb_decoded_mean_with_scale_and_bias_and_all_fields_kept(tmp_path):
    pytest.importorskip("OpenImageIO")
    stage = textured_stage(tmp_path, TEXELS, transform=True)
    card = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/World/Card"))
    uv = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    card.CreatePrimvar("uv", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying).Set([Gf.Vec2f(*c) for c in uv])
    card.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.constant).Set([Gf.Vec2f(9, 9)])
    scene, warns = load(stage)
    mesh = scene.meshes[0]
    # the texture reads primvar "uv", so the mesh keeps that set, not st: fan corners (0, 1, 2) and (0, 2, 3)
    np.testing.assert_array_equal(mesh.uvs[mesh.uv_indices], np.array(uv)[[[0, 1, 2], [0, 2, 3]]])
    expected = srgb_decoded_mean(TEXELS) * 0.5 + np.array([0.1, 0, 0])
    np.testing.assert_allclose(mesh.albedo, expected, rtol=1e-6)
    tex = mesh.textures["diffuseColor"]
    assert (tex.file, tex.wrap_s, tex.wrap_t, tex.st_primvar, tex.source_color_space) == (str(tmp_path / "tex.png"), "clamp", "useMetadata", "uv", "auto")
    # UsdTransform2d: scale (2, 3), then rotate 90 degrees counter-clockwise, then translate (0.5, 0.25)
    np.testing.assert_allclose(np.array([1.0, 0.0, 1.0]) @ tex.st_transform, [0.5, 2.25, 1.0], atol=1e-6)
    # textures are looked up in the kernels now, in the uv set they read: nothing approximated, nothing warned
    assert not any("mean colour" in w or "primvars:st" in w or "uv set" in w for w in warns)


def test_a_missing_texture_uses_its_fallback_else_the_input_value(tmp_path):
    scene, warns = load(textured_stage(tmp_path, None, "missing.png", fallback=(0.2, 0.4, 0.6, 1)))
    np.testing.assert_allclose(scene.meshes[0].albedo, f32([0.2, 0.4, 0.6]))
    assert any("/Looks/Tex/Image" in w and "not found" in w for w in warns)
    scene, _ = load(textured_stage(tmp_path, None, "missing.png"))
    np.testing.assert_allclose(scene.meshes[0].albedo, f32([0.18] * 3))


def test_without_openimageio_the_fallback_stands_in(tmp_path, monkeypatch):
    pytest.importorskip("OpenImageIO")
    stage = textured_stage(tmp_path, TEXELS, fallback=(0.3, 0.2, 0.1, 1))
    monkeypatch.setattr(shading, "image_mean", lambda path, space: None)
    monkeypatch.setattr(shading, "have_image_library", lambda: False)
    scene, warns = load(stage)
    np.testing.assert_allclose(scene.meshes[0].albedo, f32([0.3, 0.2, 0.1]))
    assert any("without OpenImageIO" in w for w in warns)


def test_a_connected_emissive_color_takes_the_texture_not_its_authored_value(tmp_path):
    pytest.importorskip("OpenImageIO")
    dark = np.full((2, 2, 3), 0)
    scene, _ = load(textured_stage(tmp_path, dark, emissive_value=(1, 1, 1)))
    mesh = scene.meshes[0]
    # the texture is black: scale 0.5, bias (0.1, 0, 0), so the emission is (0.1, 0, 0), not white
    np.testing.assert_allclose(mesh.emission, [0.1, 0.0, 0.0], atol=1e-7)
    assert "emissiveColor" in mesh.textures


def test_cut_outs_and_partial_opacity_warn_once_with_a_count():
    stage = lit_stage()
    cut, _ = preview_material(stage, "/Looks/Leaf", opacity=(Sdf.ValueTypeNames.Float, 0.2), opacityThreshold=(Sdf.ValueTypeNames.Float, 0.5))
    for k in range(3):
        bind(quad_mesh(stage, f"/World/Leaf{k}"), cut)
    scene, warns = load(stage)
    # a constant opacity under its threshold cuts the whole mesh out, in the kernels: no warning
    assert not any("cut-outs" in w for w in warns)
    assert all(m.opacity == pytest.approx(0.2) and m.opacity_threshold == 0.5 for m in scene.meshes)


def test_a_binding_to_a_missing_material_and_a_material_without_surface_warn_once_each():
    stage = lit_stage()
    empty = UsdGeom.Scope.Define(stage, "/Looks")
    hollow = UsdShade.Material.Define(stage, "/Looks/Hollow")
    assert empty
    for k in range(3):
        m = quad_mesh(stage, f"/World/Lost{k}")
        UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).GetDirectBindingRel().SetTargets(["/Looks/Gone"])
    bind(quad_mesh(stage, "/World/Plain"), hollow)
    scene, warns = load(stage)
    lost = [w for w in warns if "does not exist" in w]
    assert len(lost) == 1 and "3 prims" in lost[0] and "/World/Lost0" in lost[0]
    assert any("/Looks/Hollow" in w and "without a surface shader" in w for w in warns)
    assert all(tuple(m.albedo) == (0.5, 0.5, 0.5) for m in scene.meshes)


def test_per_vertex_display_opacity_is_kept_per_corner_and_warned_as_partial_opacity():
    stage = lit_stage()
    m = quad_mesh(stage, "/World/Veil")
    m.CreateDisplayOpacityPrimvar(UsdGeom.Tokens.vertex).Set([0.1, 0.2, 0.3, 0.4])
    scene, warns = load(stage)
    mesh = scene.meshes[0]
    np.testing.assert_allclose(mesh.opacities[mesh.opacity_indices][..., 0], f32([[0.1, 0.3, 0.4], [0.1, 0.4, 0.2]]))
    assert any("/World/Veil" in w and "partial opacity" in w for w in warns)


def test_interpolate_boundary_edge_only_rounds_the_corners_that_edge_and_corner_keeps():
    from warpmedia.usd.geometry import catmull_clark

    quad = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float64)
    kept = catmull_clark(quad, [4], [0, 1, 2, 3])[0]
    rounded = catmull_clark(quad, [4], [0, 1, 2, 3], sharp_corners=False)[0]
    np.testing.assert_allclose(kept[0], [0, 0, 0])
    np.testing.assert_allclose(rounded[0], [0.125, 0.125, 0])  # 3/4 P + 1/8 of its two boundary neighbours
    stage = lit_stage()
    m = quad_mesh(stage, "/World/Soft", scheme="catmullClark")
    m.CreateInterpolateBoundaryAttr(UsdGeom.Tokens.edgeOnly)
    scene, _ = load(stage)
    nearest = np.linalg.norm(scene.meshes[0].vertices[:, :2], axis=1).min()
    np.testing.assert_allclose(nearest, np.hypot(0.15625, 0.15625))  # the corner after two levels, by hand
