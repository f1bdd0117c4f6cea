"""The angular frame of a ray segment seen from a light point (Kulla & Fajardo 2012).

Every distance sampler first turns its float32 inputs into a :class:`SegmentFrame`,
in float64. The samplers then work with ``s = t - delta``, the signed distance
along the ray from the point closest to the light, and with ``theta = atan(s / D)``.

Why float64: the normalising constants of these densities are differences of
nearly equal numbers whenever a lit range is short, or ends where the light's
plane cuts the ray. In float32 that cancellation would make the returned pdf
differ from the true density by up to 1e-3 on short segments, a bias a careful
test detects. On the CPU float64 arithmetic costs about the same as float32.

Notation::

    delta = w . (p - o)         ray parameter of the point closest to the light
    D     = |o + delta w - p|   distance from the ray to the light point
    h     = (c - p) / D
    a     = n . h,  b = n . w   so that the light cosine is N(theta) = a cos + b sin
    N(s)  = (a D + b s) / r     with r = sqrt(D^2 + s^2) = |x - p|
"""

import warp as wp

from .phase import frame_from
from .types import LightPoint, MediumParams, RaySegment

F64_INF = wp.constant(wp.float64(float("inf")))
F64_HALF_PI = wp.constant(wp.float64(1.5707963267948966))

# A light point closer to the ray line than this fraction of its distance is
# moved off the line: the theta parameterisation needs D > 0.
DIST_FLOOR_REL = wp.constant(wp.float64(1.0e-9))


@wp.struct
class SegmentFrame:
    """A ray segment in the angular parameterisation of one light point (float64)."""

    tmin: wp.float64
    delta: wp.float64
    dist: wp.float64
    a: wp.float64
    b: wp.float64
    isotropic: wp.int32
    # the whole segment, as s = t - delta (s_max may be +inf)
    s_min: wp.float64
    s_max: wp.float64
    # its lit part: where a D + b s > 0, or the whole segment for a point emitter
    s_lo: wp.float64
    s_hi: wp.float64
    lit: wp.int32
    sigma_t: wp.float64
    g: wp.float64


@wp.func
def to_vec3d(v: wp.vec3) -> wp.vec3d:
    return wp.vec3d(wp.float64(v[0]), wp.float64(v[1]), wp.float64(v[2]))


@wp.func
def make_frame(ray: RaySegment, light: LightPoint, medium: MediumParams) -> SegmentFrame:
    """Build the angular frame and the lit range of ``ray`` for ``light``."""
    zero = wp.float64(0.0)
    o = to_vec3d(ray.origin)
    w = to_vec3d(ray.direction)
    n = to_vec3d(light.normal)
    to_light = to_vec3d(light.position) - o

    fr = SegmentFrame()
    fr.tmin = wp.float64(ray.tmin)
    fr.sigma_t = wp.float64(medium.sigma_t)
    fr.g = wp.float64(medium.g)
    fr.delta = wp.dot(w, to_light)
    off_axis = w * fr.delta - to_light  # c - p
    dist = wp.length(off_axis)
    floor = DIST_FLOOR_REL * wp.length(to_light) + wp.float64(1.0e-30)
    # a D = n . (c - p) needs no D: the light's plane below comes without waiting for the square root
    a_dist = wp.dot(n, off_axis)
    if dist > floor:
        fr.a = a_dist / dist
    else:
        dist = floor
        off_line, unused = frame_from(w)
        fr.a = wp.dot(n, off_line)
        a_dist = fr.a * dist
    fr.dist = dist
    fr.b = wp.dot(n, w)
    fr.isotropic = 0
    if wp.dot(n, n) == zero:
        fr.isotropic = 1

    fr.s_min = fr.tmin - fr.delta
    fr.s_max = F64_INF
    if ray.tmax < wp.float32(wp.inf):
        fr.s_max = wp.float64(ray.tmax) - fr.delta

    s_lo = fr.s_min
    s_hi = fr.s_max
    if fr.isotropic == 0:
        # N(s) has the sign of a D + b s: the light's plane cuts the ray at s = -a D / b
        if fr.b > zero:
            s_lo = wp.max(s_lo, -a_dist / fr.b)
        elif fr.b < zero:
            s_hi = wp.min(s_hi, -a_dist / fr.b)
        elif fr.a <= zero:
            s_hi = s_lo
    fr.s_lo = s_lo
    fr.s_hi = s_hi
    fr.lit = 0
    if s_hi > s_lo:
        fr.lit = 1
    return fr


