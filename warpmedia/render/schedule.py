"""Scheduling: one pass of the render kernel over the image, on every core, and the size of the next pass.

A pass splits the image into chunks of pixels that worker threads launch the
kernel on (a Warp CPU launch runs on one thread and releases the GIL). A
sample's random numbers depend only on (seed, pixel, sample index), and each
launch sums a pixel's samples in order, so the image is bit-identical for
every thread count and chunking.
"""

import time
from concurrent.futures import ThreadPoolExecutor, wait

import numpy as np
import warp as wp

# chunks per thread and pass: enough for threads that finish early to take more
CHUNKS_PER_THREAD = 8
# passes grow by doubling toward this many seconds each, the same way for every thread count
PASS_SECONDS = 0.25
MAX_PASS_SPP = 64


class PassRunner:
    """Runs passes of a render kernel over ``n_pixels`` pixels on ``threads`` threads."""

    def __init__(self, n_pixels, threads, device="cpu"):
        self.n_pixels = int(n_pixels)
        self.threads = int(threads)
        self.device = device
        self.chunk = max(1, -(-self.n_pixels // (self.threads * CHUNKS_PER_THREAD)))
        self.pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None

    def run(self, kernel, data, seed, sample_start, count, max_depth):
        """(per-pixel sums float64 (n_pixels, 3), count of non-finite samples dropped) of one pass.

        On KeyboardInterrupt the chunks not yet started are cancelled, the running
        ones are waited for, and the interrupt propagates (the pass is lost).
        """
        out = wp.zeros(self.n_pixels, dtype=wp.vec3, device=self.device)
        nonfinite = wp.zeros(1, dtype=wp.int32, device=self.device)

        def launch(first):
            wp.launch(
                kernel,
                dim=min(self.chunk, self.n_pixels - first),
                inputs=[data, seed, first, sample_start, count, max_depth, out, nonfinite],
                device=self.device,
            )

        starts = range(0, self.n_pixels, self.chunk)
        if self.pool is None:
            for first in starts:
                launch(first)
        else:
            futures = [self.pool.submit(launch, first) for first in starts]
            try:
                for f in futures:
                    f.result()
            except KeyboardInterrupt:
                for f in futures:
                    f.cancel()
                wait(futures)
                raise
        wp.synchronize_device(self.device)
        return out.numpy().astype(np.float64), int(nonfinite.numpy()[0])

    def close(self):
        if self.pool is not None:
            self.pool.shutdown(wait=True)


class PassSizer:
    """The spp of each pass: doubling while passes are short, and no longer than a time budget's rest."""

    def __init__(self, target_spp=None, time_budget=None):
        self.target_spp = target_spp
        self.time_budget = time_budget
        self.pass_spp = 1
        self.seconds_per_spp = None
        self.start = time.perf_counter()

    def elapsed(self):
        return time.perf_counter() - self.start

    def next_count(self, spp_done):
        """Samples per pixel of the next pass, or 0 when the render is done."""
        count = self.pass_spp if self.target_spp is None else min(self.pass_spp, self.target_spp - spp_done)
        if self.time_budget is not None and self.seconds_per_spp:
            # end close to the budget: the last pass is no longer than what is left of it
            left = self.time_budget - self.elapsed()
            count = max(1, min(count, int(left / self.seconds_per_spp) + 1))
        return max(count, 0)

    def done_pass(self, count, seconds):
        """Record a pass of ``count`` spp that took ``seconds``; True when the time budget is spent."""
        self.seconds_per_spp = seconds / count
        if self.time_budget is not None and self.elapsed() >= self.time_budget:
            return True
        if seconds < PASS_SECONDS:
            self.pass_spp = min(self.pass_spp * 2, MAX_PASS_SPP)
        return False
