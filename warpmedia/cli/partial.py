"""``warpmedia render --samples/--pixels`` (a partial render to disk) and ``warpmedia merge PARTS... -o OUT.exr``.

A partial render holds float64 sums and per-pixel sample counts
(``warpmedia.io.partial``), so parts rendered anywhere, or interrupted and
continued with the next sample range, merge into the image of one render: pixel
tiles bit-identically, sample ranges to float64 rounding when split at the
canonical pass boundaries and to float32 rounding otherwise (``renderer/ranges.py``).
"""

import argparse
import os
import re
import sys
import warnings

from .common import INTERRUPTS, BadInput, check_memory, compile_kernel, init_warp, load_scene, open_scene, print_warnings, reserve, stage_identity

RANGE = re.compile(r"\s*(\d+):(\d+)\s*")


def parse_span(text):
    """FIRST:STOP -> (FIRST, STOP), with STOP > FIRST >= 0."""
    m = RANGE.fullmatch(text)
    if not m or int(m.group(2)) <= int(m.group(1)):
        raise argparse.ArgumentTypeError(f"a range must look like FIRST:STOP with STOP > FIRST >= 0, got {text!r}")
    return int(m.group(1)), int(m.group(2))


def add_render_options(r):
    """The render command's options for partial renders."""
    r.add_argument("--samples", type=parse_span, metavar="FIRST:STOP", help="render sample indices FIRST..STOP-1 only, to a partial EXR of sums and counts (merge parts with 'warpmedia merge')")
    r.add_argument("--pixels", type=parse_span, metavar="FIRST:STOP", help="with --samples: only the row-major pixels FIRST..STOP-1")


def add_merge_parser(sub):
    m = sub.add_parser(
        "merge",
        help="merge partial renders into one image",
        description="Add the sums and sample counts of partial renders (warpmedia render --samples) and write the image "
        "they make. The parts must be of the same stage (the same content of its layers and assets, by their hash), frame, "
        "size, technique, sampler, seed, depth and camera, hold no sample twice, and together cover every pixel.",
    )
    m.add_argument("parts", metavar="PART.exr", nargs="+")
    m.add_argument("-o", "--output", metavar="OUT.exr", required=True)
    m.add_argument("--preview", metavar="OUT.png", help="also write a tone-mapped sRGB preview")
    m.add_argument("--half", action="store_true", help="write half floats instead of float32")


def job_of(args, spp, identity):
    """The Job of the command line's settings at ``spp``; ``identity``: (header label, stage hash) from ``stage_identity``."""
    from .jobs import Job

    label, digest = identity
    return Job(
        scene=os.path.abspath(args.scene), spp=int(spp), technique=args.technique, seed=int(args.seed), max_depth=int(args.max_depth), camera=args.camera,
        resolution=tuple(args.resolution) if args.resolution else None, threads=int(args.threads or os.cpu_count() or 1), sampler=args.sampler,
        clamp=args.clamp, label=label, stage_hash=digest,
    )


def make_renderer(args, job, scene):
    """The job's Renderer of ``scene``, its kernel loaded (bad settings: BadInput naming the stage)."""
    from warpmedia.renderer import Renderer

    try:
        renderer = INTERRUPTS.run(lambda: Renderer(scene, technique=job.technique, max_depth=job.max_depth, seed=job.seed, threads=job.threads, resolution=job.resolution, sampler=job.sampler, clamp=job.clamp))
    except ValueError as e:
        raise BadInput(f"{args.scene}: {e}") from None
    compile_kernel(renderer)
    return renderer


