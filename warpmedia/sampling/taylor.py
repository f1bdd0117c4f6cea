"""Taylor products T_T . N and T_rho . N (Villeneuve et al. 2021, sec. "Approximated product sampling").

A factor F(theta) of the integrand, the transmittance T or the phase function rho,
is replaced near theta = 0 (the point of the ray closest to the light) by its
Taylor polynomial P of order 6, and the technique samples P . N there. Beyond an
empirical cut-off theta_c the polynomial is poor, so the lit range splits into
two pieces::

    [theta_lo, theta_b]   density P(theta) N(theta)    theta_b = min(theta_hi, theta_c)
    [theta_b, theta_hi]   density N(theta)            (plain point-normal)

A piece is chosen in proportion to an estimate of the integrand's mass on it:
the exact integral of P . N on the first, and the integral of N times the mean
of F at its two ends on the second. The returned pdf is the exact density of
this two-piece mixture.

Choices left open by the paper, and what they are here:

- **Order 6**, as in the reference code (``TAYLOR_ORDER``, lower for experiments).
- **Cut-offs**: the paper's fits, theta_c = exp(0.210824 - 0.15974 k) with
  k = sigma_t D for T, and a quartic in g for rho. Both polynomials are positive
  on [-pi/2, theta_c] for every k >= 0 and every |g| < 1 (``tests/test_taylor.py``
  checks this on a dense grid), so P . N is a density there without clamping.
- **Inversion**: the CDF of P . N is C1 cos + C2 sin in closed form
  (docs/sampling-math.md, section 3.4), inverted by Halley's method inside a
  bisection bracket until it is within ``NEWTON_TOLERANCE`` (3e-8) of its target:
  half a float32 step of u, so it adds no more error than rounding u does.

Where the light is an isotropic point (n = 0), or for ``with_normal = 0``, the N
factor is 1 and the pieces are P alone and equi-angular.
"""

import warp as wp

from .basic import (
    angle_span,
    equiangular_density,
    equiangular_invert,
    normal_density,
    normal_invert,
    normal_mass,
    no_sample,
)
from .frame import (
    F64_HALF_PI,
    F64_INF,
    SegmentFrame,
    dist_to_light,
    hg_beta,
    in_support,
    light_cosine_at,
    make_frame,
    phase_rel,
    support_point,
    to_ray_t,
    transmittance_rel,
)
from .types import DistanceSample, LightPoint, MediumParams, RaySegment

vec7d = wp.types.vector(length=7, dtype=wp.float64)

TAYLOR_ORDER = 6
NEWTON_TOLERANCE = wp.constant(wp.float64(3.0e-8))
NEWTON_MAX_STEPS = 40
# Below this angular width of the lit range the polynomial is constant to 1e-6:
# sample N alone, whose inverse stays exact where absolute angles lose digits.
TAYLOR_MIN_SPAN = wp.constant(wp.float64(1.0e-6))
# a theta below -pi/2: "not known yet, compute it from s"
THETA_UNKNOWN = wp.constant(wp.float64(-10.0))

# Rational constants as float64 module constants: inside a kernel, wp.float64(5.0 / 6.0)
# would divide in float32 first.
FIVE_SIXTHS = wp.constant(wp.float64(5.0 / 6.0))
TWO_THIRDS = wp.constant(wp.float64(2.0 / 3.0))
SIXTY_ONE_120THS = wp.constant(wp.float64(61.0 / 120.0))
ONE_12TH = wp.constant(wp.float64(1.0 / 12.0))

FACTOR_TRANSMITTANCE = 0
FACTOR_PHASE = 1


@wp.func
def poly6(c: vec7d, x: wp.float64) -> wp.float64:
    return c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * (c[4] + x * (c[5] + x * c[6])))))


@wp.func
def poly6_derivative(c: vec7d, x: wp.float64) -> wp.float64:
    six = wp.float64(6.0)
    five = wp.float64(5.0)
    four = wp.float64(4.0)
    three = wp.float64(3.0)
    two = wp.float64(2.0)
    return c[1] + x * (two * c[2] + x * (three * c[3] + x * (four * c[4] + x * (five * c[5] + x * six * c[6]))))


