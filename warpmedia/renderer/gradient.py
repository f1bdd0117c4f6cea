"""Gradients of the image: dL/dparameter for a given dL/dI, by path replay (``kernels/gradient.py``).

``Renderer.gradient(d_image, params, spp)`` runs the backward pass and returns a
dict from each parameter's USD property path to dL/d(its value), shaped like the
value (scene/parameters.py). ``loss_and_gradient`` renders, takes a loss (``LOSSES``)
and runs the backward pass in one call; ``set_parameters`` writes new values into
the scene and uploads it again.

The backward pass splits the pixels into blocks whose number depends on the
image and the trainable voxels only, each launch adding into the block's own
accumulators (a CPU atomic add is a plain add, so launches that run at once
from several threads must not share them); the blocks' sums are added in block
order in float64. The gradient is therefore bit-identical for every thread count.

dL/dI is made from an image that the gradient pass must not reuse: the same
random numbers in both would correlate the two and bias their product. So the
backward pass draws from another seed than the image (``seed + 1`` by default).
"""

import time
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

from ..device.gradients import GradientLayout, gradient_data, gradient_sums, zero_gradient_data
from ..device.structs import COUNTERS
from ..kernels.gradient import gradient_inputs, gradient_kernel
from ..kernels.qmc import SAMPLER_CODES
from ..kernels.render_kernel import task_count
from ..scene.grid import GridMedium
from ..scene.parameters import DensityField, ParameterError, resolve_parameters, scene_parameters
from .renderer import RenderWarning
from .schedule import run_launches

# the backward pass's pixel blocks: about this many pixels each, at most MAX_BLOCKS, and their
# accumulators at most BLOCK_MEMORY bytes of trainable voxels in all
BLOCK_PIXELS = 256
MAX_BLOCKS = 64
BLOCK_MEMORY = 256 * 2**20
PIXELS_PER_TASK = 16


def l2_loss(image, target):
    """(mean squared error, its gradient dL/dI)."""
    diff = np.asarray(image, dtype=np.float64) - target
    return float(np.mean(diff**2)), 2.0 * diff / diff.size


def relative_l2_loss(image, target):
    """(sum (I - T)^2 / sum T^2, its gradient): the squared error relative to the target's energy."""
    diff = np.asarray(image, dtype=np.float64) - target
    energy = float(np.sum(np.asarray(target, dtype=np.float64) ** 2))
    if not energy > 0:
        raise ValueError("relative_l2 needs a target that is not all zero")
    return float(np.sum(diff**2)) / energy, 2.0 * diff / energy


LOSSES = {"l2": l2_loss, "relative_l2": relative_l2_loss}


