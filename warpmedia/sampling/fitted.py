"""fitted_product: point-normal sampling warped by a piecewise-linear fit of rho . T.

The target is rho . T . N+ over the lit range. Where the paper's products expand
rho and T in Taylor series at the closest point and leave the tail to plain N,
this fits rho . T on the whole lit range, in the primary space of the base N
(equi-angular for a point emitter), composed as in Hart et al. 2020:

1. ``build_fit``: FIT_BINS + 1 nodes evenly spaced in tau = tan(theta / 2) =
   s / (D + r); at each, rho . T relative to its value at the range's start, and
   N's mass coordinate m. Both are rational in tau, so no node waits on an
   angle. w(m) is the line through the node values on each piece: positive, and
   its CDF is a quadratic per piece.
2. ``fit_invert`` draws m from w by that quadratic; ``draw_to_s`` maps m through
   N's inverse CDF (a quadratic in tan of the half angle: no trig).
3. The density is p_N(t) w(m(t)) / integral of w, exact for what the sampler
   does: the pdf function rebuilds the same fit. Node values (float32,
   polynomial exp) and a point emitter's knots (polynomial atan) only shape the
   proposal, never the exactness of the pdf.

``fitted_product`` samples the fit on every lit range. ``fitted_product_adaptive``,
the renderer's default, samples N alone where ln(rho . T) varies by at most
FLAT_LOG_RANGE over the lit range (``fit_cannot_pay``), which saves the fit's
time where it would barely lower the variance; its pdf function makes the same
choice. ``fitted_technique(bins)`` builds both with another piece count, as
Warp functions of their own (for the benchmark that measures the count).

Written for latency (a branch-free node loop, float32 where only the proposal's
shape depends on it, fused multiply-adds). Math: docs/sampling-math.md 3.6;
choices and where it loses (to the near-exact Taylor products): docs/decisions.md.
"""

import functools
from types import SimpleNamespace

import warp as wp

from .basic import angle_span, no_sample, point_normal_on, point_normal_pdf_on
from .fused import fma32, fma64
from .frame import F64_HALF_PI, F64_INF, SegmentFrame, dist_to_light, hg_beta, in_support, make_frame, support_point, to_ray_t
from .types import DistanceSample, LightPoint, MediumParams, RaySegment

# the piece count (fitted_technique builds others)
FIT_BINS = 10
NODE_COUNT = FIT_BINS + 1
# Where ln(rho . T) varies by at most this over the lit range, fitted_product_adaptive samples the base N
# alone (``fit_cannot_pay``): N's relative variance on the segment is then at most sinh^2(1/2) = 0.27, and
# about 1/12 where ln(rho . T) is close to linear in N's mass. In renders the light point's own noise
# dwarfs that, while the fit costs some 10-15% more per camera sample (docs/decisions.md).
FLAT_LOG_RANGE = wp.constant(wp.float64(1.0))
# a rounding step of t below this fraction of the distance to the light moves x to first order
ROUNDING_STEP_MAX = wp.constant(wp.float64(1.0e-6))
# the end-node correction c(lambda) = END_FIT_A (1 - lambda) / (1 + END_FIT_B lambda), fitted to the exact
# least-squares shift (0.300, 0.238, 0.189, 0.089, 0, -0.078 at lambda = 0, 0.1, 0.2, 0.5, 1, 2)
END_FIT_A = wp.constant(wp.float64(0.3))
END_FIT_B = wp.constant(wp.float64(1.36))

# atan(m) ~ m (1 + ATAN_2 m^2 + ATAN_4 m^4 + ... + ATAN_10 m^10) on [0, 1], fitted in relative error (5e-6)
ATAN_2 = wp.constant(wp.float64(-0.3330890184492003))
ATAN_4 = wp.constant(wp.float64(0.19618330062949296))
ATAN_6 = wp.constant(wp.float64(-0.12251572860772039))
ATAN_8 = wp.constant(wp.float64(0.05877121425138264))
ATAN_10 = wp.constant(wp.float64(-0.013955538372791522))


# exp(y) ~ p(y)^8 on [-15, 0], p a quintic fitted to exp(y / 8) in relative error (2.9e-5, so 2.3e-4 for the 8th power)
EXP_C0 = wp.constant(wp.float32(0.9999712822417006))
EXP_C1 = wp.constant(wp.float32(0.12489280789068452))
EXP_C2 = wp.constant(wp.float32(0.007740660450524781))
EXP_C3 = wp.constant(wp.float32(0.00030665142187487565))
EXP_C4 = wp.constant(wp.float32(7.770004611630473e-06))
EXP_C5 = wp.constant(wp.float32(9.650717208927855e-08))


