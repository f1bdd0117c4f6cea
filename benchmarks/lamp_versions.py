"""relMSE and SMAPE at equal time beside lamps: this checkout against an older version, in one run.

    python -m venv --system-site-packages /tmp/old && /tmp/old/bin/pip install --no-deps git+file://$PWD@COMMIT
    python benchmarks/lamp_versions.py /tmp/old/bin/python [--label COMMIT] [--seconds 10] [--quick]

Each stage is rendered by each version in a fresh process of its own
interpreter (1 thread, the default technique and sampler, max_depth 1), for
the same wall-clock budget per render (``Renderer.render(time_budget=...)``:
passes until the budget is spent), with 3 seeds; the versions take turns. Each
version's reference is its own render of the stage for 20 x the budget (64 x the
spp with ``--equal-spp``), two halves of other seeds, cached in $WARPMEDIA_CACHE (or ~/.cache/warpmedia).
Per stage: relMSE (median over the seeds: one firefly in one seed would set a
mean) and SMAPE (mean), each version's, and the ratio this / older. The
issue's figures: relMSE at most 0.6x on fog_lamp_60, anisotropic_fog and
foggy_room; SMAPE no worse anywhere; and on dome_lamp (a dome and a small
bright lamp) SMAPE at most 0.7x. Timed figures: run on a quiet machine.
``--quick`` renders small images for a fraction of a second (a check that the
script works; its ratios mean nothing). Writes benchmarks/results/lamp_versions.md.
"""

import argparse
import concurrent.futures
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULTS = os.path.join(HERE, "results", "lamp_versions.md")
STAGES = {
    "fog_lamp_60": os.path.join(HERE, "stages", "fog_lamp_60.usda"),
    "anisotropic_fog": os.path.join(ROOT, "scenes", "anisotropic_fog.usda"),
    "foggy_room": os.path.join(ROOT, "scenes", "foggy_room.usda"),
    "dome_lamp": os.path.join(HERE, "stages", "dome_lamp.usda"),
    "fog_lamp": os.path.join(HERE, "stages", "fog_lamp.usda"),
    "isotropic_fog": os.path.join(ROOT, "scenes", "isotropic_fog.usda"),
    "mesh_light_box": os.path.join(ROOT, "scenes", "mesh_light_box.usda"),
    "distant_cloud": os.path.join(ROOT, "scenes", "distant_cloud.usda"),
    "sedan_in_fog": os.path.join(ROOT, "scenes", "sedan_in_fog.usda"),
    "sedan_under_dome": os.path.join(ROOT, "scenes", "sedan_under_dome.usda"),
    "smoke_plume": os.path.join(ROOT, "scenes", "smoke_plume.usda"),
    "cloud_sun": os.path.join(ROOT, "scenes", "cloud_sun.usda"),
    "lamp_through_fog": os.path.join(ROOT, "scenes", "lamp_through_fog.usda"),
    "vdb_smoke_lamp": os.path.join(HERE, "stages", "vdb_smoke_lamp.usda"),
    "vdb_smoke_rect": os.path.join(HERE, "stages", "vdb_smoke_rect.usda"),
    "wdas_cloud": os.path.join(ROOT, "scenes", "wdas_cloud.usda"),
    "houdini_smoke": os.path.join(ROOT, "scenes", "houdini_smoke.usda"),
}
RELMSE_STAGES = ("fog_lamp_60", "anisotropic_fog", "foggy_room")
RELMSE_TARGET = 0.6
DOME_TARGET = 0.7

# run in the version's interpreter: one render for a time budget (or spp), written as .npy
PROBE = r"""
import json, sys, time
import numpy as np
import warpmedia as wm
path, out, seed, seconds, spp, width, height, threads = sys.argv[1:9]
r = wm.Renderer(wm.load_usd(path), threads=int(threads), resolution=(int(width), int(height)), seed=int(seed))
r.render(spp=1)  # compiles; its sample is kept, as a render's first pass would be
if float(seconds) > 0:
    image = r.render(spp=None, time_budget=float(seconds))
else:
    image = r.render(spp=int(spp))
np.save(out, image.astype(np.float32))
print(json.dumps({"spp": r.spp, "file": wm.__file__}))
"""


def luminance_mean(image):
    from warpmedia.constants import luminance

    return float(luminance(image).mean())


def one_render(python, env, path, seed, seconds, spp, resolution, threads=1):
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "image.npy")
        run = subprocess.run([python, "-c", PROBE, path, out, str(seed), str(seconds), str(spp), str(resolution[0]), str(resolution[1]), str(threads)],
                             capture_output=True, text=True, env=env, cwd="/")
        lines = [line for line in run.stdout.splitlines() if line.startswith("{")]
        if run.returncode != 0 or not lines:
            raise RuntimeError(f"{python} failed on {path}: {run.stderr[-600:]}")
        return np.load(out).astype(np.float64), json.loads(lines[-1])


def package_source_hash(python, env):
    """A hash of the Python sources of the warpmedia that ``python`` imports: a cached reference is its code's."""
    run = subprocess.run([python, "-c", "import os, warpmedia; print(os.path.dirname(warpmedia.__file__))"], capture_output=True, text=True, env=env, cwd="/")
    if run.returncode != 0:
        raise RuntimeError(f"{python} cannot import warpmedia: {run.stderr[-300:]}")
    root = run.stdout.strip().splitlines()[-1]
    digest = hashlib.sha1()
    for folder, _, files in sorted(os.walk(root)):
        for name in sorted(f for f in files if f.endswith(".py")):
            with open(os.path.join(folder, name), "rb") as f:
                digest.update(name.encode() + f.read())
    return digest.hexdigest()


