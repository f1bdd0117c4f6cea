"""What the command line's subcommands share: exit statuses, bad-input errors, loading a stage, reserving outputs.

``main.py`` parses the command line; ``partial.py``, ``distributed.py`` and
``benchmark.py`` run their subcommands with these helpers. Bad input is a
``BadInput`` exception, printed by ``main`` as one line with exit status 2.
"""

import argparse
import os
import sys
import time
import warnings

from .interrupt import Interrupts

EXIT_BAD_INPUT = 2


# warpmedia.renderer.DEFAULT_TECHNIQUE, spelled out so that --help needs no Warp import (a test keeps them equal)
DEFAULT_TECHNIQUE = "fitted_product_adaptive"


# warpmedia.kernels.qmc's SAMPLERS and DEFAULT_SAMPLER, spelled out for the same reason
SAMPLERS = ("sobol", "independent")


DEFAULT_SAMPLER = "sobol"


DEFAULT_SPP = 64


# a kernel load that takes more CPU time than this is a compile (a load from Warp's cache takes a tenth of it)
COMPILE_NOTICE_SECONDS = 1.0


# bytes per pixel a render holds at its peak: the float64 sums (24), a pass's float32 values (12) and their
# float64 copy (24), the image (float64 average 24, float32 12); the preview's tone mapping adds float64 temporaries
RENDER_BYTES_PER_PIXEL = 96
PREVIEW_BYTES_PER_PIXEL = 120
# the render kernel indexes pixels with 32-bit integers
MAX_PIXELS = 2**31 - 1


INTERRUPTS = Interrupts()


class BadInput(Exception):
    """An error the user can fix: printed as one line, exit status 2."""


def fail(message, status=EXIT_BAD_INPUT):
    sys.stderr.write(f"warpmedia: error: {message}\n")
    return status


def init_warp():
    from warpmedia.runtime import init_warp as init

    init()


def version():
    from warpmedia import __version__

    return __version__


class WarningPrinter:
    """Prints the loader's warnings on stderr, each message once (a sequence of frames repeats them)."""

    def __init__(self):
        self.seen = set()

    def __call__(self, caught):
        for w in caught:
            text = str(w.message)
            if text not in self.seen:
                self.seen.add(text)
                sys.stderr.write(f"warpmedia: warning: {text}\n")


print_warnings = WarningPrinter()


def add_stage_options(parser, header=True):
    """The options of a command that reads a stage: where its assets may be, and (``header``) how the header names it."""
    parser.add_argument(
        "--confine-assets", action="store_true",
        help="refuse a stage whose layers or assets (textures, grids) resolve outside its own folder (for stages from "
        "untrusted sources; symbolic links are followed); --asset-root names another folder",
    )
    parser.add_argument("--asset-root", metavar="DIR", help="confine assets to DIR instead of the stage's folder (implies --confine-assets)")
    if header:
        parser.add_argument("--absolute-paths", action="store_true", help="record the stage's absolute path in the EXR header (default: its file name)")


def asset_root(args):
    """The folder a stage's assets are confined to, or None."""
    if getattr(args, "asset_root", None):
        if not os.path.isdir(args.asset_root):
            raise BadInput(f"--asset-root {args.asset_root}: no such folder")
        return args.asset_root
    if getattr(args, "confine_assets", False):
        return os.path.dirname(os.path.abspath(args.scene))
    return None


def open_scene(path, args=None):
    """The USD stage at ``path``; BadInput naming the file if it cannot be read, or (``args.confine_assets``) if it reaches outside."""
    from warpmedia.usd import SceneError, open_stage
    from warpmedia.usd.dependencies import check_used_layers, stage_files

    root = None if args is None else asset_root(args)
    try:
        if root is not None and os.path.exists(path):
            stage_files(path, confined_to=root)  # before USD opens any of it
        stage = open_stage(path)
        if root is not None:
            check_used_layers(stage, root)
    except SceneError as e:
        raise BadInput(str(e)) from None
    return stage


def stage_identity(args):
    """(the stage as the EXR header names it, the hash of its content and assets)."""
    from warpmedia.usd.dependencies import stage_hash

    label = os.path.abspath(args.scene) if getattr(args, "absolute_paths", False) else os.path.basename(args.scene)
    return label, stage_hash(args.scene)


def load_scene(path_or_stage, camera, time=None):
    from warpmedia.usd import SceneError, load_usd

    init_warp()  # grid media are read through Warp: initialise it quietly first
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            scene = load_usd(path_or_stage, camera=camera, time=time)
        except SceneError as e:
            print_warnings(caught)
            raise BadInput(str(e)) from None
    print_warnings(caught)
    return scene


def reserve(paths):
    """PendingOutputs of ``paths``, registered for removal on a signal; BadInput naming the path that cannot be written."""
    from warpmedia.io import OutputError, PendingOutputs

    try:
        outputs = PendingOutputs(paths)
    except OutputError as e:
        raise BadInput(str(e)) from None
    INTERRUPTS.pending.append(outputs)
    return outputs


def discard_pending():
    """Remove the temporaries of every reservation not committed."""
    for outputs in list(INTERRUPTS.pending):
        outputs.discard()
        INTERRUPTS.pending.remove(outputs)


def available_memory():
    """Bytes of memory available for a new allocation (Linux's MemAvailable), or None where unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return None


def size_text(n):
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n / 2**10:.1f} KiB"


def check_memory(where, width, height, preview=False, renders=1):
    """BadInput, before anything is allocated, if ``renders`` renders of ``width`` x ``height`` at once cannot fit in memory."""
    pixels = int(width) * int(height)
    if pixels > MAX_PIXELS:
        raise BadInput(f"{where}: {width}x{height} is {pixels} pixels; the renderer indexes pixels with 32-bit integers (at most {MAX_PIXELS})")
    needed = pixels * (RENDER_BYTES_PER_PIXEL * renders + (PREVIEW_BYTES_PER_PIXEL if preview else 0))
    available = available_memory()
    if available is not None and needed > available:
        what = f"a {width}x{height} render needs" if renders == 1 else f"{renders} renders of {width}x{height} need"
        raise BadInput(f"{where}: {what} about {size_text(needed)} of memory; {size_text(available)} is available")


def thread_cpu_seconds(thread):
    """CPU time ``thread`` has used so far (None where the platform cannot tell)."""
    try:
        return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))
    except (AttributeError, OSError, TypeError):
        return None


def compile_kernel(renderer):
    """Load the render kernel, saying so when it compiles (the first render after an install). Returns True if it compiled.

    A kernel in Warp's cache loads in a fraction of a second of CPU time; one that is not compiles for tens of
    seconds of it. CPU time, unlike wall-clock time, does not grow with the machine's load.
    """
    state = {"noticed": False, "start": time.monotonic()}

    def work():
        start = time.thread_time()
        try:
            renderer.compile()
        finally:
            state["cpu"] = time.thread_time() - start

    def poll(worker):
        if state["noticed"] or not worker.is_alive():
            return
        used = thread_cpu_seconds(worker)
        if used is None:
            used = time.monotonic() - state["start"]
        if used > COMPILE_NOTICE_SECONDS:
            state["noticed"] = True
            sys.stderr.write("compiling kernels (first run only)...\n")
            sys.stderr.flush()

    INTERRUPTS.run(work, poll=poll)
    return state["noticed"] or state["cpu"] > COMPILE_NOTICE_SECONDS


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
