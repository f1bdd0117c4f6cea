"""Per-pixel variance at equal spp: this checkout against an older version, over many seeds.

    python -m venv --system-site-packages /tmp/old && /tmp/old/bin/pip install --no-deps git+file://$PWD@COMMIT
    python benchmarks/variance_versions.py /tmp/old/bin/python --label COMMIT [--spp 64] [--seeds 48] [--stages a,b]

For a change that should lower the variance per sample and leave the cost alone (more Sobol'
dimensions, say), equal spp is the sharper measurement: no timing noise, and many seeds for the
price of the few that an equal-time run affords. Each version renders each stage in a process of its
own interpreter (both cores, the default technique and sampler, max_depth 1, 96x64; a stage of scenes/ or
of benchmarks/stages/), with seeds
1000, 1001, ...; the figure is the ratio of the mean over pixels of Var[luminance] / (mean^2 + 0.01),
this over older, with a 95% bootstrap interval over the seeds. The image means, with their standard
errors, show that the two converge to the same image. Writes the table to --out.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
STAGES = ("smoke_plume", "cloud_sun", "houdini_smoke", "wdas_cloud")
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
BOOTSTRAP_ROUNDS = 400

# run in the version's interpreter: each stage's renders, one .npy of (seeds, H, W, 3) per stage
PROBE = r"""
import sys, time, numpy as np, warpmedia as wm
out, spp, seeds, path, width, height = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], int(sys.argv[5]), int(sys.argv[6])
scene = wm.load_usd(path)
images = []
start = time.perf_counter()
for s in range(seeds):
    images.append(wm.Renderer(scene, resolution=(width, height), max_depth=1, seed=1000 + s).render(spp=spp))
np.save(out, np.array(images, dtype=np.float64))
print(time.perf_counter() - start)
"""


def render(python, stage, spp, seeds, resolution, folder, tag, env=None):
    """(images, seconds) of one version's renders of ``stage``."""
    out = os.path.join(folder, f"{tag}_{stage}.npy")
    path = os.path.join(ROOT, "scenes", f"{stage}.usda")
    if not os.path.exists(path):
        path = os.path.join(HERE, "stages", f"{stage}.usda")  # the benchmarks' own stages
    done = subprocess.run(
        [python, "-c", PROBE, out, str(spp), str(seeds), path, str(resolution[0]), str(resolution[1])],
        cwd=folder, env=env, capture_output=True, text=True, check=True,
    )
    return np.load(out), float(done.stdout.strip().splitlines()[-1])


def relative_variance(images):
    """The mean over pixels of the luminance's variance over seeds, relative to its mean squared (+ 0.01)."""
    lum = images @ LUMINANCE
    return np.mean(lum.var(axis=0, ddof=1) / (lum.mean(axis=0) ** 2 + 0.01))


def variance_ratio(new, old, seed=0):
    """(ratio, 2.5 and 97.5 percentiles of its bootstrap over the seeds of each version)."""
    rng = np.random.default_rng(seed)
    ratio = relative_variance(new) / relative_variance(old)
    boots = [relative_variance(new[rng.integers(0, len(new), len(new))]) / relative_variance(old[rng.integers(0, len(old), len(old))]) for _ in range(BOOTSTRAP_ROUNDS)]
    lo, hi = np.percentile(boots, [2.5, 97.5])
    return ratio, lo, hi


def image_mean(images):
    per_seed = (images @ LUMINANCE).mean(axis=(1, 2))
    return per_seed.mean(), per_seed.std(ddof=1) / np.sqrt(len(per_seed))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old_python", help="the interpreter of a virtual environment with the older version installed")
    parser.add_argument("--label", default="the older version")
    parser.add_argument("--spp", type=int, default=64)
    parser.add_argument("--seeds", type=int, default=48)
    parser.add_argument("--stages", default=",".join(STAGES))
    parser.add_argument("--resolution", default="96x64")
    parser.add_argument("--title", default="Per-pixel variance at equal spp")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    resolution = tuple(int(v) for v in args.resolution.split("x"))
    load_start = os.getloadavg()
    start = time.time()
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for stage in args.stages.split(","):
            new, new_s = render(sys.executable, stage, args.spp, args.seeds, resolution, folder, "new")
            old, old_s = render(args.old_python, stage, args.spp, args.seeds, resolution, folder, "old")
            ratio, lo, hi = variance_ratio(new, old)
            (nm, nse), (om, ose) = image_mean(new), image_mean(old)
            rows.append((stage, ratio, lo, hi, nm, nse, om, ose, new_s / old_s, os.getloadavg()[0]))
            print(stage, f"{ratio:.3f} ({lo:.3f}-{hi:.3f})", flush=True)
    lines = [
        f"# {args.title}",
        "",
        f"Written by `python benchmarks/variance_versions.py` ({args.spp} spp, {args.seeds} seeds per version, {resolution[0]}x{resolution[1]}, max_depth 1, "
        f"the default technique and sampler, both cores) in {(time.time() - start) / 60:.1f} minutes; this checkout against {args.label}. "
        f"Load average (1 minute) {load_start[0]:.1f} at the start, {os.getloadavg()[0]:.1f} at the end.",
        "",
        "The ratio is this checkout's mean over pixels of Var[luminance] / (mean^2 + 0.01) over the older version's, at equal spp: "
        "below 1, this checkout has less variance per sample. The interval is a 95% bootstrap over each version's seeds. "
        "The seconds ratio is the two runs' wall-clock time, one after the other, not interleaved: a guide to the cost, not a measurement of it.",
        "",
        "| stage | variance ratio | 95% interval | image mean, this | image mean, older | seconds ratio | load |",
        "|---|---|---|---|---|---|---|",
    ]
    for stage, ratio, lo, hi, nm, nse, om, ose, seconds, load in rows:
        lines.append(f"| {stage} | **{ratio:.3f}x** | {lo:.3f} to {hi:.3f} | {nm:.5f} +- {nse:.5f} | {om:.5f} +- {ose:.5f} | {seconds:.2f}x | {load:.1f} |")
    with open(args.out, "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