@wp.func(inline=True)
def exp_nodes(y: wp.float32) -> wp.float32:
    """exp(y) for -15 <= y <= -1e-6 to 2.3e-4, inline: a libm call per node would serialise the node loop."""
    y2 = y * y
    y4 = y2 * y2
    # Estrin's scheme with fused multiply-adds: the polynomial in three levels rather than five, for
    # the node loop's latency
    p = fma32(y4, fma32(y, EXP_C5, EXP_C4), fma32(y2, fma32(y, EXP_C3, EXP_C2), fma32(y, EXP_C1, EXP_C0)))
    p = p * p
    p = p * p
    return p * p


@wp.func(inline=True)
def knot_angle(num: wp.float64, den: wp.float64) -> wp.float64:
    """atan2(num, den) for num >= 0 and den >= 0, to 5e-6 of itself: a point emitter's knots, which need not sit exactly at the nodes.

    Exact at 0, so short ranges keep their knots' proportions. Monotone in num / den but for a
    step down of 8e-6 where num = den, an angle of pi / 4: for the knots (twice this angle) that
    is a knot a quarter turn past the start, on a range of at least a quarter turn, whose knots
    are 0.078 apart or more.
    """
    inverted = num > den
    m = wp.where(inverted, den / num, num / den)
    m2 = m * m
    m4 = m2 * m2
    poly = fma64(m4 * m4, fma64(m2, ATAN_10, ATAN_8), fma64(m4, fma64(m2, ATAN_6, ATAN_4), fma64(m2, ATAN_2, wp.float64(1.0))))
    angle = m * poly
    return wp.where(inverted, F64_HALF_PI - angle, angle)


@wp.func(inline=True)
def factor_at_tau(tau: wp.float32, depth_num: wp.float32, one_less: wp.float32, beta2: wp.float32) -> wp.float32:
    """rho(theta) / rho(0) times T(theta) / T(theta_lo) at tau = tan(theta / 2), one_less = 1 - tau.

    depth_num / one_less is the optical depth from theta_lo, negated. In float32 and branch-free:
    node values need only be close, and the node loop's cost is its latency.
    """
    q = fma32(tau, tau, wp.float32(1.0))
    ratio = q / fma32(tau, tau + beta2, wp.float32(1.0))
    rho = ratio * wp.sqrt(ratio)
    # below e^-15 (3e-7) of T at the start a node's value only keeps the proposal's far tail, where it
    # spends under 1e-6 of the samples, above the target. Above -1e-6 the exponent is taken as -1e-6:
    # the polynomial's powers of a smaller one are subnormal in float32, and a subnormal operand
    # costs a microcode assist, some 80 ns a sample
    exponent = depth_num / wp.max(one_less, wp.float32(1.0e-30))
    exponent = wp.where(exponent > -15.0, wp.where(exponent < -1.0e-6, exponent, -1.0e-6), -15.0)
    return rho * exp_nodes(exponent)


@wp.func
def end_shifts(n_lo: wp.float64, n_lo_next: wp.float64, n_hi: wp.float64, n_hi_next: wp.float64) -> wp.vec2d:
    """How far each end node's value moves toward its neighbour's, from N at the end nodes and their neighbours.

    With N linear across an end piece, m grows like (theta - theta_end)^2 where N(theta_end) = 0,
    so rho . T, smooth in theta, is a square root of m there, and a line through the two node
    values misses it by (v_next - v_end) / 4. The line through v_next that fits it best in
    least squares starts at v_end + c (v_next - v_end), c = 3 int (1 - u)(theta(u) - u) du, which
    is 0.3 at a zero of N, 0 where N is even across the piece, and close to
    0.3 (1 - lambda) / (1 + 1.36 lambda), lambda = N_end / N_next, in between. Both ends take one division.
    """
    zero = wp.float64(0.0)
    lo = wp.max(n_lo, zero)
    lo_next = wp.max(n_lo_next, zero)
    hi = wp.max(n_hi, zero)
    hi_next = wp.max(n_hi_next, zero)
    den_lo = lo_next + END_FIT_B * lo
    den_hi = hi_next + END_FIT_B * hi
    both = den_lo * den_hi
    if not (both > zero):
        return wp.vec2d(zero, zero)
    scale = END_FIT_A / both
    # only toward the neighbour: where N grows toward the end the exact shift is negative but small
    # (-0.08 at lambda = 2), and a convex combination of two node values stays positive
    return wp.vec2d(wp.max((lo_next - lo) * den_hi * scale, zero), wp.max((hi_next - hi) * den_lo * scale, zero))


