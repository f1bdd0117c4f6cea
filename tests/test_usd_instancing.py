"""PointInstancers and native instances: counts and world bounds against pxr's own BBoxCache, shared geometry."""

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt
from usd_stages import lit_stage, load

CUBE_TRIANGLES = 12


def world_range(stage, prim):
    cache = UsdGeom.BBoxCache(Usd.TimeCode.Default(), [UsdGeom.Tokens.default_, UsdGeom.Tokens.render])
    r = cache.ComputeWorldBound(prim).ComputeAlignedRange()
    return np.array(r.GetMin()), np.array(r.GetMax())


def instancer_stage(quat_type=Gf.Quath):
    """An instancer, moved and rotated itself, with a cube and a sphere prototype (each under a moved Xform), 5 instances."""
    stage = lit_stage()
    pi = UsdGeom.PointInstancer.Define(stage, "/World/Instancer")
    pi.AddTranslateOp().Set(Gf.Vec3d(10, 0, 0))
    pi.AddRotateYOp().Set(30.0)
    cube_root = UsdGeom.Xform.Define(stage, "/World/Instancer/Prototypes/CubeProto")
    cube_root.AddTranslateOp().Set(Gf.Vec3d(0, 1, 0))
    UsdGeom.Cube.Define(stage, "/World/Instancer/Prototypes/CubeProto/Cube").CreateSizeAttr(1.0)
    ball_root = UsdGeom.Xform.Define(stage, "/World/Instancer/Prototypes/BallProto")
    UsdGeom.Sphere.Define(stage, "/World/Instancer/Prototypes/BallProto/Ball").CreateRadiusAttr(0.5)
    pi.CreatePrototypesRel().SetTargets([cube_root.GetPath(), ball_root.GetPath()])
    pi.CreateProtoIndicesAttr(Vt.IntArray([0, 1, 0, 0, 1]))
    pi.CreatePositionsAttr([Gf.Vec3f(i * 3.0, 0, 0) for i in range(5)])
    rotations = [Gf.Rotation(Gf.Vec3d(0, 0, 1), 20.0 * i).GetQuat() for i in range(5)]
    if quat_type is Gf.Quath:
        pi.CreateOrientationsAttr([Gf.Quath(q.GetReal(), *q.GetImaginary()) for q in rotations])
    else:  # the float-precision twin (USD 24.11+)
        pi.CreateOrientationsfAttr([Gf.Quatf(q.GetReal(), *q.GetImaginary()) for q in rotations])
    pi.CreateScalesAttr([Gf.Vec3f(1 + i, 1, 2) for i in range(5)])
    return stage, pi


def cube_meshes(scene):
    return [m for m in scene.meshes if "/Cube" in m.name]


def test_point_instancer_places_every_instance_as_pxr_computes_it():
    for quat_type in (Gf.Quath, Gf.Quatf):
        stage, pi = instancer_stage(quat_type)
        UsdGeom.Xformable(pi).ClearXformOpOrder()  # pxr's per-instance bounds are tight only under an unrotated instancer
        UsdGeom.Xformable(pi).AddTranslateOp(opSuffix="moved").Set(Gf.Vec3d(10, 0, 0))
        scene, warns = load(stage)
        cubes = cube_meshes(scene)
        assert len(cubes) == 1 and cubes[0].instances == 3
        assert len(cubes[0].triangles) == 3 * CUBE_TRIANGLES
        balls = [m for m in scene.meshes if "/Ball" in m.name]
        assert len(balls) == 1 and balls[0].instances == 2
        # each cube instance's vertices span exactly pxr's bound of that instance (ids 0, 2, 3)
        cache = UsdGeom.BBoxCache(Usd.TimeCode.Default(), [UsdGeom.Tokens.default_])
        bounds = cache.ComputePointInstanceWorldBounds(pi, [0, 2, 3])
        per_instance = cubes[0].vertices.reshape(3, 8, 3)
        for box, verts in zip(bounds, per_instance):
            r = box.ComputeAlignedRange()
            np.testing.assert_allclose(verts.min(axis=0), np.array(r.GetMin()), atol=1e-5)
            np.testing.assert_allclose(verts.max(axis=0), np.array(r.GetMax()), atol=1e-5)
        # the prototypes are not drawn at their own places: all geometry is within the instancer's bound
        # (the spheres are tessellated inside pxr's bounds of the true spheres)
        lo, hi = world_range(stage, pi.GetPrim())
        allv = np.concatenate([m.vertices for m in scene.meshes])
        assert np.all(allv.min(axis=0) >= lo - 1e-5) and np.all(allv.max(axis=0) <= hi + 1e-5)
        assert len(scene.meshes) == 2