@wp.func
def truncate_order(c: vec7d) -> vec7d:
    out = c
    for j in range(7):
        if j > TAYLOR_ORDER:
            out[j] = wp.float64(0.0)
    return out


@wp.func
def taylor_transmittance_coeffs(k: wp.float64) -> vec7d:
    """Taylor coefficients of T(theta)/T(0) = exp(-k (tan theta + sec theta - 1)), k = sigma_t D.

    From f' = -k tau' f with tau - 1 = theta + theta^2/2 + theta^3/3 + 5 theta^4/24
    + 2 theta^5/15 + 61 theta^6/720 + ...: (j+1) c_{j+1} = -k sum_i (i+1) e_{i+1} c_{j-i}.
    """
    one = wp.float64(1.0)
    c = vec7d()
    c[0] = one
    c[1] = -k
    c[2] = -k / wp.float64(2.0) * (c[1] + one)
    c[3] = -k / wp.float64(3.0) * (c[2] + c[1] + one)
    c[4] = -k / wp.float64(4.0) * (c[3] + c[2] + c[1] + FIVE_SIXTHS)
    c[5] = -k / wp.float64(5.0) * (c[4] + c[3] + c[2] + FIVE_SIXTHS * c[1] + TWO_THIRDS)
    c[6] = (
        -k
        / wp.float64(6.0)
        * (c[5] + c[4] + c[3] + FIVE_SIXTHS * c[2] + TWO_THIRDS * c[1] + SIXTY_ONE_120THS)
    )
    return truncate_order(c)


@wp.func
def taylor_phase_coeffs(g: wp.float64) -> vec7d:
    """Taylor coefficients of rho(theta)/rho(0) = (1 + beta sin theta)^(-3/2), beta = 2g/(1+g^2).

    Polynomials in beta, from the series of (1 + beta sin theta)^(-3/2) (checked
    against a Cauchy-integral expansion in tests/test_taylor.py).
    """
    b = hg_beta(g)
    b2 = b * b
    c = vec7d()
    c[0] = wp.float64(1.0)
    c[1] = wp.float64(-1.5) * b
    c[2] = wp.float64(1.875) * b2
    c[3] = b * (wp.float64(0.25) - wp.float64(2.1875) * b2)
    c[4] = b2 * (wp.float64(-0.625) + wp.float64(2.4609375) * b2)
    c[5] = b * (wp.float64(-0.0125) + b2 * (wp.float64(1.09375) - wp.float64(2.70703125) * b2))
    c[6] = b2 * (ONE_12TH + b2 * (wp.float64(-1.640625) + wp.float64(2.9326171875) * b2))
    return truncate_order(c)


@wp.func
def cutoff_transmittance(k: wp.float64) -> wp.float64:
    """The paper's empirical end of the useful range of the T polynomial."""
    return wp.exp(wp.float64(0.210824) - wp.float64(0.15974) * k)


@wp.func
def cutoff_phase(g: wp.float64) -> wp.float64:
    """The paper's empirical end of the useful range of the rho polynomial (> pi/2 for |g| < ~0.3)."""
    return wp.float64(18.8217) + g * (
        wp.float64(-93.8831) + g * (wp.float64(184.173) + g * (wp.float64(-160.212) + g * wp.float64(51.7683)))
    )


@wp.func
def factor_rel(fr: SegmentFrame, kind: wp.int32, s: wp.float64) -> wp.float64:
    """The exact factor that the polynomial stands for, scaled so that it is 1 at theta = 0."""
    if kind == FACTOR_TRANSMITTANCE:
        return transmittance_rel(fr, s, wp.float64(0.0))
    return phase_rel(fr, s)


@wp.func
def base_norm(fr: SegmentFrame, with_normal: wp.int32, s0: wp.float64, s1: wp.float64) -> wp.float64:
    """The integral over theta of N (or of 1 without the normal) on [s0, s1]."""
    if s1 <= s0:
        return wp.float64(0.0)
    if with_normal != 0:
        return wp.max(normal_mass(fr, s0, s1), wp.float64(0.0))
    return angle_span(fr.dist, s0, s1)


