"""Write smoke1_32.nvdb from OpenVDB's smoke1 sample (smoke.vdb): run once, offline.

Reading the .vdb needs OpenVDB's Python module (Debian: python3-openvdb, for the
system Python); the averaging and the .nvdb are NumPy and warpmedia:

    /usr/bin/python3 make_smoke1_32.py dense smoke.vdb smoke_dense.npy
    python make_smoke1_32.py nvdb smoke_dense.npy smoke1_32.nvdb
"""

import sys

import numpy as np

SIDE, BLOCK = 224, 7  # the cube the smoke is centred in, and the blocks averaged into one voxel of 32^3


def dense(vdb_path, out):
    import pyopenvdb

    grid = pyopenvdb.read(vdb_path, "density")
    lo, hi = grid.evalActiveVoxelBoundingBox()
    values = np.zeros(tuple(int(h - l + 1) for l, h in zip(lo, hi)), np.float32)
    grid.copyToArray(values, ijk=lo)
    np.save(out, values)


def nvdb(dense_path, out):
    from warpmedia.io.vdb import write_nvdb
    from warpmedia.scene.grid import DenseGrid

    values = np.load(dense_path)
    cube = np.zeros((SIDE,) * 3, np.float32)
    at = [(SIDE - n) // 2 for n in values.shape]
    cube[at[0] : at[0] + values.shape[0], at[1] : at[1] + values.shape[1], at[2] : at[2] + values.shape[2]] = values
    n = SIDE // BLOCK
    small = cube.reshape(n, BLOCK, n, BLOCK, n, BLOCK).mean(axis=(1, 3, 5))
    write_nvdb(out, DenseGrid.from_voxel_size(small, 1.0 / 16, origin=(-(n - 1) / 32, 0.0, -(n - 1) / 32), name="density"))


if __name__ == "__main__":
    {"dense": dense, "nvdb": nvdb}[sys.argv[1]](*sys.argv[2:])
