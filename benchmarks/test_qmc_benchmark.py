"""Sobol' against independent sampling at equal time: quick in CI (it must keep running), full with --full (writes benchmarks/results/qmc.md)."""

import os

from benchmarks import qmc_report


def test_qmc_report(full, results_dir):
    mode = qmc_report.modes()["full" if full else "quick"]
    summary = qmc_report.run(mode, results_dir, log=lambda m: None)
    text = open(os.path.join(results_dir, "qmc.md")).read()
    for name in mode.scenes:
        assert f"| {name} |" in text
    for row in summary["rows"] + summary["deep"]:
        assert 0 < row["smape_sobol"] < 1 and 0 < row["smape_independent"] < 1
        assert row["independent_spp"] >= 1 and row["cost_ratio"] > 0
        assert row["floor_relmse"] < row["relmse_independent"]
    # stratified distances pay on the fog-lamp stage at any size: the issue's own case
    unseen = next(r for r in summary["rows"] if r["scene"] == "unseen_lamp_g09")
    assert unseen["smape_ratio"] < 1.0
