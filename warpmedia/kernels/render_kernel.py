"""The render kernel, one per distance-sampling technique: the technique's distance choice, and the kernel.

``distance_choice(iso, aniso, mis)`` builds the four Warp functions through which a
technique enters the estimator (``integrator.camera_sample``): ``segment_distance``,
a distance on a camera segment, from technique ``iso`` in isotropic media (g = 0)
and ``aniso`` in the others, or with ``mis`` from ``transmittance`` or the
technique with probability 1/2, weighed by the balance heuristic; ``segment_pdf``,
its density at a given distance for a given light point (the multiple importance
sampling near area lights needs it); ``tracks_distance``, whether a medium's
technique is free flight alone; and ``samples_distant_product``, whether it
samples a product with a distant light's transmittance (the registry's
``distant_product``). Only
this choice depends on the technique. On camera segments lit by a distant light,
where no point-based technique applies, the distance comes from free flight, or
with ``distant_product`` techniques from free flight times the light's
transmittance (``distant.py``).

``render_kernel`` builds (and caches) the kernel that sums a run of pixels'
camera samples. Each kernel is its own Warp module, so a render compiles only
the technique it uses; the sampler (Sobol' points or independent numbers) is a
launch parameter. The kernel counts the samples whose luminance exceeds
OUTLIER_FACTOR times their pixel's mean so far (a guard that reports, never
alters), and with ``clamp`` > 0 caps each sample's luminance there, as
Cycles' sample clamp does (off unless asked for).
"""

from collections import namedtuple

import warp as wp

import warpmedia.sampling as ws

from ..device.structs import COUNTER_NONFINITE, COUNTER_OUTLIERS, SceneData
from .distant import DEFENSIVE_SHARE, no_light_point, sample_distant_product
from .camera import camera_numbers, sample_state
from .integrator import camera_sample
from .lights import LightSample
from .medium import MediumSegment
from .qmc import SAMPLER_CODES, continuous_mixture_u, resolve_sampler
from .rgb import all_finite, luminance

_CACHE = {}
# a camera sample is counted as an outlier when its luminance exceeds this many times its pixel's mean
# luminance so far (the passes before and the samples before it in its pass), once the pixel has
# OUTLIER_MIN_SAMPLES samples and a positive mean
OUTLIER_FACTOR = wp.constant(1.0e4)
OUTLIER_MIN_SAMPLES = wp.constant(64)


def render_inputs(data, seed, first_pixel, n_pixels, pixels_per_task, sample_start, sample_count, max_depth, sampler, out, prior_mean, prior_count=0, clamp=0.0):
    """The render kernel's inputs, in its order, for pixels ``first_pixel .. first_pixel + n_pixels - 1``.

    ``sampler``: a name of ``qmc.SAMPLERS``. ``prior_mean``: each pixel's mean luminance over its
    ``prior_count`` samples before this launch (an array like ``out``). ``clamp``: the largest luminance
    a sample keeps (0: no clamp). Launch it over ``task_count(n_pixels, pixels_per_task)`` tasks.
    """
    code = SAMPLER_CODES[resolve_sampler(sampler)]
    return [data, seed, first_pixel, first_pixel + n_pixels, pixels_per_task, sample_start, sample_count, max_depth, code, out,
            prior_mean, int(prior_count), float(clamp)]


