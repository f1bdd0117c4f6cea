"""Write the OpenVDB fixtures of tests/test_openvdb.py with OpenVDB itself (not with warpmedia).

    /usr/bin/python3 tests/assets/openvdb/make_fixtures.py

Needs Debian's python3-openvdb, libopenvdb-tools and libnanovdb-tools (OpenVDB 10: pyopenvdb writes the
grids, ``vdb_tool -write codec=... bits=...`` rewrites them with each compression and
as half floats; ``nanovdb_convert`` writes a NanoVDB file of three segments). The files and expected.npz are committed, so the tests need neither.
"""

import os
import subprocess

import numpy as np
import pyopenvdb as vdb

HERE = os.path.dirname(os.path.abspath(__file__))


def density_grid():
    rng = np.random.default_rng(4)
    values = rng.random((12, 10, 9)).astype(np.float32)
    values[values < 0.2] = 0.0  # inactive holes inside leaves
    g = vdb.FloatGrid()
    g.copyFromArray(values, ijk=(-3, 2, 5), tolerance=0.0)
    g.fill((32, 0, 0), (47, 15, 15), 0.75, True)  # a 16^3 constant region: pruned to tiles
    g.prune()
    g.name = "density"
    g.gridClass = vdb.GridClass.FOG_VOLUME
    m = np.eye(4)
    c, s = np.cos(0.3), np.sin(0.3)
    m[:3, :3] = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) * np.array([0.1, 0.2, 0.3])[:, None]
    m[3, :3] = (1.0, 2.0, -1.0)
    g.transform = vdb.createLinearTransform(m.tolist())
    return g, values, m


def main():
    density, values, matrix = density_grid()
    heat = vdb.FloatGrid()
    heat.copyFromArray(values * 1500.0, ijk=(-3, 2, 5), tolerance=0.0)
    heat.name = "temperature"
    second = vdb.FloatGrid()
    second.copyFromArray(values[::-1].copy() * 2.0, ijk=(0, 0, 0), tolerance=0.0)
    second.name = "density"  # a second grid of the same name: fieldIndex 1
    vel = vdb.Vec3SGrid()
    vel.copyFromArray(np.ones((4, 4, 4, 3), np.float32), ijk=(0, 0, 0))
    vel.name = "vel"
    flags = vdb.BoolGrid()
    flags.copyFromArray(np.ones((4, 4, 4), bool))
    flags.name = "flags"
    sphere = vdb.createLevelSetSphere(radius=2.0, center=(0, 0, 0), voxelSize=0.25)
    sphere.name = "surface"
    empty = vdb.FloatGrid()
    empty.name = "empty"
    base = os.path.join(HERE, "multi.vdb")
    vdb.write(base, grids=[density, heat, second, vel, flags, sphere, empty])
    # the two density grids and the temperature, rewritten by OpenVDB's vdb_tool with each codec, and as half floats
    small = os.path.join(HERE, "small.vdb")
    vdb.write(small, grids=[density, heat, second])
    for codec in ("none", "zip", "blosc", "active"):
        subprocess.run(["vdb_tool", "-quiet", "-read", small, "-write", f"codec={codec}", os.path.join(HERE, f"density_{codec}.vdb")], check=True)
    for codec in ("zip", "blosc"):
        subprocess.run(["vdb_tool", "-quiet", "-read", small, "-write", "bits=16", f"codec={codec}", os.path.join(HERE, f"density_half_{codec}.vdb")], check=True)
    os.unlink(small)
    # NanoVDB's own converter writes one segment per grid: the three grids of density_zip.vdb, zip-compressed
    subprocess.run(["nanovdb_convert", "-f", "-z", os.path.join(HERE, "density_zip.vdb"), os.path.join(HERE, "segments.nvdb")], check=True, capture_output=True)
    # the values OpenVDB itself reads back, over each grid's index box, and the index-to-world map of the density
    expected = {"matrix": matrix, "world_of_1_2_3": np.array(density.transform.indexToWorld((1, 2, 3)))}
    for name in os.listdir(HERE):
        if not name.endswith(".vdb"):
            continue
        grids, _ = vdb.readAll(os.path.join(HERE, name))
        seen = {}
        for g in grids:  # in the order of OpenVDB's grid map: by name, then file order
            k = seen[g.name] = seen.get(g.name, -1) + 1
            if not isinstance(g, vdb.FloatGrid) or g.empty() or g.gridClass == vdb.GridClass.LEVEL_SET:
                continue
            lo, hi = g.evalLeafBoundingBox()
            lo = np.minimum(lo, g.evalActiveVoxelBoundingBox()[0])
            hi = np.maximum(hi, g.evalActiveVoxelBoundingBox()[1])
            a = np.zeros(tuple(int(h - l + 1) for l, h in zip(lo, hi)), np.float32)
            g.copyToArray(a, ijk=tuple(int(x) for x in lo))
            expected[f"{name}:{g.name}:{k}:values"] = a
            expected[f"{name}:{g.name}:{k}:origin"] = np.array(lo)
    np.savez_compressed(os.path.join(HERE, "expected.npz"), **expected)


if __name__ == "__main__":
    main()
