"""The backward pass's benchmarks (issue 30): quick in CI (they must keep running), full with --full (writes benchmarks/results/gradients.md)."""

import os

from benchmarks import gradients


def test_gradient_benchmarks(full, results_dir):
    out = os.path.join(results_dir, "gradients.md")
    results = gradients.main(([] if full else ["--quick"]) + ["--out", out])
    text = open(out).read()
    assert "## 1. The cost of a gradient pass" in text and "## 3. The fog fit" in text
    for name, (forward, backward, _) in results["cost"].items():
        assert forward > 0 and backward > 0
    for name, (ratios, spp_a, spp_b, seconds, _) in results["variance"].items():
        assert spp_a >= 1 and spp_b >= 1 and all(s > 0 for s in seconds) and all(r > 0 for r, _, _ in ratios.values())
    history, truth, final, _ = results["fit"]
    assert history[-1][1] < history[0][1]  # the fit's loss goes down, even in four steps
    if full:
        # the figures: a gradient pass at most 3x a forward pass, the fog fit within 2%
        assert all(b / f <= 3.0 for f, b, _ in results["cost"].values())
        assert all(abs(float(final[p]) - float(truth[p])) <= 0.02 * abs(float(truth[p])) for p in truth)


def test_the_smoke_example_runs(results_dir):
    """examples/fit_smoke.py in its quick mode (the full fit's output is benchmarks/results/gradients_smoke_fit.txt)."""
    import sys

    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "examples"))
    import fit_smoke

    history, floor, final = fit_smoke.main(["--quick", "--out", os.path.join(results_dir, "fit_smoke.png")])
    assert len(history) == 3 and history[-1][1] < history[0][1] and floor > 0 and final > 0
