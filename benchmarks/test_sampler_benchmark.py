"""Sampler benchmark: samples per second per technique, and relative variance against the oracle.

Run with ``python -m pytest benchmarks/test_sampler_benchmark.py``. It writes
``benchmarks/results/sampling.md``. Costs are ratios measured in one process,
technique against equiangular, so that a shared machine's noise cancels.
"""

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import warp as wp

import warpmedia.sampling as ws
from configs import battery_inputs
from direct_kernels import direct_sample_kernels
from sampler_battery import BATTERY
from samplerstats import relative_variance_exact
from warpmedia.sampling.host import sample_distance_kernel

SAMPLES = 400_000


def battery(full):
    """The whole battery in full mode; three configurations per group in quick mode."""
    return BATTERY if full else {group: configs[:3] for group, configs in BATTERY.items()}


@pytest.fixture(scope="module")
def launch_inputs(full):
    """Warp arrays of the battery repeated to SAMPLES rows, and uniform numbers."""
    wa = battery_inputs([c for group in battery(full).values() for c in group], SAMPLES)
    u = wp.array(np.random.default_rng(1).random(SAMPLES).astype(np.float32))
    return wa, u, wp.zeros(SAMPLES, dtype=float), wp.zeros(SAMPLES, dtype=float)


@pytest.fixture(scope="module")
def direct_kernels():
    return direct_sample_kernels()


def run_technique(name, launch_inputs, count=SAMPLES, kernels=None):
    """One launch: through the host API's by-id kernel, or through the technique's own kernel in ``kernels``."""
    wa, u, out_t, out_pdf = launch_inputs
    if kernels is None:
        # the weights go to out_t after the distances: only the time is measured
        wp.launch(sample_distance_kernel, dim=count, inputs=[ws.technique_id(name), wa, u, out_t, out_pdf, out_t])
    else:
        wp.launch(kernels[name], dim=count, inputs=[wa, u, out_t, out_pdf])
    wp.synchronize()


@pytest.mark.parametrize("technique", ws.TECHNIQUES)
def test_throughput(benchmark, technique, launch_inputs, direct_kernels):
    count = SAMPLES // 10 if technique == "tabulated_product" else SAMPLES
    run_technique(technique, launch_inputs, count, direct_kernels)  # compile and warm up
    benchmark.pedantic(run_technique, args=(technique, launch_inputs, count, direct_kernels), rounds=5, iterations=1)
    if benchmark.stats is not None:  # None under --benchmark-disable
        benchmark.extra_info["samples_per_second"] = count / benchmark.stats.stats.min


def measure_costs(launch_inputs, repeats, kernels=None):
    """Nanoseconds per sample of every technique, interleaved in one run, best of ``repeats``."""
    best = {}
    for name in ws.TECHNIQUES:
        run_technique(name, launch_inputs, 1000, kernels)
    for _ in range(repeats):
        for name in ws.TECHNIQUES:
            count = SAMPLES // 10 if name == "tabulated_product" else SAMPLES
            t0 = time.perf_counter()
            run_technique(name, launch_inputs, count, kernels)
            dt = (time.perf_counter() - t0) / count * 1e9
            best[name] = min(best.get(name, np.inf), dt)
    return best


def relative_variances(full):
    table = {}
    for group, configs in battery(full).items():
        rows = []
        for cfg in configs:
            rows.append({t: relative_variance_exact(t, cfg) for t in ws.TECHNIQUES})
        table[group] = rows
    return table


CHOICES_SCRIPT = os.path.join(os.path.dirname(__file__), "sampler_choices.py")


# the sampling issue's speed figures: technique -> most it may cost, times equiangular
COST_TARGETS = {
    "point_normal": 1.3,
    "taylor_tr_normal": 4.0,
    "taylor_phase_normal": 4.0,
    "bezier_phase_taylor_tr_normal": 4.0,
    "bezier_tr_taylor_phase_normal": 4.0,
    "bezier_tr_taylor_phase": 4.0,
    "fitted_product": 2.0,
}


def test_sampler_report(launch_inputs, direct_kernels, full, results_dir):
    costs = measure_costs(launch_inputs, repeats=7 if full else 1, kernels=direct_kernels)
    by_id = measure_costs(launch_inputs, repeats=7 if full else 1)
    variances = relative_variances(full)
    if full:
        choices = json.loads(subprocess.run([sys.executable, CHOICES_SCRIPT], check=True, capture_output=True, text=True).stdout)
    else:
        choices = {"markdown": "(measured in full mode only: `python -m pytest benchmarks --full`)"}
    base = costs["equiangular"]
    lines = [
        "# Distance samplers: cost and variance",
        "",
        f"Measured on this machine ({os.cpu_count()} cores, 1 thread, float32 I/O, float64 internals) "
        f"by `python -m pytest benchmarks/test_sampler_benchmark.py`, {time.strftime('%Y-%m-%d')}.",
        "",
        "Cost: ns per sample on the battery below, best of 7 interleaved runs of 400k samples, in a kernel",
        "that calls the technique's own function, as the renderer does (`benchmarks/direct_kernels.py`);",
        "beside it, the same through the host API's by-id kernel (until its switch over the techniques was",
        "inlined, that kernel added an uneven 0 to 70 ns per sample, which flattered the slower techniques);",
        "relative variance: Var[f/p] / E[f/p]^2 by quadrature, as a ratio to `tabulated_product`'s,",
        f"median (and geometric mean) over {len(next(iter(variances.values())))} configurations per group.",
        "",
        "| technique | notation | ns/sample | x equiangular | by id: ns/sample | by id: x equiangular | "
        + " | ".join(f"{g}: median (geo-mean) x oracle" for g in variances) + " |",
        "|---|---|---|---|---|---|" + "---|" * len(variances),
    ]
    summary = {}
    for name in ws.TECHNIQUES:
        cells = []
        for group, rows in variances.items():
            ratios = np.array([r[name] / r["tabulated_product"] for r in rows])
            cells.append(f"{np.median(ratios):.3g} ({np.exp(np.mean(np.log(ratios))):.3g})")
            summary.setdefault(group, {})[name] = float(np.median([r[name] for r in rows]))
        info = ws.TECHNIQUE_INFO[name]
        lines.append(
            f"| `{name}` | {info.notation} | {costs[name]:.0f} | {costs[name] / base:.2f} | {by_id[name]:.0f} | "
            f"{by_id[name] / by_id['equiangular']:.2f} | " + " | ".join(cells) + " |"
        )
    lines += ["", "Median relative variance (absolute):", ""]
    lines += ["| technique | " + " | ".join(summary) + " |", "|---|" + "---|" * len(summary)]
    for name in ws.TECHNIQUES:
        lines.append(f"| `{name}` | " + " | ".join(f"{summary[g][name]:.3g}" for g in summary) + " |")
    unmet = {name: costs[name] / base for name, most in COST_TARGETS.items() if costs[name] > most * base}
    lines += ["", "Cost figures (direct kernels): " + ", ".join(
        f"`{name}` {costs[name] / base:.2f}x (at most {most}x: {'NOT MET' if name in unmet else 'met'})" for name, most in COST_TARGETS.items()
    ) + "."]
    lines += ["", "## The choices the paper leaves open", "", choices["markdown"], ""]
    os.makedirs(results_dir, exist_ok=True)
    with open(os.path.join(results_dir, "sampling.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    if not full:
        return  # quick mode: timings on a busy machine prove nothing
    # the issues' figures, measured as the renderer pays them
    assert not unmet, f"cost per sample over its figure (x equiangular): {unmet}"
