"""Write the gallery's scenes of third-party volumes: USD stages over the .vdb files in scenes/third_party.

    python scenes/make_volumes.py              # wdas_cloud.usda, houdini_smoke.usda
    python scenes/make_volumes.py --previews   # and previews/NAME.png, rendered by warpmedia

The .vdb files are read as their authors wrote them (third_party/README.md has
their origin and licences). Each stage shows one material convention that
another renderer writes: the cloud an ND_anisotropic_vdf under a MaterialX
ND_volume node (render context mtlx), the smoke RenderMan's PxrVolume (context ri).
"""

import os
import sys

import numpy as np
from pxr import Gf, Sdf, UsdLux, UsdShade, UsdVol

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import make_gallery as mg  # noqa: E402

from warpmedia.io.vdb import read_grid  # noqa: E402

VOLUME_SCENES = {}
CLOUD = "third_party/wdas_cloud_sixteenth.vdb"
SMOKE = "third_party/houdini_smoke.vdb"


def volume_scene(name, description):
    return mg.scene(name, description, VOLUME_SCENES)


def field_volume(stage, path, file_path, grid, transform, material):
    """A UsdVol.Volume with one OpenVDBAsset density field, placed by ``transform`` (a Gf.Matrix4d)."""
    vol = UsdVol.Volume.Define(stage, path)
    asset = UsdVol.OpenVDBAsset.Define(stage, path + "/density")
    asset.CreateFilePathAttr(Sdf.AssetPath("./" + file_path))
    asset.CreateFieldNameAttr(grid)
    vol.CreateFieldRelationship("density", asset.GetPath())
    mg.set_transform(vol.GetPrim(), transform)
    mg.bind(vol, material)
    return vol


def distant(stage, path, angle, intensity, color, direction, normalize=False):
    light = UsdLux.DistantLight.Define(stage, path)
    light.CreateAngleAttr(angle)
    light.CreateIntensityAttr(intensity)
    if normalize:
        light.CreateNormalizeAttr(True)
    light.CreateColorAttr(Gf.Vec3f(*color))
    mg.set_transform(light.GetPrim(), mg.aim_matrix((0.0, 0.0, 0.0), direction))
    return light


def world_box(file_path, grid, transform):
    """(lo, hi) world corners of a grid's box once ``transform`` places it."""
    g = read_grid(os.path.join(HERE, file_path), grid)
    n = np.array(g.values.shape) - 1.0
    corners = np.array([[x, y, z, 1.0] for x in (0, n[0]) for y in (0, n[1]) for z in (0, n[2])])
    shift = np.eye(4)
    shift[3, :3] = g.index_origin
    world = corners @ shift @ g.index_to_world @ np.array(transform)
    return world[:, :3].min(0), world[:, :3].max(0)


def placed(file_path, grid, size):
    """A transform that scales the grid's box to ``size`` metres tall and stands it on the floor, centred on x and z."""
    lo, hi = world_box(file_path, grid, Gf.Matrix4d(1.0))
    s = size / (hi[1] - lo[1])
    centre = 0.5 * (lo + hi)
    return Gf.Matrix4d(1.0).SetScale(s) * Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(-s * centre[0], -s * lo[1] + 0.05, -s * centre[2]))