def check_d_image(d_image, width, height):
    """dL/dI as float32 (H*W, 3); ValueError (one line) for a wrong shape or a non-finite value, before any work."""
    a = np.asarray(d_image)
    if a.shape != (height, width, 3):
        raise ValueError(f"dL/dI must have the image's shape ({height}, {width}, 3), got {a.shape}")
    a = a.astype(np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        y, x, c = np.argwhere(bad)[0]
        raise ValueError(f"dL/dI has {int(bad.sum())} non-finite value(s), the first at pixel (row {y}, column {x}), channel {c}: refused")
    return a.reshape(-1, 3).astype(np.float32)


def gradient_blocks(n_pixels, voxels):
    """The backward pass's blocks [(first pixel, count)]: a function of the image size and voxel count only."""
    by_memory = max(1, BLOCK_MEMORY // max(4 * int(voxels), 1))
    count = max(1, min(MAX_BLOCKS, -(-n_pixels // BLOCK_PIXELS), by_memory))
    bounds = [n_pixels * i // count for i in range(count + 1)]
    return [(a, b - a) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def host_gradients(sums, layout):
    """The blocks' float64 sums as the host gradients of scene/parameters.py (density per medium, grid-shaped)."""
    density = {}
    for i, offset in layout.voxel_offset.items():
        shape = tuple(int(n) for n in layout.shapes[layout.grid_media.index(i)])
        density[i] = sums["d_density"][offset : offset + int(np.prod(shape))].reshape(shape)
    emitted = {}
    for i, offset in layout.emitted_offset.items():
        shape = tuple(int(n) for n in layout.shapes[layout.grid_media.index(i)])
        emitted[i] = sums["d_emitted"][offset : offset + int(np.prod(shape))].reshape(shape + (3,))
    return {"sigma_t": sums["d_sigma_t"], "sigma_s": sums["d_sigma_s"], "g": sums["d_g"], "radiance": sums["d_radiance"], "density": density, "emitted": emitted}


class BackwardPass:
    """The backward kernel of a Renderer's technique, its blocks and their accumulators, and a pool of threads."""

    def __init__(self, renderer):
        self.renderer = renderer
        self.kernel = None
        scene = renderer.host_scene
        self.layout = GradientLayout(scene.media or [], renderer.scene.light_count)
        n_pixels = renderer.width * renderer.height
        self.blocks = gradient_blocks(n_pixels, self.layout.voxel_count + 3 * self.layout.emitted_count)
        device = renderer.device
        self.grads = [gradient_data(self.layout, device) for _ in self.blocks]
        self.counters = [wp.zeros(COUNTERS, dtype=wp.int32, device=device) for _ in self.blocks]
        self.d_image = wp.zeros(n_pixels, dtype=wp.vec3, device=device)
        self.pool = ThreadPoolExecutor(renderer.threads) if renderer.threads > 1 else None

    def compile(self):
        if self.kernel is None:
            r = self.renderer
            t0 = time.perf_counter()
            kernel = gradient_kernel(r.iso, r.aniso, r.mis)
            inputs = gradient_inputs(r.scene.data, self.grads[0], 0, 0, 1, 1, 0, 0, r.max_depth, SAMPLER_CODES[r.sampler], self.d_image, 1.0)
            wp.launch(kernel, dim=1, inputs=inputs, device=r.device)
            self.kernel = kernel
            r.timings["compile"] += time.perf_counter() - t0
        return self.kernel

    def run(self, d_image, spp, seed, sample_start=0):
        """The host gradients (``host_gradients``) of dL/dI ``d_image`` (float32 (H*W, 3)) over ``spp`` samples."""
        r = self.renderer
        kernel = self.compile()
        self.d_image.assign(d_image)
        sobol = SAMPLER_CODES[r.sampler]
        launches = []
        for (first, size), grads, counts in zip(self.blocks, self.grads, self.counters):
            zero_gradient_data(grads)
            counts.zero_()
            inputs = gradient_inputs(r.scene.with_counters(counts), grads, int(seed), first, size, PIXELS_PER_TASK, int(sample_start), int(spp), r.max_depth, sobol, self.d_image, 1.0 / int(spp))
            launches.append((task_count(size, PIXELS_PER_TASK), inputs))

        def launch(i):
            dim, inputs = launches[i]
            wp.launch(kernel, dim=dim, inputs=inputs, device=r.device)

        t0 = time.perf_counter()
        run_launches(self.pool, r.threads, len(launches), launch)
        wp.synchronize_device(r.device)
        r.timings["gradient"] = r.timings.get("gradient", 0.0) + time.perf_counter() - t0
        events = sum(c.numpy().astype(np.int64) for c in self.counters)
        r.record_events(events)
        return host_gradients(gradient_sums(self.grads), self.layout)

    def close(self):
        if self.pool is not None:
            self.pool.shutdown(wait=True)
            self.pool = None


def image_gradient(renderer, d_image, params, spp=16, seed=None, sample_start=0):
    """dL/dparameter for dL/dI ``d_image`` ((H, W, 3)): a dict from each path of ``params`` to an array shaped like its value.

    Everything is checked before any work: unknown or untrainable parameters
    (``ParameterError``), dL/dI's shape and finiteness (``ValueError``).
    """
    bindings = resolve_parameters(renderer.host_scene, params)
    check_differentiable(renderer.host_scene)
    if int(spp) < 1:
        raise ValueError(f"spp must be >= 1, got {spp}")
    weights = check_d_image(d_image, renderer.width, renderer.height)
    warn_empty_voxels(renderer, bindings)
    seed = renderer.seed + 1 if seed is None else int(seed)
    if renderer._backward is None:
        renderer._backward = BackwardPass(renderer)
    grads = renderer._backward.run(weights, spp, seed, sample_start)
    return {b.path: b.gradient(grads) for b in bindings}


def check_differentiable(scene):
    """Refuse, naming it, a grid inside the global medium: the forward render adds the two there, the backward pass does not."""
    if scene.global_medium is None:
        return
    for m in scene.media or []:
        if isinstance(m, GridMedium):
            raise ParameterError(
                f"{m.name}: a grid inside the global medium {scene.media[scene.global_medium].name} is not differentiable yet "
                "(the backward pass does not add the global medium to the grid in its box)"
            )


def warn_empty_voxels(renderer, bindings):
    """Past the first vertex, paths never land where the density is 0: say so, once per renderer, with a count."""
    if renderer.max_depth <= 1 or getattr(renderer, "_warned_empty_voxels", False):
        return
    empty = sum(int(np.count_nonzero(b.grid(renderer.host_scene).values == 0)) for b in bindings if isinstance(b, DensityField))
    if empty:
        renderer._warned_empty_voxels = True
        warnings.warn(
            f"{empty} trainable voxel(s) of density 0: at max_depth > 1 they get their gradient from single scattering and transmittance only, "
            "not from multiple scattering (docs/gradients.md)",
            RenderWarning,
            stacklevel=3,
        )


def fresh_image(renderer, spp, seed):
    """An image of ``spp`` samples drawn from ``seed``, apart from the renderer's accumulated one."""
    from .ranges import render_range

    saved = renderer.seed
    renderer.seed = int(seed)
    try:
        sums, counts = render_range(renderer, samples=(0, int(spp)))
    finally:
        renderer.seed = saved
    image = sums / np.maximum(counts, 1)[:, None]
    return image.reshape(renderer.height, renderer.width, 3).astype(np.float32)


class LossGradient:
    """What ``loss_and_gradient`` gives: the loss, the gradients by path, the image the loss was taken of."""

    def __init__(self, loss, gradients, image):
        self.loss = loss
        self.gradients = gradients
        self.image = image

    def __iter__(self):
        return iter((self.loss, self.gradients))


def loss_and_gradient(renderer, target, params, spp=16, loss="l2", primal_spp=None, seed=None):
    """Render (``primal_spp``, default ``spp``), take ``loss`` against ``target``, and return its gradients.

    The image and the backward pass draw from seeds of their own, new at every call
    (``seed`` and ``seed + 1``; by default ``renderer.seed + 2 k`` at the k-th call),
    so that dL/dI is independent of the backward pass's estimate and successive
    calls average out.
    """
    if loss not in LOSSES:
        raise ValueError(f"unknown loss {loss!r}; valid losses: {', '.join(LOSSES)}")
    target = np.asarray(target, dtype=np.float64)
    if target.shape != (renderer.height, renderer.width, 3) or not np.all(np.isfinite(target)):
        raise ValueError(f"the target must be a finite ({renderer.height}, {renderer.width}, 3) image, got shape {target.shape}")
    resolve_parameters(renderer.host_scene, params)
    if seed is None:
        seed = renderer.seed + 2 * renderer._loss_calls
    renderer._loss_calls += 1
    image = fresh_image(renderer, primal_spp or spp, seed)
    value, d_image = LOSSES[loss](image, target)
    grads = image_gradient(renderer, d_image, params, spp=spp, seed=int(seed) + 1)
    return LossGradient(value, grads, image)


def parameter_values(renderer, params):
    """The current value of each parameter (the attribute's value, shaped like it), by path."""
    return {b.path: b.value(renderer.host_scene) for b in resolve_parameters(renderer.host_scene, params)}


def parameter_bounds(renderer, params):
    """Each parameter's valid range (lo, hi), by path: for an optimiser's projection."""
    return {b.path: b.bounds() for b in resolve_parameters(renderer.host_scene, params)}


def set_parameters(renderer, values):
    """Write ``values`` (path -> value) into the renderer's scene, then upload the scene again.

    The image accumulated so far belongs to the old values: it is dropped.
    """
    bindings = resolve_parameters(renderer.host_scene, list(values))
    for b in bindings:
        b.assign(renderer.host_scene, values[b.path])
    renderer.reload()


def parameter_names(scene):
    """Every parameter path of a scene."""
    return sorted(scene_parameters(scene))


__all__ = ["LOSSES", "LossGradient", "ParameterError", "image_gradient", "l2_loss", "loss_and_gradient", "relative_l2_loss", "set_parameters"]