def task_count(n_pixels, pixels_per_task):
    return -(-int(n_pixels) // int(pixels_per_task))


# the Warp functions of a technique pair on camera segments, which camera_sample takes in this order
DistanceChoice = namedtuple("DistanceChoice", "segment_distance segment_pdf tracks_distance samples_distant_product")


def distance_choice(iso_technique, aniso_technique, mis=False):
    """The ``DistanceChoice`` of a technique pair: its Warp functions on camera segments."""
    iso_sample, iso_pdf = ws.technique_functions(iso_technique)
    aniso_sample, aniso_pdf = ws.technique_functions(aniso_technique)
    use_mis = bool(mis)
    same = iso_technique == aniso_technique
    iso_distant = ws.TECHNIQUE_INFO[iso_technique].distant_product
    aniso_distant = ws.TECHNIQUE_INFO[aniso_technique].distant_product
    iso_free_flight = iso_technique == "transmittance"
    aniso_free_flight = aniso_technique == "transmittance"

    @wp.func
    def technique_sample(ray: ws.RaySegment, light: ws.LightPoint, medium: ws.MediumParams, u: float) -> ws.DistanceSample:
        if wp.static(same):
            return iso_sample(ray, light, medium, u)
        if medium.g == 0.0:
            return iso_sample(ray, light, medium, u)
        return aniso_sample(ray, light, medium, u)

    @wp.func
    def technique_pdf(ray: ws.RaySegment, light: ws.LightPoint, medium: ws.MediumParams, t: float) -> float:
        if wp.static(same):
            return iso_pdf(ray, light, medium, t)
        if medium.g == 0.0:
            return iso_pdf(ray, light, medium, t)
        return aniso_pdf(ray, light, medium, t)

    @wp.func
    def distant_light_sample(
        scene: wp.ref[SceneData],
        ray: ws.RaySegment,
        medium: ws.MediumParams,
        toward: wp.vec3,
        start_outward: wp.vec3,
        end_outward: wp.vec3,
        u: float,
        sobol: int,
    ) -> ws.DistanceSample:
        """Free flight, times the light's transmittance where this medium's technique asks for it (distant.py).

        The product is compiled only into kernels whose techniques ask for it.
        """
        if wp.static(iso_distant or aniso_distant):
            applies = wp.static(aniso_distant)
            if medium.g == 0.0:
                applies = wp.static(iso_distant)
            if applies:
                if sobol != 0:
                    return sample_distant_product(scene, ray, medium, toward, start_outward, end_outward, continuous_mixture_u(u, float(DEFENSIVE_SHARE)))
                return sample_distant_product(scene, ray, medium, toward, start_outward, end_outward, u)
        return ws.sample_transmittance(ray, no_light_point(ray), medium, u)

    @wp.func
    def camera_segment_pdf(ray: ws.RaySegment, light: ws.LightPoint, medium: ws.MediumParams, t: float) -> float:
        """The density of ``camera_segment_sample`` at t (its mixture's, with MIS)."""
        if wp.static(use_mis):
            return 0.5 * (ws.pdf_transmittance(ray, light, medium, t) + technique_pdf(ray, light, medium, t))
        return technique_pdf(ray, light, medium, t)

    @wp.func
    def camera_segment_sample(ray: ws.RaySegment, light: ws.LightPoint, medium: ws.MediumParams, u: float, sobol: int) -> ws.DistanceSample:
        if wp.static(use_mis):
            # one-sample MIS, balance heuristic, between free-flight and the technique
            if sobol != 0:
                u = continuous_mixture_u(u, 0.5)
            ds = ws.DistanceSample()
            if u < 0.5:
                ds = ws.sample_transmittance(ray, light, medium, wp.min(2.0 * u, ws.ONE_MINUS_EPSILON))
            else:
                ds = technique_sample(ray, light, medium, wp.min(2.0 * u - 1.0, ws.ONE_MINUS_EPSILON))
            if not (ds.pdf > 0.0):
                return ds  # "no sample": the technique finds nothing lit, so the integrand is zero here
            mixture = camera_segment_pdf(ray, light, medium, ds.t)
            # G / mixture from the drawn piece's G / pdf: at most twice it, as the mixture is at least half its pdf
            ds.weight = ds.weight * (ds.pdf / mixture)
            ds.pdf = mixture
            return ds
        return technique_sample(ray, light, medium, u)

    @wp.func
    def segment_pdf(scene: wp.ref[SceneData], ray: ws.RaySegment, params: ws.MediumParams, position: wp.vec3, normal: wp.vec3, t: float) -> float:
        """The density with which ``segment_distance`` draws t on ``ray`` for the light point (position, normal)."""
        return camera_segment_pdf(ray, ws.LightPoint(position=position, normal=normal), params, t)

    @wp.func
    def segment_distance(
        scene: wp.ref[SceneData], ray: ws.RaySegment, params: ws.MediumParams, ls: wp.ref[LightSample], seg: wp.ref[MediumSegment], u: float, sobol: int
    ) -> ws.DistanceSample:
        """A distance on the camera segment ``ray`` for the light sample ``ls``, from this technique."""
        if ls.distant != 0:
            # the light point is at infinity: of the techniques only free-flight sampling applies, alone
            # or times the light's transmittance; G is 1 there (the light's own density is per solid angle)
            ds = distant_light_sample(scene, ray, params, ls.direction, seg.start_outward, seg.end_outward, u, sobol)
            ds.weight = wp.where(ds.pdf > 0.0, 1.0 / ds.pdf, 0.0)
            return ds
        return camera_segment_sample(ray, ws.LightPoint(position=ls.position, normal=ls.normal), params, u, sobol)

    @wp.func
    def samples_distant_product(medium: ws.MediumParams) -> wp.bool:
        """Whether this medium's technique samples a product with the light's transmittance for a distant light."""
        if medium.g == 0.0:
            return wp.static(iso_distant)
        return wp.static(aniso_distant)

    @wp.func
    def tracks_distance(medium: ws.MediumParams) -> wp.bool:
        """Whether this medium's technique is free-flight sampling alone (delta tracking in a grid)."""
        if wp.static(use_mis):
            return False
        if medium.g == 0.0:
            return wp.static(iso_free_flight)
        return wp.static(aniso_free_flight)

    return DistanceChoice(segment_distance, segment_pdf, tracks_distance, samples_distant_product)


def render_kernel(iso_technique, aniso_technique, mis=False):
    """The render kernel for a pair of techniques (compiled on first launch, then cached by Warp)."""
    key = (iso_technique, aniso_technique, bool(mis))
    if key in _CACHE:
        return _CACHE[key]
    segment_distance, segment_pdf, tracks_distance, samples_distant_product = distance_choice(iso_technique, aniso_technique, mis)

    @wp.kernel(enable_backward=False, module="unique")
    def render(
        scene: SceneData,
        seed: int,
        first_pixel: int,
        pixel_end: int,
        pixels_per_task: int,
        sample_start: int,
        sample_count: int,
        max_depth: int,
        sobol: int,
        out: wp.array(dtype=wp.vec3),
        prior_mean: wp.array(dtype=float),
        prior_count: int,
        clamp: float,
    ):
        # each task renders pixels_per_task pixels of first_pixel .. pixel_end - 1: on the CPU a task copies
        # the launch's arguments (SceneData among them), some 40 ns, which a run of pixels shares
        tid = wp.tid()
        begin = first_pixel + tid * pixels_per_task
        for pixel in range(begin, wp.min(begin + pixels_per_task, pixel_end)):
            px = float(pixel % scene.width)
            py = float(pixel // scene.width)
            total = wp.vec3(0.0, 0.0, 0.0)
            for s in range(sample_count):
                rng, qs = sample_state(seed, pixel, sample_start + s, sobol)
                cs = camera_numbers(scene, px, py, qs, sobol, rng)
                value = camera_sample(scene, cs, max_depth, qs, sobol, rng, segment_distance, segment_pdf, tracks_distance, samples_distant_product)
                # a non-finite sample would poison the pixel for good: it is dropped, and counted
                if all_finite(value):
                    lum = luminance(value)
                    seen = prior_count + s
                    if seen >= OUTLIER_MIN_SAMPLES:
                        mean = (prior_mean[pixel] * float(prior_count) + luminance(total)) / float(seen)
                        if mean > 0.0 and lum > OUTLIER_FACTOR * mean:
                            wp.atomic_add(scene.counters, COUNTER_OUTLIERS, 1)
                    if clamp > 0.0 and lum > clamp:
                        value = value * (clamp / lum)
                    total = total + value
                else:
                    wp.atomic_add(scene.counters, COUNTER_NONFINITE, 1)
            out[pixel] = total

    _CACHE[key] = render
    return render
