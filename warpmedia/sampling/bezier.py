"""Warp compositions B_rho(T_T . N), B_T(T_rho . N) and B_T(T_rho) [Hart et al. 2020].

A base technique S (a Taylor product) already follows part of the integrand. The
factor it leaves out, F, is fitted in the base's primary space x in [0, 1] by a
quadratic Bernstein density w(x) ~ F(S(x)); x is drawn from w and mapped through
S. The density of the result is exact whatever the fit::

    p(t) = p_S(t) * w(S^-1(t))

The fit interpolates F at both ends of the lit range and at the midpoint of its
theta range, placed at that midpoint's base-CDF coordinate x_m (computed in
closed form, no inversion). The middle Bernstein weight solves that
interpolation and is clamped at 0, which keeps w a density; when x_m is within
``FIT_EDGE`` of 0 or 1 the solve is ill-conditioned and the weight is F there.
"""

import warp as wp

from .basic import no_sample
from .frame import F64_INF, SegmentFrame, in_support, make_frame, phase_rel, support_point, to_ray_t, transmittance_rel
from .taylor import (
    FACTOR_PHASE,
    FACTOR_TRANSMITTANCE,
    THETA_UNKNOWN,
    TaylorPieces,
    phase_pieces,
    taylor_cdf,
    taylor_density,
    taylor_invert,
    taylor_is_empty,
    taylor_weight,
    theta_after_rounding,
    transmittance_pieces,
    uses_normal,
)
from .types import DistanceSample, LightPoint, MediumParams, RaySegment

FIT_EDGE = wp.constant(wp.float64(0.02))
ONE_THIRD = wp.constant(wp.float64(1.0 / 3.0))
BERNSTEIN_MAX_STEPS = 40
BERNSTEIN_TOLERANCE = wp.constant(wp.float64(3.0e-8))


@wp.func
def bernstein_density(w: wp.vec3d, x: wp.float64) -> wp.float64:
    """3 [(1-x)^2 w0 + 2x(1-x) w1 + x^2 w2], a density on [0, 1] for weights that sum to 1."""
    y = wp.float64(1.0) - x
    return wp.float64(3.0) * (y * y * w[0] + wp.float64(2.0) * x * y * w[1] + x * x * w[2])


@wp.func
def bernstein_cdf(w: wp.vec3d, x: wp.float64) -> wp.float64:
    cubic = w[0] - wp.float64(2.0) * w[1] + w[2]
    quad = wp.float64(3.0) * (w[1] - w[0])
    lin = wp.float64(3.0) * w[0]
    return x * (lin + x * (quad + x * cubic))


@wp.func
def bernstein_invert(w: wp.vec3d, u: wp.float64) -> wp.float64:
    """The x in [0, 1] with bernstein_cdf(x) = u: Newton inside a bisection bracket."""
    lo = wp.float64(0.0)
    hi = wp.float64(1.0)
    x = u
    for step in range(BERNSTEIN_MAX_STEPS):
        err = bernstein_cdf(w, x) - u
        if wp.abs(err) <= BERNSTEIN_TOLERANCE:
            break
        if err > wp.float64(0.0):
            hi = x
        else:
            lo = x
        next_x = x - err / bernstein_density(w, x)
        if not (next_x > lo and next_x < hi):
            next_x = wp.float64(0.5) * (lo + hi)
        if next_x == x:
            break
        x = next_x
    return x


@wp.func
def bernstein_fit(f0: wp.float64, f_mid: wp.float64, f1: wp.float64, x_mid: wp.float64) -> wp.vec3d:
    """Bernstein weights through (0, f0), (x_mid, f_mid), (1, f1), kept non-negative and summing to 1."""
    zero = wp.float64(0.0)
    w1 = f_mid
    if x_mid > FIT_EDGE and x_mid < wp.float64(1.0) - FIT_EDGE:
        y = wp.float64(1.0) - x_mid
        w1 = (f_mid - y * y * f0 - x_mid * x_mid * f1) / (wp.float64(2.0) * x_mid * y)
    w = wp.vec3d(wp.max(f0, zero), wp.max(w1, zero), wp.max(f1, zero))
    total = w[0] + w[1] + w[2]
    if not (total > zero):
        return wp.vec3d(ONE_THIRD, ONE_THIRD, ONE_THIRD)
    return w / total


@wp.func
def warp_factor(fr: SegmentFrame, kind: wp.int32, s: wp.float64) -> wp.float64:
    """The fitted factor, scaled to at most 1 on the lit range (T is largest at its start)."""
    if kind == FACTOR_TRANSMITTANCE:
        return transmittance_rel(fr, s, fr.s_lo)
    return phase_rel(fr, s)