@wp.struct
class FitDraw:
    """A mass coordinate drawn from w, the linear piece of w it fell in, and the s it maps to."""

    m_num: wp.float64  # m = m_num / m_den, m_den = base_w + root: a fraction, so that the base's inversion needs no division for m
    m: wp.float64
    m0: wp.float64
    m1: wp.float64
    v0: wp.float64
    slope: wp.float64
    s: wp.float64
    inv_r: wp.float64  # 1 / |x(s) - p| as the inversion found it, or 0 where it is not known
    # the piece's quadratic, for the base's inversion: m_num = m0 (base_w + root) + excess_w, root^2 = disc
    base_w: wp.float64
    excess_w: wp.float64
    root: wp.float64
    disc: wp.float64


@wp.func
def no_draw() -> FitDraw:
    """What a pdf function passes for the draw it does not have."""
    d = FitDraw()
    d.m = wp.float64(-1.0)
    return d


@wp.func
def fit_cannot_pay(fr: SegmentFrame) -> wp.bool:
    """Whether ln(rho . T) varies by at most FLAT_LOG_RANGE over the lit range, by a bound of a few flops.

    ln T falls by sigma_t ((s_hi - s_lo) + (r_hi - r_lo)) across the range; rho is proportional to
    q^(-3/2), q = 1 + g^2 + 2 g sin theta, and ln rho changes by at most 0.75 |x - 1/x|, x the ratio
    of q at the two ends (docs/sampling-math.md, section 3.6). q r_lo r_hi at each end keeps every
    division out. A function of the segment alone, so sampler and pdf function choose alike.
    """
    one = wp.float64(1.0)
    r_lo = dist_to_light(fr, fr.s_lo)
    # an open end: sin theta = 1 there, and T falls to 0 unless sigma_t = 0
    r_hi = one
    s_hi = one
    depth = wp.where(fr.sigma_t > wp.float64(0.0), F64_INF, wp.float64(0.0))
    if fr.s_hi < F64_INF:
        r_hi = dist_to_light(fr, fr.s_hi)
        s_hi = fr.s_hi
        depth = fr.sigma_t * ((fr.s_hi - fr.s_lo) + (r_hi - r_lo))
    q_even = one + fr.g * fr.g
    q_odd = fr.g + fr.g
    q_hi = (q_even * r_hi + q_odd * s_hi) * r_lo
    q_lo = (q_even * r_lo + q_odd * fr.s_lo) * r_hi
    # false where the right side is -inf or NaN (an open end, |g| = 1): the fit is then built
    return wp.float64(0.75) * wp.abs(q_hi * q_hi - q_lo * q_lo) <= (FLAT_LOG_RANGE - depth) * q_hi * q_lo


