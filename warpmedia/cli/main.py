"""The ``warpmedia`` command: render USD stages, list techniques, compare images.

Bad input (a missing or corrupt file, a stage without a camera, invalid media,
an unknown technique, an unwritable output, an image too large for memory)
gets one line on stderr and exit status 2. A frame's outputs are reserved (their
temporary files created) when its turn comes, the first frame's before
anything renders, and renamed into place only when all are written. Ctrl-C
(exit 130) and SIGTERM (exit 143) stop the command at any moment: before a
frame's first pass with nothing written, after it with the image so far; a
second one exits at once (``interrupt.py``). Warp and USD are imported only by
the commands that need them, so ``--help`` is instant.
"""

import argparse
import os
import re
import sys
import warnings

from .common import (
    DEFAULT_SAMPLER,
    DEFAULT_SPP,
    DEFAULT_TECHNIQUE,
    EXIT_BAD_INPUT,
    INTERRUPTS,
    SAMPLERS,
    BadInput,
    add_stage_options,
    check_memory,
    compile_kernel,
    discard_pending,
    fail,
    init_warp,
    load_scene,
    open_scene,
    parse_resolution,
    positive_float,
    positive_int,
    print_warnings,
    reserve,
    stage_identity,
    version,
)
from .distributed import add_render_options as add_distributed_options
from .partial import add_merge_parser
from .partial import add_render_options as add_partial_options


class Parser(argparse.ArgumentParser):
    """argparse, with its usage errors in this command's one-line style and exit status 2."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"warpmedia: error: {message} (see {self.prog} --help)\n")


def parse_frames(text):
    """A:B[:STEP] -> the list of frames from A to B inclusive."""
    m = re.fullmatch(r"\s*(-?\d+):(-?\d+)(?::(\d+))?\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"frames must look like 1:24 or 1:24:2, got {text!r}")
    first, last, step = int(m.group(1)), int(m.group(2)), int(m.group(3) or 1)
    if step <= 0 or last < first:
        raise argparse.ArgumentTypeError(f"frames must run forward with a positive step, got {text!r}")
    return list(range(first, last + 1, step))


def parse_frame(text):
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a frame is a USD time code (a number), got {text!r}") from None


# warpmedia.kernels.aovs.AOV_NAMES, spelled out so that --help needs no Warp import (a test keeps them equal)
AOV_NAMES = ("albedo", "normal", "depth", "alpha")


def parse_aovs(text):
    """albedo,normal,... -> the AOV names, in AOV_NAMES order."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in AOV_NAMES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"unknown AOV {unknown[0]!r}; valid AOVs: {', '.join(AOV_NAMES)}" if unknown else "give at least one AOV")
    return tuple(n for n in AOV_NAMES if n in names)


FRAME_FIELD = re.compile(r"#+")
DEFAULT_FRAME_FIELD = "####"


def frame_path(pattern, frame):
    """``pattern`` with its run of '#' replaced by the zero-padded frame (one run of '####' added before the extension if none)."""
    runs = FRAME_FIELD.findall(os.path.basename(pattern))
    if len(runs) > 1:
        raise BadInput(f"{pattern}: more than one run of '#' for the frame number")
    if not runs:
        root, ext = os.path.splitext(pattern)
        pattern = f"{root}.{DEFAULT_FRAME_FIELD}{ext}"
    head, name = os.path.split(pattern)
    run = FRAME_FIELD.search(name)
    return os.path.join(head, name[: run.start()] + f"{frame:0{len(run.group())}d}" + name[run.end():])