@wp.func
def fit_warp(fr: SegmentFrame, tp: TaylorPieces, kind: wp.int32) -> wp.vec3d:
    theta_mid = wp.float64(0.5) * (tp.theta_lo + tp.theta_hi)
    s_mid = fr.dist * wp.tan(theta_mid)
    x_mid = taylor_cdf(fr, tp, s_mid, theta_mid)
    return bernstein_fit(warp_factor(fr, kind, tp.s_lo), warp_factor(fr, kind, s_mid), warp_factor(fr, kind, tp.s_hi), x_mid)


@wp.func
def composed_density_at(fr: SegmentFrame, tp: TaylorPieces, w: wp.vec3d, t: wp.float32, s_known: wp.float64, theta_known: wp.float64) -> wp.vec2d:
    """(p_S(t) w(S^-1(t)), G over it) at a float32 t; samplers and pdf functions share it (see pieces_density_at)."""
    zero = wp.float64(0.0)
    if not in_support(fr, tp.s_lo, tp.s_hi, t):
        return wp.vec2d(zero, zero)
    s = support_point(fr, tp.s_lo, tp.s_hi, t)
    theta = theta_after_rounding(fr, s_known, theta_known, s)
    if theta <= THETA_UNKNOWN and s <= tp.s_b and s >= tp.s_a:
        theta = wp.atan2(s, fr.dist)
    base = taylor_density(fr, tp, s, theta)
    if base <= zero:
        return wp.vec2d(zero, zero)
    warp_factor = bernstein_density(w, taylor_cdf(fr, tp, s, theta))
    if not (warp_factor > zero):
        return wp.vec2d(zero, zero)
    # G / (p_S w) = (G / p_S) / w: the base's cancellation (taylor_weight), over the warp's factor
    return wp.vec2d(base * warp_factor, taylor_weight(fr, tp, s, theta) / warp_factor)


@wp.func
def sample_composed(fr: SegmentFrame, tp: TaylorPieces, kind: wp.int32, ray: RaySegment, u: wp.float32) -> DistanceSample:
    if taylor_is_empty(tp):
        return no_sample(ray)
    w = fit_warp(fr, tp, kind)
    st = taylor_invert(fr, tp, bernstein_invert(w, wp.float64(u)))
    if st[0] >= F64_INF:
        return no_sample(ray)
    t = to_ray_t(fr, st[0], ray)
    dw = composed_density_at(fr, tp, w, t, st[0], st[1])
    return DistanceSample(t=t, pdf=wp.float32(dw[0]), weight=wp.float32(dw[1]))


@wp.func
def composed_pdf(fr: SegmentFrame, tp: TaylorPieces, kind: wp.int32, t: wp.float32) -> wp.float32:
    if taylor_is_empty(tp):
        return wp.float32(0.0)
    return wp.float32(composed_density_at(fr, tp, fit_warp(fr, tp, kind), t, wp.float64(0.0), THETA_UNKNOWN)[0])


@wp.func
def sample_bezier_phase_taylor_tr_normal(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
    """B_rho(T_T . N): T_T . N, warped by a Bernstein fit of the phase function."""
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return no_sample(ray)
    return sample_composed(fr, transmittance_pieces(fr, uses_normal(fr)), FACTOR_PHASE, ray, u)


@wp.func
def pdf_bezier_phase_taylor_tr_normal(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return wp.float32(0.0)
    return composed_pdf(fr, transmittance_pieces(fr, uses_normal(fr)), FACTOR_PHASE, t)


@wp.func
def sample_bezier_tr_taylor_phase_normal(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
    """B_T(T_rho . N): T_rho . N, warped by a Bernstein fit of the transmittance (the paper's anisotropic choice)."""
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return no_sample(ray)
    return sample_composed(fr, phase_pieces(fr, uses_normal(fr)), FACTOR_TRANSMITTANCE, ray, u)


@wp.func
def pdf_bezier_tr_taylor_phase_normal(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return wp.float32(0.0)
    return composed_pdf(fr, phase_pieces(fr, uses_normal(fr)), FACTOR_TRANSMITTANCE, t)


@wp.func
def sample_bezier_tr_taylor_phase(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
    """B_T(T_rho): T_rho with no cosine factor, warped by a fit of T; meant for point emitters.

    With an oriented light it still samples only the lit range.
    """
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return no_sample(ray)
    return sample_composed(fr, phase_pieces(fr, 0), FACTOR_TRANSMITTANCE, ray, u)


@wp.func
def pdf_bezier_tr_taylor_phase(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return wp.float32(0.0)
    return composed_pdf(fr, phase_pieces(fr, 0), FACTOR_TRANSMITTANCE, t)
