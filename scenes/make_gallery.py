"""Write the gallery of USD scenes in this folder (and, with --previews, their PNG previews).

    python scenes/make_gallery.py              # the .usda files
    python scenes/make_gallery.py --previews   # and previews/NAME.png, rendered by warpmedia

Every stage is in metres (metersPerUnit = 1), Y up. Media follow the MaterialX
convention of docs/usd-conventions.md: a Material whose outputs:volume is an
ND_anisotropic_vdf shader, bound to a UsdVol.Volume for fog everywhere or to a
closed gprim for a bounded medium. ``sedan_in_fog`` and ``sedan_under_dome``
reference pieces of a real asset (usd-wg's Mini Car Kit, Apache-2.0) shipped in
tests/assets/usd-wg.
"""

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, UsdShade, UsdVol

HERE = os.path.dirname(os.path.abspath(__file__))

GALLERY = {}


def scene(name, description, registry=GALLERY):
    def register(build):
        registry[name] = (description, build)
        return build

    return register


# ---------------------------------------------------------------------------
# authoring helpers
# ---------------------------------------------------------------------------


def new_stage(path, width, height):
    stage = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    settings = UsdRender.Settings.Define(stage, "/Render/Settings")
    settings.CreateResolutionAttr(Gf.Vec2i(width, height))
    stage.SetMetadata("renderSettingsPrimPath", "/Render/Settings")
    return stage, settings


def look_at_matrix(eye, target, up=(0.0, 1.0, 0.0)):
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    true_up = np.cross(back, right)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3], m[3, :3] = right, true_up, back, eye
    return Gf.Matrix4d(*m.reshape(-1).tolist())


def set_transform(prim, matrix):
    xf = UsdGeom.Xformable(prim)
    xf.ClearXformOpOrder()
    xf.AddTransformOp().Set(matrix)


def aim_matrix(position, direction, up=(0.0, 1.0, 0.0)):
    """A frame at ``position`` whose local -Z points along ``direction`` (how UsdLux lights emit)."""
    d = np.asarray(direction, float)
    d /= np.linalg.norm(d)
    up = np.asarray(up, float)
    if abs(np.dot(up, d)) > 0.99:
        up = np.array([1.0, 0.0, 0.0])
    return look_at_matrix(position, np.asarray(position, float) + d, up)


def camera(stage, settings, eye, target, focal=35.0, h_ap=36.0, v_ap=24.0, path="/World/Camera"):
    cam = UsdGeom.Camera.Define(stage, path)
    cam.CreateFocalLengthAttr(focal)
    cam.CreateHorizontalApertureAttr(h_ap)
    cam.CreateVerticalApertureAttr(v_ap)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.01, 1000.0))
    set_transform(cam.GetPrim(), look_at_matrix(eye, target))
    settings.CreateCameraRel().SetTargets([cam.GetPath()])
    return cam


def surface_material(stage, path, diffuse, emissive=(0.0, 0.0, 0.0)):
    mat = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, path + "/PreviewSurface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*diffuse))
    shader.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*emissive))
    mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return mat


def medium_material(stage, path, absorption, scattering, anisotropy):
    """A homogeneous medium, coefficients per metre."""
    mat = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, path + "/Medium")
    shader.CreateIdAttr("ND_anisotropic_vdf")
    shader.CreateInput("absorption", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*absorption))
    shader.CreateInput("scattering", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*scattering))
    shader.CreateInput("anisotropy", Sdf.ValueTypeNames.Float).Set(float(anisotropy))
    mat.CreateVolumeOutput().ConnectToSource(shader.ConnectableAPI(), "volume")
    return mat


def bind(prim, material):
    UsdShade.MaterialBindingAPI.Apply(prim.GetPrim() if hasattr(prim, "GetPrim") else prim).Bind(material)


def global_fog(stage, absorption, scattering, anisotropy, path="/World/Fog"):
    vol = UsdVol.Volume.Define(stage, path)
    bind(vol, medium_material(stage, "/World/Materials/FogMedium", absorption, scattering, anisotropy))
    return vol


