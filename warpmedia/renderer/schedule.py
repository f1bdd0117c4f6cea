"""Scheduling: one pass of the render kernel over the image, on every core, and the size of the next pass.

A pass splits the image into chunks of pixels that worker threads launch the
kernel on (a Warp CPU launch runs on one thread and releases the GIL). A
sample's random numbers depend only on (seed, pixel, sample index), and each
launch sums a pixel's samples in order, so the image is bit-identical for
every thread count and chunking.

On a CUDA device a pass is instead one launch over all pixels, and its sums are
added to a float64 accumulator on the device (``accumulate_pass``): nothing is
copied to the host until the render ends. ``one_launch`` picks that path on any
device; on the CPU it gives the same bits as the threaded chunks (the same
float32 sums per pixel, the same float64 additions), which is how it is tested
where no GPU is.
"""

import itertools
import threading
import time
from concurrent.futures import ThreadPoolExecutor, wait

import numpy as np
import warp as wp

from ..constants import luminance
from ..device.structs import COUNTERS
from ..kernels.qmc import DEFAULT_SAMPLER
from ..kernels.render_kernel import render_inputs, task_count

# guided chunks: each is this share of the pixels still unassigned per thread, so that the first are
# large (few launches) and the last small (the threads finish a pass together) ...
GUIDED_SHARE = 0.5
# ... down to 1 / SMALLEST_CHUNK_SHARE of a thread's share of the pass
SMALLEST_CHUNK_SHARE = 64
# pixels per task of a CPU launch: a task copies the launch's arguments (some 40 ns), which they share;
# on CUDA a thread per pixel
CPU_PIXELS_PER_TASK = 16


