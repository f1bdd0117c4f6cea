"""Issue 27's firefly figure: the samples at the ends of u on the fog-lamp stage seen from behind its lamp.

On benchmarks/stages/fog_lamp_60.usda (fitted_product, Sobol' points, 96x64, seed 100), this finds every
(pixel, sample) among the first 2^20 samples of each pixel whose first camera segment's distance number
is exactly u = 0 (the Owen-scrambled points reach it), renders each of those samples alone, and reports
its luminance over its pixel's mean; then, for the pixels whose sample stood out most, the luminance of
every 1024-sample chunk of the first 2^20 over the median chunk. Writes benchmarks/results/fireflies.md.

    PYTHONPATH=$PWD python benchmarks/fireflies.py [--pixels 0:6144] [--top 4]
"""

import argparse
import datetime
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
STAGE = os.path.join(HERE, "stages", "fog_lamp_60.usda")
RESULTS = os.path.join(HERE, "results", "fireflies.md")
SAMPLES = 1 << 20
CHUNK = 1024
SEED, RESOLUTION, TECHNIQUE = 100, (96, 64), "fitted_product"


def zero_u_samples(pixels):
    """{pixel: [sample indices]} whose first camera segment's distance number is 0 (of the first 2^20)."""
    from warpmedia.kernels.qmc import DECISION_SEGMENT, sobol_points

    found = {}
    for pixel in pixels:
        points = sobol_points(SAMPLES, seed=SEED, pixel=pixel, decision=int(DECISION_SEGMENT), dims=2)
        hits = np.nonzero(points[:, 1] == 0.0)[0]
        if len(hits):
            found[pixel] = [int(i) for i in hits]
    return found


def luminance_of(rgb):
    from warpmedia.constants import luminance

    return float(luminance(np.asarray(rgb, dtype=np.float64)))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pixels", default="0:6144", help="the pixels searched, FIRST:STOP (default: all)")
    p.add_argument("--top", type=int, default=4, help="the pixels whose chunks are scanned (default 4)")
    p.add_argument("-o", "--output", default=RESULTS)
    args = p.parse_args(argv)
    first, stop = (int(v) for v in args.pixels.split(":"))

    import warpmedia as wm
    from warpmedia.cli.benchmark import code_version

    load_start = os.getloadavg()[0]
    t0 = time.time()
    found = zero_u_samples(range(first, stop))
    scene = wm.load_usd(STAGE)
    r = wm.Renderer(scene, technique=TECHNIQUE, seed=SEED, threads=1, resolution=RESOLUTION, sampler="sobol")
    rows = []
    for pixel, samples in found.items():
        sums, counts = r.render_range(pixels=slice(pixel, pixel + 1), samples=(0, 4096))
        mean = luminance_of(sums[0] / counts[0])
        for s in samples:
            value = luminance_of(r.render_range(pixels=slice(pixel, pixel + 1), samples=(s, 1))[0][0])
            rows.append((pixel, s, value, mean, value / mean if mean > 0 else (float("inf") if value > 0 else 0.0)))  # 0 in a black pixel is no firefly
    rows.sort(key=lambda row: -row[4])
    scans = []
    for pixel, s, value, mean, ratio in rows[: args.top]:
        chunks = np.array([luminance_of(r.render_range(pixels=slice(pixel, pixel + 1), samples=(k * CHUNK, CHUNK))[0][0]) for k in range(SAMPLES // CHUNK)])
        median = float(np.median(chunks))
        scans.append((pixel, float(chunks.max() / median), int(np.argmax(chunks)), float(chunks.sum() / SAMPLES)))
    load_end = os.getloadavg()[0]

    worst = rows[0] if rows else None
    L = ["# Fireflies at the ends of u (issue 27)\n"]
    L.append(f"Written by `benchmarks/fireflies.py` on {datetime.date.today().isoformat()} ({time.time() - t0:.0f} s, load average "
             f"{load_start:.2f} at the start, {load_end:.2f} at the end: no timing is reported), warpmedia code {code_version()}.\n")
    L.append(f"Stage `benchmarks/stages/fog_lamp_60.usda`, `{TECHNIQUE}`, Sobol' points, {RESOLUTION[0]}x{RESOLUTION[1]}, seed {SEED}. "
             f"Pixels {first} to {stop - 1}: {sum(len(v) for v in found.values())} samples among the first 2^20 of their pixel have "
             "the first camera segment's distance number u = 0.\n")
    if worst:
        L.append(f"The largest of them is {worst[4]:.3g}x its pixel's mean (pixel {worst[0]}, sample {worst[1]}: luminance "
                 f"{worst[2]:.4g} against {worst[3]:.4g}); the issue's figure asks at most 1e4x: "
                 f"{'met' if worst[4] <= 1e4 else 'NOT met'}.\n")
    L.append("| pixel | sample | luminance | pixel mean (4096 spp) | ratio |")
    L.append("|---|---|---|---|---|")
    for row in rows[:10]:
        L.append(f"| {row[0]} | {row[1]} | {row[2]:.4g} | {row[3]:.4g} | {row[4]:.3g} |")
    L.append("")
    L.append(f"Over the first 2^20 samples of the pixels above, in chunks of {CHUNK} (the issue's figure: no chunk over 50x the median):\n")
    L.append("| pixel | largest chunk / median chunk | chunk | pixel mean |")
    L.append("|---|---|---|---|")
    for pixel, ratio, k, mean in scans:
        L.append(f"| {pixel} | {ratio:.3g} | {k} | {mean:.4g} |")
    L.append("")
    with open(args.output, "w") as f:
        f.write("\n".join(L))
    print("\n".join(L))
    return 0


if __name__ == "__main__":
    sys.exit(main())