def mesh(stage, path, points, faces, material=None):
    m = UsdGeom.Mesh.Define(stage, path)
    m.CreatePointsAttr([Gf.Vec3f(*map(float, p)) for p in points])
    m.CreateFaceVertexCountsAttr([len(f) for f in faces])
    m.CreateFaceVertexIndicesAttr([int(i) for f in faces for i in f])
    m.CreateSubdivisionSchemeAttr("none")
    if material is not None:
        bind(m, material)
    return m


def floor(stage, size=20.0, y=0.0, material=None, path="/World/Floor"):
    h = size / 2
    return mesh(stage, path, [(-h, y, -h), (-h, y, h), (h, y, h), (h, y, -h)], [(0, 1, 2, 3)], material)


def box(stage, path, lo, hi, material=None, inward=False):
    """An axis-aligned box mesh of quads, normals outward (or inward for a room)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    pts = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0), (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (3, 7, 6, 2), (0, 4, 7, 3), (1, 2, 6, 5)]
    if inward:
        faces = [f[::-1] for f in faces]
    return mesh(stage, path, pts, faces, material)


def cube(stage, path, scale, center):
    """A UsdGeom.Cube of unit size, scaled and placed."""
    prim = UsdGeom.Cube.Define(stage, path)
    prim.CreateSizeAttr(1.0)
    m = Gf.Matrix4d(1.0)
    m.SetScale(Gf.Vec3d(*scale))
    m.SetTranslateOnly(Gf.Vec3d(*center))
    set_transform(prim.GetPrim(), m)
    return prim


def icosphere(subdivisions):
    t = (1 + 5**0.5) / 2
    verts = [np.array(v, float) / np.linalg.norm(v) for v in
             [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]]
    faces = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
             [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    for _ in range(subdivisions):
        cache, out = {}, []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            out += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        faces = out
    return np.array(verts), faces


def rect_light(stage, path, position, direction, width, height, intensity, color=(1.0, 1.0, 1.0), up=(0.0, 1.0, 0.0)):
    light = UsdLux.RectLight.Define(stage, path)
    light.CreateWidthAttr(width)
    light.CreateHeightAttr(height)
    light.CreateIntensityAttr(intensity)
    light.CreateColorAttr(Gf.Vec3f(*color))
    set_transform(light.GetPrim(), aim_matrix(position, direction, up))
    return light


# ---------------------------------------------------------------------------
# the gallery
# ---------------------------------------------------------------------------


@scene("isotropic_fog", "The paper's isotropic setting: a rect lamp in fog above a floor (g = 0).")
def isotropic_fog(path):
    stage, settings = new_stage(path, 320, 240)
    camera(stage, settings, eye=(0.0, 1.6, 6.0), target=(0.0, 1.2, 0.0))
    floor(stage, material=surface_material(stage, "/World/Materials/Floor", (0.6, 0.6, 0.6)))
    rect_light(stage, "/World/Lamp", (0.0, 2.6, 0.0), (0.25, -1.0, 0.0), 1.0, 1.0, intensity=40.0)
    global_fog(stage, absorption=(0.05, 0.05, 0.05), scattering=(0.25, 0.25, 0.25), anisotropy=0.0)
    return stage


@scene("anisotropic_fog", "The anisotropic setting: g = 0.9 fog and a tilted rect light facing the camera, the stress case for point-normal sampling.")
def anisotropic_fog(path):
    stage, settings = new_stage(path, 320, 240)
    camera(stage, settings, eye=(0.0, 1.2, 5.0), target=(0.0, 1.4, 0.0))
    floor(stage, material=surface_material(stage, "/World/Materials/Floor", (0.5, 0.5, 0.5)))
    # tilted 60 degrees from straight down, toward the camera: its light runs along the view rays
    tilt = np.radians(60.0)
    rect_light(stage, "/World/Lamp", (0.6, 2.6, -1.5), (0.0, -np.cos(tilt), np.sin(tilt)), 1.0, 1.0, intensity=30.0)
    global_fog(stage, absorption=(0.2, 0.2, 0.2), scattering=(0.5, 0.5, 0.5), anisotropy=0.9)
    return stage


@scene("mesh_light_box", "A mesh light (an emissive icosphere of 320 triangles) inside a box of smoke, on a floor.")
def mesh_light_box(path):
    stage, settings = new_stage(path, 320, 240)
    camera(stage, settings, eye=(2.2, 1.8, 4.2), target=(0.0, 0.7, 0.0))
    floor(stage, material=surface_material(stage, "/World/Materials/Floor", (0.55, 0.5, 0.45)))
    verts, faces = icosphere(2)
    glow = surface_material(stage, "/World/Materials/Glow", (0.0, 0.0, 0.0), emissive=(8.0, 5.0, 2.5))
    ball = mesh(stage, "/World/Glow", verts * 0.25, faces, glow)
    set_transform(ball.GetPrim(), Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(0.0, 0.7, 0.0)))
    smoke = cube(stage, "/World/SmokeBox", (1.6, 1.4, 1.6), (0.0, 0.7, 0.0))
    bind(smoke, medium_material(stage, "/World/Materials/Smoke", (0.1, 0.1, 0.1), (1.2, 1.2, 1.2), 0.3))
    return stage


@scene("foggy_room", "A foggy room lit by a disk light, a sphere light, a rect light and a spot light (UsdLux ShapingAPI).")
def foggy_room(path):
    stage, settings = new_stage(path, 320, 240)
    camera(stage, settings, eye=(0.0, 1.5, 3.6), target=(0.0, 1.2, -1.0), focal=24.0)
    walls = surface_material(stage, "/World/Materials/Walls", (0.6, 0.58, 0.55))
    box(stage, "/World/Room", (-2.5, 0.0, -3.0), (2.5, 3.0, 4.0), walls, inward=True)
    crate = surface_material(stage, "/World/Materials/Crate", (0.5, 0.3, 0.2))
    box(stage, "/World/Crate", (0.6, 0.0, -1.6), (1.4, 0.8, -0.8), crate)
    disk = UsdLux.DiskLight.Define(stage, "/World/CeilingDisk")
    disk.CreateRadiusAttr(0.3)
    disk.CreateIntensityAttr(25.0)
    disk.CreateColorAttr(Gf.Vec3f(1.0, 0.95, 0.85))
    set_transform(disk.GetPrim(), aim_matrix((-1.2, 2.98, -1.5), (0.0, -1.0, 0.0)))
    sphere = UsdLux.SphereLight.Define(stage, "/World/Bulb")
    sphere.CreateRadiusAttr(0.08)
    sphere.CreateIntensityAttr(400.0)
    sphere.CreateEnableColorTemperatureAttr(True)
    sphere.CreateColorTemperatureAttr(2700.0)
    set_transform(sphere.GetPrim(), Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(1.5, 1.7, 0.5)))
    rect_light(stage, "/World/Window", (-2.45, 1.6, 0.0), (1.0, -0.2, 0.0), 1.2, 0.9, intensity=12.0, color=(0.7, 0.8, 1.0))
    spot = UsdLux.SphereLight.Define(stage, "/World/Spot")
    spot.CreateRadiusAttr(0.05)
    spot.CreateIntensityAttr(3000.0)
    set_transform(spot.GetPrim(), aim_matrix((0.4, 2.9, -0.5), (0.2, -1.0, -0.3)))
    shaping = UsdLux.ShapingAPI.Apply(spot.GetPrim())
    shaping.CreateShapingConeAngleAttr(18.0)
    shaping.CreateShapingConeSoftnessAttr(0.2)
    global_fog(stage, absorption=(0.03, 0.03, 0.03), scattering=(0.12, 0.12, 0.12), anisotropy=0.4)
    return stage


@scene("distant_cloud", "A bounded medium (a sphere of cloud) seen from outside, lit by a distant light, over a floor.")
def distant_cloud(path):
    stage, settings = new_stage(path, 320, 240)
    camera(stage, settings, eye=(0.0, 1.4, 5.5), target=(0.0, 1.0, 0.0))
    floor(stage, material=surface_material(stage, "/World/Materials/Floor", (0.45, 0.5, 0.45)))
    cloud = UsdGeom.Sphere.Define(stage, "/World/Cloud")
    cloud.CreateRadiusAttr(1.0)
    set_transform(cloud.GetPrim(), Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(0.0, 1.2, 0.0)))
    bind(cloud, medium_material(stage, "/World/Materials/Cloud", (0.05, 0.05, 0.05), (2.0, 2.0, 2.0), 0.6))
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateAngleAttr(2.0)
    sun.CreateIntensityAttr(4.0)
    sun.CreateNormalizeAttr(True)
    sun.CreateColorAttr(Gf.Vec3f(1.0, 0.96, 0.9))
    set_transform(sun.GetPrim(), aim_matrix((0.0, 0.0, 0.0), (-0.5, -1.0, -0.4)))
    return stage


# usd-wg's Mini Car Kit (Apache-2.0), pieces shipped with the tests; paths relative to this folder
CAR_KIT = "../tests/assets/usd-wg/Vehicles/USD_Mini_Car_Kit/assets"
# the kit's sedanFullAsset.usda places its four wheels so (in the kit's units, centimetres at heart)
WHEELS = [((60, 0, 134), False), ((60, 0, -128), False), ((-60, 0, -128), True), ((-60, 0, 134), True)]


def place_sedan(stage):
    """The kit's sedan body and its four instanced wheels at /World/Sedan, standing on y = 0."""
    car = UsdGeom.Xform.Define(stage, "/World/Sedan")
    # the kit is modelled in centimetres, its wheels' axles at height 0 (wheels of radius 55)
    set_transform(car.GetPrim(), Gf.Matrix4d(1.0).SetScale(0.01) * Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(0.0, 0.551, 0.0)))
    body = stage.DefinePrim("/World/Sedan/Body")
    body.GetReferences().AddReference(f"{CAR_KIT}/vehicles/sedan/asset/sedanBodyAsset.usda")
    for k, (position, turned) in enumerate(WHEELS):
        wheel = UsdGeom.Xform.Define(stage, f"/World/Sedan/Wheel{k}")
        wheel.GetPrim().GetReferences().AddReference(f"{CAR_KIT}/wheels/wheelNormal/asset/wheelNormalAsset.usda")
        wheel.GetPrim().SetInstanceable(True)
        turn = Gf.Matrix4d(1.0).SetRotate(Gf.Rotation(Gf.Vec3d(0, 1, 0), 180.0 if turned else 0.0))
        set_transform(wheel.GetPrim(), turn * Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(*position)))


