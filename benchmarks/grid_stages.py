"""Write the grid stages of the Cycles comparison: third-party .vdb volumes under one light (issue 31).

    python benchmarks/grid_stages.py      # benchmarks/stages/vdb_smoke_lamp.usda, vdb_cloud_sun.usda, vdb_smoke_rect.usda

Each stage is a ``UsdVol.Volume`` over one of the .vdb files in
``scenes/third_party`` (referenced by a relative path, not copied; their
licences are there), with warpmedia's own medium convention: an
``ND_anisotropic_vdf`` bound to the Volume, whose absorption and scattering are
per metre at density 1, so that sigma(x) = coefficient x density(x). One UsdLux
light, a Lambert floor, a pinhole camera and a RenderSettings prim at 96x64.
The floor is an unbound mesh with a displayColor: a UsdPreviewSurface would
have a specular layer in warpmedia and only a Diffuse BSDF in the Cycles set-up,
and the two references would then differ by the floor, not by the volume.
``benchmarks/cycles_compare.py`` builds the same scene in Blender Cycles.
"""

import os
import sys

from pxr import Gf, Sdf, UsdGeom, UsdLux

HERE = os.path.dirname(os.path.abspath(__file__))
STAGES = os.path.join(HERE, "stages")
SCENES = os.path.join(HERE, "..", "scenes")
sys.path.insert(0, SCENES)
import make_gallery as mg  # noqa: E402
import make_volumes as mv  # noqa: E402

RESOLUTION = (96, 64)


def grid_volume(stage, file_path, size, absorption, scattering, anisotropy):
    """The Volume over ``scenes/<file_path>``'s density grid, ``size`` metres tall on the floor; its world box."""
    transform = mv.placed(file_path, "density", size)
    material = mg.medium_material(stage, "/World/Materials/Medium", absorption, scattering, anisotropy)
    relative = os.path.relpath(os.path.join(SCENES, file_path), STAGES)
    mv.field_volume(stage, "/World/Volume", relative, "density", transform, material)
    # field_volume writes "./" + its argument: keep the path relative to this stage's folder
    stage.GetPrimAtPath("/World/Volume/density").GetAttribute("filePath").Set(Sdf.AssetPath(relative))
    return mv.world_box(file_path, "density", transform)


def lambert_floor(stage, albedo):
    """The floor as an unbound mesh whose displayColor is its albedo: Lambert in both renderers."""
    floor = mg.floor(stage)
    UsdGeom.PrimvarsAPI(floor).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.constant).Set([Gf.Vec3f(*albedo)])
    return floor


def smoke_stage(path):
    """(stage, box low and high corners, box centre): the Houdini smoke plume, 2 m tall, on a floor, before a camera."""
    stage, settings = mg.new_stage(path, *RESOLUTION)
    lo, hi = grid_volume(stage, mv.SMOKE, 2.0, (4.0, 4.0, 4.0), (16.0, 16.0, 16.0), 0.3)
    centre = 0.5 * (lo + hi)
    mg.camera(stage, settings, eye=(centre[0], 0.95, hi[2] + 2.1), target=(centre[0], 0.95, centre[2]), focal=35.0)
    lambert_floor(stage, (0.4, 0.4, 0.4))
    return stage, lo, hi, centre


def smoke_lamp(path):
    """The Houdini smoke plume, 2 m tall, with a warm sphere lamp inside it, low, in a pocket of thin smoke behind its dense core.

    Seen through the core (optical depth about 13), the lamp adds little to the pixels that see it: a lamp seen
    through thinner smoke made those few pixels 98% of the image mean's variance (its transmittance's noise).
    """
    stage, lo, hi, centre = smoke_stage(path)
    lamp = UsdLux.SphereLight.Define(stage, "/World/Lamp")
    lamp.CreateRadiusAttr(0.05)
    lamp.CreateIntensityAttr(1000.0)
    lamp.CreateColorAttr(Gf.Vec3f(1.0, 0.7, 0.4))
    mg.set_transform(lamp.GetPrim(), Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(centre[0], 0.3, centre[2] - 0.25)))
    return stage


def smoke_rect(path):
    """The Houdini smoke plume, 2 m tall, beside a rect lamp (0.3 x 0.2 m) that faces into it from the camera's left.

    A softbox lighting smoke: camera rays pass within a few of its extents, where the point by area and the
    distance for it leave G / pdf large; the lamp itself faces away from the camera, which sees its back.
    """
    stage, lo, hi, centre = smoke_stage(path)
    lamp = UsdLux.RectLight.Define(stage, "/World/Softbox")
    lamp.CreateWidthAttr(0.3)
    lamp.CreateHeightAttr(0.2)
    lamp.CreateIntensityAttr(300.0)
    lamp.CreateColorAttr(Gf.Vec3f(1.0, 0.85, 0.7))
    # a RectLight emits along its -Z: turned about +Y by -60 degrees, it faces +X and away from the camera
    place = Gf.Matrix4d(1.0).SetRotate(Gf.Rotation(Gf.Vec3d(0.0, 1.0, 0.0), -60.0))
    place.SetTranslateOnly(Gf.Vec3d(lo[0] - 0.05, 0.7, centre[2]))
    mg.set_transform(lamp.GetPrim(), place)
    return stage


def cloud_sun(path):
    """The WDAS cloud (1/16), 2.4 m tall, under one small sun from the side and above, on a floor."""
    stage, settings = mg.new_stage(path, *RESOLUTION)
    lo, hi = grid_volume(stage, mv.CLOUD, 2.4, (0.05, 0.05, 0.05), (4.0, 4.0, 4.0), 0.5)
    centre = 0.5 * (lo + hi)
    mg.camera(stage, settings, eye=(centre[0] - 1.0, centre[1] + 0.2, hi[2] + 4.0), target=tuple(centre), focal=35.0)
    lambert_floor(stage, (0.35, 0.4, 0.35))
    mv.distant(stage, "/World/Sun", 3.0, 6.0, (1.0, 0.92, 0.8), (0.9, -0.55, -0.1), normalize=True)
    return stage


GRID_STAGES = {"vdb_smoke_lamp": smoke_lamp, "vdb_cloud_sun": cloud_sun, "vdb_smoke_rect": smoke_rect}


def main():
    for name, build in GRID_STAGES.items():
        path = os.path.join(STAGES, name + ".usda")
        if os.path.exists(path):
            os.remove(path)
        stage = build(path)
        stage.GetRootLayer().documentation = f"{build.__doc__.splitlines()[0]} Written by benchmarks/grid_stages.py for benchmarks/cycles_compare.py."
        stage.GetRootLayer().Save()
        print(path)


if __name__ == "__main__":
    main()
