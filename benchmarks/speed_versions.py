"""Camera samples per second, this checkout against an installed older version, in one run.

Each round renders every case once with each version, in turn (and the order
alternates from round to round), each render in a fresh process of the
version's own interpreter: a virtual environment with the older commit
installed, for example

    python -m venv --system-site-packages /tmp/old && /tmp/old/bin/pip install --no-deps git+file://$PWD@COMMIT
    python benchmarks/speed_versions.py /tmp/old/bin/python [--rounds 7]

A render's time is the CPU time of its passes at 1 thread (a CPU launch runs
on the calling thread), so load on the machine from other work is left out as
far as it can be; the median over rounds is reported, with the ratio of the
medians. The stages come from this checkout for both versions. Writes
benchmarks/results/speed_versions.md.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULTS = os.path.join(HERE, "results", "speed_versions.md")
CASES = [
    ("isotropic_fog", os.path.join(ROOT, "scenes", "isotropic_fog.usda")),
    ("two_quad_thin_g0", os.path.join(HERE, "stages", "two_quad_thin_g0.usda")),
    ("unseen_lamp_g09", os.path.join(HERE, "stages", "unseen_lamp_g09.usda")),
    ("foggy_room", os.path.join(ROOT, "scenes", "foggy_room.usda")),
]

# run in the version's interpreter: a 1-thread render at 160x120, max_depth 1, the default technique
PROBE = r"""
import json, sys, time
import warpmedia as wm
scene = wm.load_usd(sys.argv[1])
r = wm.Renderer(scene, threads=1, resolution=(160, 120), seed=1)
r.render(spp=2)
t0 = time.thread_time()
r.render(spp=int(sys.argv[2]))
seconds = time.thread_time() - t0
print(json.dumps({"sps": int(sys.argv[2]) * 160 * 120 / seconds, "file": wm.__file__}))
"""


def one_render(python, path, spp, env):
    out = subprocess.run([python, "-c", PROBE, path, str(spp)], capture_output=True, text=True, env=env, cwd="/")
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    if out.returncode != 0 or not lines:
        raise RuntimeError(f"{python} failed on {path}: {out.stderr[-400:]}")
    return json.loads(lines[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old_python", help="the interpreter of a virtual environment with the older version installed")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--label", default="the older version", help="what to call the older version in the report (a commit)")
    args = parser.parse_args()
    new_env = dict(os.environ, PYTHONPATH=ROOT)
    old_env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    versions = {"old": (args.old_python, old_env), "new": (sys.executable, new_env)}
    speeds = {(name, v): [] for name, _ in CASES for v in versions}
    files = {}
    for r in range(args.rounds):
        order = ["old", "new"] if r % 2 == 0 else ["new", "old"]
        for name, path in CASES:
            for v in order:
                python, env = versions[v]
                got = one_render(python, path, args.spp, env)
                speeds[(name, v)].append(got["sps"])
                files[v] = got["file"]
        print(f"round {r + 1} of {args.rounds}", file=sys.stderr, flush=True)
    load = os.getloadavg()
    lines = [
        "# Camera samples per second: this version against an older one",
        "",
        "Written by `python benchmarks/speed_versions.py` (method in its docstring): 1 thread, 160x120, max_depth 1, the default technique,",
        f"{args.spp} spp per render, median of {args.rounds} interleaved rounds, CPU seconds of the passes. Older version: {args.label}",
        f"(`{files['old']}`); this version: `{files['new']}`. Load average at the end: {load[0]:.1f}, {load[1]:.1f}, {load[2]:.1f}.",
        "",
        "| stage | older (M samples/s) | this (M samples/s) | this / older |",
        "|---|---|---|---|",
    ]
    for name, _ in CASES:
        old, new = statistics.median(speeds[(name, "old")]), statistics.median(speeds[(name, "new")])
        lines.append(f"| `{name}` | {old / 1e6:.3f} | {new / 1e6:.3f} | **{new / old:.2f}x** |")
    text = "\n".join(lines) + "\n"
    print(text)
    with open(RESULTS, "w") as f:
        f.write(text)


if __name__ == "__main__":
    main()