@wp.func
def base_invert(fr: SegmentFrame, with_normal: wp.int32, s0: wp.float64, s1: wp.float64, norm: wp.float64, v: wp.float64) -> wp.float64:
    """Point-normal (or equi-angular) inversion of v on [s0, s1]."""
    if with_normal != 0:
        return normal_invert(fr, s0, s1, v * norm)
    return equiangular_invert(fr.dist, s0, s1, norm, v)


@wp.func
def base_density(fr: SegmentFrame, with_normal: wp.int32, norm: wp.float64, s: wp.float64) -> wp.float64:
    if with_normal != 0:
        return normal_density(fr, norm, s)
    return equiangular_density(fr.dist, norm, s)


@wp.func
def base_weight(fr: SegmentFrame, with_normal: wp.int32, norm: wp.float64, s: wp.float64) -> wp.float64:
    """G over the base density: N's mass over D with N; the cosine times the angle span over D with equi-angular."""
    if with_normal != 0:
        return norm / fr.dist
    return light_cosine_at(fr, s) * norm / fr.dist


@wp.func
def base_cdf(fr: SegmentFrame, with_normal: wp.int32, s0: wp.float64, norm: wp.float64, s: wp.float64) -> wp.float64:
    if with_normal != 0:
        return normal_mass(fr, s0, s) / norm
    return angle_span(fr.dist, s0, s) / norm


@wp.struct
class TaylorPieces:
    """The density of a Taylor technique on one frame: N, then P . N, then N, along the lit range."""

    poly: vec7d  # P(theta)
    cdf: vec7d  # E_even of P when with_normal, else c_j / (j + 1)
    with_normal: wp.int32
    theta_lo: wp.float64
    theta_hi: wp.float64
    # the polynomial piece is [s_a, s_b], theta in [theta_a, theta_b]
    theta_a: wp.float64
    theta_b: wp.float64
    s_lo: wp.float64
    s_a: wp.float64
    s_b: wp.float64
    s_hi: wp.float64
    cdf_a: wp.float64  # G(theta_a)
    mass_poly: wp.float64  # integral of P N over the polynomial piece
    norm_low: wp.float64  # integral of N over [s_lo, s_a]
    norm_high: wp.float64  # integral of N over [s_b, s_hi]
    p_low: wp.float64  # probability of the low tail
    p_poly: wp.float64  # probability of the polynomial piece


@wp.func
def poly_cdf(fr: SegmentFrame, tp: TaylorPieces, theta: wp.float64, cos_t: wp.float64, sin_t: wp.float64) -> wp.float64:
    """G(theta), a primitive of P(theta) N(theta): C1 cos + C2 sin, C1 = a E_odd - b E_even, C2 = a E_even + b E_odd."""
    if tp.with_normal == 0:
        return theta * poly6(tp.cdf, theta)
    even = poly6(tp.cdf, theta)
    odd = poly6_derivative(tp.cdf, theta)
    return (fr.a * odd - fr.b * even) * cos_t + (fr.a * even + fr.b * odd) * sin_t


@wp.func
def poly_times_normal(fr: SegmentFrame, tp: TaylorPieces, theta: wp.float64, cos_t: wp.float64, sin_t: wp.float64) -> wp.float64:
    """P(theta) N(theta), the derivative of G."""
    p = poly6(tp.poly, theta)
    if tp.with_normal == 0:
        return p
    return p * (fr.a * cos_t + fr.b * sin_t)


@wp.func
def cdf_at_s(fr: SegmentFrame, tp: TaylorPieces, theta: wp.float64, s: wp.float64) -> wp.float64:
    if s >= F64_INF:
        return poly_cdf(fr, tp, theta, wp.float64(0.0), wp.float64(1.0))
    r = dist_to_light(fr, s)
    return poly_cdf(fr, tp, theta, fr.dist / r, s / r)