def test_instances_under_a_rotated_instancer_compose_as_usdgeom_specifies():
    """protoXform, then scale, orientation, position, then the instancer's own transform (row vectors)."""
    stage, pi = instancer_stage()
    scene, _ = load(stage)
    cube = cube_meshes(scene)[0]
    proto = np.array(UsdGeom.Xformable(stage.GetPrimAtPath("/World/Instancer/Prototypes/CubeProto")).GetLocalTransformation())
    world = np.array(UsdGeom.Xformable(pi).ComputeLocalToWorldTransform(Usd.TimeCode.Default()))
    corners = np.array([[x, y, z, 1.0] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    positions, orientations, scales = pi.GetPositionsAttr().Get(), pi.GetOrientationsAttr().Get(), pi.GetScalesAttr().Get()
    assert orientations is not None
    for verts, i in zip(cube.vertices.reshape(3, 8, 3), [0, 2, 3]):
        s = np.array(Gf.Matrix4d().SetScale(Gf.Vec3d(scales[i])))
        r = np.array(Gf.Matrix4d().SetRotate(Gf.Quatd(orientations[i].GetReal(), Gf.Vec3d(orientations[i].GetImaginary()))))
        t = np.array(Gf.Matrix4d().SetTranslate(Gf.Vec3d(positions[i])))
        expected = (corners @ proto @ s @ r @ t @ world)[:, :3]
        np.testing.assert_allclose(np.sort(verts, axis=0), np.sort(expected, axis=0), atol=1e-3)  # quath: 3 digits


def test_invisible_and_inactive_ids_are_masked():
    stage, pi = instancer_stage()
    pi.CreateInvisibleIdsAttr(Vt.Int64Array([2]))
    pi.DeactivateId(3)
    scene, _ = load(stage)
    cubes = cube_meshes(scene)
    assert cubes[0].instances == 1  # cubes were ids 0, 2, 3
    expected = np.array(pi.ComputeInstanceTransformsAtTime(Usd.TimeCode.Default(), Usd.TimeCode.Default()))
    assert len(expected) == 3


def test_per_instance_primvars_are_named_in_a_warning_and_constant_ones_are_not():
    stage, pi = instancer_stage()
    colors = UsdGeom.PrimvarsAPI(pi).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.vertex)
    colors.Set([Gf.Vec3f(1, 0, 0)] * 5)
    _, warned = load(stage)
    assert [w for w in warned if "per-instance primvars (displayColor)" in w and "/World/Instancer" in w]
    colors.SetInterpolation(UsdGeom.Tokens.constant)
    _, warned = load(stage)
    assert not [w for w in warned if "per-instance" in w]


def test_nested_instancers_multiply():
    stage = lit_stage()
    outer = UsdGeom.PointInstancer.Define(stage, "/Outer")
    inner_root = UsdGeom.Xform.Define(stage, "/Outer/Protos/Row")
    inner = UsdGeom.PointInstancer.Define(stage, "/Outer/Protos/Row/Inner")
    UsdGeom.Cube.Define(stage, "/Outer/Protos/Row/Inner/Protos/Cube").CreateSizeAttr(0.5)
    inner.CreatePrototypesRel().SetTargets(["/Outer/Protos/Row/Inner/Protos/Cube"])
    inner.CreateProtoIndicesAttr([0, 0, 0])
    inner.CreatePositionsAttr([Gf.Vec3f(i, 0, 0) for i in range(3)])
    outer.CreatePrototypesRel().SetTargets([inner_root.GetPath()])
    outer.CreateProtoIndicesAttr([0, 0])
    outer.CreatePositionsAttr([Gf.Vec3f(0, 0, 0), Gf.Vec3f(0, 5, 0)])
    outer.CreateScalesAttr([Gf.Vec3f(1, 1, 1), Gf.Vec3f(2, 2, 2)])
    scene, _ = load(stage)
    assert sum(m.instances for m in scene.meshes) == 6
    allv = np.concatenate([m.vertices for m in scene.meshes])
    lo, hi = world_range(stage, outer.GetPrim())
    np.testing.assert_allclose(allv.min(axis=0), lo, atol=1e-5)
    np.testing.assert_allclose(allv.max(axis=0), hi, atol=1e-5)


def test_native_instances_share_one_geometry_and_mirrored_ones_keep_outward_winding():
    stage = lit_stage()
    stage.CreateClassPrim("/Asset")  # abstract: not drawn itself
    UsdGeom.Cube.Define(stage, "/Asset/Box").CreateSizeAttr(2.0)
    places = [((0, 0, 0), (1, 1, 1)), ((5, 0, 0), (1, 2, 1)), ((-5, 0, 0), (-1, 1, 1))]
    for k, (t, s) in enumerate(places):
        x = UsdGeom.Xform.Define(stage, f"/World/I{k}")
        x.AddTranslateOp().Set(Gf.Vec3d(*t))
        x.AddScaleOp().Set(Gf.Vec3f(*s))
        x.GetPrim().GetReferences().AddInternalReference("/Asset")
        x.GetPrim().SetInstanceable(True)
    scene, _ = load(stage)
    assert sum(m.instances for m in scene.meshes) == 3
    assert len(scene.meshes) == 2  # the two unmirrored instances share one mesh; the mirrored one has its own
    for k in range(3):
        lo, hi = world_range(stage, stage.GetPrimAtPath(f"/World/I{k}"))
        assert any(np.allclose(v.min(axis=0), lo) and np.allclose(v.max(axis=0), hi) for m in scene.meshes for v in m.vertices.reshape(-1, 8, 3))
    for m in scene.meshes:
        for v in m.vertices.reshape(-1, 8, 3):
            tri = v[(m.triangles % 8)[:CUBE_TRIANGLES]]
            centre = v.mean(axis=0)
            signed = np.einsum("ij,ij->i", tri[:, 0] - centre, np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
            assert np.all(signed > 0)  # every face's normal points away from the box's centre


def test_skinned_meshes_are_posed_by_usdskel_at_the_load_time():
    """One joint, bound at the identity, animated to a translation of (t, 2t, 0) and a 90 degree turn about Z at t = 1."""
    from pxr import UsdSkel

    stage = lit_stage()
    root = UsdSkel.Root.Define(stage, "/Rig")
    root.AddTranslateOp().Set(Gf.Vec3d(0, 0, -3))
    skel = UsdSkel.Skeleton.Define(stage, "/Rig/Skel")
    skel.CreateJointsAttr(["root"])
    skel.CreateBindTransformsAttr([Gf.Matrix4d(1)])
    skel.CreateRestTransformsAttr([Gf.Matrix4d(1)])
    anim = UsdSkel.Animation.Define(stage, "/Rig/Skel/Anim")
    anim.CreateJointsAttr(["root"])
    for t in (0.0, 1.0):
        anim.CreateTranslationsAttr().Set([Gf.Vec3f(t, 2 * t, 0)], t)
        anim.CreateRotationsAttr().Set([Gf.Quatf(Gf.Rotation(Gf.Vec3d(0, 0, 1), 90.0 * t).GetQuat())], t)
        anim.CreateScalesAttr().Set([Gf.Vec3h(1, 1, 1)], t)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    mesh = UsdGeom.Mesh.Define(stage, "/Rig/Body")
    points = [(1, 0, 0), (2, 0, 0), (2, 1, 0), (1, 1, 0)]
    mesh.CreatePointsAttr(points)
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateSubdivisionSchemeAttr("none")
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(constant=True, elementSize=1).Set([0])
    binding.CreateJointWeightsPrimvar(constant=True, elementSize=1).Set([1.0])
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1))
    scene, warns = load(stage, time=1.0)
    # (x, y, z) -> (-y, x, z) + (1, 2, 0), then the SkelRoot's move by (0, 0, -3)
    expected = np.array([(-y + 1, x + 2, z - 3) for x, y, z in points], dtype=np.float64)
    np.testing.assert_allclose(np.sort(scene.meshes[0].vertices, axis=0), np.sort(expected, axis=0), atol=1e-6)
    assert not any("rest pose" in w for w in warns)


