import os
import sys

HERE = os.path.dirname(__file__)
# the benchmarks reuse the tests' independent reference integrand and quadrature
sys.path.insert(0, os.path.join(HERE, "..", "tests"))
sys.path.insert(0, HERE)

import warp as wp  # noqa: E402

wp.config.quiet = True

RESULTS = os.path.join(HERE, "results")