@wp.func
def tail_weight(fr: SegmentFrame, kind: wp.int32, norm: wp.float64, s0: wp.float64, s1: wp.float64) -> wp.float64:
    """Estimated integrand mass of a tail: its integral of N times the mean of F at its ends."""
    if norm <= wp.float64(0.0):
        return wp.float64(0.0)
    return norm * wp.float64(0.5) * (factor_rel(fr, kind, s0) + factor_rel(fr, kind, s1))


@wp.func
def taylor_pieces(
    fr: SegmentFrame, coeffs: vec7d, window_lo: wp.float64, window_hi: wp.float64, kind: wp.int32, with_normal: wp.int32
) -> TaylorPieces:
    """Cut the lit range at the polynomial's window [window_lo, window_hi] (in theta) and weigh the pieces."""
    zero = wp.float64(0.0)
    tp = TaylorPieces()
    tp.poly = coeffs
    tp.with_normal = with_normal
    e = vec7d()
    if with_normal != 0:
        # E_even = P - P'' + P'''' - P^(6), by coefficient
        e[0] = coeffs[0] - wp.float64(2.0) * coeffs[2] + wp.float64(24.0) * coeffs[4] - wp.float64(720.0) * coeffs[6]
        e[1] = coeffs[1] - wp.float64(6.0) * coeffs[3] + wp.float64(120.0) * coeffs[5]
        e[2] = coeffs[2] - wp.float64(12.0) * coeffs[4] + wp.float64(360.0) * coeffs[6]
        e[3] = coeffs[3] - wp.float64(20.0) * coeffs[5]
        e[4] = coeffs[4] - wp.float64(30.0) * coeffs[6]
        e[5] = coeffs[5]
        e[6] = coeffs[6]
    else:
        for j in range(7):
            e[j] = coeffs[j] / wp.float64(j + 1)
    tp.cdf = e

    tp.s_lo = fr.s_lo
    tp.s_hi = fr.s_hi
    tp.theta_lo = wp.atan2(fr.s_lo, fr.dist)
    tp.theta_hi = wp.atan2(fr.s_hi, fr.dist)
    tp.theta_a = tp.theta_lo
    tp.s_a = tp.s_lo
    tp.theta_b = tp.theta_hi
    tp.s_b = tp.s_hi
    narrow = tp.theta_hi - tp.theta_lo < TAYLOR_MIN_SPAN
    if narrow or window_lo >= tp.theta_hi or window_hi <= tp.theta_lo:
        # no polynomial piece: the whole lit range is the low N piece
        tp.theta_a = tp.theta_hi
        tp.s_a = tp.s_hi
    else:
        if window_lo > tp.theta_lo:
            tp.theta_a = window_lo
            tp.s_a = wp.clamp(fr.dist * wp.tan(window_lo), tp.s_lo, tp.s_hi)
        if window_hi < tp.theta_hi:
            tp.theta_b = window_hi
            tp.s_b = wp.clamp(fr.dist * wp.tan(window_hi), tp.s_a, tp.s_hi)

    tp.cdf_a = cdf_at_s(fr, tp, tp.theta_a, tp.s_a)
    tp.mass_poly = zero
    if tp.s_b > tp.s_a:
        tp.mass_poly = wp.max(cdf_at_s(fr, tp, tp.theta_b, tp.s_b) - tp.cdf_a, zero)
    tp.norm_low = base_norm(fr, with_normal, tp.s_lo, tp.s_a)
    tp.norm_high = base_norm(fr, with_normal, tp.s_b, tp.s_hi)
    w_low = tail_weight(fr, kind, tp.norm_low, tp.s_lo, tp.s_a)
    w_high = tail_weight(fr, kind, tp.norm_high, tp.s_b, tp.s_hi)
    total = w_low + tp.mass_poly + w_high
    tp.p_low = zero
    tp.p_poly = zero
    if total > zero:
        tp.p_low = w_low / total
        tp.p_poly = tp.mass_poly / total
    else:
        # the factor underflowed at every end: sample N alone rather than nothing
        tp.theta_a = tp.theta_hi
        tp.s_a = tp.s_hi
        tp.theta_b = tp.theta_hi
        tp.s_b = tp.s_hi
        tp.mass_poly = zero
        tp.norm_low = base_norm(fr, with_normal, tp.s_lo, tp.s_hi)
        tp.norm_high = zero
        if tp.norm_low > zero:
            tp.p_low = wp.float64(1.0)
    return tp


