"""Grid media at equal time: the techniques against delta tracking + NEE, and their agreement (issue 31).

Per scene (the grid gallery: a lamp in smoke, a cloud under a sun, and the two third-party volumes):

1. agreement: every technique renders ``--chunks`` independent seeds; the image's mean (per channel
   and per quadrant) is compared with delta tracking's, within 4 standard errors (from the chunks'
   spread) plus 1%;
2. a reference: the spp-weighted mean of every chunk of every technique (all unbiased);
3. equal time: every technique for ``--time`` seconds per seed (``cli.benchmark.equal_time``: the
   techniques take turns in half-second slices, so a neighbour's load falls on all alike), SMAPE and
   relMSE against the reference, averaged over the seeds.

Writes benchmarks/results/heterogeneous.md with the load average at each step.

    PYTHONPATH=$PWD python benchmarks/heterogeneous.py [--quick]
"""

import argparse
import datetime
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULTS = os.path.join(HERE, "results", "heterogeneous.md")
SCENES = {
    "smoke_plume": ("scenes/smoke_plume.usda", "a lamp inside a smoke plume (and a dim sky)"),
    "cloud_sun": ("scenes/cloud_sun.usda", "a cloud under a sun"),
    "houdini_smoke": ("scenes/houdini_smoke.usda", "third-party: Houdini's smoke plume (.vdb), a lamp inside it and a sky"),
    "wdas_cloud": ("scenes/wdas_cloud.usda", "third-party: Disney's cloud (.vdb, 1/16), a low sun and a sky"),
}
BASELINE = "transmittance"  # delta tracking + NEE: the peers' method
DEFAULT = "fitted_product_adaptive"
TECHNIQUES = ("transmittance", "equiangular", "point_normal", "product", "fitted_product_adaptive", "mis:point_normal")
POINT_PRODUCTS = ("point_normal", "product", "fitted_product_adaptive")


def chunk_means(scene, technique, seeds, spp, resolution):
    """Per-chunk images of a technique (independent seeds), their spp."""
    from warpmedia.renderer import Renderer

    images = []
    for seed in seeds:
        r = Renderer(scene, technique=technique, seed=seed, resolution=resolution)
        r.render(spp=spp)
        images.append(r.image.astype(np.float64))
        r.close()
    return np.array(images)


