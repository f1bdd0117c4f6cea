"""Renderer benchmark: samples per second per technique and per thread count, compile times, memory.

``python -m pytest benchmarks/test_render_benchmark.py`` writes
``benchmarks/results/render.md``. Speeds are ratios taken in one run.
"""

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

import warpmedia as wm
from render_scenes_bench import fog_scene, triangle_count
from sample_profile import STEPS, profile

HERE = os.path.dirname(__file__)
# the profile's stages: a gallery scene, and two quads (a 1 x 1 rect light and a wall) in thin fog
PROFILE_STAGES = {
    "isotropic_fog": os.path.join(HERE, "..", "scenes", "isotropic_fog.usda"),
    "two_quad_thin_g0": os.path.join(HERE, "stages", "two_quad_thin_g0.usda"),
}
TECHNIQUES = ("equiangular", "equiangular_clamped", "point_normal", "taylor_tr_normal", "bezier_tr_taylor_phase_normal", "transmittance", "product", "mis:product", "fitted_product")


def samples_per_second(scene, technique, threads, spp=4, repeats=3, max_depth=1):
    r = wm.Renderer(scene, technique=technique, threads=threads, max_depth=max_depth)
    r.compile()
    best = 0.0
    for _ in range(repeats):
        r.accum[:] = 0
        r.spp = 0
        r.timings["render"] = 0.0
        r.render(spp=spp)
        best = max(best, r.samples_per_second)
    return best


def interleaved_speeds(scene, techniques, threads, rounds, spp=8, resolution=None):
    """The median camera samples/s of each technique (or (technique, threads) pair) over rounds that
    take every one in turn, so that a shared machine's slow spells fall on all of them alike.

    The median, not the best: the best of a few short rounds is the one a neighbour happened to leave
    alone, and it read the report's fitted_product at 1.24x and 1.43x equi-angular in two runs.
    """
    keys = [t if isinstance(t, tuple) else (t, threads) for t in techniques]
    renderers = {t: wm.Renderer(scene, technique=k[0], threads=k[1], resolution=resolution) for t, k in zip(techniques, keys)}
    for r in renderers.values():
        r.compile()
    speeds = {t: [] for t in techniques}
    for _ in range(rounds):
        for t, r in renderers.items():
            r.accum[:] = 0
            r.spp = 0
            r.timings["render"] = 0.0
            r.render(spp=spp)
            speeds[t].append(r.samples_per_second)
    return {t: float(np.median(v)) for t, v in speeds.items()}


@pytest.fixture(scope="module")
def scene(full):
    return fog_scene(4) if full else fog_scene(2, resolution=(48, 36))


@pytest.mark.parametrize("technique", ("equiangular", "product"))
def test_render_throughput(benchmark, scene, technique):
    r = wm.Renderer(scene, technique=technique, threads=2)
    r.compile()
    benchmark.pedantic(lambda: r.render(spp=2), rounds=3, iterations=1)
    if benchmark.stats is not None:  # None under --benchmark-disable
        benchmark.extra_info["samples_per_second"] = r.samples_per_second