@wp.func
def taylor_is_empty(tp: TaylorPieces) -> wp.bool:
    return not (tp.p_low > wp.float64(0.0) or tp.p_poly > wp.float64(0.0) or tp.norm_high > wp.float64(0.0))


@wp.func
def invert_poly_piece(fr: SegmentFrame, tp: TaylorPieces, v: wp.float64) -> wp.vec2d:
    """(s, theta) where the polynomial piece's CDF reaches v: Halley steps inside a bisection bracket."""
    target = tp.cdf_a + v * tp.mass_poly
    theta = tp.theta_a + v * (tp.theta_b - tp.theta_a)
    cos_t = wp.cos(theta)
    sin_t = wp.sin(theta)
    lo = tp.theta_a
    hi = tp.theta_b
    tolerance = NEWTON_TOLERANCE * tp.mass_poly
    for step in range(NEWTON_MAX_STEPS):
        err = poly_cdf(fr, tp, theta, cos_t, sin_t) - target
        if wp.abs(err) <= tolerance:
            break
        if err > wp.float64(0.0):
            hi = theta
        else:
            lo = theta
        # Halley's step: G' = P N and G'' = P' N + P N' are at hand, and it converges cubically
        p = poly6(tp.poly, theta)
        dp = poly6_derivative(tp.poly, theta)
        n = wp.float64(1.0)
        dn = wp.float64(0.0)
        if tp.with_normal != 0:
            n = fr.a * cos_t + fr.b * sin_t
            dn = fr.b * cos_t - fr.a * sin_t
        slope = p * n
        curve = dp * n + p * dn
        next_theta = theta - wp.float64(2.0) * err * slope / (wp.float64(2.0) * slope * slope - err * curve)
        if not (next_theta > lo and next_theta < hi):
            next_theta = wp.float64(0.5) * (lo + hi)
        if next_theta == theta:
            break
        theta = next_theta
        cos_t = wp.cos(theta)
        sin_t = wp.sin(theta)
    s = tp.s_b
    if cos_t > wp.float64(0.0):
        s = fr.dist * sin_t / cos_t
    return wp.vec2d(wp.clamp(s, tp.s_a, tp.s_b), theta)


@wp.func
def taylor_invert(fr: SegmentFrame, tp: TaylorPieces, v: wp.float64) -> wp.vec2d:
    """(s, theta) at the three-piece CDF value v; theta is THETA_UNKNOWN outside the polynomial piece."""
    one = wp.float64(1.0)
    if v < tp.p_low:
        return wp.vec2d(base_invert(fr, tp.with_normal, tp.s_lo, tp.s_a, tp.norm_low, wp.min(v / tp.p_low, one)), THETA_UNKNOWN)
    v = v - tp.p_low
    if v < tp.p_poly:
        return invert_poly_piece(fr, tp, wp.min(v / tp.p_poly, one))
    p_high = one - tp.p_low - tp.p_poly
    s = base_invert(fr, tp.with_normal, tp.s_b, tp.s_hi, tp.norm_high, wp.clamp((v - tp.p_poly) / p_high, wp.float64(0.0), one))
    return wp.vec2d(s, THETA_UNKNOWN)


@wp.func
def theta_after_rounding(fr: SegmentFrame, s: wp.float64, theta: wp.float64, s_rounded: wp.float64) -> wp.float64:
    """theta(s_rounded) from a known theta(s): theta + atan of the exact difference, to first order when it is tiny."""
    if theta <= THETA_UNKNOWN:
        return THETA_UNKNOWN
    x = (s_rounded - s) * fr.dist / (fr.dist * fr.dist + s * s_rounded)
    if wp.abs(x) < wp.float64(1.0e-5):
        return theta + x  # atan(x) = x - x^3/3: the cubic term is below 1e-15
    return wp.atan2(s_rounded, fr.dist)


