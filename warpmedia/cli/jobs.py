"""Frames and tiles of a render job, as a worker process renders them (a Dask worker, or the command itself).

A ``Job`` is what every task of a render needs, small and picklable. A worker
opens the stage once, loads the scene once per frame (the Renderer of the last
frame is kept, so the tiles of one frame share it), and loads the render kernel
from Warp's kernel cache. Every render here goes through ``render_range``, on
fixed pass boundaries, so a frame is the same image whichever worker renders
it, in one piece or in tiles, and however often it is retried.

``finished`` is the resume check: an output is done when its header says it
holds the job's frame, finished (not interrupted) at the job's spp, technique,
sampler, seed, depth, size and camera, of a stage whose content and assets
hash as the job's (``warpmedia.usd.dependencies.stage_hash``). A worker checks
the stage it opens against that hash too: one that sees another version of the
stage at the same path refuses the task.
"""

import dataclasses
import os
import socket
import time
import warnings

import numpy as np

from warpmedia import __version__


STAGE_HASH = "warpmedia:stage_hash"


class StageChanged(Exception):
    """A worker's copy of the stage differs from the one the command hashed."""


@dataclasses.dataclass(frozen=True)
class Job:
    scene: str  # absolute path of the stage
    spp: int
    technique: str
    seed: int = 0
    max_depth: int = 1
    camera: str = None
    resolution: tuple = None
    threads: int = 1
    sampler: str = "sobol"
    clamp: float = None  # the largest luminance a camera sample keeps (None: no clamp)
    label: str = None  # the stage as the header names it (its file name unless asked for the absolute path)
    stage_hash: str = None  # usd.dependencies.stage_hash of the stage and its assets


def frame_attributes(job, frame, render_seconds, compile_seconds, samples=None, interrupted=False, outlier_samples=None):
    """The warpmedia:* header of a frame's EXR (or, with ``samples=(first, stop)``, of a partial one).

    ``outlier_samples``: the render's count of samples over OUTLIER_FACTOR times their pixel's mean (recorded when given).
    """
    attributes = {
        "warpmedia:version": __version__,
        "warpmedia:technique": job.technique,
        "warpmedia:sampler": job.sampler,
        "warpmedia:spp": int(job.spp if samples is None else samples[1] - samples[0]),
        "warpmedia:seed": int(job.seed),
        "warpmedia:max_depth": int(job.max_depth),
        "warpmedia:render_seconds": float(render_seconds),
        "warpmedia:compile_seconds": float(compile_seconds),
        "warpmedia:interrupted": int(interrupted),
        "warpmedia:scene": job.label or os.path.basename(job.scene),
    }
    if job.stage_hash:
        attributes[STAGE_HASH] = job.stage_hash
    if job.camera:
        attributes["warpmedia:camera"] = job.camera
    if job.clamp is not None:
        attributes["warpmedia:clamp"] = float(job.clamp)
    if outlier_samples is not None:
        # counted, never altered
        attributes["warpmedia:outlier_samples"] = int(outlier_samples)
    if frame is not None:
        attributes["warpmedia:frame"] = float(frame)
    return attributes


def finished(path, job, frame):
    """True when ``path`` is an EXR of ``frame`` that ``job`` finished (the resume check)."""
    from warpmedia.io import OutputError, read_exr

    if not os.path.isfile(path):
        return False
    try:
        image, header = read_exr(path)
    except OutputError:
        return False
    expected = {
        "warpmedia:interrupted": 0,
        "warpmedia:spp": job.spp,
        "warpmedia:technique": job.technique,
        "warpmedia:sampler": job.sampler,
        "warpmedia:seed": job.seed,
        "warpmedia:max_depth": job.max_depth,
        STAGE_HASH: job.stage_hash,
        "warpmedia:camera": job.camera or None,
        "warpmedia:clamp": None if job.clamp is None else float(job.clamp),
    }
    if any(header.get(k) != v for k, v in expected.items()) or header.get("warpmedia:partial"):
        return False
    if frame is not None and header.get("warpmedia:frame") != float(frame):
        return False
    return job.resolution is None or tuple(job.resolution) == (image.shape[1], image.shape[0])


_STAGES = {}
_RENDERER = {}


def renderer_for(job, frame):
    """The Renderer of ``job`` at ``frame``: the stage opened once per process, the scene loaded once per frame."""
    from warpmedia.renderer import Renderer
    from warpmedia.usd import load_usd, open_stage
    from warpmedia.usd.dependencies import stage_hash

    key = (job, frame)
    if key not in _RENDERER:
        if (job.scene, job.stage_hash) not in _STAGES:
            if job.stage_hash and stage_hash(job.scene) != job.stage_hash:
                raise StageChanged(f"{job.scene}: this worker's copy of the stage or of its assets differs from the one the command read (on {socket.gethostname()})")
            _STAGES[(job.scene, job.stage_hash)] = open_stage(job.scene)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the command printed the loader's warnings before sending the job
            scene = load_usd(_STAGES[(job.scene, job.stage_hash)], camera=job.camera, time=frame)
        _RENDERER.clear()
        _RENDERER[key] = Renderer(scene, technique=job.technique, max_depth=job.max_depth, seed=job.seed, threads=job.threads, resolution=job.resolution, sampler=job.sampler, clamp=job.clamp)
    renderer = _RENDERER[key]
    renderer.compile()
    return renderer


def render_tile(job, frame, pixels):
    """{frame, pixels, sums, counts, samples, seconds, pid} of pixels ``pixels = (first, stop)`` of ``frame``, all of the job's samples."""
    renderer = renderer_for(job, frame)
    t0 = time.perf_counter()
    sums, counts = renderer.render_range(pixels=slice(*pixels), samples=(0, job.spp))
    return {"frame": frame, "pixels": tuple(pixels), "sums": sums, "counts": counts, "samples": int(counts.sum()), "seconds": time.perf_counter() - t0, "pid": os.getpid()}


def write_image(path, png, half, image, attributes):
    """Write a frame's EXR (and preview) atomically, both or neither."""
    from warpmedia.io import PendingOutputs, tonemap_srgb

    with PendingOutputs([p for p in (path, png) if p]) as outputs:
        outputs.write_exr(path, image, attributes, half=half)
        if png:
            outputs.write_png(png, tonemap_srgb(image))
        outputs.commit()


def render_frame_file(job, frame, exr, png=None, half=False):
    """Render all of ``frame`` and write it to ``exr`` (and ``png``) atomically: the task of one frame."""
    from warpmedia.renderer.ranges import image_of

    renderer = renderer_for(job, frame)
    t0 = time.perf_counter()
    renderer.timings["render"] = 0.0
    sums, counts = renderer.render_range(samples=(0, job.spp))
    seconds = time.perf_counter() - t0
    image = image_of(sums, counts, renderer.width, renderer.height)
    write_image(exr, png, half, image, frame_attributes(job, frame, seconds, renderer.timings["compile"], outlier_samples=renderer.outlier_samples))
    return {"frame": frame, "samples": int(counts.sum()), "seconds": seconds, "pid": os.getpid(), "nonfinite": renderer.nonfinite_samples}


def assemble(parts, width, height):
    """The full-size (sums, counts) of a frame's tiles (dicts from ``render_tile``)."""
    sums = np.zeros((width * height, 3), dtype=np.float64)
    counts = np.zeros(width * height, dtype=np.int64)
    for part in parts:
        first, stop = part["pixels"]
        sums[first:stop] = part["sums"]
        counts[first:stop] = part["counts"]
    return sums, counts
