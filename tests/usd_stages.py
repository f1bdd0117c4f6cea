"""Small in-memory USD stages for the loader tests, and a load that records SceneWarnings."""

import warnings

from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

from warpmedia.usd import SceneWarning, load_usd


def lit_stage(light=True):
    """A Y-up stage in metres with a camera at +Z looking down -Z, and a distant light unless ``light`` is False."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, "Y")
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 0, 50))
    if light:
        UsdLux.DistantLight.Define(stage, "/Sun")
    return stage


def load(stage, **kwargs):
    """(scene, [warning messages]) of load_usd."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = load_usd(stage, **kwargs)
    return scene, [str(w.message) for w in caught if issubclass(w.category, SceneWarning)]


def quad_mesh(stage, path, faces=1, scheme="none"):
    """A strip of ``faces`` unit quads along +X in the XY plane, counter-clockwise seen from +Z."""
    m = UsdGeom.Mesh.Define(stage, path)
    pts = [(x, y, 0.0) for x in range(faces + 1) for y in (0, 1)]
    m.CreatePointsAttr([Gf.Vec3f(*p) for p in pts])
    m.CreateFaceVertexCountsAttr([4] * faces)
    m.CreateFaceVertexIndicesAttr([i for f in range(faces) for i in (2 * f, 2 * f + 2, 2 * f + 3, 2 * f + 1)])
    if scheme is not None:
        m.CreateSubdivisionSchemeAttr(scheme)
    return m


def preview_material(stage, path, diffuse=(0.18, 0.18, 0.18), **inputs):
    """A UsdPreviewSurface material; ``inputs`` are further (name, Sdf type, value) triples keyed by name."""
    mat = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, path + "/Surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*diffuse))
    for name, (type_name, value) in inputs.items():
        shader.CreateInput(name, type_name).Set(value)
    mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return mat, shader


def bind(prim, material, strength=None):
    api = UsdShade.MaterialBindingAPI.Apply(prim.GetPrim() if hasattr(prim, "GetPrim") else prim)
    if strength is None:
        api.Bind(material)
    else:
        api.Bind(material, strength)