@functools.lru_cache(maxsize=None)
def fitted_technique(bins=FIT_BINS):
    """The fitted product's Warp functions and types for a fit of ``bins`` pieces, as a namespace.

    ``sample_fitted_product`` / ``pdf_fitted_product`` sample the fit on every lit range;
    ``sample_fitted_product_adaptive`` / ``pdf_fitted_product_adaptive`` take N alone where
    ``fit_cannot_pay``. The piece count sizes Warp vector types, so each count is a set of
    functions of its own; the module's own functions are ``fitted_technique(FIT_BINS)``'s.
    """
    FIT_BINS = int(bins)
    NODE_COUNT = FIT_BINS + 1  # a plain constant: Warp unrolls range(NODE_COUNT), not range(FIT_BINS + 1)
    FIT_STEP = wp.constant(wp.float64(1.0 / FIT_BINS))
    fit_nodes = wp.types.vector(length=FIT_BINS + 1, dtype=wp.float64)
    node_values32 = wp.types.vector(length=FIT_BINS + 1, dtype=wp.float32)
    # j as a float for node j, in both precisions: wp.float64(j) would retype the unrolled loop's constant j
    NODE_MULT = wp.constant(fit_nodes(*[float(i) for i in range(FIT_BINS + 1)]))
    NODE_MULT32 = wp.constant(node_values32(*[float(i) for i in range(FIT_BINS + 1)]))

    @wp.struct
    class ProductFit:
        """w, piecewise linear in the base's mass coordinate m in [0, mass], and the base on the lit range.

        The mass coordinate is the base's CDF before normalisation: N's integral in
        theta from s_lo, or the angle from s_lo for a point emitter.
        """

        m: fit_nodes  # node positions, non-decreasing, m[0] = 0 and m[FIT_BINS] = mass
        v: fit_nodes  # rho . T at the nodes, unnormalised (the end values corrected by end_shifts)
        cum: fit_nodes  # twice the integral of the unnormalised w below node j
        cum_total: wp.float64
        inv_norm: wp.float64  # 1 / (mass cum_total / 2): the density of (base, w) is base' w inv_norm
        mass: wp.float64
        s_lo: wp.float64
        s_hi: wp.float64
        r_lo: wp.float64
        n_lo: wp.float64  # N at s_lo
        f_lo: wp.float64  # a sin - b cos at s_lo: N's mass from s_lo is n_lo sin(alpha) - f_lo (1 - cos(alpha))


    @wp.func(inline=True)
    def half_angle_parts(fit: ProductFit, fr: SegmentFrame, s: wp.float64, r: wp.float64) -> wp.vec2d:
        """tan(alpha / 2), alpha = theta(s) - theta(s_lo), as a fraction (num, den): sin(alpha) / (1 + cos(alpha)) times r r_lo.

        (1 + cos alpha) r r_lo = r r_lo + D^2 + s s_lo. Where s s_lo < 0 the sum r r_lo + s s_lo
        cancels; there it is D^2 (D^2 + s^2 + s_lo^2) / (r r_lo - s s_lo), folded into the fraction.
        """
        d2 = fr.dist * fr.dist
        rr = r * fit.r_lo
        prod = s * fit.s_lo
        num = fr.dist * (s - fit.s_lo)
        if prod < wp.float64(0.0):
            apart = rr - prod
            return wp.vec2d(num * apart, d2 * (apart + d2 + s * s + fit.s_lo * fit.s_lo))
        return wp.vec2d(num, rr + d2 + prod)


    @wp.func(inline=True)
    def normal_mass_between(fit: ProductFit, half_tan: wp.vec2d) -> wp.float64:
        """N's mass over [theta_lo, theta_lo + alpha], tau = tan(alpha / 2) = half_tan[0] / half_tan[1].

        2 tau (n_lo - f_lo tau) / (1 + tau^2), in one division.
        """
        num = half_tan[0]
        den = half_tan[1]
        return wp.float64(2.0) * num * fma64(fit.n_lo, den, -fit.f_lo * num) / fma64(den, den, num * num)


    @wp.func
    def build_fit(fr: SegmentFrame) -> ProductFit:
        zero = wp.float64(0.0)
        one = wp.float64(1.0)
        two = wp.float64(2.0)
        fit = ProductFit()
        fit.s_lo = fr.s_lo
        fit.s_hi = fr.s_hi
        fit.cum_total = zero
        r0 = dist_to_light(fr, fr.s_lo)
        inv_r0 = one / r0
        c0 = fr.dist * inv_r0
        s0 = fr.s_lo * inv_r0
        fit.r_lo = r0
        fit.n_lo = fma64(fr.a, c0, fr.b * s0)
        fit.f_lo = fma64(fr.a, s0, -fr.b * c0)
        open_end = fr.s_hi >= F64_INF
        # the nodes are evenly spaced in tau = tan(theta / 2) = s / (D + r): each node's N mass, optical
        # depth and phase function are rational in its tau, so no node waits on an angle or a rotation
        inv_dr0 = one / (fr.dist + r0)
        tau_lo = fr.s_lo * inv_dr0
        tau_hi = one
        r1 = F64_INF
        if not open_end:
            r1 = dist_to_light(fr, fr.s_hi)
            tau_hi = fr.s_hi / (fr.dist + r1)
        if fr.isotropic != 0:
            fit.mass = angle_span(fr.dist, fr.s_lo, fr.s_hi)
        else:
            # tan of half the lit range's angle, without an atan2: N's mass is algebraic in it
            parts = wp.vec2d()
            if open_end:
                if fr.s_lo >= zero:
                    parts = wp.vec2d(fr.dist, r0 + fr.s_lo)
                else:
                    parts = wp.vec2d(r0 - fr.s_lo, fr.dist)
            else:
                parts = half_angle_parts(fit, fr, fr.s_hi, r1)
            fit.mass = normal_mass_between(fit, parts)
        if not (fit.mass > zero):
            return fit
        # path_tau(s_lo) = s_lo + r0, or D^2 / (r0 - s_lo) where that sum cancels; 2 D / (1 - tau) = D + path_tau(s),
        # which keeps 1 - tau from cancelling as tau nears 1 (s >> D)
        path_lo = fr.s_lo + r0
        one_less_lo = one - tau_lo
        if fr.s_lo < zero:
            path_lo = fr.dist * fr.dist / (r0 - fr.s_lo)
        else:
            one_less_lo = two * fr.dist / (fr.dist + path_lo)
        one_less_hi = zero
        tau_span = one_less_lo
        if not open_end:
            one_less_hi = one - tau_hi
            if fr.s_hi > zero:
                one_less_hi = two * fr.dist / (fr.dist + fr.s_hi + r1)
            tau_span = wp.max(tau_hi - tau_lo, zero)
        tau_step = tau_span * FIT_STEP
        fit.m[0] = zero
        if fr.isotropic == 0:
            # m_j = a (sin_j - sin_lo) - b (cos_j - cos_lo) = 2 d_j (A + B tau_j) / ((1 + tau_j^2) (1 + tau_lo^2)),
            # d_j = tau_j - tau_lo = j tau_step: free of cancellation however short the range.
            # 1 + tau_lo^2 = 2 r0 / (D + r0), so the factor 2 / (1 + tau_lo^2) needs no division of its own
            iq_lo2 = (fr.dist + r0) * inv_r0
            mass_a = fma64(fr.b, tau_lo, fr.a) * iq_lo2
            mass_b = fma64(-fr.a, tau_lo, fr.b) * iq_lo2
            for j in range(1, FIT_BINS):
                d_j = tau_step * NODE_MULT[j]
                tau_j = tau_lo + d_j
                fit.m[j] = wp.min(wp.max(d_j * fma64(mass_b, tau_j, mass_a) / fma64(tau_j, tau_j, one), zero), fit.mass)
        else:
            # theta_j - theta_lo = 2 atan(d_j / (1 + tau_j tau_lo)), and 1 + tau_j tau_lo >= 0 as |tau| <= 1
            for j in range(1, FIT_BINS):
                d_j = tau_step * NODE_MULT[j]
                fit.m[j] = wp.min(wp.max(two * knot_angle(d_j, fma64(tau_lo + d_j, tau_lo, one)), zero), fit.mass)
        fit.m[FIT_BINS] = fit.mass
        # the end nodes' corrections (end_shifts) from N at the end nodes and their neighbours, each pair
        # scaled alike, which their ratio ignores: N (1 + tau^2) = a (1 - tau^2) + 2 b tau
        shift_lo = zero
        shift_hi = zero
        if fr.isotropic == 0:
            tau_1 = tau_lo + tau_step
            tau_k1 = tau_lo + tau_step * NODE_MULT[FIT_BINS - 1]
            q_1 = fma64(tau_1, tau_1, one)
            q_k1 = fma64(tau_k1, tau_k1, one)
            q_hi = fma64(tau_hi, tau_hi, one)
            n_1 = fma64(fr.a, two - q_1, two * fr.b * tau_1)
            n_k1 = fma64(fr.a, two - q_k1, two * fr.b * tau_k1)
            n_hi = fma64(fr.a, two - q_hi, two * fr.b * tau_hi)
            shifts = end_shifts(fit.n_lo * q_1, n_1, n_hi * q_k1, n_k1 * q_hi)
            shift_lo = shifts[0]
            shift_hi = shifts[1]
        # rho . T at the nodes, in float32: they shape the proposal only. s + r = D (1 + tau) / (1 - tau), so
        # T(tau_j) / T(tau_lo) = exp(rate d_j / (1 - tau_j)), rate = -2 sigma_t D / (1 - tau_lo), and
        # rho(tau_j) / rho(0) = ((1 + tau_j^2) / (1 + tau_j^2 + 2 beta tau_j))^(3/2)
        beta2 = wp.float32(two * hg_beta(fr.g))
        tau_lo32 = wp.float32(tau_lo)
        step32 = wp.float32(tau_step)
        one_less32 = wp.float32(one_less_lo)
        rate_step32 = wp.float32(-fr.sigma_t * (fr.dist + path_lo) * tau_step)
        # T falls to 0 at infinity only within an angle ~ sigma_t D of pi/2: an open end's node takes
        # the value half a step before it, or the last piece would halve the density it spans
        last = wp.where(open_end, wp.float32(FIT_BINS) - wp.float32(0.5), wp.float32(FIT_BINS))
        # a closed segment's last node takes 1 - tau_hi as computed above: 1 - tau_lo - 10 step cancels
        # in float32 once (1 - tau_hi) / (1 - tau_lo) is below 1e-7
        one_less_last = wp.where(open_end, fma32(-step32, last, one_less32), wp.float32(one_less_hi))
        values = node_values32()
        for j in range(NODE_COUNT):
            mult = NODE_MULT32[j]
            one_less = fma32(-step32, mult, one_less32)
            if j == FIT_BINS:
                mult = last
                one_less = one_less_last
            values[j] = factor_at_tau(fma32(step32, mult, tau_lo32), rate_step32 * mult, one_less, beta2)
        # every node value is positive: rho >= 2^-1.5 and T >= e^-15 as exp_nodes takes it
        for j in range(NODE_COUNT):
            fit.v[j] = wp.float64(values[j])
        v_lo = fit.v[0]
        fit.v[0] = fma64(shift_lo, fit.v[1] - v_lo, v_lo)
        fit.v[FIT_BINS] = fma64(shift_hi, fit.v[FIT_BINS - 1] - fit.v[FIT_BINS], fit.v[FIT_BINS])
        fit.cum[0] = zero
        cum_odd = zero  # the pieces' sum in two chains, shorter than one
        cum_even = zero
        for j in range(1, NODE_COUNT):
            width = wp.max(fit.m[j] - fit.m[j - 1], zero)
            if j == 1:
                # the first piece's sum from the unshifted value: the shift is then off the chain
                cum_odd = fma64(shift_lo, fit.v[1] - v_lo, v_lo + fit.v[1]) * width
            elif j % 2 == 1:
                cum_odd = fma64(fit.v[j - 1] + fit.v[j], width, cum_odd)
            else:
                cum_even = fma64(fit.v[j - 1] + fit.v[j], width, cum_even)
            fit.cum[j] = cum_odd + cum_even
        fit.cum_total = fit.cum[FIT_BINS]
        fit.inv_norm = wp.float64(2.0) / fit.cum_total
        return fit


    @wp.func
    def fit_invert(fit: ProductFit, u: wp.float64) -> FitDraw:
        """The mass coordinate where the CDF of the piecewise-linear w reaches u."""
        zero = wp.float64(0.0)
        target = u * fit.cum_total
        # the piece as a count of nodes below the target: cum is non-decreasing, and a count has no unpredictable branch
        j = int(0)
        for i in range(1, FIT_BINS):
            j += wp.where(fit.cum[i] < target, 1, 0)
        d = FitDraw()
        d.m0 = fit.m[j]
        d.m1 = fit.m[j + 1]
        width = d.m1 - d.m0
        v0 = fit.v[j]
        v1 = fit.v[j + 1]
        d.v0 = v0
        d.slope = zero
        if width > zero:
            d.slope = (v1 - v0) / width
        # the offset into the piece solves v0 d + (v1 - v0) d^2 / (2 width) = area, and
        # excess = 2 area >= 0: cum[j] < target for the piece counted (cum[0] = 0). By the root that
        # does not cancel, multiplied through by the width: offset = excess width / (v0 width + root).
        # No clamp waits on excess: where rounding puts it a hair past the piece's own, the offset
        # ends a hair past the piece, and the density reads the next piece there, as the pdf function does
        excess = target - fit.cum[j]
        d.base_w = v0 * width
        d.excess_w = excess * width
        d.disc = wp.max(fma64((v1 - v0) * width, excess, d.base_w * d.base_w), zero)
        d.root = wp.sqrt(d.disc)
        m_den = d.base_w + d.root
        d.m_num = fma64(d.m0, m_den, d.excess_w)
        # m_den > 0 but for degenerate input (values are positive, and a piece that is drawn has a width);
        # draw_to_s then takes the piece's start
        d.m = wp.min(d.m_num / m_den, d.m1)
        return d


    @wp.func
    def draw_to_s(fit: ProductFit, fr: SegmentFrame, d: FitDraw) -> FitDraw:
        """Map the drawn mass coordinate through the base's inverse CDF."""
        zero = wp.float64(0.0)
        out = d
        out.inv_r = zero
        out.s = fit.s_hi
        d2 = fr.dist * fr.dist
        if not (d.base_w + d.root > zero):
            out.m_num = d.m0
            out.m = d.m0
            out.base_w = wp.float64(1.0)
            out.excess_w = zero
            out.root = zero
            out.disc = zero
        if fr.isotropic != 0:
            half_tan = wp.tan(wp.float64(0.5) * out.m)
            den = fr.dist * (wp.float64(1.0) - half_tan * half_tan) - wp.float64(2.0) * fit.s_lo * half_tan
            if den > zero:
                out.s = wp.min(fit.s_lo + wp.float64(2.0) * half_tan * (d2 + fit.s_lo * fit.s_lo) / den, fit.s_hi)
            return out
        # n_lo sin(alpha) - f_lo (1 - cos(alpha)) = m is a quadratic in tau = tan(alpha / 2), and from tau,
        # s - s_lo = 2 tau (D^2 + s_lo^2) / (D (1 - tau^2) - 2 s_lo tau). With m = m_num / m_den,
        # tau = m_num / g, g = n_lo m_den + sqrt((n_lo m_den)^2 - m_num (m_num + 2 f_lo m_den)): the
        # fit's inversion and the base's together take one division
        two = wp.float64(2.0)
        # m_den = w0 + R, m_num = M0 + m0 R and n_lo m_den = N0 + n_lo R are linear in the fit's root R,
        # and R^2 = disc: the base's discriminant is Q + P R, all but one multiply-add of it computed
        # while R's square root is
        w0 = out.base_w
        m0 = out.m0
        root = out.root
        big_m0 = fma64(m0, w0, out.excess_w)
        big_n0 = fit.n_lo * w0
        big_s0 = fma64(two * fit.f_lo, w0, big_m0)  # m_num + 2 f_lo m_den = S0 + S1 R
        big_s1 = fma64(two, fit.f_lo, m0)
        p_coef = fma64(two * fit.n_lo, big_n0, -fma64(big_m0, big_s1, m0 * big_s0))
        q_coef = fma64(fma64(-m0, big_s1, fit.n_lo * fit.n_lo), out.disc, fma64(big_n0, big_n0, -big_m0 * big_s0))
        disc2 = wp.max(fma64(p_coef, root, q_coef), zero)
        root2 = wp.sqrt(disc2)
        n_den = fma64(fit.n_lo, root, big_n0)
        m_num = out.m_num
        m_num2 = m_num * m_num
        # g = n_den + root2 and root2^2 = disc2: g^2 - m_num^2, -2 s_lo m_num g and 2 (D^2 + s_lo^2) m_num g
        # are each one multiply-add after root2
        g2_less = fma64(two * n_den, root2, fma64(n_den, n_den, disc2) - m_num2)
        c_lo = two * fit.s_lo * m_num
        c_k = two * (d2 + fit.s_lo * fit.s_lo) * m_num
        den = fma64(fr.dist, g2_less, -fma64(c_lo, root2, c_lo * n_den))
        if den > zero:
            out.s = wp.min(fit.s_lo + fma64(c_k, root2, c_k * n_den) / den, fit.s_hi)
            # cos(theta) = den / (r_lo (g^2 + m_num^2)), and 1 / r = cos(theta) / D
            out.inv_r = den / (fr.dist * fit.r_lo * fma64(two, m_num2, g2_less))
        return out


    @wp.func
    def fit_weight(fit: ProductFit, m: wp.float64) -> wp.float64:
        """w at the mass coordinate m, unnormalised."""
        j = int(0)
        for i in range(1, FIT_BINS):
            j += wp.where(fit.m[i] < m, 1, 0)
        m0 = fit.m[j]
        width = fit.m[j + 1] - m0
        v0 = fit.v[j]
        lerp = wp.float64(0.0)
        if width > wp.float64(0.0):
            lerp = (fit.v[j + 1] - v0) * wp.min(wp.max(m - m0, wp.float64(0.0)), width) / width
        return v0 + lerp


    @wp.func
    def fitted_density_at(fr: SegmentFrame, fit: ProductFit, t: wp.float32, draw: FitDraw) -> wp.vec2d:
        """(p_base(t) w(m(t)), G over it) at a float32 t; samplers and pdf functions share it.

        G over the density is 1 / (D w(m) inv_norm) for both bases: the cosine and 1 / r^2 of
        point-normal's density, and equi-angular's 1 / r^2, are G's own factors.

        A sampler passes the draw that t rounds. Where the rounding step is under
        1e-6 of the distance to the light and stays in the drawn piece, N is taken
        exactly at t and r^-3 and w to first order in the step, from the draw's own
        values (the second order is 1e-12 of the density, below float32's
        rounding): the step then meets a single multiply-add, and the rest waits on
        no part of the rounding. Otherwise, and for a pdf function (no_draw()),
        everything is computed outright.
        """
        zero = wp.float64(0.0)
        if not in_support(fr, fit.s_lo, fit.s_hi, t) or t >= wp.float32(wp.inf):
            return wp.vec2d(zero, zero)
        s_t = wp.float64(t) - fr.delta
        if draw.inv_r > zero and s_t >= fit.s_lo and s_t <= fit.s_hi:
            step = s_t - draw.s
            inv_r2 = draw.inv_r * draw.inv_r
            scale = fr.dist * inv_r2 * draw.inv_r * fit.inv_norm
            # dm/ds = N D / r^3 at the draw, and w there
            rate = wp.max(fma64(fr.b, draw.s, fr.a * fr.dist), zero) * fr.dist * inv_r2 * draw.inv_r
            w_drawn = fma64(draw.slope, draw.m - draw.m0, draw.v0)
            m = fma64(rate, step, draw.m)
            if wp.abs(step) * draw.inv_r <= ROUNDING_STEP_MAX and m >= draw.m0 and m <= draw.m1:
                # D r^-3 w inv_norm = scale (w + (w d ln r^-3 / ds + dw/ds) step), d ln r^-3 / ds = -3 s / r^2
                at_draw = scale * w_drawn
                slope = scale * fma64(wp.float64(-3.0) * draw.s * inv_r2, w_drawn, draw.slope * rate)
                density = wp.max(fma64(fr.b, s_t, fr.a * fr.dist), zero) * fma64(slope, step, at_draw)
                if not (density > zero):
                    return wp.vec2d(zero, zero)
                w_t = fma64(draw.slope * rate, step, w_drawn)  # w at m(t), to the same first order
                return wp.vec2d(density, wp.float64(1.0) / (fr.dist * w_t * fit.inv_norm))
        s = support_point(fr, fit.s_lo, fit.s_hi, t)
        step = s - draw.s
        r2 = fma64(fr.dist, fr.dist, s * s)
        r = wp.sqrt(r2)
        # dm/ds: N D / r^2 for the point-normal base, D / r^2 (d theta / ds) for a point emitter
        base = zero
        m = zero
        if fr.isotropic == 0:
            base = wp.max(fr.a * fr.dist + fr.b * s, zero) * fr.dist / (r * r2)
            m = normal_mass_between(fit, half_angle_parts(fit, fr, s, r))
        else:
            base = fr.dist / r2
            if draw.m >= zero and wp.abs(step) <= ROUNDING_STEP_MAX * r:
                m = draw.m + base * step
            else:
                m = angle_span(fr.dist, fit.s_lo, s)
        if not (base > zero):
            return wp.vec2d(zero, zero)
        w_m = fit_weight(fit, m)
        if not (w_m > zero):
            return wp.vec2d(zero, zero)
        return wp.vec2d(base * w_m * fit.inv_norm, wp.float64(1.0) / (fr.dist * w_m * fit.inv_norm))


    @wp.func(inline=True)
    def sample_fit(fr: SegmentFrame, ray: RaySegment, u: wp.float32) -> DistanceSample:
        """A draw from the fit on the lit range of ``fr`` (lit), and its density."""
        fit = build_fit(fr)
        if not (fit.cum_total > wp.float64(0.0)):
            return no_sample(ray)
        draw = draw_to_s(fit, fr, fit_invert(fit, wp.float64(u)))
        if draw.s >= F64_INF:
            return no_sample(ray)  # the point at infinity, where nothing scatters
        t = to_ray_t(fr, draw.s, ray)
        dw = fitted_density_at(fr, fit, t, draw)
        return DistanceSample(t=t, pdf=wp.float32(dw[0]), weight=wp.float32(dw[1]))


    @wp.func(inline=True)
    def pdf_fit(fr: SegmentFrame, t: wp.float32) -> wp.float32:
        fit = build_fit(fr)
        if not (fit.cum_total > wp.float64(0.0)):
            return wp.float32(0.0)
        return wp.float32(fitted_density_at(fr, fit, t, no_draw())[0])


    @wp.func
    def sample_fitted_product(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
        """rho . T . N+: point-normal (equi-angular for a point emitter) warped by a piecewise-linear fit of rho . T."""
        fr = make_frame(ray, light, medium)
        if fr.lit == 0:
            return no_sample(ray)
        return sample_fit(fr, ray, u)


    @wp.func
    def pdf_fitted_product(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
        fr = make_frame(ray, light, medium)
        if fr.lit == 0:
            return wp.float32(0.0)
        return pdf_fit(fr, t)


    @wp.func
    def sample_fitted_product_adaptive(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
        """fitted_product, or N alone where rho . T is nearly flat over the lit range (``fit_cannot_pay``)."""
        fr = make_frame(ray, light, medium)
        if fr.lit == 0:
            return no_sample(ray)
        if fit_cannot_pay(fr):
            return point_normal_on(fr, ray, fr.s_lo, fr.s_hi, u)
        return sample_fit(fr, ray, u)


    @wp.func
    def pdf_fitted_product_adaptive(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
        fr = make_frame(ray, light, medium)
        if fr.lit == 0:
            return wp.float32(0.0)
        if fit_cannot_pay(fr):
            return point_normal_pdf_on(fr, fr.s_lo, fr.s_hi, t)
        return pdf_fit(fr, t)


    return SimpleNamespace(
        FIT_BINS=FIT_BINS,
        NODE_COUNT=NODE_COUNT,
        ProductFit=ProductFit,
        build_fit=build_fit,
        sample_fitted_product=sample_fitted_product,
        pdf_fitted_product=pdf_fitted_product,
        sample_fitted_product_adaptive=sample_fitted_product_adaptive,
        pdf_fitted_product_adaptive=pdf_fitted_product_adaptive,
    )


_DEFAULT = fitted_technique(FIT_BINS)
ProductFit = _DEFAULT.ProductFit
build_fit = _DEFAULT.build_fit
sample_fitted_product = _DEFAULT.sample_fitted_product
pdf_fitted_product = _DEFAULT.pdf_fitted_product
sample_fitted_product_adaptive = _DEFAULT.sample_fitted_product_adaptive
pdf_fitted_product_adaptive = _DEFAULT.pdf_fitted_product_adaptive