@wp.func
def in_low_tail(tp: TaylorPieces, s: wp.float64) -> wp.bool:
    """Whether s falls in the first piece (plain N before the window): before the window, or anywhere when
    no later piece has probability (the whole lit range then, its end included)."""
    zero = wp.float64(0.0)
    if not (tp.p_low > zero):
        return False
    return s < tp.s_a or not (wp.float64(1.0) - tp.p_low > zero)


@wp.func
def in_poly_piece(tp: TaylorPieces, s: wp.float64) -> wp.bool:
    """Whether s falls in the polynomial's piece (s past in_low_tail): inside the window, or past it where the
    last piece has no probability, as at a lit range's end that the window's rounded end falls short of."""
    if not (tp.p_poly > wp.float64(0.0)):
        return False
    return s <= tp.s_b or not (wp.float64(1.0) - tp.p_low - tp.p_poly > wp.float64(0.0))


@wp.func
def taylor_density(fr: SegmentFrame, tp: TaylorPieces, s: wp.float64, theta: wp.float64) -> wp.float64:
    """The three-piece density at s, in t-measure. theta is theta(s), or THETA_UNKNOWN to compute it."""
    if s < tp.s_lo or s > tp.s_hi or s >= F64_INF:
        return wp.float64(0.0)
    if in_low_tail(tp, s):
        return tp.p_low * base_density(fr, tp.with_normal, tp.norm_low, s)
    if in_poly_piece(tp, s):
        r = dist_to_light(fr, s)
        th = theta
        if th <= THETA_UNKNOWN:
            th = wp.atan2(s, fr.dist)
        value = poly_times_normal(fr, tp, th, fr.dist / r, s / r)
        return tp.p_poly * wp.max(value, wp.float64(0.0)) / tp.mass_poly * fr.dist / (r * r)
    p_high = wp.float64(1.0) - tp.p_low - tp.p_poly
    if p_high <= wp.float64(0.0):
        return wp.float64(0.0)
    return p_high * base_density(fr, tp.with_normal, tp.norm_high, s)


@wp.func
def taylor_weight(fr: SegmentFrame, tp: TaylorPieces, s: wp.float64, theta: wp.float64) -> wp.float64:
    """G / taylor_density at s (theta as there): each piece's shared factors cancelled, N's with N.

    The polynomial piece's density is p_poly P N D / (mass r^2), so G / density there is
    mass / (p_poly P D), times the cosine where N is not a factor of the density.
    """
    zero = wp.float64(0.0)
    if s < tp.s_lo or s > tp.s_hi or s >= F64_INF:
        return zero
    if in_low_tail(tp, s):
        return base_weight(fr, tp.with_normal, tp.norm_low, s) / tp.p_low
    if in_poly_piece(tp, s):
        th = theta
        if th <= THETA_UNKNOWN:
            th = wp.atan2(s, fr.dist)
        p = poly6(tp.poly, th)
        if not (p > zero):
            return zero
        cosine = wp.float64(1.0)
        if tp.with_normal == 0:
            cosine = light_cosine_at(fr, s)
        return cosine * tp.mass_poly / (tp.p_poly * p * fr.dist)
    p_high = wp.float64(1.0) - tp.p_low - tp.p_poly
    if p_high <= zero:
        return zero
    return base_weight(fr, tp.with_normal, tp.norm_high, s) / p_high


