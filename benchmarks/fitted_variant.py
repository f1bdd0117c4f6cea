"""One fitted_product variant, measured in its own process: ``python fitted_variant.py BINS``.

FIT_BINS sizes Warp vector types, so a variant is a copy of the package with
the constant changed, imported from a temporary folder. Prints one JSON
object: the relative variance of each configuration of the fitted battery, and
the cost per sample against equiangular on the sampler benchmark's lamp battery, each in its own
kernel (``direct_kernels.py``).
"""

import json
import os
import re
import shutil
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def package_copy(bins, folder):
    shutil.copytree(os.path.join(ROOT, "warpmedia"), os.path.join(folder, "warpmedia"), ignore=shutil.ignore_patterns("__pycache__"))
    path = os.path.join(folder, "warpmedia", "sampling", "fitted.py")
    with open(path) as f:
        source = f.read()
    source, count = re.subn(r"^FIT_BINS = \d+$", f"FIT_BINS = {bins}", source, flags=re.M)
    assert count == 1, "fitted.py must define FIT_BINS once"
    with open(path, "w") as f:
        f.write(source)


def measure(bins):
    sys.path.insert(0, os.path.join(ROOT, "tests"))
    sys.path.insert(0, HERE)
    import numpy as np
    import warp as wp

    wp.config.quiet = True
    import samplerstats
    import warpmedia.sampling as ws
    from configs import battery_inputs
    from direct_kernels import direct_sample_kernels
    from fitted_battery import fitted_battery
    from sampler_battery import BATTERY

    samplerstats.FIT_BINS = bins  # the quadrature's breakpoints follow the variant's nodes
    relvar = [samplerstats.relative_variance_exact("fitted_product", c) for c in fitted_battery()]

    configs = [c for group in BATTERY.values() for c in group]
    n = 400_000
    inputs = battery_inputs(configs, n)
    u = wp.array(np.random.default_rng(1).random(n).astype(np.float32))
    out = [wp.zeros(n, dtype=float), wp.zeros(n, dtype=float)]
    kernels = direct_sample_kernels(("equiangular", "fitted_product"))
    best = {}
    for _ in range(7):
        for name in ("equiangular", "fitted_product"):
            t0 = time.perf_counter()
            wp.launch(kernels[name], dim=n, inputs=[inputs, u, *out])
            wp.synchronize()
            best[name] = min(best.get(name, np.inf), time.perf_counter() - t0)
    return {"bins": bins, "package": os.path.dirname(ws.__file__), "relvar": relvar, "cost": best["fitted_product"] / best["equiangular"]}


def main():
    bins = int(sys.argv[1])
    with tempfile.TemporaryDirectory() as folder:
        package_copy(bins, folder)
        sys.path.insert(0, folder)
        print(json.dumps(measure(bins)))


if __name__ == "__main__":
    main()