@scene("sedan_in_fog", "A real asset, usd-wg's Mini Car Kit sedan (GeomSubset materials, four native instances of one wheel), in fog under a rect light.")
def sedan_in_fog(path):
    stage, settings = new_stage(path, 400, 240)
    camera(stage, settings, eye=(5.2, 2.0, 5.6), target=(0.0, 0.9, 0.0))
    floor(stage, material=surface_material(stage, "/World/Materials/Floor", (0.5, 0.5, 0.5)))
    place_sedan(stage)
    rect_light(stage, "/World/Lamp", (1.5, 3.8, 1.0), (-0.4, -1.0, -0.3), 1.5, 1.5, intensity=30.0)
    global_fog(stage, absorption=(0.02, 0.02, 0.02), scattering=(0.1, 0.1, 0.1), anisotropy=0.3)
    return stage


def write_sky(path, width=256, height=128):
    """A procedural lat-long sky (linear HDR, EXR): a blue zenith, a bright hazy horizon, a dark ground and a low sun."""
    import OpenImageIO as oiio

    v = (np.arange(height) + 0.5) / height
    u = (np.arange(width) + 0.5) / width
    lat = np.pi / 2 - np.pi * v[:, None]
    lon = np.pi - 2 * np.pi * u[None, :]
    d = np.stack(np.broadcast_arrays(np.cos(lat) * np.sin(lon), np.sin(lat), np.cos(lat) * np.cos(lon)), axis=-1)
    up = np.clip(d[..., 1], 0.0, 1.0)[..., None]
    sky = np.array([1.0, 0.95, 0.85]) * (1 - up) ** 4 + np.array([0.25, 0.45, 0.9]) * (1 - (1 - up) ** 4)
    sky = np.where(d[..., 1:2] >= 0, sky, np.array([0.08, 0.07, 0.06]))
    sun = np.array([np.cos(0.6) * np.sin(2.2), np.sin(0.6), np.cos(0.6) * np.cos(2.2)])
    sky = sky + np.array([900.0, 820.0, 680.0]) * (d @ sun > np.cos(np.radians(3.0)))[..., None]
    pixels = np.ascontiguousarray(sky.astype(np.float32))
    os.makedirs(os.path.dirname(path), exist_ok=True)
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(width, height, 3, oiio.FLOAT))
    out.write_image(pixels)
    out.close()


