"""Write the gallery's grid scenes: USD stages with their density grids as .nvdb files beside them.

    python scenes/make_grids.py              # smoke_plume.usda, cloud_sun.usda and their .nvdb grids
    python scenes/make_grids.py --previews   # and previews/NAME.png, rendered by warpmedia

The grids are made here in NumPy (smooth value noise, no data files) and written
through warpmedia.io.write_nvdb (Warp's NanoVDB writer, zip-compressed). Each
stage's UsdVol.Volume has a field:density relationship to an OpenVDBAsset
whose filePath is the .nvdb file beside it, and binds an ND_anisotropic_vdf
material whose coefficients the density multiplies.
"""

import os
import sys

import numpy as np
from pxr import Gf, Sdf, UsdLux, UsdVol

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import make_gallery as mg  # noqa: E402

from warpmedia.io.vdb import DenseGrid, write_nvdb  # noqa: E402

GRID_SCENES = {}


def grid_scene(name, description):
    return mg.scene(name, description, GRID_SCENES)


# ---------------------------------------------------------------------------
# authoring helpers
# ---------------------------------------------------------------------------


def grid_volume(stage, path, material, fields, transform=None):
    """A UsdVol.Volume at ``path`` with one OpenVDBAsset per field: {field: (filePath, fieldName)}; ``material`` (or None) bound."""
    vol = UsdVol.Volume.Define(stage, path)
    for field, (file_path, field_name) in fields.items():
        asset = UsdVol.OpenVDBAsset.Define(stage, f"{path}/{field}")
        asset.CreateFilePathAttr(Sdf.AssetPath(file_path))
        asset.CreateFieldNameAttr(field_name)
        vol.CreateFieldRelationship(field, asset.GetPath())
    if transform is not None:
        mg.set_transform(vol.GetPrim(), transform)
    if material is not None:
        mg.bind(vol, material)
    return vol


def value_noise(shape, cells, rng):
    """Smooth noise in [0, 1] on a grid of ``shape``: random values on a coarse lattice, trilinearly interpolated."""
    lattice = rng.random(tuple(c + 2 for c in cells))
    axes = [np.linspace(0.0, c, n) for c, n in zip(cells, shape)]
    lo = [np.minimum(a.astype(int), c - 1) for a, c in zip(axes, cells)]
    f = [a - i for a, i in zip(axes, lo)]
    f = [x * x * (3.0 - 2.0 * x) for x in f]  # smoothstep: no creases at the lattice's planes
    out = np.zeros(shape)
    for dx in (0, 1):
        wx = (f[0] if dx else 1.0 - f[0])[:, None, None]
        for dy in (0, 1):
            wy = (f[1] if dy else 1.0 - f[1])[None, :, None]
            for dz in (0, 1):
                wz = (f[2] if dz else 1.0 - f[2])[None, None, :]
                out += wx * wy * wz * lattice[np.ix_(lo[0] + dx, lo[1] + dy, lo[2] + dz)]
    return out


def fractal_noise(shape, rng, octaves=3, base=4):
    total, norm = np.zeros(shape), 0.0
    for o in range(octaves):
        amp = 0.5**o
        cells = [max(2, int(round(base * 2**o * s / max(shape)))) for s in shape]
        total += amp * value_noise(shape, cells, rng)
        norm += amp
    return total / norm


def zero_border(v):
    v[0], v[-1], v[:, 0], v[:, -1], v[:, :, 0], v[:, :, -1] = 0, 0, 0, 0, 0, 0
    return v.astype(np.float32)


def plume_density(shape=(56, 96, 56), seed=7):
    """A rising smoke column: a Gaussian core that widens and thins with height, broken up by noise."""
    rng = np.random.default_rng(seed)
    nx, ny, nz = shape
    x = np.linspace(-1.0, 1.0, nx)[:, None, None]
    y = np.linspace(0.0, 1.0, ny)[None, :, None]
    z = np.linspace(-1.0, 1.0, nz)[None, None, :]
    sway = 0.25 * np.sin(3.0 * y + 0.5) * y
    width = 0.1 + 0.3 * y
    r2 = (x - sway) ** 2 + z**2
    core = np.exp(-r2 / (2.0 * width**2)) * (1.0 - y) ** 1.5
    noise = fractal_noise(shape, rng)
    return zero_border(np.clip(core * (0.3 + 1.4 * noise) - 0.08, 0.0, None))


