"""How fast .vdb and .nvdb files load, and the memory it takes: writes benchmarks/results/vdb_load.md.

    python benchmarks/vdb_load.py            # 5 loads of each file, the median; writes benchmarks/results/vdb_load.md
    python benchmarks/vdb_load.py --quick    # 1 load of each, into a temporary folder (what CI runs)

Files: the two third-party Houdini files of scenes/third_party (a smoke plume of 1,049,275 active voxels saved as
half floats; a zip-compressed cloud of 415,642), the gallery's .nvdb grids, and the OpenVDB fixtures in every
codec. For each: the median wall time of ``warpmedia.io.vdb.read_grid`` (file read, decompression, the dense box),
the peak of Python's traced allocations during a load (NumPy's arrays included) and the dense grid's own size.
With tinyvdb installed (it is not a dependency), the voxels it finds are set beside OpenVDB's count.
"""

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
import tracemalloc

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..")
sys.path.insert(0, ROOT)

from warpmedia.io.vdb import read_grid  # noqa: E402

FIXTURES = os.path.join(ROOT, "tests", "assets", "openvdb")
FILES = [
    ("scenes/third_party/houdini_smoke.vdb", "density", "Houdini smoke, half floats, active-mask compression, 1.05 M active voxels"),
    ("scenes/third_party/wdas_cloud_sixteenth.vdb", "density", "Disney cloud 1/16, zip + active mask"),
    ("scenes/smoke_plume_density.nvdb", "density", "gallery plume (.nvdb, zip)"),
    ("scenes/cloud_sun_density.nvdb", "density", "gallery cloud (.nvdb, zip)"),
    ("tests/assets/openvdb/density_none.vdb", "temperature", "OpenVDB fixture, uncompressed"),
    ("tests/assets/openvdb/density_blosc.vdb", "temperature", "OpenVDB fixture, blosc"),
    ("tests/assets/openvdb/density_half_zip.vdb", "temperature", "OpenVDB fixture, half, zip"),
    ("tests/assets/openvdb/segments.nvdb", "temperature", "nanovdb_convert, 3rd segment"),
]


def measure(path, field, runs):
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        grid = read_grid(path, field)
        times.append(time.perf_counter() - start)
    tracemalloc.start()
    read_grid(path, field)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return statistics.median(times), peak, grid


def tinyvdb_voxels(path):
    """Active voxels tinyvdb reads from a .vdb (None when tinyvdb is not installed)."""
    try:
        import tinyvdb
    except ImportError:
        return None
    f = tinyvdb.open(path)
    f.read_grids()
    return int(f.grid(0).to_sparse()["count"])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one load of each file, report into a temporary folder")
    parser.add_argument("--out", default=None, help="the report's folder (default benchmarks/results, or a temporary one with --quick)")
    args = parser.parse_args(argv)
    runs = 1 if args.quick else 5
    out = args.out or (tempfile.mkdtemp(prefix="vdb_load_") if args.quick else os.path.join(HERE, "results"))
    read_grid(os.path.join(FIXTURES, "density_zip.vdb"), "density")  # Warp's module load, not a file's cost
    expected = json.load(open(os.path.join(FIXTURES, "third_party_expected.json")))
    load = os.getloadavg()
    rows = []
    for rel, field, what in FILES:
        path = os.path.join(ROOT, rel)
        seconds, peak, grid = measure(path, field, runs)
        dense = grid.values.nbytes
        row = dict(file=rel, what=what, size=os.path.getsize(path), seconds=seconds, peak=peak, dense=dense, shape=grid.values.shape, nonzero=int(np.count_nonzero(grid.values)))
        name = os.path.basename(rel)
        if name in expected:
            row["openvdb_active"] = expected[name]["active"]
            row["tinyvdb_active"] = tinyvdb_voxels(path)
        rows.append(row)
    lines = [
        "# Loading grid files (`benchmarks/vdb_load.py`)",
        "",
        f"{'Quick run (1 load each)' if args.quick else f'Median of {runs} loads each'}, one process, load average "
        f"{load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min) on this 2-core machine. "
        "Time: `warpmedia.io.vdb.read_grid` from the file on disk to the DenseGrid. Peak: Python's traced allocations "
        "during one load (NumPy's included; the file's bytes, the decompressed buffers and the dense box).",
        "",
        "| file | what | file MB | dense box | dense MB | time (s) | peak traced MB |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        box = "x".join(str(n) for n in r["shape"])
        lines.append(f"| `{r['file']}` | {r['what']} | {r['size'] / 2**20:.2f} | {box} | {r['dense'] / 2**20:.1f} | {r['seconds']:.3f} | {r['peak'] / 2**20:.1f} |")
    smoke = rows[0]
    lines += [
        "",
        f"The issue's figure: a 1 M-voxel .vdb ({smoke['openvdb_active']:,} active voxels, `{smoke['file']}`) loads in "
        f"{smoke['seconds']:.2f} s (at most 2 s asked), with a peak of {smoke['peak'] / 2**20:.0f} MB of traced allocations "
        f"for a dense grid of {smoke['dense'] / 2**20:.0f} MB.",
    ]
    third = [r for r in rows if "openvdb_active" in r]
    if any(r["tinyvdb_active"] is not None for r in third):
        lines += ["", "Voxels found, against OpenVDB 10's own count:", "", "| file | OpenVDB | tinyvdb | warpmedia (non-zero) |", "|---|---|---|---|"]
        for r in third:
            lines.append(f"| `{r['file']}` | {r['openvdb_active']:,} | {r['tinyvdb_active']:,} | {r['nonzero']:,} |")
    os.makedirs(out, exist_ok=True)
    target = os.path.join(out, "vdb_load.md")
    with open(target, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(target)
    return rows


if __name__ == "__main__":
    main()
