"""Reading and writing density grids: round trips, OpenVDB files, transforms, and one-line errors."""

import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import warp as wp

from warpmedia.io import vdb
from warpmedia.io.vdb import DenseGrid, GridError, read_grid, save_named_volume, write_nvdb

wp.config.quiet = True
NANOVDB_CONVERT = shutil.which("nanovdb_convert")
SYSTEM_PYTHON = "/usr/bin/python3"


def lumpy(shape=(10, 12, 14), seed=1):
    return np.random.default_rng(seed).random(shape).astype(np.float32)


def interior(grid, shape):
    """The values of a read grid at the index points of a written array whose index (0, 0, 0) is at 0."""
    a = -grid.index_origin
    return grid.values[a[0] : a[0] + shape[0], a[1] : a[1] + shape[1], a[2] : a[2] + shape[2]]


def test_nvdb_round_trip_keeps_values_transform_and_name(tmp_path):
    values = lumpy()
    path = tmp_path / "g.nvdb"
    write_nvdb(path, DenseGrid.from_voxel_size(values, 0.25, origin=(1.0, -2.0, 3.0), name="density"))
    g = read_grid(path, "density")
    np.testing.assert_array_equal(interior(g, values.shape), values)
    # everything else in the box is background, and the box is padded by one zero voxel on each side
    assert g.values.sum() == pytest.approx(values.sum(), rel=1e-6)
    assert np.all(g.values[0] == 0) and np.all(g.values[-1] == 0)
    # index point (2, 3, 4) of the written array lies at origin + 0.25 (2, 3, 4)
    world = np.array([2.0, 3.0, 4.0, 1.0]) @ g.index_to_world
    np.testing.assert_allclose(world[:3], [1.5, -1.25, 4.0])
    assert os.listdir(tmp_path) == ["g.nvdb"]  # no temporary file left beside it


def test_bad_grids_give_one_line_naming_the_file(tmp_path):
    path = tmp_path / "g.nvdb"
    write_nvdb(path, DenseGrid.from_voxel_size(lumpy(), 1.0, name="density"))
    with pytest.raises(GridError, match=r"missing\.nvdb: grid file not found"):
        read_grid(tmp_path / "missing.nvdb", "density")
    with pytest.raises(GridError, match=r"g\.nvdb: no grid named 'temperature' \(the file has: density\)"):
        read_grid(path, "temperature")

    negative = lumpy() - 0.5
    save_named_volume(wp.Volume.load_from_numpy(negative, bg_value=0.0, device="cpu"), tmp_path / "neg.nvdb", "density")
    with pytest.raises(GridError, match=r"neg\.nvdb: grid 'density' has negative values \(min -0\.4"):
        read_grid(tmp_path / "neg.nvdb", "density")

    integers = np.ones((4, 4, 4), dtype=np.int32)
    save_named_volume(wp.Volume.load_from_numpy(integers, bg_value=0, device="cpu"), tmp_path / "int.nvdb", "density")
    with pytest.raises(GridError, match=r"int\.nvdb: grid 'density' holds int32 values, not float"):
        read_grid(tmp_path / "int.nvdb", "density")

    (tmp_path / "junk.nvdb").write_bytes(b"not a grid at all, just some bytes")
    with pytest.raises(GridError, match=r"junk\.nvdb: not a readable NanoVDB file"):
        read_grid(tmp_path / "junk.nvdb", "density")
    (tmp_path / "grid.txt").write_text("x")
    with pytest.raises(GridError, match=r"grid\.txt: not a grid file"):
        read_grid(tmp_path / "grid.txt", "density")


def test_vdb_without_the_converter_names_the_package(tmp_path, monkeypatch):
    (tmp_path / "cloud.vdb").write_bytes(b"\x20\xbd\xb6\x56")
    monkeypatch.setattr(vdb.shutil, "which", lambda name: None)
    with pytest.raises(GridError, match=r"cloud\.vdb: reading \.vdb needs nanovdb_convert: apt-get install libnanovdb-tools"):
        read_grid(tmp_path / "cloud.vdb", "density")


