"""The Renderer: a Scene rendered in passes until an spp target or a time budget.

Upload lives in ``warpmedia.device``, the render kernel in
``warpmedia.kernels``, the passes over threads in ``schedule.py`` and
technique names in ``techniques.py``; the progress bar and Ctrl-C handling of
the command line live in ``warpmedia.cli``. The Renderer reports progress to a
callback and stops between passes when its ``stop`` check says so.

Ctrl-C in library use: the Renderer installs no signal handler. Python's own
KeyboardInterrupt, raised while a pass runs, cancels the rest of that pass,
waits for the launches already running, and ends the render cleanly:
``render`` returns the image of the passes completed and ``interrupted`` is
set. A second Ctrl-C while it waits propagates as usual.
"""

import os
import threading
import time
import warnings

import numpy as np
import warp as wp

from ..device.structs import COUNTER_CROSSINGS, COUNTER_CUTOUT_HITS, COUNTER_NONFINITE, COUNTER_OUTLIERS, COUNTERS
from ..device.upload import SIGMA_T_MODES, DeviceScene
from ..kernels.geometry import MAX_CUTOUT_HITS
from ..kernels.medium import MAX_CROSSINGS
from ..kernels.qmc import DEFAULT_SAMPLER, resolve_sampler
from ..kernels.render_kernel import render_inputs, render_kernel
from ..runtime import init_warp
from .aovs import FirstHitOutputs, resolve_aovs
from .schedule import PassRunner, PassSizer
from .techniques import DEFAULT_TECHNIQUE, resolve_technique


class RenderWarning(UserWarning):
    """What a render gave up somewhere, with a count: rays past the limit of medium crossings or of cut-out hits."""


# the event counters a render warns about, and what each means
LIMIT_WARNINGS = {
    COUNTER_CROSSINGS: f"{{}} ray(s) crossed {MAX_CROSSINGS} medium boundaries and were given up there, their light lost (nested or overlapping media?)",
    COUNTER_CUTOUT_HITS: f"{{}} ray(s) passed {MAX_CUTOUT_HITS} cut-out hits and were stopped there as if nothing were hit",
}


def _stop_check(stop):
    if stop is None:
        return lambda: False
    if isinstance(stop, threading.Event):
        return stop.is_set
    if callable(stop):
        return stop
    raise TypeError("stop must be a threading.Event or a callable returning True to stop")


