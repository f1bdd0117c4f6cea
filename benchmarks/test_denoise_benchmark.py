"""Open Image Denoise on the gallery: quick in CI (it must keep running), full with --full (writes benchmarks/results/denoise.md).

The full run checks issue 28's figure: on every gallery scene at 16 spp the denoised image's relMSE against a
long reference is at most 0.3x the noisy image's.
"""

import os

import pytest

from benchmarks import denoise

pytest.importorskip("pyoidn")


def test_denoise_report(full, results_dir):
    mode = denoise.modes()["full" if full else "quick"]
    summary = denoise.run(mode, results_dir, log=lambda m: None)
    text = open(os.path.join(results_dir, "denoise.md")).read()
    for name in mode.scenes:
        assert f"| {name} |" in text
    for row in summary["rows"]:
        assert 0 < row["denoised_relmse"] and 0 < row["noisy_relmse"] and row["aov_share"] > 0
        # even the quick mode's small images must come out closer to the reference than the noisy ones
        assert row["ratio"] < 1.0, row
    if full:
        assert summary["met"], [(r["scene"], round(r["ratio"], 3)) for r in summary["rows"]]
