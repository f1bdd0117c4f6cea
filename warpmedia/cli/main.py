"""The ``warpmedia`` command: render USD stages, list techniques, compare images.

Bad input (a missing or corrupt file, a stage without a camera, invalid media,
an unknown technique, an unwritable output) gets one line on stderr and exit
status 2. Ctrl-C during a render writes what was rendered so far and exits 130.
"""

import argparse
import contextlib
import os
import sys
import time
import warnings

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
# warpmedia.render.DEFAULT_TECHNIQUE, spelled out so that --help needs no Warp import (a test keeps them equal)
DEFAULT_TECHNIQUE = "fitted_product"


class BadInput(Exception):
    """An error the user can fix: printed as one line, exit status 2."""


def fail(message, status=EXIT_BAD_INPUT):
    sys.stderr.write(f"warpmedia: error: {message}\n")
    return status


@contextlib.contextmanager
def quiet_native_stderr():
    """Silence what Warp's native library prints while it looks for a GPU driver."""
    try:
        saved = os.dup(2)
    except OSError:
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def init_warp():
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING if hasattr(wp, "LOG_WARNING") else 30
    with quiet_native_stderr():
        wp.init()


def parse_resolution(text):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"resolution must look like 640x480, got {text!r}") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"resolution must be positive, got {text!r}")
    return w, h


def positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def positive_float(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


class Parser(argparse.ArgumentParser):
    """argparse, with its usage errors in this command's one-line style and exit status 2."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"warpmedia: error: {message} (see {self.prog} --help)\n")


def build_parser():
    p = Parser(
        prog="warpmedia",
        description="Render participating media (fog, smoke, haze) lit by lamps, from USD stages, "
        "with the product distance sampling of Villeneuve et al. (EGSR 2021).",
    )
    p.add_argument("--version", action="version", version=f"warpmedia {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)

    r = sub.add_parser(
        "render",
        help="render a USD stage to an OpenEXR image",
        description="Render a USD stage to a linear float32 OpenEXR image. Shows a progress bar and ends "
        "with a one-line summary. Ctrl-C stops after the current pass and writes the image so far.",
    )
    r.add_argument("scene", metavar="SCENE", help="the USD stage (.usd, .usda, .usdc, .usdz)")
    r.add_argument("-o", "--output", metavar="OUT.exr", required=True, help="the EXR file to write (atomically)")
    budget = r.add_mutually_exclusive_group()
    budget.add_argument("--spp", type=positive_int, metavar="N", help="samples per pixel (default 64)")
    budget.add_argument("--time", type=positive_float, metavar="SECONDS", help="render passes for this long instead")
    r.add_argument("--technique", default=DEFAULT_TECHNIQUE, metavar="NAME", help=f"distance sampling technique, or mis:NAME (default {DEFAULT_TECHNIQUE}; 'product' is the paper's choice; see 'warpmedia techniques')")
    r.add_argument("--max-depth", type=positive_int, default=1, metavar="K", help="scattering and bounce vertices per path (default 1: single scattering)")
    r.add_argument("--resolution", type=parse_resolution, metavar="WxH", help="image size, overriding the stage's render settings")
    r.add_argument("--camera", metavar="PRIM_PATH", help="the camera prim to render from")
    r.add_argument("--threads", type=positive_int, metavar="K", help="worker threads (default: every core)")
    r.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    r.add_argument("--preview", metavar="OUT.png", help="also write a tone-mapped sRGB preview")
    r.add_argument("--half", action="store_true", help="write half floats instead of float32")
    r.add_argument("--quiet", action="store_true", help="no progress bar")

    sub.add_parser("techniques", help="list the distance sampling techniques", description="List every distance sampling technique with its notation in the paper.")

    c = sub.add_parser(
        "compare",
        help="compare an image with a reference",
        description="Print SMAPE (the paper's definition, on luminance), relMSE and MSE of IMG against REF.",
    )
    c.add_argument("reference", metavar="REF.exr")
    c.add_argument("image", metavar="IMG.exr")
    c.add_argument("--heatmap", metavar="OUT.png", help="write a map of the per-pixel SMAPE term")

    b = sub.add_parser(
        "benchmark",
        help="equal-time comparison of techniques on a stage",
        description="Render the stage for the same wall-clock time with each technique and print spp, SMAPE, "
        "relMSE and FLIP against a long reference render (cached).",
    )
    b.add_argument("scene", metavar="SCENE")
    b.add_argument("--time", type=positive_float, default=10.0, metavar="SECONDS", help="seconds per technique (default 10)")
    b.add_argument("--techniques", default=f"equiangular,point_normal,product,{DEFAULT_TECHNIQUE}", metavar="A,B,C", help="comma-separated technique names")
    b.add_argument("--reference-time", type=positive_float, metavar="SECONDS", help="seconds for the reference render (default 20 x --time)")
    b.add_argument("--resolution", type=parse_resolution, metavar="WxH")
    b.add_argument("--camera", metavar="PRIM_PATH")
    b.add_argument("--max-depth", type=positive_int, default=1, metavar="K")
    return p


def _version():
    from warpmedia import __version__

    return __version__


def print_warnings(caught):
    for w in caught:
        sys.stderr.write(f"warpmedia: warning: {w.message}\n")


def load_scene(path, camera):
    from warpmedia.usd import SceneError, load_usd

    init_warp()  # grid media are read through Warp: initialise it quietly first
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            scene = load_usd(path, camera=camera)
        except SceneError as e:
            print_warnings(caught)
            raise BadInput(str(e)) from None
    print_warnings(caught)
    return scene


def cmd_render(args):
    from warpmedia.io import OutputError, check_writable, tonemap_srgb, write_exr, write_png
    from warpmedia.render import Renderer, resolve_technique

    try:
        resolve_technique(args.technique)
    except ValueError as e:
        raise BadInput(str(e)) from None
    for path in filter(None, (args.output, args.preview)):
        try:
            check_writable(path)
        except OutputError as e:
            raise BadInput(str(e)) from None
    scene = load_scene(args.scene, args.camera)
    init_warp()
    try:
        renderer = Renderer(scene, technique=args.technique, max_depth=args.max_depth, seed=args.seed, threads=args.threads, resolution=args.resolution)
    except ValueError as e:
        raise BadInput(f"{args.scene}: {e}") from None
    spp = None if args.time else (args.spp or 64)
    started = time.perf_counter()
    renderer.render(spp=spp, time_budget=args.time, progress=not args.quiet)
    elapsed = time.perf_counter() - started
    if renderer.nonfinite_samples:
        sys.stderr.write(f"warpmedia: warning: {renderer.nonfinite_samples} samples were not finite and were dropped\n")
    attributes = {
        "warpmedia:version": _version(),
        "warpmedia:technique": args.technique,
        "warpmedia:spp": int(renderer.spp),
        "warpmedia:seed": int(args.seed),
        "warpmedia:max_depth": int(args.max_depth),
        "warpmedia:render_seconds": float(renderer.timings["render"]),
        "warpmedia:interrupted": int(renderer.interrupted),
        "warpmedia:scene": os.path.abspath(args.scene),
    }
    image = renderer.image
    try:
        write_exr(args.output, image, attributes, half=args.half)
        if args.preview:
            write_png(args.preview, tonemap_srgb(image))
    except OutputError as e:
        raise BadInput(str(e)) from None
    state = "interrupted after" if renderer.interrupted else "rendered"
    sys.stderr.write(
        f"{args.output}: {state} {renderer.spp} spp in {elapsed:.1f} s ({renderer.samples_per_second / 1e6:.2f} M samples/s, "
        f"{args.technique}, {renderer.width}x{renderer.height})\n"
    )
    return EXIT_INTERRUPTED if renderer.interrupted else 0


def cmd_techniques(args):
    from warpmedia.render.renderer import ANISOTROPIC_PRODUCT, ISOTROPIC_PRODUCT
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
    from warpmedia.io import OutputError, error_heatmap, mse, read_exr, relmse, smape, write_png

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
    if args.heatmap:
        try:
            write_png(args.heatmap, error_heatmap(ref, img))
        except OutputError as e:
            raise BadInput(str(e)) from None
    return 0


def cmd_benchmark(args):
    from warpmedia.cli.benchmark import run_benchmark

    return run_benchmark(args, load_scene, init_warp, BadInput)


COMMANDS = {"render": cmd_render, "techniques": cmd_techniques, "compare": cmd_compare, "benchmark": cmd_benchmark}


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    try:
        return COMMANDS[args.command](args)
    except BadInput as e:
        return fail(str(e))
    except KeyboardInterrupt:
        sys.stderr.write("warpmedia: interrupted\n")
        return EXIT_INTERRUPTED
    except Exception as e:  # noqa: BLE001 - a bug: one line, unless asked for the traceback
        if os.environ.get("WARPMEDIA_DEBUG"):
            raise
        return fail(f"internal error: {type(e).__name__}: {e} (set WARPMEDIA_DEBUG=1 for a traceback)", status=1)


if __name__ == "__main__":
    sys.exit(main())