def guided_chunks(first_pixel, n_pixels, threads):
    """[(first pixel, pixel count)] covering the pixels: decreasing chunks, for workers that take the next one free."""
    smallest = max(1, -(-n_pixels // (threads * SMALLEST_CHUNK_SHARE)))
    chunks, first, end = [], first_pixel, first_pixel + n_pixels
    while first < end:
        size = min(end - first, max(smallest, int(GUIDED_SHARE * (end - first) / threads)))
        chunks.append((first, size))
        first += size
    return chunks


# passes grow by doubling toward this many seconds each, the same way for every thread count, up to
# MAX_PASS_SPP: small images (previews, tiles) reach it, and a kernel sums at most that many samples of a
# pixel in float32 (relative rounding below 256 x 2^-24) before the float64 sum takes them
PASS_SECONDS = 0.25
MAX_PASS_SPP = 256


@wp.kernel(enable_backward=False)
def accumulate_pass(values: wp.array(dtype=wp.vec3), first_pixel: int, sums: wp.array(dtype=wp.vec3d)):
    """sums[i] += float64(values[first_pixel + i]): one pass added on the device, as numpy adds it on the host."""
    i = wp.tid()
    v = values[first_pixel + i]
    sums[i] = sums[i] + wp.vec3d(wp.float64(v[0]), wp.float64(v[1]), wp.float64(v[2]))


def is_cuda(device):
    return str(device).startswith("cuda")


def run_launches(pool, threads, count, launch):
    """``launch(i)`` for i in range(count): in turn without a pool, else from ``threads`` workers taking the next i.

    Ctrl-C stops the workers after their current launch (each launch releases the GIL).
    """
    if pool is None:
        for i in range(count):
            launch(i)
        return
    # next() of an itertools.count is atomic under the GIL: each launch goes to exactly one worker
    counter = itertools.count()
    stop = threading.Event()

    def work():
        while not stop.is_set():
            i = next(counter)
            if i >= count:
                return
            launch(i)

    futures = [pool.submit(work) for _ in range(threads)]
    try:
        for f in futures:
            f.result()
    except KeyboardInterrupt:
        stop.set()
        wait(futures)
        raise


class PassRunner:
    """Runs passes of a render kernel over pixels ``first_pixel .. first_pixel + n_pixels - 1``.

    On the CPU the pixels are split into decreasing chunks (``guided_chunks``), and
    each of ``threads`` workers takes the next from a shared counter until none is left: one task per
    worker and pass, and per chunk a recorded launch whose sample range is the
    only thing set anew (a full ``wp.launch`` costs about ten times as much on
    the host). Each chunk counts events into its own copy of the scene's counters
    (a CPU launch adds to them without atomics, so launches that run side by side
    must not share them). With ``one_launch`` (the default on CUDA) a pass is one
    launch over them all. ``accumulate`` adds each pass to a float64 sum: a numpy
    array on the CPU path, an array on the device on the one-launch path, copied
    into the host array only by ``finish``.
    """

    def __init__(self, n_pixels, threads, device="cpu", first_pixel=0, one_launch=None):
        self.n_pixels = int(n_pixels)
        self.first_pixel = int(first_pixel)
        self.device = device
        self.one_launch = is_cuda(device) if one_launch is None else bool(one_launch)
        self.threads = 1 if self.one_launch else int(threads)
        self.chunks = [(self.first_pixel, self.n_pixels)] if self.one_launch else guided_chunks(self.first_pixel, self.n_pixels, self.threads)
        self.pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self.counts = np.zeros(COUNTERS, dtype=np.int64)
        # the kernel writes out[pixel] at the pixel's index in the image, every pixel of the range each pass,
        # and reads each pixel's mean luminance before the pass from prior[pixel]
        self._values = None
        self._prior = None
        self._launches = {}
        self._device_sums = None
        self._device_scene = None

    def _buffer(self):
        if self._values is None:
            self._values = wp.zeros(self.first_pixel + self.n_pixels, dtype=wp.vec3, device=self.device)
            self._prior = wp.zeros(self.first_pixel + self.n_pixels, dtype=float, device=self.device)
        return self._values

    def _set_prior(self, sums, prior_count):
        """Each pixel's mean luminance over the ``prior_count`` samples already in ``sums`` (float64 (n_pixels, 3))."""
        self._buffer()
        if prior_count > 0:
            means = np.zeros(self.first_pixel + self.n_pixels, dtype=np.float32)
            means[self.first_pixel:] = luminance(sums) / prior_count
            self._prior.assign(means)

    def _chunk_launches(self, kernel, scene, seed, max_depth, sampler, clamp):
        """(recorded launches, their counters): one per chunk for this kernel and its fixed arguments (sample range set per pass)."""
        key = (id(kernel), id(scene), int(seed), int(max_depth), sampler, float(clamp))
        # the kernel and scene are held with their launches, so that their ids cannot be reused meanwhile
        held = self._launches.get(key)
        if held is None:
            values = self._buffer()
            per_task = CPU_PIXELS_PER_TASK
            launches, counters = [], []
            for first, size in self.chunks:
                counts = wp.zeros(COUNTERS, dtype=wp.int32, device=self.device)
                inputs = render_inputs(scene.with_counters(counts), seed, first, size, per_task, 0, 0, max_depth, sampler, values, self._prior, 0, clamp)
                launches.append(wp.launch(kernel, dim=task_count(size, per_task), inputs=inputs, device=self.device, record_cmd=True))
                counters.append(counts)
            held = self._launches[key] = (kernel, scene, launches, counters)
        return held[2], held[3]

    def run(self, kernel, scene, seed, sample_start, count, max_depth, sampler=DEFAULT_SAMPLER, prior=None, prior_count=0, clamp=0.0):
        """(per-pixel sums float64 (n_pixels, 3), the COUNTERS event counts) of one pass over a DeviceScene.

        ``prior``: the sums of the ``prior_count`` samples each pixel has already (for the outlier count);
        ``clamp``: the largest luminance a sample keeps (0: none). On KeyboardInterrupt the workers take
        no more chunks, the running ones are waited for, and the interrupt propagates (the pass is lost).
        """
        launches, counters = self._chunk_launches(kernel, scene, seed, max_depth, sampler, clamp)
        values = self._buffer()
        self._set_prior(prior, prior_count if prior is not None else 0)
        for cmd, counts in zip(launches, counters):
            counts.zero_()
            cmd.set_param_by_name("sample_start", int(sample_start))
            cmd.set_param_by_name("sample_count", int(count))
            cmd.set_param_by_name("prior_count", int(prior_count if prior is not None else 0))
        run_launches(self.pool, self.threads, len(launches), lambda i: launches[i].launch())
        wp.synchronize_device(self.device)
        events = sum(c.numpy().astype(np.int64) for c in counters)
        return values.numpy()[self.first_pixel:].astype(np.float64), events

    def accumulate(self, kernel, scene, seed, sample_start, count, max_depth, sums, sampler=DEFAULT_SAMPLER, prior_count=0, clamp=0.0):
        """Add one pass to ``sums`` (float64 (n_pixels, 3) on the host; on the one-launch path, to its device copy).

        ``prior_count``: how many samples of each pixel ``sums`` holds already.
        """
        if not self.one_launch:
            values, events = self.run(kernel, scene, seed, sample_start, count, max_depth, sampler, sums, prior_count, clamp)
            sums += values
            self.counts += events
            return
        values = self._buffer()
        if self._device_sums is None:
            # once per render: the sums so far go to the device, and its counters start at 0
            self._device_sums = wp.array(sums, dtype=wp.vec3d, device=self.device)
            self._device_scene = scene
            scene.data.counters.zero_()
        # this path keeps its sums on the device until the end: its outlier count looks at each pass alone
        prior = self._prior
        wp.launch(
            kernel,
            dim=self.n_pixels,
            inputs=render_inputs(scene.data, seed, self.first_pixel, self.n_pixels, 1, sample_start, count, max_depth, sampler, values, prior, 0, clamp),
            device=self.device,
        )
        wp.launch(accumulate_pass, dim=self.n_pixels, inputs=[values, self.first_pixel, self._device_sums], device=self.device)

    def finish(self, sums):
        """Copy the device's sums into ``sums`` (one-launch path); return the COUNTERS event counts since the start."""
        if self._device_sums is not None:
            wp.synchronize_device(self.device)
            sums[...] = self._device_sums.numpy()
            self.counts += self._device_scene.data.counters.numpy().astype(np.int64)
            self._device_sums = None
            self._device_scene = None
        counts, self.counts = self.counts, np.zeros(COUNTERS, dtype=np.int64)
        return counts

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
