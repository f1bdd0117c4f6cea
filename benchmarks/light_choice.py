"""SMAPE and relMSE at equal time: the light choice by contribution against the power CDF, in one run.

    python benchmarks/light_choice.py [--seconds 10] [--seeds 3] [--stages dome_lamp,foggy_room] [--quick]

The choice is a switch of the uploaded scene (``Renderer(light_choice="contribution" | "power")``),
so both run the same compiled kernel in this process. Each stage is rendered with each choice for
the same wall-clock budget per render (``Renderer.render(time_budget=...)``, 1 thread, the default
technique and sampler, max_depth 1), with ``--seeds`` seeds; the choices take turns, the first of
each round alternating. The reference is the stage rendered for 40 x the budget, half by each
choice (each is unbiased, one per core), with other seeds; cached in $WARPMEDIA_CACHE (or ~/.cache/warpmedia).
Per stage: SMAPE (mean over the seeds), relMSE (median: one firefly in one seed would set a mean),
the samples per pixel each choice reached, and the ratio contribution / power. The issue's figure:
SMAPE at most 0.7x on dome_lamp (a dome and a small bright lamp that the power CDF picks 89% of
the time). Timed figures: run on a quiet machine. ``--quick`` renders small images for half a
second on dome_lamp and foggy_room (a check that the script works; its ratios mean little). Writes benchmarks/results/light_choice.md.
"""

import argparse
import concurrent.futures
import hashlib
import os
import statistics
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

import warpmedia as wm  # noqa: E402
from warpmedia.io.compare import relmse, smape  # noqa: E402

RESULTS = os.path.join(HERE, "results", "light_choice.md")
STAGES = {
    "dome_lamp": os.path.join(HERE, "stages", "dome_lamp.usda"),
    "foggy_room": os.path.join(ROOT, "scenes", "foggy_room.usda"),
    "smoke_plume": os.path.join(ROOT, "scenes", "smoke_plume.usda"),
    "houdini_smoke": os.path.join(ROOT, "scenes", "houdini_smoke.usda"),
}
QUICK_STAGES = ("dome_lamp", "foggy_room")
CHOICES = ("power", "contribution")
DOME_TARGET = 0.7
REFERENCE_FACTOR = 40


def render(scene, choice, seed, seconds, resolution):
    """(image, spp) of a 1-thread render for ``seconds`` of wall-clock time after its kernel is compiled."""
    r = wm.Renderer(scene, seed=seed, threads=1, resolution=resolution, light_choice=choice)
    try:
        r.compile()
        image = r.render(spp=None, time_budget=seconds)
        return image.astype(np.float64), r.spp
    finally:
        r.close()


def reference(name, scene, resolution, seconds):
    """The stage rendered for REFERENCE_FACTOR x ``seconds``, half by each choice (cached by the stage's text and the settings)."""
    cache = os.environ.get("WARPMEDIA_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "warpmedia"))
    os.makedirs(cache, exist_ok=True)
    with open(STAGES[name], "rb") as f:
        key = hashlib.sha1(f.read() + repr((resolution, seconds, REFERENCE_FACTOR)).encode()).hexdigest()[:16]
    file = os.path.join(cache, f"light_choice_reference_{name}_{key}.npy")
    if os.path.exists(file):
        return np.load(file)
    # the two halves side by side, one per core (each render is one thread)
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        halves = list(pool.map(lambda k: render(scene, CHOICES[k], 1000 + k, REFERENCE_FACTOR * seconds / 2, resolution)[0], range(2)))
    image = 0.5 * (halves[0] + halves[1])
    np.save(file, image)
    return image


def power_shares(scene):
    """Each light's share of the power CDF (the name of the light, its share), for the table's notes."""
    from warpmedia.device.upload import DeviceScene

    ds = DeviceScene(scene, resolution=(2, 2))
    cdf = ds.arrays["light_cdf"].numpy()[: ds.light_count].astype(np.float64)
    names = [light.name for light in scene.lights] + [d.name for d in scene.dome_lights[:1]]
    return list(zip(names, np.diff(np.concatenate([[0.0], cdf])))), bool(ds.data.light_choice)


def measure(name, resolution, seconds, seeds):
    scene = wm.load_usd(STAGES[name])
    ref = reference(name, scene, resolution, seconds)
    scores = {c: {"smape": [], "relmse": [], "spp": []} for c in CHOICES}
    for s in range(seeds):
        for choice in CHOICES if s % 2 == 0 else CHOICES[::-1]:
            image, spp = render(scene, choice, 1 + s, seconds, resolution)
            scores[choice]["smape"].append(smape(ref, image))
            scores[choice]["relmse"].append(relmse(ref, image))
            scores[choice]["spp"].append(spp)
    row = {c: {"smape": statistics.mean(v["smape"]), "relmse": statistics.median(v["relmse"]), "spp": statistics.mean(v["spp"])} for c, v in scores.items()}
    shares, by_contribution = power_shares(scene)
    return row, shares, by_contribution


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="wall-clock budget per render")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--stages", default=None, help=f"comma-separated, of {', '.join(STAGES)} (default: all; with --quick, {', '.join(QUICK_STAGES)})")
    parser.add_argument("--quick", action="store_true", help="small images, half-second budgets, two stages; writes nothing")
    parser.add_argument("--out", default=RESULTS)
    args = parser.parse_args()
    resolution = (48, 32) if args.quick else (160, 120)
    seconds = 0.5 if args.quick else args.seconds
    seeds = 2 if args.quick else args.seeds
    stages = args.stages.split(",") if args.stages else list(QUICK_STAGES if args.quick else STAGES)
    load = os.getloadavg()[0]
    lines = [
        "# Light choice: by contribution against the power CDF, at equal time",
        "",
        "Written by `python benchmarks/light_choice.py`; the method is in its docstring.",
        f"{resolution[0]}x{resolution[1]}, {seconds:g} s per render (1 thread, wall clock), {seeds} seeds, reference {REFERENCE_FACTOR} x the budget (half per choice).",
        f"Load average {load:.2f} at the start ({os.cpu_count()} cores).",
        "",
        "| stage | lights (power CDF share) | choice | spp | SMAPE | relMSE | SMAPE contribution / power | relMSE contribution / power |",
        "|---|---|---|---|---|---|---|---|",
    ]
    verdicts = []
    for name in stages:
        row, shares, by_contribution = measure(name, resolution, seconds, seeds)
        lights = ", ".join(f"{n} {s:.0%}" for n, s in shares) + ("" if by_contribution else " (power CDF either way)")
        smape_ratio = row["contribution"]["smape"] / row["power"]["smape"]
        relmse_ratio = row["contribution"]["relmse"] / row["power"]["relmse"]
        for choice in CHOICES:
            r = row[choice]
            ratios = f"{smape_ratio:.2f}x | {relmse_ratio:.2f}x" if choice == "contribution" else " | "
            lines.append(f"| `{name}` | {lights} | {choice} | {r['spp']:.0f} | {r['smape']:.4f} | {r['relmse']:.4f} | {ratios} |")
            print(lines[-1], flush=True)
        if name == "dome_lamp":
            verdicts.append(f"dome_lamp: SMAPE at equal time {smape_ratio:.2f}x the power CDF's (target at most {DOME_TARGET}x): {'met' if smape_ratio <= DOME_TARGET else 'NOT met'}.")
    lines += [""] + verdicts
    print("\n".join(verdicts))
    if not args.quick:
        with open(args.out, "w") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
