"""Cycles against warpmedia on the fog-lamp stage (issue 18): optional, skipped unless a Python with bpy is named.

bpy lives in its own virtual environment, never warpmedia's: point
``WARPMEDIA_CYCLES_PYTHON`` at it (benchmarks/discussion.md). Without it the
module skips at collection and imports nothing of the comparison. Quick mode
renders short references in 6 independent chunks each and checks that the two
renderers agree in the mean, within 5 standard errors: Cycles is an independent
implementation of the same integral. Full mode runs the whole comparison,
writes benchmarks/results/cycles.md, and checks the issue's figure.
"""

import json
import os
import subprocess
import sys

import pytest


def _python_with_bpy():
    for exe in (os.environ.get("WARPMEDIA_CYCLES_PYTHON"), sys.executable):
        if exe and os.path.exists(exe) and subprocess.run([exe, "-c", "import bpy"], capture_output=True).returncode == 0:
            return exe
    return None


CYCLES_PYTHON = _python_with_bpy()
if CYCLES_PYTHON is None:
    pytest.skip("no Python with bpy: set WARPMEDIA_CYCLES_PYTHON to run the Cycles comparison", allow_module_level=True)

import cycles_compare  # noqa: E402  (only once bpy is known to be there)


def test_cycles_comparison(full, results_dir, tmp_path):
    out = os.path.join(results_dir, "cycles.md")
    args = ["--cycles-python", CYCLES_PYTHON, "-o", out]
    if not full:
        args += ["--time", "0.5", "--reference-time", "6", "--chunks", "6", "--seeds", "1",
                 "--techniques", "equiangular,fitted_product", "--cycles-methods", "equiangular,mis",
                 "--workdir", str(tmp_path)]
    assert cycles_compare.main(args) == 0
    with open(os.path.splitext(out)[0] + ".json") as f:
        report = json.load(f)
    a = report["agreement"]
    # the means of two independent renderers, each with a standard error from its chunks
    assert abs(a["ratio"]) <= 5 * a["ratio_se"], f"warpmedia/Cycles - 1 = {a['ratio']:+.4%} +- {a['ratio_se']:.4%}"
    # a flipped film, or one shifted by a pixel (2.5% in a quadrant here), agrees in the mean but not region by region
    assert all(abs(q - 1) < 0.01 for q in a["quadrants"]), a["quadrants"]
    if full:
        assert abs(a["ratio"]) < 1e-3, "the references must agree to 0.1% in the mean"
        cycles = [s for s in report["summary"] if s["renderer"] == "Cycles"]
        best = min(s["smape_own"] for s in cycles)
        ours = next(s for s in report["summary"] if s["renderer"] == "warpmedia" and s["technique"] == "fitted_product")
        # the issue's figure: SMAPE <= 0.5x Cycles' best on this stage, on our side
        assert ours["smape_own"] <= 0.5 * best, f"fitted_product SMAPE {ours['smape_own']:.4f} is {ours['smape_own'] / best:.2f}x Cycles' best {best:.4f}"