def test_a_prototype_outside_its_instancer_is_drawn_only_as_its_instances_at_their_time():
    stage = lit_stage()
    UsdGeom.Cube.Define(stage, "/Library/Box").CreateSizeAttr(1.0)  # not under the instancer
    pi = UsdGeom.PointInstancer.Define(stage, "/World/Scatter")
    pi.CreatePrototypesRel().SetTargets(["/Library/Box"])
    pi.CreateProtoIndicesAttr([0, 0])
    positions = pi.CreatePositionsAttr()
    positions.Set([Gf.Vec3f(0, 0, 0), Gf.Vec3f(2, 0, 0)], 0.0)  # only time samples
    positions.Set([Gf.Vec3f(0, 4, 0), Gf.Vec3f(2, 4, 0)], 10.0)
    scene, _ = load(stage, time=5.0)
    (mesh,) = scene.meshes
    assert mesh.instances == 2
    np.testing.assert_allclose(mesh.vertices.min(axis=0), [-0.5, 1.5, -0.5])
    np.testing.assert_allclose(mesh.vertices.max(axis=0), [2.5, 2.5, 0.5])


def test_lights_inside_prototypes_are_named_in_a_warning():
    stage = lit_stage()
    pi = UsdGeom.PointInstancer.Define(stage, "/World/Lamps")
    UsdGeom.Cube.Define(stage, "/World/Lamps/Proto/Shade")
    from pxr import UsdLux

    UsdLux.SphereLight.Define(stage, "/World/Lamps/Proto/Bulb")
    pi.CreatePrototypesRel().SetTargets(["/World/Lamps/Proto"])
    pi.CreateProtoIndicesAttr([0, 0, 0])
    pi.CreatePositionsAttr([Gf.Vec3f(i, 0, 0) for i in range(3)])
    scene, warns = load(stage)
    assert sum(m.instances for m in scene.meshes) == 3 and len(scene.lights) == 1  # the stage's own distant light
    bulb = [w for w in warns if "/World/Lamps/Proto/Bulb" in w]
    assert len(bulb) == 1 and "3 instances" in bulb[0] and "not instanced" in bulb[0]


