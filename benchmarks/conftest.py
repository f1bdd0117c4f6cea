"""The benchmark suite: quick by default (CI runs it, under 3 minutes), full with --full.

Quick mode checks that every benchmark still runs and writes its report to a
temporary folder. Full mode measures for real, writes benchmarks/results/ and
checks the figures the issues ask for.
"""

import os
import sys

import pytest

HERE = os.path.dirname(__file__)
# the benchmarks reuse the tests' independent reference integrand and quadrature
sys.path.insert(0, os.path.join(HERE, "..", "tests"))
sys.path.insert(0, HERE)

import warp as wp  # noqa: E402

wp.config.log_level = getattr(wp, "LOG_WARNING", 30)

RESULTS = os.path.join(HERE, "results")


def pytest_addoption(parser):
    parser.addoption("--full", action="store_true", default=False, help="run the full benchmark suite and write benchmarks/results/")


@pytest.fixture(scope="session")
def full(request):
    return bool(request.config.getoption("--full"))


@pytest.fixture(scope="session")
def results_dir(full, tmp_path_factory):
    """Where a benchmark writes its report: benchmarks/results/ in full mode, a temporary folder otherwise."""
    return RESULTS if full else str(tmp_path_factory.mktemp("results"))
