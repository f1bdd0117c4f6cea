"""Reading and writing density grids: round trips, OpenVDB files against OpenVDB itself, every grid, one-line errors.

The .vdb fixtures in tests/assets/openvdb were written by OpenVDB 10 (make_fixtures.py there) and the values
they must read back to are the ones OpenVDB's own reader gives (expected.npz); the third-party files in
scenes/third_party are checked against OpenVDB's figures for them (third_party_expected.json).
"""

import json
import os
import struct
import sys

import numpy as np
import pytest
import warp as wp

from warpmedia.io import openvdb, vdb
from warpmedia.io.vdb import DenseGrid, GridError, grid_names, read_grid, save_named_volume, write_nvdb

wp.config.quiet = True
ROOT = os.path.join(os.path.dirname(__file__), "..")
FIXTURES = os.path.join(os.path.dirname(__file__), "assets", "openvdb")
THIRD_PARTY = os.path.join(ROOT, "scenes", "third_party")
EXPECTED = np.load(os.path.join(FIXTURES, "expected.npz"))
CODEC_FILES = ["density_none.vdb", "density_zip.vdb", "density_blosc.vdb", "density_active.vdb", "density_half_zip.vdb", "density_half_blosc.vdb"]


def lumpy(shape=(10, 12, 14), seed=1):
    return np.random.default_rng(seed).random(shape).astype(np.float32)


def interior(grid, shape, origin=(0, 0, 0)):
    """The values of a read grid over the box of ``shape`` at index ``origin``."""
    a = np.asarray(origin) - grid.index_origin
    assert np.all(a >= 0)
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


@pytest.mark.parametrize("name", CODEC_FILES)
def test_every_codec_and_half_floats_read_as_openvdb_reads_them(name):
    """Uncompressed, zip, blosc and active-mask buffers, floats and floats saved as half, tiles included."""
    path = os.path.join(FIXTURES, name)
    headers = openvdb.read_headers(path)
    assert sorted(h.name for h in headers) == ["density", "density", "temperature"]
    assert any(h.half for h in headers) == ("half" in name)
    for field in ("density", "temperature"):
        for index in range(sum(h.name == field for h in headers)):
            key = f"{name}:{field}:{index}"
            g = read_grid(path, field, index)
            ref = EXPECTED[key + ":values"]
            np.testing.assert_array_equal(interior(g, ref.shape, EXPECTED[key + ":origin"]), ref)
            # and nothing outside OpenVDB's box: the sums agree to float32 rounding
            assert g.values.astype(np.float64).sum() == pytest.approx(ref.astype(np.float64).sum(), rel=1e-6)


def test_the_transform_is_openvdbs_index_to_world_map():
    g = read_grid(os.path.join(FIXTURES, "multi.vdb"), "density", 0)
    np.testing.assert_allclose(g.index_to_world, EXPECTED["matrix"], atol=1e-12)
    np.testing.assert_allclose((np.array([1.0, 2.0, 3.0, 1.0]) @ g.index_to_world)[:3], EXPECTED["world_of_1_2_3"], atol=1e-9)


def test_every_grid_of_a_multi_grid_file_by_name_and_index():
    path = os.path.join(FIXTURES, "multi.vdb")
    assert grid_names(path) == [
        ("density", "fog volume"), ("temperature", "unknown"), ("density", "unknown"), ("vel", "unknown"),
        ("flags", "unknown"), ("surface", "level set"), ("empty", "unknown"),
    ]
    first, second = read_grid(path, "density", 0), read_grid(path, "density", 1)
    assert first.values.sum() == pytest.approx(EXPECTED["multi.vdb:density:0:values"].sum(), rel=1e-6)
    assert second.values.sum() == pytest.approx(EXPECTED["multi.vdb:density:1:values"].sum(), rel=1e-6)
    # no name: the index counts every grid of the file
    assert read_grid(path, "", 1).values.max() == pytest.approx(EXPECTED["multi.vdb:temperature:0:values"].max())
    with pytest.raises(GridError, match=r"multi\.vdb: no grid at index 2: the file has 2 grids named 'density' \('density', 'temperature', 'density', 'vel'"):
        read_grid(path, "density", 2)
    with pytest.raises(GridError, match=r"multi\.vdb: no grid named 'smoke' \(the file has: 'density', 'temperature', 'density', 'vel', 'flags', 'surface', 'empty'\)"):
        read_grid(path, "smoke")


@pytest.mark.parametrize(
    "field, message",
    [
        ("vel", r"grid 'vel' holds vec3 float values, not float"),
        ("flags", r"grid 'flags' holds bool values, not float"),
        ("surface", r"grid 'surface' is a level set \(signed distances to a surface\), not a density: convert it to a fog volume"),
        ("empty", r"grid 'empty' is empty \(no voxels\)"),
    ],
)
def test_grids_that_are_not_densities_are_named_with_the_reason(field, message):
    with pytest.raises(GridError, match=r"multi\.vdb: " + message):
        read_grid(os.path.join(FIXTURES, "multi.vdb"), field)