@wp.func
def taylor_cdf(fr: SegmentFrame, tp: TaylorPieces, s: wp.float64, theta: wp.float64) -> wp.float64:
    """The three-piece CDF at s (theta as for taylor_density): the primary-space coordinate of s."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    if s <= tp.s_lo:
        return zero
    if s >= tp.s_hi:
        return one
    if s < tp.s_a:
        return tp.p_low * wp.clamp(base_cdf(fr, tp.with_normal, tp.s_lo, tp.norm_low, s), zero, one)
    if s <= tp.s_b and tp.p_poly > zero:
        th = theta
        if th <= THETA_UNKNOWN:
            th = wp.atan2(s, fr.dist)
        return tp.p_low + tp.p_poly * wp.clamp((cdf_at_s(fr, tp, th, s) - tp.cdf_a) / tp.mass_poly, zero, one)
    p_high = one - tp.p_low - tp.p_poly
    return tp.p_low + tp.p_poly + p_high * wp.clamp(base_cdf(fr, tp.with_normal, tp.s_b, tp.norm_high, s), zero, one)


@wp.func
def transmittance_pieces(fr: SegmentFrame, with_normal: wp.int32) -> TaylorPieces:
    k = fr.sigma_t * fr.dist
    return taylor_pieces(fr, taylor_transmittance_coeffs(k), -F64_HALF_PI, cutoff_transmittance(k), FACTOR_TRANSMITTANCE, with_normal)


@wp.func
def phase_pieces(fr: SegmentFrame, with_normal: wp.int32) -> TaylorPieces:
    """HG in theta mirrors under g -> -g, theta -> -theta: a back-scattering medium has its window on the other side."""
    coeffs = taylor_phase_coeffs(fr.g)
    if fr.g >= wp.float64(0.0):
        return taylor_pieces(fr, coeffs, -F64_HALF_PI, cutoff_phase(fr.g), FACTOR_PHASE, with_normal)
    return taylor_pieces(fr, coeffs, -cutoff_phase(-fr.g), F64_HALF_PI, FACTOR_PHASE, with_normal)


@wp.func
def uses_normal(fr: SegmentFrame) -> wp.int32:
    return 1 - fr.isotropic


@wp.func
def pieces_density_at(fr: SegmentFrame, tp: TaylorPieces, t: wp.float32, s_known: wp.float64, theta_known: wp.float64) -> wp.vec2d:
    """(density, G / density) of the three pieces at a float32 t; samplers and pdf functions share it.

    A sampler passes the (s, theta) it produced before rounding t, which saves an atan2;
    a pdf function passes THETA_UNKNOWN and ignores the weight.
    """
    zero = wp.float64(0.0)
    if not in_support(fr, tp.s_lo, tp.s_hi, t):
        return wp.vec2d(zero, zero)
    s = support_point(fr, tp.s_lo, tp.s_hi, t)
    theta = theta_after_rounding(fr, s_known, theta_known, s)
    density = taylor_density(fr, tp, s, theta)
    if not (density > zero):
        return wp.vec2d(zero, zero)
    return wp.vec2d(density, taylor_weight(fr, tp, s, theta))


@wp.func
def sample_pieces(fr: SegmentFrame, tp: TaylorPieces, ray: RaySegment, u: wp.float32) -> DistanceSample:
    if taylor_is_empty(tp):
        return no_sample(ray)
    st = taylor_invert(fr, tp, wp.float64(u))
    if st[0] >= F64_INF:
        return no_sample(ray)
    t = to_ray_t(fr, st[0], ray)
    dw = pieces_density_at(fr, tp, t, st[0], st[1])
    return DistanceSample(t=t, pdf=wp.float32(dw[0]), weight=wp.float32(dw[1]))


@wp.func
def pieces_pdf(fr: SegmentFrame, tp: TaylorPieces, t: wp.float32) -> wp.float32:
    if taylor_is_empty(tp):
        return wp.float32(0.0)
    return wp.float32(pieces_density_at(fr, tp, t, wp.float64(0.0), THETA_UNKNOWN)[0])


@wp.func
def sample_taylor_tr_normal(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
    """T_T . N: the order-6 Taylor polynomial of the transmittance times the light cosine."""
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return no_sample(ray)
    return sample_pieces(fr, transmittance_pieces(fr, uses_normal(fr)), ray, u)


@wp.func
def pdf_taylor_tr_normal(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return wp.float32(0.0)
    return pieces_pdf(fr, transmittance_pieces(fr, uses_normal(fr)), t)


@wp.func
def sample_taylor_phase_normal(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
    """T_rho . N: the order-6 Taylor polynomial of the HG phase function times the light cosine."""
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return no_sample(ray)
    return sample_pieces(fr, phase_pieces(fr, uses_normal(fr)), ray, u)


@wp.func
def pdf_taylor_phase_normal(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return wp.float32(0.0)
    return pieces_pdf(fr, phase_pieces(fr, uses_normal(fr)), t)