class Renderer:
    """Renders a Scene in passes; exposes the accumulated image, the spp reached and the timings.

    ``technique`` is ``"fitted_product_adaptive"`` by default (beyond the paper: the lowest
    variance per unit time in our benchmarks; ``"fitted_product"`` builds its fit on every
    segment, the adaptive one only where it pays), ``"product"`` (the paper's choice:
    T_T*N in isotropic media, B_T(T_rho*N) in anisotropic ones), any name of
    ``warpmedia.sampling.TECHNIQUES``, or ``"mis:NAME"`` for one-sample MIS
    between ``transmittance`` and NAME.
    ``sigma_t_mode`` is how the distance samplers' scalar extinction comes
    from a medium's RGB one: the channels' ``mean`` (as the paper's code), or
    ``max``, ``min``, ``luminance``. The estimator always uses the RGB
    transmittance, so every mode is unbiased.
    ``sampler`` is where a camera sample's numbers come from: ``"sobol"``
    (Owen-scrambled Sobol' points for the pixel jitter, the light choice and
    point and the distance on camera segments, and the surface hit's light
    sample; ``warpmedia/kernels/qmc.py``), or ``"independent"`` (the pixel's PCG stream alone).
    Either way they depend only on (seed, pixel, sample index).
    ``verbose`` leaves Warp's banner and module-load lines on (None: the
    ``WARPMEDIA_VERBOSE`` environment variable; quiet by default).
    ``clamp``: the largest luminance a camera sample keeps (None: no clamp, the default; a clamp
    biases the image, as Cycles' does). Either way the render counts the samples whose luminance
    exceeds OUTLIER_FACTOR times their pixel's mean so far (``outlier_samples``).

    ``light_choice``: ``"contribution"`` (the default) chooses a light at each point and camera
    segment by an estimate of what it gives there, in scenes of at most 16 lights
    (``warpmedia.device.lights.CONTRIBUTION_MAX_LIGHTS``; above that, and with ``"power"``, the power CDF).

    ``aovs`` names first-hit outputs to render beside the beauty, over the same
    camera samples (``"albedo"``, ``"normal"``, ``"depth"``, ``"alpha"``; a list or a
    comma-separated string): ``aov_images`` holds them (``renderer/aovs.py``).
    """

    def __init__(self, scene, technique=DEFAULT_TECHNIQUE, max_depth=1, seed=0, threads=None, resolution=None, device="cpu", sigma_t_mode="mean", verbose=None, sampler=DEFAULT_SAMPLER, clamp=None, aovs=(), light_choice="contribution"):
        if int(max_depth) < 1:
            raise ValueError(f"max_depth must be >= 1, got {max_depth}")
        self.technique = technique
        self.iso, self.aniso, self.mis = resolve_technique(technique)
        self.sampler = resolve_sampler(sampler)
        self.aov_names = resolve_aovs(aovs)
        self.max_depth = int(max_depth)
        self.seed = int(seed)
        self.threads = int(threads) if threads else (os.cpu_count() or 1)
        if self.threads < 1:
            raise ValueError("threads must be >= 1")
        self.device = device
        if clamp is not None and not float(clamp) > 0.0:
            raise ValueError(f"clamp must be a positive luminance, got {clamp}")
        self.clamp = None if clamp is None else float(clamp)
        if sigma_t_mode not in SIGMA_T_MODES:
            raise ValueError(f"unknown sigma_t mode {sigma_t_mode!r}; valid modes: {', '.join(SIGMA_T_MODES)}")
        init_warp(verbose)
        t0 = time.perf_counter()
        self.host_scene = scene
        self._upload_options = dict(resolution=resolution, device=device, sigma_t_mode=sigma_t_mode, light_choice=light_choice)
        self.scene = DeviceScene(scene, **self._upload_options)
        self.width, self.height = self.scene.width, self.scene.height
        self.timings = {"upload": time.perf_counter() - t0, "compile": 0.0, "render": 0.0, "aovs": 0.0}
        self.accum = np.zeros((self.height * self.width, 3), dtype=np.float64)
        self.spp = 0
        self.interrupted = False
        self.nonfinite_samples = 0
        # COUNTERS event counts since the renderer was made (COUNTER_NONFINITE is nonfinite_samples)
        self.events = np.zeros(COUNTERS, dtype=np.int64)
        self._kernel = None
        # the pass runner (its worker threads and recorded launches) is kept from one render call to the next
        self._runner = None
        self._aovs = FirstHitOutputs(self.aov_names, self.width, self.height, self.threads, device) if self.aov_names else None
        # the backward pass (gradient.py), made on the first gradient; loss_and_gradient's calls so far
        self._backward = None
        self._loss_calls = 0

    @property
    def image(self):
        """The image so far: float32 (H, W, 3), linear radiance (zeros before the first pass)."""
        img = self.accum / max(self.spp, 1)
        return img.reshape(self.height, self.width, 3).astype(np.float32)

    @property
    def outlier_samples(self):
        """Camera samples so far whose luminance exceeded OUTLIER_FACTOR times their pixel's mean before them."""
        return int(self.events[COUNTER_OUTLIERS])

    @property
    def aov_images(self):
        """{name: float32 image} of the AOVs asked for (albedo and normal (H, W, 3), depth and alpha (H, W)); {} without."""
        return {} if self._aovs is None else self._aovs.images(self.spp)

    @property
    def samples_per_second(self):
        return self.spp * self.width * self.height / self.timings["render"] if self.timings["render"] > 0 else 0.0

    def compile(self):
        """Build and load the render kernel (cached by Warp on disk after the first time)."""
        if self._kernel is None:
            t0 = time.perf_counter()
            kernel = render_kernel(self.iso, self.aniso, self.mis)
            # one real launch, of no samples, loads the module exactly as the passes will use it
            scratch = wp.zeros(self.width * self.height, dtype=wp.vec3, device=self.device)
            prior = wp.zeros(self.width * self.height, dtype=float, device=self.device)
            wp.launch(kernel, dim=1, inputs=render_inputs(self.scene.data, self.seed, 0, 1, 1, 0, 0, self.max_depth, self.sampler, scratch, prior), device=self.device)
            self._kernel = kernel
            self.timings["compile"] += time.perf_counter() - t0
        return self._kernel

    def render(self, spp=64, time_budget=None, progress=None, stop=None):
        """Render ``spp`` more samples per pixel, or passes until ``time_budget`` seconds (with spp=None).

        ``progress`` is called after each pass as ``progress(spp_done, spp_target,
        elapsed, samples_per_second, time_budget)``. ``stop`` (a threading.Event or
        a callable) is checked before each pass; when it is set the render ends
        there with ``interrupted`` set. Returns the image.
        """
        if spp is None and time_budget is None:
            raise ValueError("give spp, or time_budget with spp=None")
        if spp is not None and int(spp) < 1:
            raise ValueError(f"spp must be >= 1, got {spp}")
        if progress is not None and not callable(progress):
            raise TypeError("progress must be a callable (the command line's bar is warpmedia.cli.progress.ProgressBar)")
        should_stop = _stop_check(stop)
        kernel = self.compile()
        self.interrupted = False
        first_spp = self.spp
        sizer = PassSizer(None if spp is None else self.spp + int(spp), time_budget)
        if self._runner is None:
            self._runner = PassRunner(self.width * self.height, self.threads, self.device)
        runner = self._runner
        try:
            while True:
                if should_stop():
                    self.interrupted = True
                    break
                count = sizer.next_count(self.spp)
                if count <= 0:
                    break
                # a pass's AOVs first, kept aside: a pass counts only when its beauty and its AOVs are both done
                aov_sums, aov_seconds = None, 0.0
                if self._aovs is not None:
                    t_aovs = time.perf_counter()
                    try:
                        aov_sums = self._aovs.pass_sums(self.scene, self.seed, self.spp, count, self.sampler)
                    except KeyboardInterrupt:
                        self.interrupted = True
                        break
                    aov_seconds = time.perf_counter() - t_aovs
                t_pass = time.perf_counter()
                try:
                    runner.accumulate(kernel, self.scene, self.seed, self.spp, count, self.max_depth, self.accum, self.sampler, self.spp, self.clamp or 0.0)
                except KeyboardInterrupt:
                    self.interrupted = True
                    break
                seconds = time.perf_counter() - t_pass
                self.timings["render"] += seconds
                if aov_sums is not None:
                    self._aovs.add(aov_sums)
                    self.timings["aovs"] += aov_seconds
                    seconds += aov_seconds
                self.spp += count
                if progress is not None:
                    progress(self.spp - first_spp, None if spp is None else int(spp), sizer.elapsed(), self.samples_per_second, time_budget)
                if sizer.done_pass(count, seconds):
                    break
        finally:
            self.record_events(runner.finish(self.accum))
        return self.image

    def record_events(self, counts):
        """Add a render's COUNTERS event counts; warn (RenderWarning, once per render) about each limit it reached."""
        self.events += counts
        self.nonfinite_samples += int(counts[COUNTER_NONFINITE])
        for counter, message in LIMIT_WARNINGS.items():
            if counts[counter] > 0:
                warnings.warn(message.format(int(counts[counter])), RenderWarning, stacklevel=3)

    def close(self):
        """Let the worker threads go now (they also go when the renderer is garbage-collected)."""
        if self._runner is not None:
            self._runner.close()
            self._runner = None
        if self._aovs is not None:
            self._aovs.close()
        if self._backward is not None:
            self._backward.close()
            self._backward = None

    def reload(self):
        """Upload ``host_scene`` again after its values changed; the image accumulated so far is dropped."""
        self.close()
        t0 = time.perf_counter()
        self.scene = DeviceScene(self.host_scene, **self._upload_options)
        self.timings["upload"] += time.perf_counter() - t0
        self.accum[...] = 0.0
        self.spp = 0

    def gradient(self, d_image, params, spp=16, seed=None):
        """dL/dparameter for dL/dI ``d_image`` ((H, W, 3)): a dict from each USD property path in ``params`` to
        an array shaped like its value (3 for a color3f, () for a float, the grid's shape for a density field).

        The backward pass replays ``spp`` samples per pixel drawn from ``seed`` (default ``self.seed + 1``,
        independent of the renderer's own image); see ``renderer/gradient.py``.
        """
        from .gradient import image_gradient

        return image_gradient(self, d_image, params, spp=spp, seed=seed)

    def loss_and_gradient(self, target, params, spp=16, loss="l2", primal_spp=None, seed=None):
        """Render, take ``loss`` ("l2" or "relative_l2") against ``target`` and return (loss, gradients by path).

        The result also has ``.image``; see ``renderer/gradient.py`` for the seeds each call draws from.
        """
        from .gradient import loss_and_gradient

        return loss_and_gradient(self, target, params, spp=spp, loss=loss, primal_spp=primal_spp, seed=seed)

    def parameters(self, params):
        """The current value of each parameter in ``params``, by path (the attribute's units and shape)."""
        from .gradient import parameter_values

        return parameter_values(self, params)

    def parameter_bounds(self, params):
        """Each parameter's valid range (lo, hi), by path (for an optimiser's projection; see ``optim.Adam``)."""
        from .gradient import parameter_bounds

        return parameter_bounds(self, params)

    def parameter_names(self):
        """Every parameter path the scene has (scene/parameters.py)."""
        from .gradient import parameter_names

        return parameter_names(self.host_scene)

    def set_parameters(self, values):
        """Write ``values`` (path -> value, as ``parameters`` gives them) into the scene and upload it again."""
        from .gradient import set_parameters

        set_parameters(self, values)

    def render_range(self, pixels=slice(None), samples=(0, 64), stop=None):
        """(sums float64 (n, 3), counts int64 (n,)) of pixels ``pixels`` (a slice of the row-major image) over samples ``start .. start + count - 1``.

        Independent of ``render`` and of the image accumulated so far; see ``ranges.py``
        for which merges of ranges are bit-identical to a full render.
        """
        from .ranges import render_range

        return render_range(self, pixels, samples, stop=stop)


def render(scene, spp=64, technique=DEFAULT_TECHNIQUE, max_depth=1, seed=0, threads=None, resolution=None, time_budget=None, progress=None, device="cpu", sigma_t_mode="mean", stop=None, verbose=None, sampler=DEFAULT_SAMPLER, light_choice="contribution"):
    """Render ``scene`` and return a float32 (H, W, 3) array of linear radiance. See :class:`Renderer`."""
    renderer = Renderer(scene, technique=technique, max_depth=max_depth, seed=seed, threads=threads, resolution=resolution, device=device, sigma_t_mode=sigma_t_mode, verbose=verbose, sampler=sampler, light_choice=light_choice)
    return renderer.render(spp=spp, time_budget=time_budget, progress=progress, stop=stop)
