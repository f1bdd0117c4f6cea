"""A real asset from github:usd-wg/assets (the Mini Car Kit's sedan body): its GeomSubset materials, as pxr resolves them."""

import os

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdShade
from usd_stages import load

SEDAN = os.path.join(os.path.dirname(__file__), "assets", "usd-wg", "Vehicles", "USD_Mini_Car_Kit", "assets", "vehicles", "sedan", "asset", "sedanBodyAsset.usda")


def texture_colour(shader):
    """The mean linear colour of the 8-bit sRGB texture connected to a shader's diffuseColor."""
    import OpenImageIO as oiio

    source = shader.GetInput("diffuseColor").GetConnectedSources()[0][0].source
    path = source.GetInput("file").Get().resolvedPath
    buf = oiio.ImageBuf(path)
    assert buf.read(force=True), path
    c = np.asarray(buf.get_pixels(oiio.UINT8)).reshape(-1, 3) / 255.0
    return tuple(np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).mean(axis=0))


def test_the_sedan_body_gets_each_subset_s_authored_colour_on_its_own_faces():
    pytest.importorskip("OpenImageIO")
    stage = Usd.Stage.Open(SEDAN)
    from pxr import UsdLux

    UsdGeom.Camera.Define(stage, "/Cam").AddTranslateOp().Set((0, 100, 600))
    UsdLux.DistantLight.Define(stage, "/Sun")
    scene, warns = load(stage)
    # what pxr says: each materialBind subset's faces, and the diffuseColor of the material bound to it
    expected = {}
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        counts = np.array(UsdGeom.Mesh(prim).GetFaceVertexCountsAttr().Get())
        for subset in UsdShade.MaterialBindingAPI(prim).GetMaterialBindSubsets():
            material, _ = UsdShade.MaterialBindingAPI(subset.GetPrim()).ComputeBoundMaterial()
            shader = material.ComputeSurfaceSource()[0]
            colour = texture_colour(shader)
            triangles = int(np.sum(counts[np.array(subset.GetIndicesAttr().Get())] - 2))
            expected[colour] = expected.get(colour, 0) + triangles
    assert len(expected) >= 4  # the body has red, window, lights and grey parts
    got = {}
    for mesh in scene.meshes:
        key = min(expected, key=lambda c: np.abs(np.array(c) - mesh.albedo).max())
        np.testing.assert_allclose(mesh.albedo, key, rtol=1e-9)
        got[key] = got.get(key, 0) + len(mesh.triangles)
    assert got == expected
    assert not [w for w in warns if "subset" in w.lower()]