def test_every_segment_of_a_nanovdb_file():
    """nanovdb_convert writes one segment per grid; Warp alone reads the first one only."""
    path = os.path.join(FIXTURES, "segments.nvdb")
    assert [n for n, _ in grid_names(path)] == ["density", "density", "temperature"]
    for field, index in (("density", 0), ("density", 1), ("temperature", 0)):
        ref = EXPECTED[f"density_zip.vdb:{field}:{index}:values"]
        g = read_grid(path, field, index)
        # the same values as the .vdb it was converted from, its constant tiles included
        np.testing.assert_array_equal(interior(g, ref.shape, EXPECTED[f"density_zip.vdb:{field}:{index}:origin"]), ref)


def test_concatenated_nanovdb_files_are_one_file_of_two_segments(tmp_path):
    a, b = lumpy((5, 6, 7), 1), lumpy((4, 4, 4), 2) * 3.0
    write_nvdb(tmp_path / "a.nvdb", DenseGrid.from_voxel_size(a, 1.0, name="density"))
    write_nvdb(tmp_path / "b.nvdb", DenseGrid.from_voxel_size(b, 1.0, name="heat"))
    (tmp_path / "ab.nvdb").write_bytes((tmp_path / "a.nvdb").read_bytes() + (tmp_path / "b.nvdb").read_bytes())
    np.testing.assert_array_equal(interior(read_grid(tmp_path / "ab.nvdb", "heat"), b.shape), b)
    np.testing.assert_array_equal(interior(read_grid(tmp_path / "ab.nvdb", "", 0), a.shape), a)


def _double_vdb(values):
    """A one-leaf OpenVDB file of a double grid, uncompressed, written here from the format (OpenVDB 10's Python
    bindings cannot write double grids): values (8, 8, 8) at index origin (8, 16, 0), voxel size 0.5."""

    def string(s):
        return struct.pack("<I", len(s)) + s.encode()

    def meta(entries):
        out = struct.pack("<I", len(entries))
        for name, value in entries:
            out += string(name) + string("string") + string(value)
        return out

    grid = struct.pack("<I", 0) + meta([("class", "fog volume")])
    grid += string("UniformScaleMap") + struct.pack("<3d", 0.5, 0.5, 0.5) + struct.pack("<12d", *([0.5] * 3 + [2.0] * 3 + [4.0] * 3 + [1.0] * 3))
    grid += struct.pack("<i", 1) + struct.pack("<d", 0.0) + struct.pack("<II", 0, 1) + struct.pack("<3i", 0, 0, 0)
    upper_child = np.zeros(32768, bool)
    upper_child[0] = True
    lower_child = np.zeros(4096, bool)
    lower_child[(1 << 8) | (2 << 4) | 0] = True  # the leaf at (8, 16, 0): the lower node's child (1, 2, 0), z fastest
    leaf_mask = np.ones(512, bool)

    def mask(bits):
        return np.packbits(bits, bitorder="little").tobytes()

    def all_values(count):
        return struct.pack("<b", 6) + np.zeros(count, "<f8").tobytes()

    grid += mask(upper_child) + mask(np.zeros(32768, bool)) + all_values(32768)
    grid += mask(lower_child) + mask(np.zeros(4096, bool)) + all_values(4096)
    grid += mask(leaf_mask)  # the leaf's topology
    grid += mask(leaf_mask) + struct.pack("<b", 6) + values.astype("<f8").tobytes()  # its buffer
    head = struct.pack("<qIII", openvdb.MAGIC, 224, 10, 0) + b"\x01" + b"0" * 36 + meta([]) + struct.pack("<i", 1)
    descriptor_size = len(string("density")) + len(string("Tree_double_5_4_3")) + len(string("")) + 24
    grid_pos = len(head) + descriptor_size
    descriptor = string("density") + string("Tree_double_5_4_3") + string("") + struct.pack("<qqq", grid_pos, grid_pos, grid_pos + len(grid))
    return head + descriptor + grid


def test_double_grids(tmp_path):
    values = np.random.default_rng(3).random((8, 8, 8)) + 1e-12  # a double's digits beyond float32 round off
    (tmp_path / "d.vdb").write_bytes(_double_vdb(values.reshape(-1)))
    g = read_grid(tmp_path / "d.vdb", "density")
    np.testing.assert_array_equal(interior(g, (8, 8, 8), (8, 16, 0)), values.astype(np.float32))
    np.testing.assert_allclose((np.array([8.0, 16.0, 0.0, 1.0]) @ g.index_to_world)[:3], [4.0, 8.0, 0.0])


