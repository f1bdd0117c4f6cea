"""The grid-file loading benchmark: quick mode runs it; full mode writes benchmarks/results/vdb_load.md and checks the figure."""

import vdb_load


def test_vdb_load(full, results_dir):
    rows = vdb_load.main(["--out", results_dir] + ([] if full else ["--quick"]))
    smoke = rows[0]
    assert smoke["openvdb_active"] > 1_000_000 and smoke["nonzero"] <= smoke["openvdb_active"]
    if full:
        assert smoke["seconds"] <= 2.0, f"a 1 M-voxel .vdb took {smoke['seconds']:.2f} s (issue 31 asks at most 2 s)"