@wp.func
def dist_to_light(fr: SegmentFrame, s: wp.float64) -> wp.float64:
    """r = |x(s) - p|."""
    return wp.sqrt(fr.dist * fr.dist + s * s)


@wp.func
def path_tau(fr: SegmentFrame, s: wp.float64) -> wp.float64:
    """D (tan theta + sec theta) = s + r, the varying part of the optical path in units of 1/sigma_t.

    T(s) = exp(-sigma_t (t - tmin)) exp(-sigma_t r) = C exp(-sigma_t (s + r)). For
    s < 0 the sum s + r cancels, so it is computed as D^2 / (r - s).
    """
    if s >= F64_INF:
        return F64_INF
    r = dist_to_light(fr, s)
    if s >= wp.float64(0.0):
        return s + r
    return fr.dist * fr.dist / (r - s)


@wp.func
def transmittance_rel(fr: SegmentFrame, s: wp.float64, s_ref: wp.float64) -> wp.float64:
    """T(s) / T(s_ref) for the camera segment and the light segment together."""
    if fr.sigma_t == wp.float64(0.0):
        return wp.float64(1.0)
    return wp.exp(-fr.sigma_t * (path_tau(fr, s) - path_tau(fr, s_ref)))


@wp.func
def light_cosine_at(fr: SegmentFrame, s: wp.float64) -> wp.float64:
    """The light's cosine toward x(s), (a D + b s) / r clamped at 0, or 1 for an isotropic point emitter."""
    if fr.isotropic != 0:
        return wp.float64(1.0)
    return wp.max(fr.a * fr.dist + fr.b * s, wp.float64(0.0)) / dist_to_light(fr, s)


@wp.func
def geometry_at(fr: SegmentFrame, s: wp.float64) -> wp.float64:
    """G(s) = the light's cosine over r^2, in float64."""
    r = dist_to_light(fr, s)
    return light_cosine_at(fr, s) / (r * r)


@wp.func
def hg_beta(g: wp.float64) -> wp.float64:
    """beta = 2 g / (1 + g^2): HG in theta is proportional to (1 + beta sin theta)^(-3/2)."""
    return wp.float64(2.0) * g / (wp.float64(1.0) + g * g)


@wp.func
def phase_rel(fr: SegmentFrame, s: wp.float64) -> wp.float64:
    """rho(theta(s)) / rho(0): Henyey-Greenstein for light arriving from p and leaving toward -w."""
    if fr.g == wp.float64(0.0):
        return wp.float64(1.0)
    sin_theta = wp.float64(1.0)
    if s < F64_INF:
        sin_theta = s / dist_to_light(fr, s)
    q = wp.float64(1.0) + hg_beta(fr.g) * sin_theta
    return wp.float64(1.0) / (q * wp.sqrt(q))


@wp.func
def to_ray_t(fr: SegmentFrame, s: wp.float64, ray: RaySegment) -> wp.float32:
    """The float32 ray parameter of s, kept inside [tmin, tmax]."""
    t = wp.float32(fr.delta + s)
    return wp.min(wp.max(t, ray.tmin), ray.tmax)


@wp.func
def in_support(fr: SegmentFrame, s0: wp.float64, s1: wp.float64, t: wp.float32) -> wp.bool:
    """Whether t can come out of a sampler over [s0, s1]: its ends rounded to float32 as t is."""
    if t < wp.float32(fr.delta + s0):
        return False
    if s1 < F64_INF:
        return t <= wp.float32(fr.delta + s1)
    return True


@wp.func
def support_point(fr: SegmentFrame, s0: wp.float64, s1: wp.float64, t: wp.float32) -> wp.float64:
    """The s of a float32 t, kept inside [s0, s1] where rounding pushed it out.

    Samplers and pdf functions both evaluate densities here, so that a sample
    rounded onto the edge of its range gets the same pdf from either.
    """
    return wp.clamp(wp.float64(t) - fr.delta, s0, s1)