def test_third_party_files_read_as_openvdb_reads_them():
    """Houdini's files: a cloud (zip, active mask) and a smoke plume saved as half floats (1 M voxels)."""
    expected = json.load(open(os.path.join(FIXTURES, "third_party_expected.json")))
    for name, ref in expected.items():
        g = read_grid(os.path.join(THIRD_PARTY, name), "density")
        assert g.values.astype(np.float64).sum() == pytest.approx(ref["sum"], rel=1e-6), name
        assert g.values.max() == ref["max"]
        assert np.count_nonzero(g.values) <= ref["active"]
        probes = np.array([p for p, _ in ref["probes"]]) - g.index_origin
        np.testing.assert_array_equal(g.values[tuple(probes.T)], np.array([v for _, v in ref["probes"]], dtype=np.float32))
        np.testing.assert_allclose((np.array([1.0, 1.0, 1.0, 1.0]) @ g.index_to_world)[:3], ref["world_of_111"], rtol=1e-12)


def test_bad_grids_give_one_line_naming_the_file(tmp_path):
    path = tmp_path / "g.nvdb"
    write_nvdb(path, DenseGrid.from_voxel_size(lumpy(), 1.0, name="density"))
    with pytest.raises(GridError, match=r"missing\.nvdb: grid file not found"):
        read_grid(tmp_path / "missing.nvdb", "density")
    with pytest.raises(GridError, match=r"g\.nvdb: no grid named 'temperature' \(the file has: 'density'\)"):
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
    with pytest.raises(GridError, match=r"junk\.nvdb: not a NanoVDB file \(no NanoVDB signature\)"):
        read_grid(tmp_path / "junk.nvdb", "density")
    (tmp_path / "junk.vdb").write_bytes(b"not a grid at all, just some bytes")
    with pytest.raises(GridError, match=r"junk\.vdb: not an OpenVDB file \(no VDB signature\)"):
        read_grid(tmp_path / "junk.vdb", "density")
    for ext in ("vdb", "nvdb"):
        (tmp_path / f"empty.{ext}").write_bytes(b"")
        with pytest.raises(GridError, match=rf"empty\.{ext}: the file is empty"):
            read_grid(tmp_path / f"empty.{ext}", "density")
    (tmp_path / "grid.txt").write_text("x")
    with pytest.raises(GridError, match=r"grid\.txt: not a grid file"):
        read_grid(tmp_path / "grid.txt", "density")


@pytest.mark.parametrize("source", ["scenes/smoke_plume_density.nvdb", "tests/assets/openvdb/segments.nvdb", "tests/assets/openvdb/density_blosc.vdb", "tests/assets/openvdb/density_half_zip.vdb", "tests/assets/openvdb/density_none.vdb"])
def test_a_file_cut_anywhere_is_one_line_naming_it(tmp_path, source):
    """Issue 27's `head -c 30000` of a grid, and cuts at 40 other places: a GridError naming the file, never a crash."""
    data = open(os.path.join(ROOT, source), "rb").read()
    ext = os.path.splitext(source)[1]
    cuts = sorted({30000 % len(data), *np.linspace(1, len(data) - 1, 40).astype(int).tolist()})
    for cut in cuts:
        path = tmp_path / f"cut{ext}"
        path.write_bytes(data[:cut])
        with pytest.raises(GridError) as err:
            for field, _ in [("density", 0)] if ext == ".nvdb" and "segments" not in source else [("density", 0), ("temperature", 0)]:
                read_grid(path, field)
        text = str(err.value)
        assert text.startswith(str(path) + ": ") and "\n" not in text, (cut, text)


def test_blosc_files_without_blosc_name_the_extra(tmp_path, monkeypatch):
    volume = wp.Volume.load_from_numpy(lumpy((4, 4, 4)), bg_value=0.0, device="cpu")
    volume.save_to_nvdb(str(tmp_path / "b.nvdb"), codec="blosc")
    # blosc absent, whether or not the vdb extra is installed: a None entry makes `import blosc` fail
    monkeypatch.setitem(sys.modules, "blosc", None)
    with pytest.raises(GridError, match=r"b\.nvdb: blosc-compressed NanoVDB needs the blosc package: pip install 'warpmedia\[vdb\]'"):
        read_grid(tmp_path / "b.nvdb", "")
    with pytest.raises(GridError, match=r"density_blosc\.vdb: grid 'density' is blosc-compressed: reading it needs the blosc package: pip install 'warpmedia\[vdb\]'"):
        read_grid(os.path.join(FIXTURES, "density_blosc.vdb"), "density")


def test_vdb_reading_needs_no_system_tool(monkeypatch):
    """The .vdb path runs no subprocess (no nanovdb_convert)."""
    import subprocess

    def refuse(*args, **kwargs):
        raise AssertionError("a subprocess was started")

    monkeypatch.setattr(subprocess, "run", refuse)
    monkeypatch.setattr(subprocess, "Popen", refuse)
    assert read_grid(os.path.join(FIXTURES, "density_zip.vdb"), "temperature").values.max() > 0
    assert vdb.grid_names(os.path.join(FIXTURES, "density_zip.vdb"))
