"""The closed-form techniques: uniform, transmittance, equi-angular (plain and clamped) and point-normal.

Each technique NAME has ``sample_NAME(ray, light, medium, u) -> DistanceSample``
and ``pdf_NAME(ray, light, medium, t) -> float32``. The ``*_on`` helpers work on
any sub-range ``[s0, s1]`` of a frame, so that the composed techniques reuse them.
A sample's ``weight`` (G / pdf) is formed where the factors cancel: N over
N's density is its mass over D, equi-angular's 1 / r^2 over its density is its
angle span over D (pbrt's form of equi-angular's f / pdf).
"""

import warp as wp

from .frame import F64_INF, SegmentFrame, dist_to_light, geometry_at, in_support, light_cosine_at, make_frame, support_point, to_ray_t
from .types import DistanceSample, LightPoint, MediumParams, RaySegment


@wp.func
def no_sample(ray: RaySegment) -> DistanceSample:
    """The answer of a technique that finds nothing lit: pdf 0."""
    return DistanceSample(t=ray.tmin, pdf=wp.float32(0.0), weight=wp.float32(0.0))


# ---------------------------------------------------------------------------
# Equi-angular [Kulla & Fajardo 2012]: uniform in theta on [s0, s1].
# ---------------------------------------------------------------------------


@wp.func
def angle_span(dist: wp.float64, s0: wp.float64, s1: wp.float64) -> wp.float64:
    """theta(s1) - theta(s0) without cancellation: one atan2 of exact differences."""
    if s1 >= F64_INF:
        return wp.atan2(dist, s0)
    return wp.atan2((s1 - s0) * dist, dist * dist + s0 * s1)


@wp.func
def advance_angle(dist: wp.float64, s0: wp.float64, s1: wp.float64, half_tan: wp.float64) -> wp.float64:
    """The s whose theta is theta(s0) + alpha, given tan(alpha / 2), without forming theta.

    With tau = tan(alpha/2): s - s0 = 2 tau (D^2 + s0^2) / (D (1 - tau^2) - 2 s0 tau).
    The angles of a ray stay below pi/2, where the denominator is positive; a
    denominator at or below zero means the far end, s1.
    """
    den = dist * (wp.float64(1.0) - half_tan * half_tan) - wp.float64(2.0) * s0 * half_tan
    if not (den > wp.float64(0.0)):
        return s1
    return wp.clamp(s0 + wp.float64(2.0) * half_tan * (dist * dist + s0 * s0) / den, s0, s1)


@wp.func
def equiangular_invert(dist: wp.float64, s0: wp.float64, s1: wp.float64, span: wp.float64, v: wp.float64) -> wp.float64:
    """The s with theta(s) = theta(s0) + v * span."""
    return advance_angle(dist, s0, s1, wp.tan(wp.float64(0.5) * v * span))


@wp.func
def equiangular_density(dist: wp.float64, span: wp.float64, s: wp.float64) -> wp.float64:
    return dist / ((dist * dist + s * s) * span)


@wp.func
def equiangular_on(fr: SegmentFrame, ray: RaySegment, s0: wp.float64, s1: wp.float64, u: wp.float32) -> DistanceSample:
    span = angle_span(fr.dist, s0, s1)
    if not (span > wp.float64(0.0)):
        return no_sample(ray)
    s = equiangular_invert(fr.dist, s0, s1, span, wp.float64(u))
    if s >= F64_INF:
        return no_sample(ray)  # the point at infinity, where nothing scatters
    t = to_ray_t(fr, s, ray)
    sc = support_point(fr, s0, s1, t)
    # G / pdf = cos / r^2 over D / (r^2 span): the cosine times span / D
    weight = light_cosine_at(fr, sc) * span / fr.dist
    return DistanceSample(t=t, pdf=wp.float32(equiangular_density(fr.dist, span, sc)), weight=wp.float32(weight))


@wp.func
def equiangular_pdf_on(fr: SegmentFrame, s0: wp.float64, s1: wp.float64, t: wp.float32) -> wp.float32:
    span = angle_span(fr.dist, s0, s1)
    if not (span > wp.float64(0.0)) or not in_support(fr, s0, s1, t) or t >= wp.float32(wp.inf):
        return wp.float32(0.0)
    return wp.float32(equiangular_density(fr.dist, span, support_point(fr, s0, s1, t)))