def reference(python, path, resolution, seconds, spp, env):
    """A version's own long render of a stage, for ``seconds`` or ``spp`` (cached by the version's source code, the stage's text, the resolution and either)."""
    cache = os.environ.get("WARPMEDIA_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "warpmedia"))
    os.makedirs(cache, exist_ok=True)
    with open(path, "rb") as f:
        key = hashlib.sha1(f.read() + repr((package_source_hash(python, env), resolution, seconds, spp)).encode()).hexdigest()[:16]
    file = os.path.join(cache, f"lamp_reference_{os.path.basename(path)}_{key}.npy")
    if os.path.exists(file):
        return np.load(file)
    # the two halves side by side, one per core (each render is one thread)
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        halves = list(pool.map(lambda k: one_render(python, env, path, 1000 + k, seconds / 2, spp // 2, resolution)[0], range(2)))
    image = 0.5 * (halves[0] + halves[1])
    np.save(file, image)
    return image


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old_python", help="the interpreter of a virtual environment with the older version installed")
    parser.add_argument("--old-pythonpath", default=None, help="PYTHONPATH for the older version (a source tree) instead of its installed package")
    parser.add_argument("--label", default="the older version")
    parser.add_argument("--seconds", type=float, default=10.0, help="wall-clock budget per render")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--stages", default=",".join(STAGES))
    parser.add_argument("--quick", action="store_true", help="small images, short budgets, three stages")
    parser.add_argument("--equal-spp", type=int, default=0, help="render N spp per render instead of a time budget (a loaded machine's check)")
    parser.add_argument("--reference-factor", type=float, default=20.0, help="each version's reference renders for this many times the budget")
    parser.add_argument("--out", default=RESULTS)
    args = parser.parse_args()
    sys.path.insert(0, ROOT)
    from warpmedia.io.compare import relmse, smape

    resolution = (48, 32) if args.quick else (160, 120)
    seconds = 0.5 if args.quick else args.seconds
    stages = list(RELMSE_STAGES) if args.quick else args.stages.split(",")
    new_env = dict(os.environ, PYTHONPATH=ROOT)
    old_env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if args.old_pythonpath:
        old_env["PYTHONPATH"] = args.old_pythonpath
    versions = {"old": (args.old_python, old_env), "new": (sys.executable, new_env)}
    rows = []
    files = {}
    for name in stages:
        path = STAGES[name]
        # each version against its own reference: the versions' estimands differ where the models changed
        # (UsdPreviewSurface's specular layer, fixed biases), and a shared reference would count that as noise
        refs = {v: reference(versions[v][0], path, resolution, 0 if args.equal_spp else args.reference_factor * seconds, 64 * args.equal_spp, versions[v][1]) for v in versions}
        scores = {v: {"relmse": [], "smape": [], "spp": []} for v in versions}
        for s in range(args.seeds):
            for v in (["old", "new"] if s % 2 == 0 else ["new", "old"]):
                python, env = versions[v]
                image, info = one_render(python, env, path, 1 + s, 0 if args.equal_spp else seconds, args.equal_spp, resolution)
                files[v] = info["file"]
                scores[v]["relmse"].append(relmse(refs[v], image))
                scores[v]["smape"].append(smape(refs[v], image))
                scores[v]["spp"].append(info["spp"])
        row = {"stage": name, "estimands": float(luminance_mean(refs["new"]) / luminance_mean(refs["old"]))}
        for v in versions:
            row[v] = {"relmse": statistics.median(scores[v]["relmse"]), "smape": statistics.mean(scores[v]["smape"]), "spp": statistics.mean(scores[v]["spp"])}
        rows.append(row)
        print(f"{name}: relMSE {row['old']['relmse']:.3g} -> {row['new']['relmse']:.3g}, SMAPE {row['old']['smape']:.4f} -> {row['new']['smape']:.4f}", file=sys.stderr, flush=True)
    load = os.getloadavg()
    budget = f"{args.equal_spp} spp per render (equal spp, not equal time)" if args.equal_spp else f"{seconds:g} s per render"
    lines = [
        "# Beside the lamps: relMSE and SMAPE at equal time, this version against an older one",
        "",
        f"Written by `python benchmarks/lamp_versions.py{' --quick' if args.quick else ''}` (method in its docstring): {resolution[0]}x{resolution[1]},",
        f"1 thread, max_depth 1, the default technique and sampler, {budget}, {args.seeds} seeds. Older version: {args.label}",
        f"(`{files.get('old')}`); this version: `{files.get('new')}`. Load average at the end: {load[0]:.1f}, {load[1]:.1f}, {load[2]:.1f}.",
        f"Targets: relMSE ratio at most {RELMSE_TARGET} on {', '.join(RELMSE_STAGES)}; SMAPE ratio at most 1 everywhere, {DOME_TARGET} on dome_lamp.",
        "",
        f"Each version's errors are against its own reference ({args.reference_factor:g} x the budget, two halves of other seeds): where the",
        "models changed (UsdPreviewSurface's specular layer since issue 28, biases fixed since) the two converge to different",
        "images, whose mean luminances' ratio is the column `this / older mean`.",
        "",
        "| stage | spp older / this | this / older mean | relMSE older | relMSE this | ratio | SMAPE older | SMAPE this | ratio |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        o, n = row["old"], row["new"]
        lines.append(f"| `{row['stage']}` | {o['spp']:.0f} / {n['spp']:.0f} | {row['estimands']:.4f} | {o['relmse']:.3g} | {n['relmse']:.3g} | **{n['relmse'] / o['relmse']:.2f}x** | "
                     f"{o['smape']:.4f} | {n['smape']:.4f} | **{n['smape'] / o['smape']:.2f}x** |")
    text = "\n".join(lines) + "\n"
    print(text)
    with open(args.out, "w") as f:
        f.write(text)


if __name__ == "__main__":
    main()