def cmd_render_partial(args, plan, outputs):
    """Render one frame's sample range (and pixel range) to a partial EXR."""
    import numpy as np

    from warpmedia.io import OutputError
    from warpmedia.io.partial import write_partial_file

    if len(plan) != 1 or args.preview:
        raise BadInput("--samples renders one partial frame: give --frame, not --frames, and no --preview")
    if args.time:
        raise BadInput("--samples renders a sample range: --time does not apply")
    frame, exr, _ = plan[0]
    first, stop = args.samples
    stage = INTERRUPTS.run(lambda: open_scene(args.scene, args))
    job = job_of(args, stop - first, INTERRUPTS.run(lambda: stage_identity(args)))
    init_warp()
    scene = INTERRUPTS.run(lambda: load_scene(stage, args.camera, time=frame))
    check_memory(args.scene, *(job.resolution or scene.camera.resolution))
    renderer = make_renderer(args, job, scene)
    n = renderer.width * renderer.height
    pixels = args.pixels or (0, n)
    if pixels[1] > n:
        raise BadInput(f"--pixels {pixels[0]}:{pixels[1]} runs past the image's {n} pixels ({renderer.width}x{renderer.height})")
    from warpmedia.renderer.ranges import render_range

    def progress(done, count):
        INTERRUPTS.keep = True  # a pass is done: a signal now ends the range after the current pass, and what is done is written

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sums, counts = INTERRUPTS.run(lambda: render_range(renderer, slice(*pixels), (first, stop - first), stop=INTERRUPTS.stop.is_set, progress=progress))
    print_warnings(caught)
    done = int(counts[0])
    if done == 0 and renderer.interrupted:
        INTERRUPTS.exit_now()  # nothing rendered: nothing to keep
    full_sums = np.zeros((n, 3))
    full_counts = np.zeros(n, dtype=np.int64)
    full_sums[pixels[0]:pixels[1]] = sums
    full_counts[pixels[0]:pixels[1]] = counts
    from .jobs import frame_attributes

    attributes = frame_attributes(job, frame, renderer.timings["render"], renderer.timings["compile"], samples=(first, first + done), interrupted=renderer.interrupted, outlier_samples=renderer.outlier_samples)
    attributes["warpmedia:pixels"] = f"{pixels[0]}:{pixels[1]}"
    attributes["warpmedia:samples"] = f"{first}:{first + done}"
    try:
        outputs.write_with(exr, lambda tmp: write_partial_file(tmp, full_sums, full_counts, renderer.width, renderer.height, attributes))
        INTERRUPTS.deferred = True
        outputs.commit()
    except OutputError as e:
        raise BadInput(str(e)) from None
    finally:
        INTERRUPTS.deferred = False
    INTERRUPTS.pending.remove(outputs)
    state = "interrupted after" if renderer.interrupted else "rendered"
    sys.stderr.write(f"{exr}: partial, {state} samples {first}:{first + done} of pixels {pixels[0]}:{pixels[1]} in {renderer.timings['render']:.1f} s\n")
    return INTERRUPTS.status if renderer.interrupted or INTERRUPTS.stop.is_set() else 0


def cmd_merge(args):
    import numpy as np

    from warpmedia.io import OutputError
    from warpmedia.io import tonemap_srgb
    from warpmedia.io.partial import merge_partials
    from warpmedia.renderer.ranges import image_of

    outputs = reserve([p for p in (args.output, args.preview) if p])
    try:
        try:
            sums, counts, width, height, header = merge_partials(args.parts)
        except OutputError as e:
            raise BadInput(str(e)) from None
        attributes = {k: v for k, v in header.items() if k.startswith("warpmedia:") and k not in ("warpmedia:partial", "warpmedia:pixels", "warpmedia:samples")}
        attributes["warpmedia:spp"] = int(counts.min())
        attributes["warpmedia:interrupted"] = 0
        attributes["warpmedia:merged_parts"] = len(args.parts)
        missing = int(np.count_nonzero(counts == 0))
        if missing:
            raise BadInput(f"{args.parts[-1]}: the parts leave {missing} of {width * height} pixels without samples (is a part missing?)")
        if counts.min() != counts.max():
            attributes["warpmedia:spp_max"] = int(counts.max())
        image = image_of(sums, counts, width, height)
        outputs.write_exr(args.output, image, attributes, half=args.half)
        if args.preview:
            outputs.write_png(args.preview, tonemap_srgb(image))
        outputs.commit()
    except OutputError as e:
        raise BadInput(str(e)) from None
    finally:
        outputs.discard()
    sys.stderr.write(f"{args.output}: merged {len(args.parts)} parts, {int(counts.min())} spp\n")
    return 0