@pytest.mark.skipif(NANOVDB_CONVERT is None, reason="nanovdb_convert (libnanovdb-tools) is not installed")
def test_vdb_read_through_nanovdb_convert(tmp_path):
    values = lumpy((9, 8, 20))
    write_nvdb(tmp_path / "g.nvdb", DenseGrid.from_voxel_size(values, 0.5, origin=(0.0, 1.0, 0.0), name="density"))
    subprocess.run([NANOVDB_CONVERT, "-f", str(tmp_path / "g.nvdb"), str(tmp_path / "g.vdb")], check=True, capture_output=True)
    g = read_grid(tmp_path / "g.vdb", "density")
    np.testing.assert_array_equal(interior(g, values.shape), values)
    with pytest.raises(GridError, match=r"g\.vdb: no grid named 'smoke'"):
        read_grid(tmp_path / "g.vdb", "smoke")


def _system_openvdb():
    if not os.path.exists(SYSTEM_PYTHON):
        return False
    return subprocess.run([SYSTEM_PYTHON, "-c", "import pyopenvdb, numpy"], capture_output=True).returncode == 0


@pytest.mark.skipif(NANOVDB_CONVERT is None or not _system_openvdb(), reason="needs nanovdb_convert and Debian's python3-openvdb")
def test_openvdb_transform_and_types(tmp_path):
    """A grid written by OpenVDB itself (the system Python's pyopenvdb), with a rotated, scaled, shifted transform."""
    script = textwrap.dedent(
        f"""
        import numpy as np, pyopenvdb as vdb
        v = np.random.default_rng(4).random((6, 7, 8)).astype(np.float32)
        g = vdb.FloatGrid(); g.copyFromArray(v, ijk=(-3, 2, 5)); g.name = "density"
        m = np.eye(4); c, s = np.cos(0.3), np.sin(0.3)
        m[:3, :3] = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) * np.array([0.1, 0.2, 0.3])[:, None]
        m[3, :3] = (1.0, 2.0, -1.0)
        g.transform = vdb.createLinearTransform(m.tolist())
        flags = vdb.BoolGrid(); flags.copyFromArray(np.ones((4, 4, 4), bool)); flags.name = "flags"
        vdb.write({str(tmp_path / "o.vdb")!r}, grids=[g, flags])
        np.save({str(tmp_path / "v.npy")!r}, v)
        np.save({str(tmp_path / "p.npy")!r}, np.array(g.transform.indexToWorld((1, 2, 3))))
        """
    )
    subprocess.run([SYSTEM_PYTHON, "-c", script], check=True, capture_output=True)
    g = read_grid(tmp_path / "o.vdb", "density")
    values = np.load(tmp_path / "v.npy")
    a = np.array([-3, 2, 5]) - g.index_origin
    np.testing.assert_array_equal(g.values[a[0] : a[0] + 6, a[1] : a[1] + 7, a[2] : a[2] + 8], values)
    np.testing.assert_allclose((np.array([1.0, 2.0, 3.0, 1.0]) @ g.index_to_world)[:3], np.load(tmp_path / "p.npy"), atol=1e-6)
    with pytest.raises(GridError, match=r"o\.vdb: grid 'flags' holds bool values, not float"):
        read_grid(tmp_path / "o.vdb", "flags")


def test_blosc_nvdb_without_blosc_names_the_extra(tmp_path, monkeypatch):
    import struct

    # blosc absent, whether or not the vdb extra is installed: a None entry makes `import blosc` fail
    monkeypatch.setitem(sys.modules, "blosc", None)

    # a NanoVDB file header (magic "NanoVDB0", version 32.x, no grids) that declares blosc compression
    (tmp_path / "b.nvdb").write_bytes(struct.pack("<QIHH", 0x304244566F6E614E, 32 << 21, 0, 2))
    with pytest.raises(GridError, match=r"b\.nvdb: blosc-compressed NanoVDB needs the blosc package: pip install 'warpmedia\[vdb\]'"):
        read_grid(tmp_path / "b.nvdb", "density")