@scene("sedan_under_dome", "A real asset, usd-wg's Mini Car Kit sedan (GeomSubset materials, textured lights, native instances), in a box of haze under a lat-long sky dome.")
def sedan_under_dome(path):
    stage, settings = new_stage(path, 400, 240)
    camera(stage, settings, eye=(5.6, 1.6, 5.2), target=(0.0, 0.8, 0.0))
    floor(stage, size=16.0, material=surface_material(stage, "/World/Materials/Floor", (0.45, 0.45, 0.42)))
    place_sedan(stage)
    haze = cube(stage, "/World/Haze", (9.0, 3.0, 9.0), (0.0, 1.501, 0.0))
    bind(haze, medium_material(stage, "/World/Materials/Haze", (0.005, 0.005, 0.005), (0.06, 0.06, 0.06), 0.6))
    sky_file = os.path.join(os.path.dirname(path), "textures", "sky_latlong.exr")
    write_sky(sky_file)
    dome = UsdLux.DomeLight.Define(stage, "/World/Sky")
    dome.CreateTextureFileAttr(Sdf.AssetPath("./textures/sky_latlong.exr"))
    dome.CreateTextureFormatAttr(UsdLux.Tokens.latlong)
    dome.CreateIntensityAttr(1.0)
    return stage


def write_gallery(names=None, registry=GALLERY, folder=HERE):
    written = []
    for name, (description, build) in registry.items():
        if names and name not in names:
            continue
        path = os.path.join(folder, f"{name}.usda")
        if os.path.exists(path):
            os.unlink(path)
        stage = build(path)
        stage.GetRootLayer().documentation = description
        stage.GetRootLayer().Save()
        written.append(path)
    return written