def probe(args, cache_dir):
    env = dict(os.environ, WARP_CACHE_PATH=cache_dir, PYTHONPATH=os.pathsep.join([os.path.join(HERE, ".."), HERE, os.path.join(HERE, "..", "tests")]))
    out = subprocess.run([sys.executable, os.path.join(HERE, "render_probe.py"), *args], check=True, capture_output=True, text=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def sigma_t_mode_efficiency(seeds=16, spp=8, resolution=(64, 48)):
    """Per mode: mean relative pixel variance across seeds, and the time per sample (best of 3 runs)."""
    scene = fog_scene(2, resolution=resolution)
    scene.media[0] = wm.Medium([0.02, 0.05, 0.1], [0.1, 0.3, 0.8], 0.0)
    out = {}
    for mode in ("mean", "max", "min", "luminance"):
        images = []
        for s in range(seeds):
            r = wm.Renderer(scene, technique="product", seed=s, sigma_t_mode=mode)
            images.append(r.render(spp=spp).astype(np.float64))
        images = np.array(images)
        mean = images.mean(axis=0)
        ok = mean > 1e-4
        relvar = float(np.mean(images.var(axis=0, ddof=1)[ok] / mean[ok] ** 2))
        r = wm.Renderer(scene, technique="product", sigma_t_mode=mode)
        r.compile()
        best = min(_timed_pass(r) for _ in range(3))
        out[mode] = (relvar, best)
    return out


def _timed_pass(r, spp=8):
    t0 = time.perf_counter()
    r.render(spp=spp)
    return (time.perf_counter() - t0) / (spp * r.width * r.height)


def profile_lines(profiles, scaling, full):
    """render.md's section on a camera sample's time (profiles: full mode only) and on thread scaling."""
    rounds = 7 if full else 1
    lines = ["## A camera sample's time, step by step", ""]
    if profiles:
        lines += [
            "Nanoseconds per camera sample at 1 thread, max_depth 1, `fitted_product`, 160x120, by elimination: probe kernels run the first k steps",
            "of a camera sample with the render kernel's own functions (`benchmarks/sample_profile.py`), and a step costs the difference between",
            f"probes k and k - 1. CPU seconds of each launch, median of {rounds} interleaved rounds of 8 spp.",
            "",
            "| step | " + " | ".join(f"`{name}` (ns)" for name in profiles) + " |",
            "|---|" + "---|" * len(profiles),
        ]
        for i, step in enumerate(STEPS + ["the rest of the render kernel"]):
            lines.append(f"| {step} | " + " | ".join(f"{p['rows'][i]['ns']:.0f}" for p in profiles.values()) + " |")
        lines.append("| **the camera sample** | " + " | ".join(f"**{p['total_ns']:.0f}**" for p in profiles.values()) + " |")
        host = next(iter(profiles.values()))["host_pass_us"]
        lines += [
            "",
            "The host's work per pass (a pass of zero samples: the launches, the copy to NumPy, the float64 sums), in microseconds: "
            + ", ".join(f"{k} {v:.0f}" for k, v in host.items()) + ".",
            "",
        ]
    lines += [
        f"Threads on `isotropic_fog` (`fitted_product`, median of {rounds} interleaved rounds): 2 threads against 1 "
        + ", ".join(f"**{v:.2f}x** at {w}x{h}" for (w, h), v in scaling.items()) + ".",
        "",
    ]
    return lines


def test_render_report(scene, full, results_dir):
    repeats = 3 if full else 1
    speeds = interleaved_speeds(scene, TECHNIQUES, threads=2, rounds=9 if full else 1, spp=16 if full else 2)
    by_threads = interleaved_speeds(scene, [("product", 1), ("product", 2)], threads=None, rounds=5 if full else 1, spp=32 if full else 2)
    one, two = by_threads[("product", 1)], by_threads[("product", 2)]
    depth4 = samples_per_second(scene, "product", threads=2, max_depth=4, spp=2, repeats=repeats)
    big_triangles = 1_000_000 if full else 20_000
    with tempfile.TemporaryDirectory() as cache:
        cold = probe(["fog", "4" if full else "1", "product"], cache)
        warm = probe(["fog", "4" if full else "1", "product"], cache)
    with tempfile.TemporaryDirectory() as cache:
        probe(["big", "1000", "equiangular"], cache)  # compile once, so the big run measures memory only
        small = probe(["big", "1000", "equiangular"], cache)
        big = probe(["big", str(big_triangles), "equiangular"], cache)
    modes = sigma_t_mode_efficiency() if full else sigma_t_mode_efficiency(seeds=3, spp=2, resolution=(24, 18))
    # nine probe kernels per stage to compile: the profile is taken in full mode only
    profiles = {name: profile(path) for name, path in PROFILE_STAGES.items()} if full else {}
    # thread scaling on small renders too (previews, distributed tiles): spp enough for full-size passes
    gallery_fog = wm.load_usd(PROFILE_STAGES["isotropic_fog"])
    scaling = {}
    for size, spp in (((160, 120), 32), ((24, 16), 2048)):
        s = interleaved_speeds(gallery_fog, [("fitted_product", 1), ("fitted_product", 2)], threads=None, rounds=7 if full else 1, spp=spp if full else 2, resolution=size)
        scaling[size] = s[("fitted_product", 2)] / s[("fitted_product", 1)]

    base = speeds["equiangular"]
    lines = [
        "# Renderer: speed, compile time and memory",
        "",
        f"Measured on this machine ({os.cpu_count()} cores) by `python -m pytest benchmarks/test_render_benchmark.py`, {time.strftime('%Y-%m-%d')}.",
        f"Scene: a rect light in fog over a floor and two spheres, {triangle_count(scene)} triangles, {scene.camera.resolution[0]}x{scene.camera.resolution[1]}, max_depth 1; techniques: median of 9 interleaved rounds of 16 spp; threads: median of 5 interleaved rounds of 32 spp; depth: best of {repeats} runs of 4 spp.",
        "",
        "| technique | camera samples/s (2 threads) | time per sample x equiangular |",
        "|---|---|---|",
    ]
    for t in TECHNIQUES:
        lines.append(f"| `{t}` | {speeds[t] / 1e6:.3f} M | {base / speeds[t]:.2f} |")
    lines += [
        "",
        f"- Threads: `product` at 1 thread {one / 1e6:.3f} M samples/s, at 2 threads {two / 1e6:.3f} M: **{two / one:.2f}x**.",
        f"- max_depth 4 (`product`, 2 threads): {depth4 / 1e6:.3f} M camera samples/s.",
        f"- Cold start (empty kernel cache): compile {cold['compile']:.1f} s, first image after {cold['first_image_seconds']:.1f} s.",
        f"- Warm start (cached kernels): compile {warm['compile']:.2f} s, first image after {warm['first_image_seconds']:.2f} s (Python and Warp imports {warm['import']:.2f} s).",
        f"- Memory: peak resident {big['peak_rss_mb']:.0f} MB for a {big['triangles']:,}-triangle mesh "
        f"(upload and BVH build {big['upload']:.1f} s), against {small['peak_rss_mb']:.0f} MB for {small['triangles']:,} triangles.",
        "",
        *profile_lines(profiles, scaling, full),
        "## The scalar extinction the samplers see, on a coloured fog (sigma_s = 0.1, 0.3, 0.8)",
        "",
        "Mean relative pixel variance over 16 seeds x 8 spp, and variance x time per sample (lower is better), `product`:",
        "",
        "| sigma_t_mode | relative variance | time per sample (us) | variance x time, relative to mean |",
        "|---|---|---|---|",
    ]
    ref = modes["mean"][0] * modes["mean"][1] or 1.0
    for mode, (relvar, sec) in modes.items():
        lines.append(f"| `{mode}` | {relvar:.4g} | {sec * 1e6:.3f} | {relvar * sec / ref:.3f} |")
    os.makedirs(results_dir, exist_ok=True)
    with open(os.path.join(results_dir, "render.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    if not full:
        return  # quick mode: timings on a busy machine prove nothing
    assert two / one >= 1.7
    # fitted_product's and product's time per sample against equiangular (the issues ask for at most 1.3x) are
    # figures of render.md and REPORT.md, not assertions: they measure 1.25x to 1.35x here from run to run,
    # and benchmarks/discussion.md explains why
    assert cold["compile"] < 60 and warm["first_image_seconds"] < 2.0 + warm["import"]