def cloud_density(shape=(96, 48, 64), seed=11):
    """A cumulus: a union of soft spheres over a flat base, eroded by noise at its edge."""
    rng = np.random.default_rng(seed)
    nx, ny, nz = shape
    x = np.linspace(-1.0, 1.0, nx)[:, None, None]
    y = np.linspace(0.0, 1.0, ny)[None, :, None]
    z = np.linspace(-1.0, 1.0, nz)[None, None, :]
    blobs = [(-0.45, 0.35, 0.0, 0.42), (0.1, 0.5, 0.1, 0.5), (0.55, 0.35, -0.1, 0.36), (0.0, 0.3, -0.35, 0.35)]
    field = np.full(shape, -1.0)
    for cx, cy, cz, r in blobs:
        d = np.sqrt(((x - cx) / 1.0) ** 2 + ((y - cy) / 0.9) ** 2 * 4.0 + ((z - cz) / 0.67) ** 2 * 2.25)
        field = np.maximum(field, 1.0 - d / r)
    field = np.where(y < 0.12, -1.0, field)  # a flat base
    noise = fractal_noise(shape, rng, octaves=4, base=5)
    return zero_border(np.clip(3.0 * (field - 0.7 * noise + 0.3), 0.0, 1.0))


def write_grid(stage_path, suffix, values, voxel_size, origin, name="density"):
    """Write ``values`` as NAME_suffix.nvdb beside the stage; returns the relative filePath."""
    base = os.path.splitext(os.path.basename(stage_path))[0]
    file_name = f"{base}_{suffix}.nvdb"
    write_nvdb(os.path.join(os.path.dirname(os.path.abspath(stage_path)), file_name), DenseGrid.from_voxel_size(values, voxel_size, origin, name=name))
    return "./" + file_name


# ---------------------------------------------------------------------------
# the scenes
# ---------------------------------------------------------------------------


@grid_scene("smoke_plume", "A smoke plume rising from the floor, lit by a small lamp inside it (a heterogeneous medium from a grid).")
def smoke_plume(path):
    stage, settings = mg.new_stage(path, 240, 320)
    mg.camera(stage, settings, eye=(0.0, 1.3, 4.2), target=(0.0, 1.2, 0.0))
    mg.floor(stage, material=mg.surface_material(stage, "/World/Materials/Floor", (0.4, 0.4, 0.4)))
    values = plume_density()
    voxel = 0.025
    origin = (-0.5 * voxel * (values.shape[0] - 1), 0.0, -0.5 * voxel * (values.shape[2] - 1))
    density = write_grid(path, "density", values, voxel, origin)
    material = mg.medium_material(stage, "/World/Materials/Smoke", (0.5, 0.5, 0.5), (6.0, 6.0, 6.0), 0.3)
    grid_volume(stage, "/World/Smoke", material, {"density": (density, "density")})
    lamp = UsdLux.SphereLight.Define(stage, "/World/Lamp")
    lamp.CreateRadiusAttr(0.04)
    lamp.CreateIntensityAttr(400.0)
    lamp.CreateColorAttr(Gf.Vec3f(1.0, 0.75, 0.45))
    mg.set_transform(lamp.GetPrim(), Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(0.0, 0.7, 0.0)))
    fill = UsdLux.DistantLight.Define(stage, "/World/Sky")
    fill.CreateAngleAttr(10.0)
    fill.CreateIntensityAttr(1.5)
    fill.CreateColorAttr(Gf.Vec3f(0.6, 0.7, 1.0))
    mg.set_transform(fill.GetPrim(), mg.aim_matrix((0.0, 0.0, 0.0), (0.3, -1.0, -0.2)))
    return stage


@grid_scene("cloud_sun", "A cumulus cloud from a density grid over a floor, lit by a distant sun.")
def cloud_sun(path):
    stage, settings = mg.new_stage(path, 320, 240)
    mg.camera(stage, settings, eye=(0.0, 1.2, 6.0), target=(0.0, 1.3, 0.0))
    mg.floor(stage, material=mg.surface_material(stage, "/World/Materials/Floor", (0.45, 0.5, 0.45)))
    values = cloud_density()
    voxel = 0.04
    origin = (-0.5 * voxel * (values.shape[0] - 1), 0.4, -0.5 * voxel * (values.shape[2] - 1))
    density = write_grid(path, "density", values, voxel, origin)
    material = mg.medium_material(stage, "/World/Materials/Cloud", (0.02, 0.02, 0.02), (3.0, 3.0, 3.0), 0.6)
    grid_volume(stage, "/World/Cloud", material, {"density": (density, "density")})
    sun = UsdLux.DistantLight.Define(stage, "/World/Sun")
    sun.CreateAngleAttr(2.0)
    sun.CreateIntensityAttr(4.0)
    sun.CreateNormalizeAttr(True)
    sun.CreateColorAttr(Gf.Vec3f(1.0, 0.96, 0.9))
    mg.set_transform(sun.GetPrim(), mg.aim_matrix((0.0, 0.0, 0.0), (-0.5, -1.0, -0.4)))
    return stage


def write_grid_scenes(names=None, folder=HERE):
    return mg.write_gallery(names, GRID_SCENES, folder)


def main():
    args = mg.gallery_arguments(__doc__, 64)
    paths = write_grid_scenes(args.names)
    for p in paths:
        print(p, f"({sum(os.path.getsize(os.path.join(HERE, f)) for f in os.listdir(HERE) if f.startswith(os.path.basename(p)[:-5] + '_'))} bytes of grids)")
    if args.previews:
        mg.render_previews(paths, args.spp)


if __name__ == "__main__":
    main()