@wp.func
def sample_equiangular(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
    """Equi-angular sampling [KF12]: uniform in theta over the whole segment."""
    fr = make_frame(ray, light, medium)
    return equiangular_on(fr, ray, fr.s_min, fr.s_max, u)


@wp.func
def pdf_equiangular(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
    fr = make_frame(ray, light, medium)
    return equiangular_pdf_on(fr, fr.s_min, fr.s_max, t)


@wp.func
def sample_equiangular_clamped(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
    """Equi-angular sampling restricted to the lit part of the segment (where N > 0)."""
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return no_sample(ray)
    return equiangular_on(fr, ray, fr.s_lo, fr.s_hi, u)


@wp.func
def pdf_equiangular_clamped(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return wp.float32(0.0)
    return equiangular_pdf_on(fr, fr.s_lo, fr.s_hi, t)


# ---------------------------------------------------------------------------
# Uniform in t. An open segment has no uniform density: there it falls back to
# equi-angular, which is proper on an infinite ray.
# ---------------------------------------------------------------------------


@wp.func
def sample_uniform(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
    """Uniform in t on [tmin, tmax]; equi-angular when tmax is +inf."""
    fr = make_frame(ray, light, medium)
    if fr.s_max >= F64_INF:
        return equiangular_on(fr, ray, fr.s_min, fr.s_max, u)
    length = fr.s_max - fr.s_min
    if not (length > wp.float64(0.0)):
        return no_sample(ray)
    t = to_ray_t(fr, fr.s_min + wp.float64(u) * length, ray)
    weight = geometry_at(fr, support_point(fr, fr.s_min, fr.s_max, t)) * length
    return DistanceSample(t=t, pdf=wp.float32(wp.float64(1.0) / length), weight=wp.float32(weight))


@wp.func
def pdf_uniform(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
    fr = make_frame(ray, light, medium)
    if fr.s_max >= F64_INF:
        return equiangular_pdf_on(fr, fr.s_min, fr.s_max, t)
    length = fr.s_max - fr.s_min
    if not (length > wp.float64(0.0)) or not in_support(fr, fr.s_min, fr.s_max, t):
        return wp.float32(0.0)
    return wp.float32(wp.float64(1.0) / length)


# ---------------------------------------------------------------------------
# Transmittance: exp(-sigma_t (t - tmin)), truncated to the segment.
# ---------------------------------------------------------------------------

# Below this optical depth the truncated exponential equals the uniform density
# to 1e-12 relative, far below float32 resolution.
MIN_OPTICAL_DEPTH = wp.constant(wp.float64(1.0e-12))


@wp.func
def transmittance_mass(fr: SegmentFrame) -> wp.float64:
    """1 - exp(-sigma_t L): the probability mass of the untruncated exponential on the segment."""
    if fr.s_max >= F64_INF:
        return wp.float64(1.0)
    return wp.float64(1.0) - wp.exp(-fr.sigma_t * (fr.s_max - fr.s_min))


@wp.func
def transmittance_is_uniform(fr: SegmentFrame) -> wp.bool:
    if fr.sigma_t <= wp.float64(0.0):
        return True
    return fr.sigma_t * (fr.s_max - fr.s_min) < MIN_OPTICAL_DEPTH


@wp.func
def sample_transmittance(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
    """Free-flight sampling, proportional to exp(-sigma_t (t - tmin)) on the segment.

    With sigma_t = 0 this is the uniform technique (equi-angular on an open segment).
    """
    fr = make_frame(ray, light, medium)
    if transmittance_is_uniform(fr):
        return sample_uniform(ray, light, medium, u)
    mass = transmittance_mass(fr)
    depth = -wp.log(wp.float64(1.0) - wp.float64(u) * mass) / fr.sigma_t
    t = to_ray_t(fr, fr.s_min + depth, ray)
    pdf = fr.sigma_t * wp.exp(-fr.sigma_t * (wp.float64(t) - fr.tmin)) / mass
    weight = geometry_at(fr, support_point(fr, fr.s_min, fr.s_max, t)) / pdf
    return DistanceSample(t=t, pdf=wp.float32(pdf), weight=wp.float32(weight))


@wp.func
def pdf_transmittance(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
    fr = make_frame(ray, light, medium)
    if transmittance_is_uniform(fr):
        return pdf_uniform(ray, light, medium, t)
    if not in_support(fr, fr.s_min, fr.s_max, t):
        return wp.float32(0.0)
    return wp.float32(fr.sigma_t * wp.exp(-fr.sigma_t * (wp.float64(t) - fr.tmin)) / transmittance_mass(fr))


# ---------------------------------------------------------------------------
# Point-normal N: density proportional to N(theta) = a cos + b sin on the lit range.
#
# The mass of N between theta0 and theta0 + alpha is N0 sin(alpha) - F0 (1 - cos(alpha)),
# with N0 = N(theta0) and F0 = a sin(theta0) - b cos(theta0). In tau = tan(alpha/2)
# that is a quadratic, so the inverse is closed form and needs no trigonometry.
# Everything is measured from the start of the range: far from the light
# (D << |s|) every theta is close to -pi/2 and absolute angles lose their digits.
# ---------------------------------------------------------------------------


@wp.func
def sin_theta_diff(dist: wp.float64, s0: wp.float64, s1: wp.float64) -> wp.float64:
    """sin(theta(s1)) - sin(theta(s0)), sin(theta) = s / r, without cancellation."""
    r0 = wp.sqrt(dist * dist + s0 * s0)
    if s1 >= F64_INF:
        if s0 <= wp.float64(0.0):
            return (r0 - s0) / r0
        return dist * dist / (r0 * (r0 + s0))
    r1 = wp.sqrt(dist * dist + s1 * s1)
    if s0 <= wp.float64(0.0) and s1 >= wp.float64(0.0):
        return (s1 * r0 - s0 * r1) / (r0 * r1)
    return dist * dist * (s1 - s0) * (s1 + s0) / ((s1 * r0 + s0 * r1) * r0 * r1)


@wp.func
def cos_theta_diff(dist: wp.float64, s0: wp.float64, s1: wp.float64) -> wp.float64:
    """cos(theta(s1)) - cos(theta(s0)), cos(theta) = D / r, without cancellation."""
    r0 = wp.sqrt(dist * dist + s0 * s0)
    if s1 >= F64_INF:
        return -dist / r0
    r1 = wp.sqrt(dist * dist + s1 * s1)
    return dist * (s0 - s1) * (s0 + s1) / ((r0 + r1) * r0 * r1)


@wp.func
def normal_mass(fr: SegmentFrame, s0: wp.float64, s1: wp.float64) -> wp.float64:
    """The integral of N(theta) d theta over [s0, s1]: a (sin1 - sin0) - b (cos1 - cos0)."""
    return fr.a * sin_theta_diff(fr.dist, s0, s1) - fr.b * cos_theta_diff(fr.dist, s0, s1)


@wp.func
def normal_invert(fr: SegmentFrame, s0: wp.float64, s1: wp.float64, mass: wp.float64) -> wp.float64:
    """The s in [s0, s1] where the mass of N from s0 reaches ``mass``."""
    if not (mass > wp.float64(0.0)):
        # u = 0: the range's start. Where N vanishes there (a range that starts at the light's plane),
        # the quadratic's root below would be 0 / 0
        return s0
    r0 = dist_to_light(fr, s0)
    n0 = (fr.a * fr.dist + fr.b * s0) / r0
    f0 = (fr.a * s0 - fr.b * fr.dist) / r0
    disc = wp.max(n0 * n0 - mass * (mass + wp.float64(2.0) * f0), wp.float64(0.0))
    den = n0 + wp.sqrt(disc)
    if not (den > wp.float64(0.0)):
        return s1
    return advance_angle(fr.dist, s0, s1, mass / den)


@wp.func
def normal_density(fr: SegmentFrame, norm: wp.float64, s: wp.float64) -> wp.float64:
    """N(theta) / norm, in t-measure: (a D + b s) D / (r^3 norm), zero where the light faces away."""
    r = dist_to_light(fr, s)
    return wp.max(fr.a * fr.dist + fr.b * s, wp.float64(0.0)) * fr.dist / (r * r * r * norm)


@wp.func
def point_normal_on(fr: SegmentFrame, ray: RaySegment, s0: wp.float64, s1: wp.float64, u: wp.float32) -> DistanceSample:
    """Point-normal sampling on the lit sub-range [s0, s1] (equi-angular for a point emitter)."""
    if fr.isotropic != 0:
        return equiangular_on(fr, ray, s0, s1, u)
    norm = normal_mass(fr, s0, s1)
    if not (norm > wp.float64(0.0)):
        return no_sample(ray)
    s = normal_invert(fr, s0, s1, wp.float64(u) * norm)
    if s >= F64_INF:
        return no_sample(ray)
    t = to_ray_t(fr, s, ray)
    pdf = normal_density(fr, norm, support_point(fr, s0, s1, t))
    # G / pdf = (N / r^2) / (N D / (r^2 norm)): N's mass over D, wherever the density is positive
    weight = wp.where(pdf > wp.float64(0.0), norm / fr.dist, wp.float64(0.0))
    return DistanceSample(t=t, pdf=wp.float32(pdf), weight=wp.float32(weight))


@wp.func
def point_normal_pdf_on(fr: SegmentFrame, s0: wp.float64, s1: wp.float64, t: wp.float32) -> wp.float32:
    if fr.isotropic != 0:
        return equiangular_pdf_on(fr, s0, s1, t)
    norm = normal_mass(fr, s0, s1)
    if not (norm > wp.float64(0.0)) or not in_support(fr, s0, s1, t) or t >= wp.float32(wp.inf):
        return wp.float32(0.0)
    return wp.float32(normal_density(fr, norm, support_point(fr, s0, s1, t)))


@wp.func
def sample_point_normal(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
    """Point-normal sampling N: proportional to the light cosine times 1/r^2, in closed form."""
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return no_sample(ray)
    return point_normal_on(fr, ray, fr.s_lo, fr.s_hi, u)


@wp.func
def pdf_point_normal(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return wp.float32(0.0)
    return point_normal_pdf_on(fr, fr.s_lo, fr.s_hi, t)
