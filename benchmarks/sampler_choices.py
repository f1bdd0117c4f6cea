"""Measure the choices the paper leaves open: Taylor order, Newton tolerance, oracle table size.

Each variant runs in its own process, because the choices are compile-time
constants of the Warp modules. Prints one JSON object with a markdown table.
"""

import json
import os
import subprocess
import sys
import time

from warpmedia.sampling import tabulated, taylor

HERE = os.path.dirname(os.path.abspath(__file__))

# the defaults' labels read the package's own constants, so that they cannot drift from the code
VARIANTS = [
    (f"taylor order {taylor.TAYLOR_ORDER} (default)", {}),
    ("taylor order 4", {"taylor.TAYLOR_ORDER": 4}),
    (f"newton tolerance {taylor.NEWTON_TOLERANCE.value:.0e} (default)".replace("e-0", "e-"), {}),
    ("newton tolerance 1e-3 (about 10 bits)", {"taylor.NEWTON_TOLERANCE": 1e-3}),
    (f"table {tabulated.TABLE_BINS} bins (default)", {}),
    ("table 16 bins", {"tabulated.TABLE_BINS": 16}),
    ("table 128 bins", {"tabulated.TABLE_BINS": 128}),
]
TECHNIQUES = {
    "taylor": ("taylor_tr_normal", "taylor_phase_normal"),
    "newton": ("taylor_tr_normal", "bezier_tr_taylor_phase_normal"),
    "table": ("tabulated_product",),
}


def measure(patch):
    sys.path.insert(0, os.path.join(HERE, "..", "tests"))
    sys.path.insert(0, HERE)
    import numpy as np
    import warp as wp

    wp.config.quiet = True

    for key, value in patch.items():
        module, name = key.split(".")
        mod = {"taylor": taylor, "tabulated": tabulated}[module]
        if name == "TABLE_BINS":
            setattr(mod, name, value)
            setattr(mod, "TABLE_BINS_F64", wp.constant(wp.float64(value)))
        elif isinstance(value, float):
            setattr(mod, name, wp.constant(wp.float64(value)))
        else:
            setattr(mod, name, value)
    import warpmedia.sampling as ws
    from configs import repeat_config
    from configs import battery_inputs
    from direct_kernels import direct_sample_kernels
    from reference import integrand
    from sampler_battery import BATTERY
    from samplerstats import reference, relative_variance_exact

    out = {}
    kinds = ("taylor_tr_normal", "taylor_phase_normal", "bezier_tr_taylor_phase_normal", "tabulated_product", "equiangular")
    kernels = direct_sample_kernels(kinds)
    for name in kinds:
        group = "anisotropic g=0.9" if "phase" in name else "isotropic"
        configs = BATTERY[group]
        rel = [relative_variance_exact(name, c) for c in configs]
        # bias with stratified u (deterministic): what an inexact inversion leaves
        n = 200_000
        u = (np.arange(n) + 0.5) / n
        biases = []
        for c in configs:
            t, p = ws.sample_distance(name, u=u, **repeat_config(c, n))
            w = np.where(p > 0, integrand(c, t.astype(np.float64)) / np.where(p > 0, p, 1), 0)
            biases.append(abs(w.mean() / reference(c) - 1))
        out[name] = {"relvar": float(np.median(rel)), "bias": float(np.max(biases))}
    # cost: each technique's own kernel over the whole battery, best of 5 interleaved rounds (as the sampler benchmark)
    n = 200_000
    every = [c for group_configs in BATTERY.values() for c in group_configs]
    inputs = battery_inputs(every, n)
    uu = wp.array(np.random.default_rng(0).random(n).astype(np.float32))
    outputs = [wp.zeros(n, dtype=float), wp.zeros(n, dtype=float)]
    for name in kinds:
        wp.launch(kernels[name], dim=1000, inputs=[inputs, uu, *outputs])
    for _ in range(5):
        for name in kinds:
            t0 = time.perf_counter()
            wp.launch(kernels[name], dim=n, inputs=[inputs, uu, *outputs])
            wp.synchronize()
            out[name]["seconds"] = min(out[name].get("seconds", np.inf), time.perf_counter() - t0)
    return out


def main():
    if len(sys.argv) > 1:
        print(json.dumps(measure(json.loads(sys.argv[1]))))
        return
    rows = []
    for label, patch in VARIANTS:
        res = subprocess.run([sys.executable, __file__, json.dumps(patch)], check=True, capture_output=True, text=True)
        rows.append((label, json.loads(res.stdout.strip().splitlines()[-1])))
    lines = [
        "| variant | technique | median relative variance | worst error of 200k stratified samples | cost x equiangular |",
        "|---|---|---|---|---|",
    ]
    for label, res in rows:
        family = label.split()[0]
        for name in TECHNIQUES[family]:
            r = res[name]
            cost = r["seconds"] / res["equiangular"]["seconds"]
            lines.append(f"| {label} | `{name}` | {r['relvar']:.4g} | {r['bias']:.1e} | {cost:.2f} |")
    print(json.dumps({"rows": rows, "markdown": "\n".join(lines)}))


if __name__ == "__main__":
    main()