def test_native_instances_of_a_fog_box_share_one_medium():
    from pxr import Sdf, UsdShade

    stage = lit_stage()
    stage.CreateClassPrim("/Puff")
    UsdGeom.Cube.Define(stage, "/Puff/Box").CreateSizeAttr(1.0)
    mat = UsdShade.Material.Define(stage, "/Puff/Smoke")
    vdf = UsdShade.Shader.Define(stage, "/Puff/Smoke/Vdf")
    vdf.CreateIdAttr("ND_anisotropic_vdf")
    vdf.CreateInput("scattering", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(1, 1, 1))
    mat.CreateVolumeOutput().ConnectToSource(vdf.ConnectableAPI(), "volume")
    UsdShade.MaterialBindingAPI.Apply(stage.GetPrimAtPath("/Puff/Box")).Bind(mat)
    for k in range(3):
        x = UsdGeom.Xform.Define(stage, f"/World/Puff{k}")
        x.AddTranslateOp().Set(Gf.Vec3d(3 * k, 0, 0))
        x.GetPrim().GetReferences().AddInternalReference("/Puff")
        x.GetPrim().SetInstanceable(True)
    scene, _ = load(stage)
    (boundary,) = scene.meshes
    assert len(scene.media) == 1 and boundary.interior_medium == 0 and boundary.instances == 3
