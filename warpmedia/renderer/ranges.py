"""Render ranges: the sums and sample counts of a range of pixels over a range of sample indices.

A sample's random numbers depend only on (seed, pixel, sample index), and the
render kernel sums one pixel's samples of a pass in float32, in order; the
renderer adds each pass to a float64 sum. So what a range gives depends on the
pass boundaries, and ``render_range`` always uses the same ones: those of the
doubling schedule ``1, 2, 4, ..., MAX_PASS_SPP, MAX_PASS_SPP, ...`` counted from
sample 0 (``pass_boundaries``), which is also the schedule of ``Renderer.render``
with an spp target whenever each of its passes is shorter than PASS_SECONDS.

What merges give, against one render over all pixels and samples 0..N-1 on
those boundaries:
- pixel tiles (any split of the pixels, same samples): bit-identical, because
  every pixel's sum is computed by the same additions in the same order;
- sample ranges split at pass boundaries: the same float32 pass sums, added in
  float64 in another grouping: equal to float64 rounding (relative error at
  most about passes x 2^-53, radiance being non-negative);
- sample ranges split elsewhere: a pass is cut in two, so its float32 sum is
  rounded differently: equal to float32 rounding (relative error at most about
  samples-per-pass x 2^-24).
"""

import time

import numpy as np

from .schedule import MAX_PASS_SPP, PassRunner


def pass_boundaries(start, count):
    """[(first sample, samples)] of the passes of samples ``start .. start + count - 1`` on the canonical boundaries."""
    start, end = int(start), int(start) + int(count)
    if start < 0 or end < start:
        raise ValueError(f"a sample range needs start >= 0 and count >= 0, got ({start}, {count})")
    passes, boundary, size = [], 0, 1
    first = start
    while first < end:
        while boundary <= first:
            boundary += size
            size = min(size * 2, MAX_PASS_SPP)
        last = min(boundary, end)
        passes.append((first, last - first))
        first = last
    return passes


def pixel_range(pixels, n_pixels):
    """(first, stop) of a contiguous slice of the row-major pixels, ValueError otherwise."""
    first, stop, step = pixels.indices(n_pixels)
    if step != 1 or stop <= first:
        raise ValueError(f"pixels must be a non-empty contiguous slice of the {n_pixels} pixels, got {pixels}")
    return first, stop


def tiles(n_pixels, n_tiles):
    """``n_tiles`` contiguous slices covering ``n_pixels`` pixels, as equal as can be (whole rows are not needed)."""
    n_tiles = max(1, min(int(n_tiles), int(n_pixels)))
    bounds = [n_pixels * i // n_tiles for i in range(n_tiles + 1)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


def render_range(renderer, pixels=slice(None), samples=(0, 64), stop=None, progress=None):
    """(sums float64 (n, 3), counts int64 (n,)) of a Renderer's pixels ``pixels`` over samples ``samples = (start, count)``.

    ``stop`` (a callable) is checked before each pass, and Ctrl-C cancels the
    pass under way: the counts then say how many samples the sums hold
    (``renderer.interrupted`` is set). ``progress(samples_done, count)`` is called
    after each pass. Non-finite samples are dropped as in ``render`` and added to
    ``renderer.nonfinite_samples`` (and the limits it reached warned about, as by ``render``); the seconds to ``renderer.timings["render"]``.
    """
    first, end = pixel_range(pixels, renderer.width * renderer.height)
    start, count = (int(x) for x in samples)
    passes = pass_boundaries(start, count)
    kernel = renderer.compile()
    sums = np.zeros((end - first, 3), dtype=np.float64)
    done = 0
    renderer.interrupted = False
    runner = PassRunner(end - first, renderer.threads, renderer.device, first_pixel=first)
    t0 = time.perf_counter()
    try:
        for sample_start, n in passes:
            if stop is not None and stop():
                renderer.interrupted = True
                break
            try:
                runner.accumulate(kernel, renderer.scene, renderer.seed, sample_start, n, renderer.max_depth, sums, renderer.sampler, done, renderer.clamp or 0.0)
            except KeyboardInterrupt:
                renderer.interrupted = True
                break
            done += n
            if progress is not None:
                progress(done, count)
    finally:
        renderer.record_events(runner.finish(sums))
        runner.close()
        renderer.timings["render"] += time.perf_counter() - t0
    return sums, np.full(end - first, done, dtype=np.int64)


def image_of(sums, counts, width, height):
    """The float32 (H, W, 3) image of full-size sums and counts, as ``Renderer.image`` computes it (0 where no samples)."""
    image = sums / np.maximum(counts, 1)[:, None]
    return image.reshape(height, width, 3).astype(np.float32)
