"""The equal-time report: quick in CI (it must keep running), full with --full (writes benchmarks/results/REPORT.md)."""

import os

from benchmarks import report


def test_equal_time_report(full, results_dir):
    mode = report.modes()["full" if full else "quick"]
    summary = report.run(mode, results_dir, log=lambda m: None)
    text = open(os.path.join(results_dir, "REPORT.md")).read()
    for name in mode.scenes:
        assert f"## {name}" in text
        assert os.path.exists(os.path.join(results_dir, f"crops_{name}.png"))
    assert os.path.exists(os.path.join(results_dir, "convergence.png"))
    for data in summary["scenes"].values():
        for row in data["rows"]:
            assert row["spp"] > 0 and 0 <= row["smape"] < 1
    if full:
        # the cost per sample of the best technique (at most 1.3x equiangular) and fitted_product against the
        # paper's best are rows of REPORT.md's table, met or not; where they fall short, discussion.md says why
        # the slides' reductions and the unseen stage's 10%
        issue_rows = report.target_rows(summary)[: len(report.TARGETS) + len(report.BEST_TARGETS)]
        assert all(met for _, _, _, met in issue_rows), [row for row in issue_rows if not row[3]]