def build_parser():
    p = Parser(
        prog="warpmedia",
        description="Render participating media (fog, smoke, haze) lit by lamps, from USD stages, "
        "with the product distance sampling of Villeneuve et al. (EGSR 2021).",
    )
    p.add_argument("--version", action="version", version=f"warpmedia {version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)

    r = sub.add_parser(
        "render",
        help="render a USD stage to an OpenEXR image",
        description="Render a USD stage to a linear float32 OpenEXR image. Shows a progress bar (plain lines "
        "when stderr is not a terminal) and ends with a one-line summary, the kernel compile time apart from "
        "the render time. A frame's outputs are reserved before it renders and written only when all can be. "
        "Ctrl-C or SIGTERM stops after the current pass and writes the image so far (before the first pass: "
        "nothing); a second one exits at once. Exit status 130 after Ctrl-C, 143 after SIGTERM.",
    )
    r.add_argument("scene", metavar="SCENE", help="the USD stage (.usd, .usda, .usdc, .usdz)")
    r.add_argument("-o", "--output", metavar="OUT.exr", required=True, help="the EXR file to write (atomically); with --frames, a pattern such as out/fog.####.exr")
    budget = r.add_mutually_exclusive_group()
    budget.add_argument("--spp", type=positive_int, metavar="N", help=f"samples per pixel (default {DEFAULT_SPP})")
    budget.add_argument("--time", type=positive_float, metavar="SECONDS", help="render passes for this long instead")
    r.add_argument("--technique", default=DEFAULT_TECHNIQUE, metavar="NAME", help=f"distance sampling technique, or mis:NAME (default {DEFAULT_TECHNIQUE}; 'product' is the paper's choice; see 'warpmedia techniques')")
    r.add_argument("--max-depth", type=positive_int, default=1, metavar="K", help="scattering and bounce vertices per path (default 1: single scattering)")
    r.add_argument(
        "--sampler", choices=SAMPLERS, default=DEFAULT_SAMPLER,
        help=f"where a sample's numbers come from: Owen-scrambled Sobol' points for the pixel jitter, the light choice and point and the distance, or independent random numbers (default {DEFAULT_SAMPLER})",
    )
    r.add_argument("--resolution", type=parse_resolution, metavar="WxH", help="image size, overriding the stage's render settings")
    r.add_argument("--camera", metavar="PRIM_PATH", help="the camera prim to render from, or 'auto': frame the stage's bounds as usdview does (the default when the stage has no camera)")
    r.add_argument(
        "--aov", type=parse_aovs, default=(), metavar="LIST",
        help=f"first-hit outputs to write as layers of the EXR, a comma-separated list of {', '.join(AOV_NAMES)} "
        "(channels A, 'Denoising Albedo.RGB', Normal.XYZ, Depth.Z, as Cycles names them; docs/usd-conventions.md)",
    )
    r.add_argument(
        "--denoise", action="store_true",
        help="denoise the image with Intel Open Image Denoise guided by the albedo and normal AOVs "
        "(pip install 'warpmedia[denoise]'); the noisy image is kept as the EXR's 'Noisy Image' layer",
    )
    r.add_argument("--threads", type=positive_int, metavar="K", help="worker threads (default: every core)")
    r.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    r.add_argument(
        "--clamp", type=positive_float, metavar="L",
        help="cap each camera sample's luminance at L, as Cycles' sample clamp does: fewer fireflies, a biased image "
        "(off by default; recorded in the EXR header)",
    )
    frames = r.add_mutually_exclusive_group()
    frames.add_argument("--frame", type=parse_frame, metavar="F", help="render at USD time code F (default: the stage's start time code when anything is animated); a run of '#' in OUT takes F")
    frames.add_argument(
        "--frames", type=parse_frames, metavar="A:B[:STEP]",
        help="render frames A to B (every STEP-th) to OUT with its run of '#' replaced by the zero-padded frame "
        "number (out/fog.####.exr -> out/fog.0001.exr); without '#', '.####' goes before the extension",
    )
    r.add_argument("--preview", metavar="OUT.png", help="also write a tone-mapped sRGB preview (with --frames, a pattern as for -o)")
    r.add_argument("--half", action="store_true", help="write half floats instead of float32")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    add_stage_options(r)
    add_partial_options(r)
    add_distributed_options(r)

    sub.add_parser("techniques", help="list the distance sampling techniques", description="List every distance sampling technique with its notation in the paper.")

    c = sub.add_parser(
        "compare",
        help="compare an image with a reference",
        description="Print SMAPE (the paper's definition, on luminance), relMSE and MSE of IMG against REF.",
    )
    c.add_argument("reference", metavar="REF.exr")
    c.add_argument("image", metavar="IMG.exr")
    c.add_argument("--heatmap", metavar="OUT.png", help="write a colour map of the per-pixel SMAPE term, with its scale (needs matplotlib: pip install 'warpmedia[plot]')")

    add_merge_parser(sub)

    b = sub.add_parser(
        "benchmark",
        help="equal-time comparison of techniques on a stage",
        description="Render the stage for the same wall-clock time with each technique and print spp, SMAPE, "
        "relMSE and FLIP against a long reference render. The reference is rendered first, for 20 x --time "
        "seconds unless --reference-time says otherwise (200 s for --time 10), with a progress bar, and is "
        "cached (in $WARPMEDIA_CACHE or ~/.cache/warpmedia), so later runs on the same stage and settings skip it.",
    )
    b.add_argument("scene", metavar="SCENE")
    b.add_argument("--time", type=positive_float, default=10.0, metavar="SECONDS", help="seconds per technique (default 10)")
    b.add_argument("--techniques", default=f"equiangular,point_normal,product,{DEFAULT_TECHNIQUE}", metavar="A,B,C", help="comma-separated technique names")
    b.add_argument("--reference-time", type=positive_float, metavar="SECONDS", help="seconds for the reference render (default 20 x --time; cached)")
    b.add_argument("--resolution", type=parse_resolution, metavar="WxH")
    b.add_argument("--camera", metavar="PRIM_PATH")
    b.add_argument("--max-depth", type=positive_int, default=1, metavar="K")
    add_stage_options(b, header=False)
    return p


def output_plan(args):
    """[(frame or None, exr path, preview path or None)] of a render command."""
    if args.frames is not None:
        return [(f, frame_path(args.output, f), frame_path(args.preview, f) if args.preview else None) for f in args.frames]
    outputs = (args.output, args.preview)
    if args.frame is not None and any(map(has_frame_field, outputs)):
        # a pattern with --frame: its run of '#' takes the frame number, as with --frames
        if not float(args.frame).is_integer():
            raise BadInput(f"{args.output}: a '#' pattern needs a whole frame number, got --frame {args.frame:g}")
        outputs = tuple(frame_path(p, int(args.frame)) if has_frame_field(p) else p for p in outputs)
    return [(args.frame, *outputs)]


def has_frame_field(path):
    return bool(path) and FRAME_FIELD.search(os.path.basename(path)) is not None


def cmd_render(args):
    plan = output_plan(args)
    check_range_options(args)
    # the first frame's outputs now: what cannot be written is found before anything renders
    first = reserve([p for p in plan[0][1:] if p])
    try:
        if args.scheduler:
            from .distributed import cmd_render_distributed

            return cmd_render_distributed(args, plan)
        if args.samples:
            from .partial import cmd_render_partial

            return cmd_render_partial(args, plan, first)
        return render_frames(args, plan, first)
    finally:
        discard_pending()


def check_range_options(args):
    if args.pixels and not args.samples:
        raise BadInput("--pixels needs --samples (a partial render)")
    if args.tiles > 1 and not args.scheduler:
        raise BadInput("--tiles needs --scheduler (tiles are tasks on a Dask cluster)")
    if args.scheduler and args.samples:
        raise BadInput("--samples renders one partial frame here: not with --scheduler")
    if (args.aov or args.denoise) and (args.scheduler or args.samples):
        raise BadInput(f"{'--aov' if args.aov else '--denoise'} renders the whole frame here: not with --samples or --scheduler")


def render_frames(args, plan, first):
    """Render every frame of the plan in turn, each one's outputs reserved when its turn comes."""
    INTERRUPTS.pause_at("import")
    from warpmedia.renderer import DenoiserMissing, resolve_technique
    from warpmedia.renderer.denoiser import require_denoiser

    from .partial import job_of

    try:
        resolve_technique(args.technique)
        if args.denoise:
            require_denoiser()  # before any work: the extra may be missing
    except (ValueError, DenoiserMissing) as e:
        raise BadInput(str(e)) from None
    INTERRUPTS.pause_at("load")
    stage = INTERRUPTS.run(lambda: open_scene(args.scene, args))
    identity = INTERRUPTS.run(lambda: stage_identity(args))
    init_warp()
    for i, (frame, exr, png) in enumerate(plan):
        outputs = first if i == 0 else reserve([p for p in (exr, png) if p])
        INTERRUPTS.keep = False
        scene = INTERRUPTS.run(lambda: load_scene(stage, args.camera, time=frame))
        renderer, compiled = render_frame(args, scene, label=None if args.frames is None else f"frame {frame}")
        write_frame(args, renderer, compiled, job_of(args, renderer.spp, identity), frame, outputs, exr, png)
        if renderer.interrupted:
            return INTERRUPTS.status
    return 0


def render_frame(args, scene, label=None):
    """(Renderer that has rendered ``scene`` as the arguments say, or until a signal after its first pass; whether its kernel compiled)."""
    from warpmedia.cli.progress import ProgressBar
    from warpmedia.renderer import Renderer

    width, height = args.resolution or scene.camera.resolution
    check_memory(args.scene, width, height, preview=bool(args.preview))
    try:
        aovs = tuple(dict.fromkeys(args.aov + (("albedo", "normal") if args.denoise else ())))  # the denoiser's guides
        renderer = INTERRUPTS.run(
            lambda: Renderer(scene, technique=args.technique, max_depth=args.max_depth, seed=args.seed, threads=args.threads, resolution=args.resolution, sampler=args.sampler, clamp=args.clamp, aovs=aovs)
        )
    except ValueError as e:
        raise BadInput(f"{args.scene}: {e}") from None
    INTERRUPTS.pause_at("compile")
    compiled = compile_kernel(renderer)
    bar = None if args.quiet else ProgressBar(label=label or "")

    def progress(*state):
        INTERRUPTS.keep = True  # a pass is done: a signal now stops after the current pass
        if bar is not None:
            bar(*state)
        INTERRUPTS.pause_at("pass")

    spp = None if args.time else (args.spp or DEFAULT_SPP)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            # in a worker thread: the main thread answers a second signal at once, whatever the pass is doing
            INTERRUPTS.run(lambda: renderer.render(spp=spp, time_budget=args.time, progress=progress, stop=INTERRUPTS.stop))
        finally:
            if bar is not None:
                bar.close()
    print_warnings(caught)
    if renderer.spp == 0 and renderer.interrupted:
        INTERRUPTS.exit_now()  # interrupted before its first pass ended: nothing to keep
    return renderer, compiled


def outlier_note(renderer):
    """The summary's note on outlier samples and the clamp, or nothing."""
    from warpmedia.kernels.render_kernel import OUTLIER_FACTOR

    notes = []
    if renderer.outlier_samples:
        notes.append(f"{renderer.outlier_samples} outlier sample(s) of over {float(OUTLIER_FACTOR):.0e}x their pixel's mean")
    if renderer.clamp is not None:
        notes.append(f"samples clamped at luminance {renderer.clamp:g}")
    return "; " + "; ".join(notes) if notes else ""


def write_frame(args, renderer, compiled, job, frame, outputs, exr, png):
    from warpmedia.io import OutputError, tonemap_srgb

    from .jobs import frame_attributes

    if renderer.nonfinite_samples:
        sys.stderr.write(f"warpmedia: warning: {renderer.nonfinite_samples} samples were not finite and were dropped\n")
    attributes = frame_attributes(job, frame, renderer.timings["render"], renderer.timings["compile"], interrupted=renderer.interrupted, outlier_samples=renderer.outlier_samples)
    image = renderer.image
    aov_images = renderer.aov_images
    layers = {name: aov_images[name] for name in args.aov}
    if args.aov:
        attributes["warpmedia:aovs"] = ",".join(args.aov)
    if args.denoise:
        from warpmedia.renderer import denoise

        layers["noisy"] = image
        image = denoise(image, aov_images["albedo"], aov_images["normal"])
        attributes["warpmedia:denoised"] = "Intel Open Image Denoise (RT, hdr), albedo and normal guides; the noisy image is the 'Noisy Image' layer"
    try:
        outputs.write_exr(exr, image, attributes, half=args.half, layers=layers)
        if png:
            outputs.write_png(png, tonemap_srgb(image))
        INTERRUPTS.deferred = True
        outputs.commit()
    except OutputError as e:
        raise BadInput(str(e)) from None
    finally:
        INTERRUPTS.deferred = False
    INTERRUPTS.pending.remove(outputs)
    state = "interrupted after" if renderer.interrupted else "rendered"
    sys.stderr.write(
        f"{exr}: {state} {renderer.spp} spp in {renderer.timings['render']:.1f} s ({renderer.samples_per_second / 1e6:.2f} M samples/s, "
        f"{args.technique}, {renderer.width}x{renderer.height}); kernels {'compiled' if compiled else 'loaded'} in {renderer.timings['compile']:.1f} s"
        f"{outlier_note(renderer)}\n"
    )
    if INTERRUPTS.stop.is_set() and not renderer.interrupted:
        # a signal came while the last pass ended or the files were written: they are kept, and the command stops here
        renderer.interrupted = True


def cmd_techniques(args):
    from warpmedia.renderer.techniques import ANISOTROPIC_PRODUCT, ISOTROPIC_PRODUCT
    from warpmedia.sampling import TECHNIQUE_INFO, TECHNIQUES

    rows = [("product", "T_T*N | B_T(T_rho*N)", f"the paper's choice: {ISOTROPIC_PRODUCT} in isotropic media, {ANISOTROPIC_PRODUCT} otherwise")]
    rows += [(t, TECHNIQUE_INFO[t].notation, TECHNIQUE_INFO[t].description) for t in TECHNIQUES]
    width = max(len(r[0]) for r in rows)
    notation = max(len(r[1]) for r in rows)
    for name, note, desc in rows:
        print(f"{name:<{width}}  {note:<{notation}}  {desc}")
    print(f"{'mis:NAME':<{width}}  {'':<{notation}}  one-sample MIS between transmittance and NAME on camera segments")
    return 0


def cmd_compare(args):
    from warpmedia.io import OutputError, mse, read_exr, relmse, smape

    heatmap = reserve([args.heatmap]) if args.heatmap else None
    try:
        if heatmap is not None:
            try:
                from warpmedia.io.heatmap import save_heatmap  # before any work: matplotlib may be missing
            except ImportError as e:
                raise BadInput(str(e)) from None
        try:
            ref, _ = read_exr(args.reference)
            img, _ = read_exr(args.image)
        except OutputError as e:
            raise BadInput(str(e)) from None
        if ref.shape != img.shape:
            raise BadInput(f"{args.image}: size {img.shape[1]}x{img.shape[0]} differs from {args.reference}'s {ref.shape[1]}x{ref.shape[0]}")
        print(f"SMAPE  {smape(ref, img):.6f}")
        print(f"relMSE {relmse(ref, img):.6g}")
        print(f"MSE    {mse(ref, img):.6g}")
        if heatmap is not None:
            try:
                title = f"{os.path.basename(args.image)} against {os.path.basename(args.reference)}"
                heatmap.write_with(args.heatmap, lambda tmp: save_heatmap(tmp, ref, img, title))
                heatmap.commit()
            except OutputError as e:
                raise BadInput(str(e)) from None
        return 0
    finally:
        if heatmap is not None:
            heatmap.discard()


def cmd_benchmark(args):
    from warpmedia.cli.benchmark import run_benchmark

    return run_benchmark(args)


def cmd_merge(args):
    from .partial import cmd_merge as merge

    return merge(args)


COMMANDS = {"render": cmd_render, "techniques": cmd_techniques, "compare": cmd_compare, "benchmark": cmd_benchmark, "merge": cmd_merge}


def main(argv=None):
    INTERRUPTS.install()
    INTERRUPTS.pause_at("start")
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    try:
        status = COMMANDS[args.command](args)
    except BadInput as e:
        return fail(str(e))
    except KeyboardInterrupt:
        INTERRUPTS.exit_now()
    except Exception as e:  # noqa: BLE001 - a bug: one line, unless asked for the traceback
        if os.environ.get("WARPMEDIA_DEBUG"):
            raise
        return fail(f"internal error: {type(e).__name__}: {e} (set WARPMEDIA_DEBUG=1 for a traceback)", status=1)
    if INTERRUPTS.stop.is_set():
        INTERRUPTS.finish(status)  # everything is written and closed: nothing in finalisation may delay the exit
    return status


if __name__ == "__main__":
    sys.exit(main())