@volume_scene("wdas_cloud", "Walt Disney Animation Studios' cloud (1/16 resolution, CC BY-SA 3.0) under a low sun: a MaterialX ND_volume holding an ND_anisotropic_vdf.")
def wdas_cloud(path):
    stage, settings = mg.new_stage(path, 320, 200)
    transform = placed(CLOUD, "density", 2.4)
    lo, hi = world_box(CLOUD, "density", transform)
    centre = 0.5 * (lo + hi)
    mg.camera(stage, settings, eye=(centre[0] - 1.0, centre[1] + 0.2, hi[2] + 4.0), target=tuple(centre), focal=35.0)
    mg.floor(stage, material=mg.surface_material(stage, "/World/Materials/Ground", (0.35, 0.4, 0.35)))
    mat = UsdShade.Material.Define(stage, "/World/Materials/Cloud")
    vdf = UsdShade.Shader.Define(stage, "/World/Materials/Cloud/Vdf")
    vdf.CreateIdAttr("ND_anisotropic_vdf")
    vdf.CreateInput("absorption", Sdf.ValueTypeNames.Vector3f).Set(Gf.Vec3f(0.05, 0.05, 0.05))
    vdf.CreateInput("scattering", Sdf.ValueTypeNames.Vector3f).Set(Gf.Vec3f(5.0, 5.0, 5.0))
    vdf.CreateInput("anisotropy", Sdf.ValueTypeNames.Float).Set(0.7)
    volume = UsdShade.Shader.Define(stage, "/World/Materials/Cloud/Volume")
    volume.CreateIdAttr("ND_volume")
    volume.CreateInput("vdf", Sdf.ValueTypeNames.Token).ConnectToSource(vdf.CreateOutput("out", Sdf.ValueTypeNames.Token))
    mat.CreateVolumeOutput("mtlx").ConnectToSource(volume.ConnectableAPI(), "out")
    field_volume(stage, "/World/Cloud", CLOUD, "density", transform, mat)
    distant(stage, "/World/Sun", 2.0, 12.0, (1.0, 0.92, 0.8), (0.8, -0.5, -0.35), normalize=True)
    distant(stage, "/World/Sky", 60.0, 0.6, (0.55, 0.7, 1.0), (0.0, -1.0, 0.1), normalize=True)
    return stage


@volume_scene("houdini_smoke", "A Houdini smoke plume (1 M voxels saved as half floats) lit by a warm lamp inside it and a cool sky: RenderMan's PxrVolume.")
def houdini_smoke(path):
    stage, settings = mg.new_stage(path, 200, 320)
    transform = placed(SMOKE, "density", 2.0)
    lo, hi = world_box(SMOKE, "density", transform)
    centre = 0.5 * (lo + hi)
    mg.camera(stage, settings, eye=(centre[0], centre[1], hi[2] + 2.4), target=tuple(centre), focal=35.0)
    mg.floor(stage, material=mg.surface_material(stage, "/World/Materials/Floor", (0.4, 0.4, 0.4)))
    mat = UsdShade.Material.Define(stage, "/World/Materials/Smoke")
    shader = UsdShade.Shader.Define(stage, "/World/Materials/Smoke/PxrVolume")
    shader.CreateIdAttr("PxrVolume")
    shader.CreateInput("densityFloat", Sdf.ValueTypeNames.Float).Set(30.0)
    shader.CreateInput("densityFloatPrimVar", Sdf.ValueTypeNames.String).Set("density")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.85, 0.85, 0.85))
    shader.CreateInput("anisotropy", Sdf.ValueTypeNames.Float).Set(0.3)
    mat.CreateVolumeOutput("ri").ConnectToSource(shader.ConnectableAPI(), "volume")
    field_volume(stage, "/World/Smoke", SMOKE, "density", transform, mat)
    lamp = UsdLux.SphereLight.Define(stage, "/World/Lamp")
    lamp.CreateRadiusAttr(0.05)
    lamp.CreateIntensityAttr(250.0)
    lamp.CreateColorAttr(Gf.Vec3f(1.0, 0.7, 0.4))
    mg.set_transform(lamp.GetPrim(), Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(centre[0], lo[1] + 0.8, centre[2])))
    distant(stage, "/World/Sky", 10.0, 4.0, (0.6, 0.7, 1.0), (0.3, -1.0, -0.2))
    return stage


def write_volume_scenes(names=None, folder=HERE):
    return mg.write_gallery(names, VOLUME_SCENES, folder)


def main():
    args = mg.gallery_arguments(__doc__, 64)
    paths = write_volume_scenes(args.names)
    for p in paths:
        print(p)
    if args.previews:
        mg.render_previews(paths, args.spp)


if __name__ == "__main__":
    main()