def regions(images):
    """(chunks, 15): per chunk, the image's mean per channel, then each quadrant's mean per channel."""
    n, h, w, _ = images.shape
    out = [images.mean(axis=(1, 2))]
    for rows in (slice(0, h // 2), slice(h // 2, h)):
        for cols in (slice(0, w // 2), slice(w // 2, w)):
            out.append(images[:, rows, cols].mean(axis=(1, 2)))
    return np.concatenate(out, axis=1)


def agreement(chunks):
    """Per technique: the worst |mean - delta tracking's| over (4 SE + 1%) across the 15 regional means (<= 1 agrees)."""
    base = regions(chunks[BASELINE])
    b_mean, b_se = base.mean(0), base.std(0, ddof=1) / np.sqrt(len(base))
    out = {}
    for name, images in chunks.items():
        r = regions(images)
        mean, se = r.mean(0), r.std(0, ddof=1) / np.sqrt(len(r))
        allowed = 4.0 * np.sqrt(se**2 + b_se**2) + 0.01 * np.abs(b_mean)
        ratio = np.abs(mean - b_mean) / np.maximum(allowed, 1e-300)
        k = int(np.argmax(ratio))
        out[name] = {"worst": float(ratio[k]), "where": k, "mean": float(mean[:3].mean()), "rel": float((mean[:3].sum() / b_mean[:3].sum()) - 1.0)}
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", default=",".join(SCENES))
    p.add_argument("--techniques", default=",".join(TECHNIQUES))
    p.add_argument("--time", type=float, default=8.0, help="seconds per technique per seed (default 8)")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--chunks", type=int, default=6, help="independent seeds per technique for the agreement and the reference")
    # the reference's noise must sit well below the best technique's at equal time, or every SMAPE ratio
    # is pulled toward 1 (docs/decisions.md, "heterogeneous.md's reference")
    p.add_argument("--chunk-spp", type=int, default=1024)
    p.add_argument("--resolution", default="96x64")
    p.add_argument("--quick", action="store_true", help="a smoke test: 48x32, 1 s, 2 seeds, 3 chunks of 16 spp")
    p.add_argument("-o", "--output", default=RESULTS)
    args = p.parse_args(argv)
    if args.quick:
        args.time, args.seeds, args.chunks, args.chunk_spp, args.resolution = 1.0, 2, 3, 16, "48x32"
    resolution = tuple(int(v) for v in args.resolution.split("x"))
    techniques = [t for t in args.techniques.split(",") if t]
    if BASELINE not in techniques:
        techniques.insert(0, BASELINE)

    import warpmedia as wm
    from warpmedia.cli.benchmark import code_version, equal_time

    started = time.time()
    sections = []
    for key in [s for s in args.scenes.split(",") if s]:
        path, what = SCENES[key]
        scene = wm.load_usd(os.path.join(ROOT, path))
        load_a = os.getloadavg()[0]
        chunks = {t: chunk_means(scene, t, range(1000, 1000 + args.chunks), args.chunk_spp, resolution) for t in techniques}
        agree = agreement(chunks)
        reference = np.mean([c.mean(0) for c in chunks.values()], axis=0).astype(np.float32)
        load_b = os.getloadavg()[0]
        rows = {t: [] for t in techniques}
        for seed in range(args.seeds):
            for row in equal_time(scene, techniques, args.time, reference, resolution=resolution, seed=seed):
                rows[row["technique"]].append(row)
        load_c = os.getloadavg()[0]
        summary = {t: {k: float(np.mean([r[k] for r in rs])) for k in ("spp", "seconds", "smape", "relmse")} for t, rs in rows.items()}
        sections.append((key, path, what, agree, summary, (load_a, load_b, load_c)))
        print(f"{key}: done", file=sys.stderr, flush=True)

    L = ["# Heterogeneous media: equal time against delta tracking + NEE (issue 31)\n"]
    L.append(f"Written by `benchmarks/heterogeneous.py` on {datetime.date.today().isoformat()} "
             f"({time.time() - started:.0f} s), warpmedia code {code_version()}; rerun with\n")
    L.append("    PYTHONPATH=$PWD python benchmarks/heterogeneous.py " + " ".join(argv if argv is not None else sys.argv[1:]) + "\n")
    L.append(f"{resolution[0]}x{resolution[1]}, single scattering, the renderer's default threads and sampler (Sobol'). "
             f"Equal time: {args.time:g} s per technique and seed, {args.seeds} seeds, the techniques taking turns in 0.5 s "
             f"slices. Reference: the mean of {args.chunks} independent renders of {args.chunk_spp} spp of every technique "
             "(each unbiased). `transmittance` is delta tracking + NEE, the peers' method: the camera segment's distance "
             "by delta tracking, the light by next-event estimation. The point techniques draw a block of the DDA by its "
             "share of the product, then their distance in its homogeneous control (docs/volumes.md).\n")
    for key, path, what, agree, summary, loads in sections:
        base = summary[BASELINE]
        eq = summary.get("equiangular")
        L.append(f"## {key}: {what}\n")
        L.append(f"`{path}`. Load average (1 min): {loads[0]:.2f} before the agreement renders, {loads[1]:.2f} before the "
                 f"equal-time renders, {loads[2]:.2f} after.\n")
        L.append("| technique | spp | time (s) | SMAPE | vs delta tracking | relMSE | vs delta tracking | agreement (<= 1) | mean vs delta tracking |")
        L.append("|---|---|---|---|---|---|---|---|---|")
        for t, s in summary.items():
            a = agree[t]
            L.append(f"| `{t}` | {s['spp']:.0f} | {s['seconds']:.1f} | {s['smape']:.4f} | {s['smape'] / base['smape']:.2f}x | "
                     f"{s['relmse']:.4g} | {s['relmse'] / base['relmse']:.2f}x | {a['worst']:.2f} | {a['rel'] * 100:+.2f}% |")
        L.append("")
        d = summary.get(DEFAULT)
        notes = []
        if d:
            notes.append(f"The default (`{DEFAULT}`): SMAPE {d['smape'] / base['smape']:.2f}x delta tracking + NEE's.")
        if eq:
            best = min((t for t in POINT_PRODUCTS if t in summary), key=lambda t: summary[t]["smape"], default=None)
            if best:
                notes.append(f"Best point product (`{best}`): SMAPE {summary[best]['smape'] / eq['smape']:.2f}x equi-angular's.")
        worst = max(agree.values(), key=lambda a: a["worst"])["worst"]
        notes.append(f"Agreement with delta tracking: every technique within 4 SE + 1% in every regional mean: {'yes' if worst <= 1.0 else 'NO'} (worst {worst:.2f}).")
        L.append(" ".join(notes) + "\n")
    os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
    with open(args.output, "w") as f:
        f.write("\n".join(L))
    print("\n".join(L))
    return 0


if __name__ == "__main__":
    sys.exit(main())