def render_previews(paths, spp=64):
    os.makedirs(os.path.join(HERE, "previews"), exist_ok=True)
    for path in paths:
        name = os.path.splitext(os.path.basename(path))[0]
        with tempfile.TemporaryDirectory() as tmp:
            subprocess.run(
                [sys.executable, "-m", "warpmedia.cli.main", "render", path, "-o", os.path.join(tmp, "out.exr"),
                 "--spp", str(spp), "--preview", os.path.join(HERE, "previews", f"{name}.png"), "--quiet"],
                check=True,
            )


def gallery_arguments(description, default_spp):
    """The options every gallery script takes: --previews, --spp and the names of the scenes to write."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--previews", action="store_true", help="also render previews/NAME.png")
    parser.add_argument("--spp", type=int, default=default_spp, help="samples per pixel of the previews")
    parser.add_argument("names", nargs="*", help="only these scenes")
    return parser.parse_args()


def main():
    args = gallery_arguments(__doc__, 256)
    paths = write_gallery(args.names)
    import make_volumes  # the scenes of third-party volumes (scenes/third_party), in their own script

    paths += make_volumes.write_volume_scenes(args.names)
    for p in paths:
        print(p)
    if args.previews:
        render_previews(paths, args.spp)


if __name__ == "__main__":
    main()
