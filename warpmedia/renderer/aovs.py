"""AOVs (arbitrary output variables) of a render: the first-hit kernel's sums, and the images made from them.

``FirstHitOutputs`` launches ``kernels.aovs.aov_kernel`` over the same samples
as each beauty pass, on as many threads (one launch per thread's share of the
pixels; one launch on CUDA), and keeps float64 sums; the Renderer adds a
pass's sums only once its beauty is done too. The images are means over
the pixel's samples, as Cycles and Karma filter them with a box: albedo, normal
and alpha over all samples, depth over the samples that hit a surface
(``NO_HIT_DEPTH``, Cycles' value, where none did).
"""

from concurrent.futures import ThreadPoolExecutor, wait

import numpy as np
import warp as wp

from ..device.structs import COUNTERS
from ..kernels.aovs import AOV_NAMES, aov_kernel
from ..kernels.qmc import SAMPLER_CODES
from .schedule import CPU_PIXELS_PER_TASK, is_cuda

# the depth of a pixel in which no sample hit a surface (Cycles writes 1e10 there)
NO_HIT_DEPTH = 1.0e10
# a launch sums at most this many samples of a pixel in float32 before the float64 sum takes them
MAX_LAUNCH_SAMPLES = 256


def resolve_aovs(names):
    """The AOV names, checked and without repeats, in AOV_NAMES order; ValueError naming the valid ones otherwise."""
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    names = list(names or ())
    unknown = [n for n in names if n not in AOV_NAMES]
    if unknown:
        raise ValueError(f"unknown AOV {unknown[0]!r}; valid AOVs: {', '.join(AOV_NAMES)}")
    return tuple(n for n in AOV_NAMES if n in names)


class FirstHitOutputs:
    """Float64 sums of the AOV kernel's outputs over the samples rendered so far, and the AOV images."""

    def __init__(self, names, width, height, threads, device="cpu"):
        self.names = resolve_aovs(names)
        self.width, self.height = int(width), int(height)
        n = self.width * self.height
        self.sums = np.zeros((3, n, 3), dtype=np.float64)  # albedo, normal, (depth, hits, alpha)
        self.device = device
        self.chunks = [(0, n)] if is_cuda(device) else [(k * n // threads, (k + 1) * n // threads - k * n // threads) for k in range(threads)]
        self.chunks = [c for c in self.chunks if c[1] > 0]
        self.pool = ThreadPoolExecutor(len(self.chunks)) if len(self.chunks) > 1 else None
        self._buffers = [wp.zeros(n, dtype=wp.vec3, device=device) for _ in range(3)]
        self._counters = [wp.zeros(COUNTERS, dtype=wp.int32, device=device) for _ in self.chunks]

    def pass_sums(self, scene, seed, sample_start, count, sampler):
        """float64 (3, n, 3) sums over samples ``sample_start .. + count - 1`` of every pixel, not yet added (see ``add``).

        On KeyboardInterrupt the launches under way are waited for, and the interrupt propagates. The AOV
        kernel's event counts are the beauty's over again: they are not kept.
        """
        code = SAMPLER_CODES[sampler]
        per_task = 1 if is_cuda(self.device) else CPU_PIXELS_PER_TASK
        sums = np.zeros_like(self.sums)
        for start in range(int(sample_start), int(sample_start) + int(count), MAX_LAUNCH_SAMPLES):
            samples = min(MAX_LAUNCH_SAMPLES, int(sample_start) + int(count) - start)

            def launch(k):
                first, size = self.chunks[k]
                data = scene.with_counters(self._counters[k])
                wp.launch(aov_kernel, dim=-(-size // per_task), inputs=[data, int(seed), first, first + size, per_task, start, samples, code, *self._buffers], device=self.device)

            if self.pool is None:
                launch(0)
            else:
                futures = [self.pool.submit(launch, k) for k in range(len(self.chunks))]
                try:
                    for f in futures:
                        f.result()
                except KeyboardInterrupt:
                    wait(futures)
                    raise
            wp.synchronize_device(self.device)
            for k, buffer in enumerate(self._buffers):
                sums[k] += buffer.numpy()
        return sums

    def add(self, sums):
        self.sums += sums

    def images(self, spp):
        """{name: image} of the AOVs asked for: albedo and normal (H, W, 3), depth and alpha (H, W), float32."""
        shape = (self.height, self.width)
        albedo, normal, dha = self.sums / max(int(spp), 1)
        hits = self.sums[2, :, 1]
        depth = np.where(hits > 0, self.sums[2, :, 0] / np.maximum(hits, 1.0), NO_HIT_DEPTH)
        every = {"albedo": albedo.reshape(*shape, 3), "normal": normal.reshape(*shape, 3), "depth": depth.reshape(shape), "alpha": dha[:, 2].reshape(shape)}
        return {name: every[name].astype(np.float32) for name in self.names}

    def close(self):
        if self.pool is not None:
            self.pool.shutdown(wait=True)
            self.pool = None
