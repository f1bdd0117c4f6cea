"""Equal-time comparison of techniques on one scene: the paper's experiment, for any stage.

Each technique renders for the same wall-clock budget, the techniques taking
turns in short slices of it; its image is compared with a reference, a long
render with the technique of lowest variance per unit time
(``fitted_product``, with a seed no comparison uses), cached on disk under a
key made of the content of every layer and asset the stage reads
(``usd.dependencies.stage_hash``), the render settings, the warpmedia and
Warp versions and the estimator's version: a hash of warpmedia's own source,
which any change to the estimator changes. The oracle ``tabulated_product`` has a slightly lower
variance per sample but costs about ten times as much per sample in renders:
in the same minute it reaches a tenth of the samples, and a reference as
noisy as the images it judges compresses every difference between them.
"""

import hashlib
import os
import time

import numpy as np

# the renderer's default: the lowest variance per unit time, and the kernel a user has compiled already
REFERENCE_TECHNIQUE = "fitted_product_adaptive"


def cache_dir():
    base = os.environ.get("WARPMEDIA_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "warpmedia")
    return os.path.join(base, "references")


def code_version():
    """A hash of warpmedia's own source, the estimator's version: a reference from other code is not a reference."""
    import warpmedia

    root = os.path.dirname(os.path.abspath(warpmedia.__file__))
    h = hashlib.sha256(warpmedia.__version__.encode())
    for folder, _, files in sorted(os.walk(root)):
        for name in sorted(files):
            if name.endswith(".py"):
                with open(os.path.join(folder, name), "rb") as f:
                    h.update(name.encode())
                    h.update(f.read())
    return h.hexdigest()[:16]


def scene_key(scene_path, resolution, max_depth, camera, seconds):
    """The reference's cache key: the stage's layers and assets, the settings, and the versions of warpmedia, Warp and the estimator."""
    import warp

    import warpmedia
    from warpmedia.usd.dependencies import stage_hash

    h = hashlib.sha256(stage_hash(scene_path).encode())
    settings = (tuple(resolution) if resolution else None, max_depth, camera, float(seconds), REFERENCE_TECHNIQUE)
    h.update(repr((settings, warpmedia.__version__, warp.__version__, code_version())).encode())
    return h.hexdigest()[:24]


def reference_image(scene, scene_path, resolution, max_depth, camera, seconds, progress=None, seed=12345, announce=None):
    """The cached reference of a scene, rendered now if it is missing (``announce()`` first). Returns (image, spp, cached)."""
    from warpmedia.io import read_exr, write_exr
    from warpmedia.renderer import Renderer

    path = os.path.join(cache_dir(), scene_key(scene_path, resolution, max_depth, camera, seconds) + ".exr")
    if os.path.exists(path):
        img, header = read_exr(path)
        return img, int(header.get("warpmedia:spp", 0)), True
    if announce is not None:
        announce()
    r = Renderer(scene, technique=REFERENCE_TECHNIQUE, max_depth=max_depth, seed=seed, resolution=resolution)
    r.render(spp=None, time_budget=seconds, progress=progress)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    write_exr(path, r.image, {"warpmedia:spp": int(r.spp), "warpmedia:technique": REFERENCE_TECHNIQUE, "warpmedia:scene": os.path.basename(scene_path)})
    return r.image, r.spp, False


def flip(reference, image):
    """Mean HDR-FLIP error, or None when the flip-evaluator package is not installed."""
    try:
        import flip_evaluator
    except ImportError:
        return None
    _, mean, _ = flip_evaluator.evaluate(np.maximum(reference, 0).astype(np.float32), np.maximum(image, 0).astype(np.float32), "HDR")
    return float(mean)


# Each technique renders in turns of this many seconds until it has had its budget
SLICE_SECONDS = 0.5


def equal_time(scene, techniques, seconds, reference, resolution=None, max_depth=1, seed=0, compile_first=True, slice_seconds=SLICE_SECONDS, sampler=None):
    """Render each technique for ``seconds`` and compare with ``reference``: a list of result dicts.

    ``sampler``: the renderer's sample pattern (None: its default, Sobol' points).

    The techniques take turns, ``slice_seconds`` at a time, until each has had
    ``seconds`` of rendering, so that on a shared machine a neighbour's load
    falls on every technique alike, not on whichever ran during a burst.
    """
    from warpmedia.io import relmse, smape
    from warpmedia.renderer import Renderer

    options = {} if sampler is None else {"sampler": sampler}
    renderers = [Renderer(scene, technique=name, max_depth=max_depth, seed=seed, resolution=resolution, **options) for name in techniques]
    if compile_first:
        for r in renderers:
            r.compile()  # compilation is not part of the budget
    used = [0.0] * len(renderers)
    interrupted = False
    while not interrupted and any(u < seconds for u in used):
        for i, r in enumerate(renderers):
            if used[i] >= seconds:
                continue
            t0 = time.perf_counter()
            r.render(spp=None, time_budget=min(slice_seconds, seconds - used[i]))
            used[i] += time.perf_counter() - t0
            if r.interrupted:
                interrupted = True
                break
    rows = []
    for name, r, wall in zip(techniques, renderers, used):
        img = r.image
        rows.append({
            "technique": name,
            "spp": r.spp,
            "seconds": wall,
            "seconds_per_spp": wall / max(r.spp, 1),
            "smape": smape(reference, img),
            "relmse": relmse(reference, img),
            "flip": flip(reference, img),
            "image": img,
        })
    return rows


def format_table(rows, baseline="equiangular"):
    """A markdown table like the slides' comparisons, with SMAPE relative to the baseline when present."""
    base = next((r for r in rows if r["technique"] == baseline), None)
    lines = ["| technique | spp | time (s) | SMAPE | vs " + baseline + " | relMSE | FLIP |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        rel = f"{(r['smape'] / base['smape'] - 1) * 100:+.1f}%" if base and base["smape"] > 0 else "-"
        fl = f"{r['flip']:.4f}" if r["flip"] is not None else "n/a"
        lines.append(f"| `{r['technique']}` | {r['spp']} | {r['seconds']:.1f} | {r['smape']:.4f} | {rel} | {r['relmse']:.4g} | {fl} |")
    return "\n".join(lines)


def run_benchmark(args):
    """The ``warpmedia benchmark`` command."""
    import sys

    from warpmedia.cli.progress import ProgressBar

    from warpmedia.renderer import resolve_technique

    from .common import BadInput, check_memory, init_warp, load_scene, open_scene

    techniques = [t.strip() for t in args.techniques.split(",") if t.strip()]
    if not techniques:
        raise BadInput("--techniques needs at least one name")
    for t in techniques:
        try:
            resolve_technique(t)
        except ValueError as e:
            raise BadInput(str(e)) from None
    scene = load_scene(open_scene(args.scene, args), args.camera)
    # the reference and every technique's renderer are held at once
    check_memory(args.scene, *(args.resolution or scene.camera.resolution), renders=len(techniques) + 1)
    init_warp()
    ref_seconds = args.reference_time or 20.0 * args.time
    bar = ProgressBar(label="reference")
    try:
        reference, ref_spp, cached = reference_image(
            scene, args.scene, args.resolution, args.max_depth, args.camera, ref_seconds, progress=bar,
            announce=lambda: sys.stderr.write(f"reference: rendering {REFERENCE_TECHNIQUE} for {ref_seconds:.0f} s first, once (cached in {cache_dir()})\n"),
        )
    finally:
        bar.close()
    sys.stderr.write(f"reference: {ref_spp} spp{' (from the cache)' if cached else ''}\n")
    sys.stderr.write(f"equal time: {len(techniques)} technique(s) x {args.time:g} s, taking turns ({len(techniques) * args.time:.0f} s)\n")
    rows = equal_time(scene, techniques, args.time, reference, resolution=args.resolution, max_depth=args.max_depth)
    print(f"{os.path.basename(args.scene)}: {args.time:g} s per technique, reference {ref_spp} spp of {REFERENCE_TECHNIQUE}")
    print(format_table(rows, baseline="equiangular" if "equiangular" in techniques else techniques[0]))
    return 0
