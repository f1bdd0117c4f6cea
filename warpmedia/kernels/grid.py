"""Grid media on the device: majorant walks, ratio tracking and delta tracking through a density grid.

In the grid's box coordinates q (index space, shifted so that the box is
[0, n - 1]^3, the medium's boundary; outside it the density is zero):

- ``majorant_begin`` / ``majorant_next``: the ray's majorant segments, a 3-D DDA
  through the majorant grid (pbrt-v4's ``DDAMajorantIterator``); the ray
  parameter is the world ray's, since the map to box coordinates is affine;
- ``grid_transmittance``: the RGB transmittance by a telescoping series of
  ray-marched estimates (Misso et al. 2022, as Cycles 5 estimates it): the
  DDA's blocks are merged into segments of residual optical depth at least 1,
  and each segment's transmittance is exp(-depth) marched at k points, k its
  residual depth, plus one randomly chosen debiasing term of a geometric order.
  Unbiased, and of far less variance per density lookup than ratio tracking
  (benchmarks/results/heterogeneous.md);
- ``grid_flight``: delta tracking with one scalar majorant for the three
  channels (max over RGB of sigma_t times the block's density), and the
  null-collision weights that keep it unbiased for chromatic media;
- ``grid_emission``: the emission seen along a segment of an emitting grid,
  an unbiased track-length estimate with ratio-tracking weights (camera rays);
  ``grid_flight`` adds up the emission its tentative collisions see (path rays);
- ``segment_control_depth``: the optical depth of the density midway between
  each block's bounds, from which camera segments take the control extinction
  their techniques sample against (any choice that depends on the ray alone
  keeps their pdf exact).

The grids and their (max, min, mean) blocks are built on upload (``device/grids.py``), with the global
medium that adds to a grid in its box (``GridDevice.base_*``); ``docs/volumes.md`` derives the estimators.
"""

import warp as wp

from ..constants import FLOAT_INF, ONE_MINUS_EPSILON
from ..device.grids import BLOCK_FLOATS
from ..device.structs import GridDevice
from .rgb import max3
from .rng import uniform

wp.set_module_options({"enable_backward": False})

# a transmittance estimate goes on by Russian roulette (survival = its largest channel) once every
# channel is below this
RATIO_TRACKING_ROULETTE = wp.constant(0.0001)
# floats per majorant block in SceneData.majorants: (max, min, mean) density, the largest emitted luminance
BLOCK_STRIDE = wp.constant(BLOCK_FLOATS)
# an emitting block is crossed with at least this many points (on average) by the emission estimate
EMISSION_POINTS_PER_BLOCK = wp.constant(4.0)
# the telescoping transmittance's debiasing order j (2^j k points) has P(j) = (1 - r) r^j, the rest of
# the mass at DEBIAS_MAX_ORDER: r < 1/2 keeps the expected cost finite (1.5 k points at r = 1/4), and
# the terms shrink as 4^-j, faster than P(j), so the variance is finite too. Cut at order 16 (P = 2e-10),
# the estimate's mean is that of the 2^16 k-point march, within ~1e-11 of T (docs/volumes.md)
DEBIAS_RATIO = wp.constant(0.25)
DEBIAS_MAX_ORDER = wp.constant(16)
# the base march's points per segment: its residual optical depth, at most this
MARCH_MAX_POINTS = wp.constant(1024)


@wp.struct
class MajorantWalk:
    """A DDA through the majorant grid along a ray, in ray parameters (pbrt-v4's DDAMajorantIterator)."""

    t: wp.float32  # where the next segment starts
    t_end: wp.float32
    cell: wp.vec3i
    step: wp.vec3i
    next_t: wp.vec3  # the ray parameter of the next block face on each axis
    delta_t: wp.vec3  # the ray parameter between block faces on each axis
    alive: wp.int32


@wp.func
def to_box(g: wp.ref[GridDevice], p: wp.vec3) -> wp.vec3:
    return g.world_to_box * p + g.box_offset


@wp.func
def grid_density(g: wp.ref[GridDevice], p: wp.vec3) -> float:
    """The trilinear density at world point p (0 outside the box)."""
    return wp.volume_sample_f(g.volume, to_box(g, p), wp.Volume.LINEAR)


@wp.func
def majorant_begin(g: wp.ref[GridDevice], o: wp.vec3, d: wp.vec3, t0: float, t1: float) -> MajorantWalk:
    """The DDA over [t0, t1] of the ray o + t d, clipped to the grid's box."""
    w = MajorantWalk()
    w.alive = 0
    qo = to_box(g, o)
    qd = g.world_to_box * d
    lo = t0
    hi = t1
    for a in range(3):
        if qd[a] == 0.0:
            if qo[a] < 0.0 or qo[a] > g.box_max[a]:
                return w
        else:
            inv = 1.0 / qd[a]
            ta = (0.0 - qo[a]) * inv
            tb = (g.box_max[a] - qo[a]) * inv
            lo = wp.max(lo, wp.min(ta, tb))
            hi = wp.min(hi, wp.max(ta, tb))
    if not (hi > lo):
        return w
    w.alive = 1
    w.t = lo
    w.t_end = hi
    u = (qo + qd * lo) / g.block  # the entry point in block units
    for a in range(3):
        c = wp.clamp(int(wp.floor(u[a])), 0, g.res[a] - 1)
        w.cell[a] = c
        if qd[a] == 0.0:
            w.step[a] = 0
            w.next_t[a] = FLOAT_INF
            w.delta_t[a] = FLOAT_INF
        else:
            dv = qd[a] / g.block  # blocks per unit of t
            face = float(c)
            if dv > 0.0:
                face = float(c + 1)
                w.step[a] = 1
            else:
                w.step[a] = -1
            w.next_t[a] = lo + (face - u[a]) / dv
            w.delta_t[a] = wp.abs(1.0 / dv)
    return w


@wp.func
def majorant_block(g: wp.ref[GridDevice], majorants: wp.array(dtype=wp.float32), w: wp.ref[MajorantWalk]):
    """(alive, t0, t1, max, min and mean density of the block on [t0, t1], the walk advanced)."""
    nxt = w
    if w.alive == 0 or not (w.t < w.t_end):
        nxt.alive = 0
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, nxt
    axis = 0
    if w.next_t[1] < w.next_t[axis]:
        axis = 1
    if w.next_t[2] < w.next_t[axis]:
        axis = 2
    t1 = wp.min(w.next_t[axis], w.t_end)
    index = BLOCK_STRIDE * (g.majorant_offset + (w.cell[0] * g.res[1] + w.cell[1]) * g.res[2] + w.cell[2])
    dmax = majorants[index]
    dmin = majorants[index + 1]
    dmean = majorants[index + 2]
    nxt.t = t1
    c = w.cell[axis] + w.step[axis]
    nxt.next_t[axis] = w.next_t[axis] + w.delta_t[axis]
    nxt.cell[axis] = c
    if c < 0 or c >= g.res[axis]:
        nxt.alive = 0  # out of the grid: this is the last segment
        nxt.t_end = t1
    return True, w.t, t1, dmax, dmin, dmean, nxt


@wp.func
def block_emission(g: wp.ref[GridDevice], majorants: wp.array(dtype=wp.float32), w: wp.ref[MajorantWalk]) -> float:
    """The largest emitted luminance in the block the walk is at (before ``majorant_block`` moves it on)."""
    index = BLOCK_STRIDE * (g.majorant_offset + (w.cell[0] * g.res[1] + w.cell[1]) * g.res[2] + w.cell[2])
    return majorants[index + 3]


@wp.func
def majorant_next(g: wp.ref[GridDevice], majorants: wp.array(dtype=wp.float32), w: wp.ref[MajorantWalk]):
    """(alive, t0, t1, max and min density on [t0, t1], the walk advanced)."""
    alive, t0, t1, dmax, dmin, dmean, nxt = majorant_block(g, majorants, w)
    return alive, t0, t1, dmax, dmin, nxt


@wp.func
def merged_segment(g: wp.ref[GridDevice], majorants: wp.array(dtype=wp.float32), w: wp.ref[MajorantWalk], sigma_max: float):
    """(alive, t0, t1, max, min, the walk advanced): consecutive blocks merged until the residual optical
    depth sigma_max (max - min) (t1 - t0) reaches 1 or the walk ends (as Cycles merges its octree's leaves).

    Fewer, longer segments: each costs at least one density lookup, which a thin one does not repay.
    """
    alive, s0, s1, dmax, dmin, nxt = majorant_next(g, majorants, w)
    if not alive:
        return False, s0, s1, dmax, dmin, nxt
    going = sigma_max * (dmax - dmin) * (s1 - s0) < 1.0
    while going:
        more, b0, b1, bmax, bmin, after = majorant_next(g, majorants, nxt)
        if more:
            nxt = after
            s1 = b1
            dmax = wp.max(dmax, bmax)
            dmin = wp.min(dmin, bmin)
            going = sigma_max * (dmax - dmin) * (s1 - s0) < 1.0
        else:
            going = wp.bool(False)
    return True, s0, s1, dmax, dmin, nxt


@wp.func
def segment_control_depth(g: wp.ref[GridDevice], majorants: wp.array(dtype=wp.float32), o: wp.vec3, d: wp.vec3, t0: float, t1: float) -> float:
    """The optical depth over [t0, t1] of the density midway between each block's minorant and majorant."""
    w = majorant_begin(g, o, d, t0, t1)
    depth = float(0.0)
    alive = w.alive != 0
    while alive:
        alive, s0, s1, dmax, dmin, w = majorant_next(g, majorants, w)
        if alive:
            depth = depth + 0.5 * (dmax + dmin) * (s1 - s0)
    return depth


@wp.func
def debias_order(u: float):
    """(j, P(j)): the telescoping series' debiasing order, geometric with ratio DEBIAS_RATIO, cut at DEBIAS_MAX_ORDER."""
    j = int(wp.floor(wp.log(1.0 - u) / wp.log(DEBIAS_RATIO)))  # P(J >= j) = r^j
    if j >= DEBIAS_MAX_ORDER:
        return DEBIAS_MAX_ORDER, wp.pow(DEBIAS_RATIO, float(DEBIAS_MAX_ORDER))
    return j, (1.0 - DEBIAS_RATIO) * wp.pow(DEBIAS_RATIO, float(j))


@wp.func
def optical_transmittance(sigma_t: wp.vec3, density_length: float) -> wp.vec3:
    """exp(-sigma_t * density_length), per channel."""
    return wp.vec3(wp.exp(-sigma_t[0] * density_length), wp.exp(-sigma_t[1] * density_length), wp.exp(-sigma_t[2] * density_length))


@wp.func
def base_transmittance(g: wp.ref[GridDevice], length: float) -> wp.vec3:
    """The transmittance over ``length`` of the global medium that fills the grid's box too (1 without one)."""
    one = wp.vec3(1.0, 1.0, 1.0)
    if g.base_medium < 0:
        return one
    st = g.base_sigma_t
    if length >= FLOAT_INF:
        return wp.vec3(wp.where(st[0] > 0.0, 0.0, 1.0), wp.where(st[1] > 0.0, 0.0, 1.0), wp.where(st[2] > 0.0, 0.0, 1.0))
    return optical_transmittance(st, length)


@wp.func
def marched_transmittance(g: wp.ref[GridDevice], o: wp.vec3, d: wp.vec3, s0: float, s1: float, k: int, u_offset: float, rng: wp.ref[wp.uint32]) -> wp.vec3:
    """An unbiased estimate of exp(-sigma_t * integral of the density over [s0, s1]): a telescoping series.

    T_m is exp(-depth) marched at m points a step apart from one random offset. With an order j of
    probability P(j) and n = 2^j, the n k points give n interleaved k-point marches, their mean T_k, two
    interleaved (n k / 2)-point marches, their mean T_half, and the full march T_full; the estimate is
    T_k + (T_full - T_half) / P(j) (T_k alone for j = 0), whose mean telescopes to the limit of T_m.
    ``u_offset`` in [0, 1): the offset (a Sobol' number); negative: from the stream.
    """
    order, p_order = debias_order(uniform(rng))
    offset = u_offset
    if u_offset < 0.0:
        offset = uniform(rng)
    n = int(1)
    for i in range(order):
        n = n * 2
    h = (s1 - s0) / float(n * k)
    if order == 0:
        total = float(0.0)
        for i in range(k):
            total = total + grid_density(g, o + d * (s0 + (offset + float(i)) * h))
        return optical_transmittance(g.sigma_t, total * h)
    base = wp.vec3(0.0, 0.0, 0.0)
    even = float(0.0)  # n is even: march m's points have m's parity
    odd = float(0.0)
    for m in range(n):
        part = float(0.0)
        for i in range(k):
            part = part + grid_density(g, o + d * (s0 + (offset + float(i * n + m)) * h))
        base = base + optical_transmittance(g.sigma_t, part * h * float(n))
        if m % 2 == 0:
            even = even + part
        else:
            odd = odd + part
    full = optical_transmittance(g.sigma_t, (even + odd) * h)
    half = 0.5 * (optical_transmittance(g.sigma_t, even * 2.0 * h) + optical_transmittance(g.sigma_t, odd * 2.0 * h))
    return base / float(n) + (full - half) / p_order


@wp.func
def roulette_survival(m: float) -> float:
    """The survival probability of a transmittance estimate whose largest channel m fell below RATIO_TRACKING_ROULETTE."""
    return wp.min(m / RATIO_TRACKING_ROULETTE, 1.0)


@wp.func
def grid_transmittance(
    g: wp.ref[GridDevice], majorants: wp.array(dtype=wp.float32), o: wp.vec3, d: wp.vec3, t0: float, t1: float, u_offset: float, rng: wp.ref[wp.uint32]
) -> wp.vec3:
    """An unbiased estimate of the RGB transmittance over [t0, t1]: a telescoping march per merged segment.

    Segments of constant density (max = min) are exact; each other segment marches k = its residual
    optical depth points (``marched_transmittance``). Once every channel's magnitude is below
    RATIO_TRACKING_ROULETTE, Russian roulette (survival = the largest) decides whether to go on.
    A global medium in the box multiplies it by its own closed form over the part of [t0, t1] in the box.
    ``u_offset`` in [0, 1) is the first marched segment's offset (a Sobol' number: only one segment's,
    since the segments' estimates multiply and must stay independent); negative: every number from the stream.
    """
    tr = wp.vec3(1.0, 1.0, 1.0)
    offset = u_offset
    st_max = max3(g.sigma_t)
    w = majorant_begin(g, o, d, t0, t1)
    if w.alive != 0:
        tr = base_transmittance(g, w.t_end - w.t)
    alive = w.alive != 0 and st_max > 0.0
    while alive:
        alive, s0, s1, dmax, dmin, w = merged_segment(g, majorants, w, st_max)
        if alive and dmax > 0.0:
            residual = st_max * (dmax - dmin) * (s1 - s0)
            if residual > 0.0:
                k = int(wp.min(wp.ceil(residual), float(MARCH_MAX_POINTS)))
                tr = wp.cw_mul(tr, marched_transmittance(g, o, d, s0, s1, k, offset, rng))
                offset = -1.0
            else:
                tr = wp.cw_mul(tr, optical_transmittance(g.sigma_t, dmin * (s1 - s0)))
            m = wp.max(wp.max(wp.abs(tr[0]), wp.abs(tr[1])), wp.abs(tr[2]))
            if m < RATIO_TRACKING_ROULETTE:
                survive = roulette_survival(m)
                if m <= 0.0 or uniform(rng) >= survive:
                    return wp.vec3(0.0, 0.0, 0.0)
                tr = tr / survive
    return tr


@wp.func
def grid_emitted(g: wp.ref[GridDevice], x: wp.vec3) -> wp.vec3:
    """The emitted radiance per unit length at world point x (trilinear on the density's voxels; 0 outside)."""
    return wp.volume_sample_v(g.emission, to_box(g, x), wp.Volume.LINEAR)


@wp.func
def grid_emission(
    g: wp.ref[GridDevice], majorants: wp.array(dtype=wp.float32), o: wp.vec3, d: wp.vec3, t0: float, t1: float, rng: wp.ref[wp.uint32]
) -> wp.vec3:
    """An unbiased estimate of the emission seen over [t0, t1]: the integral of T(t0, t) Le(t) dt, per channel.

    Points of a Poisson process of rate r in each block (at least the majorant, and EMISSION_POINTS_PER_BLOCK
    over an emitting block); each adds W Le(x) / r, W the ratio-tracking transmittance of the points before
    it, and then multiplies W by 1 - sigma_t density(x) / r. E[W] at t is T(t0, t), so the sum's mean is the
    integral. Russian roulette once W is below RATIO_TRACKING_ROULETTE, as the transmittance's. A global
    medium in the box attenuates each point's emission by its closed form from where the ray enters the box.
    """
    total = wp.vec3(0.0, 0.0, 0.0)
    if g.emissive == 0:
        return total
    weight = wp.vec3(1.0, 1.0, 1.0)
    st_max = max3(g.sigma_t)
    w = majorant_begin(g, o, d, t0, t1)
    t_in = w.t
    alive = w.alive != 0
    while alive:
        emax = float(0.0)
        if w.alive != 0:
            emax = block_emission(g, majorants, w)
        alive, s0, s1, dmax, dmin, w = majorant_next(g, majorants, w)
        if alive and (emax > 0.0 or dmax > 0.0):
            rate = st_max * dmax
            if emax > 0.0:
                rate = wp.max(rate, EMISSION_POINTS_PER_BLOCK / (s1 - s0))
            t = s0 - wp.log(1.0 - uniform(rng)) / rate
            while t < s1:
                x = o + d * t
                if emax > 0.0:
                    seen = wp.cw_mul(weight, grid_emitted(g, x)) / rate
                    total = total + wp.cw_mul(seen, base_transmittance(g, t - t_in))
                weight = wp.cw_mul(weight, wp.vec3(1.0, 1.0, 1.0) - g.sigma_t * (grid_density(g, x) / rate))
                t = t - wp.log(1.0 - uniform(rng)) / rate
            m = max3(weight)
            if m < RATIO_TRACKING_ROULETTE:
                survive = roulette_survival(m)
                if m <= 0.0 or uniform(rng) >= survive:
                    return total
                weight = weight / survive
    return total


@wp.func
def real_collision(g: wp.ref[GridDevice], weight: wp.vec3, dens: float, st_mean: float, st_x_mean: float, rng: wp.ref[wp.uint32]):
    """(weight sigma_s(x) / mean(sigma_t(x)), by the global medium's phase) of a real collision where the density is dens.

    With a global medium in the box, sigma_s(x) = base sigma_s + dens sigma_s: the collision scatters by its
    phase with probability its share of mean(sigma_s(x)), else by the grid's, each part over its probability,
    so that the mean over the two is sigma_s(x) times the sigma_s-weighted mixture of the two phase functions.
    """
    if g.base_medium < 0:
        return wp.cw_mul(weight, g.sigma_s) / st_mean, False  # the density cancels
    grid_s = g.sigma_s * dens
    base_mean = (g.base_sigma_s[0] + g.base_sigma_s[1] + g.base_sigma_s[2]) / 3.0
    grid_mean = (grid_s[0] + grid_s[1] + grid_s[2]) / 3.0
    if not (base_mean + grid_mean > 0.0):
        return wp.vec3(0.0, 0.0, 0.0), False
    share = base_mean / (base_mean + grid_mean)
    w = weight / st_x_mean
    if share >= 1.0 or (share > 0.0 and uniform(rng) < share):
        return wp.cw_mul(w, g.base_sigma_s) / share, True
    return wp.cw_mul(w, grid_s) / (1.0 - share), False


@wp.func
def grid_flight(
    g: wp.ref[GridDevice], majorants: wp.array(dtype=wp.float32), o: wp.vec3, d: wp.vec3, t0: float, t1: float, u_first: float, rng: wp.ref[wp.uint32]
):
    """Delta tracking over [t0, t1]: (scattered, t, weight, emitted, by the global medium's phase).

    ``u_first`` in [0, 1) draws the first tentative collision (a Sobol' number, which it then
    stratifies), carried over empty blocks and block ends as the exponential's residual (as Cycles
    reuses its number); negative: every draw from the stream.

    At a tentative collision x (rate sigma_bar), it scatters with probability
    P = mean(sigma_t(x)) / sigma_bar, weight sigma_s(x) / mean(sigma_t(x)), else it
    goes on with weight (sigma_bar - sigma_t(x)) / (sigma_bar - mean(sigma_t(x))):
    the null-collision estimator's weights, which are 1 and the albedo for grey media.
    With no collision before t1, the weight is the product of the null weights.
    A global medium in the box adds its coefficients to sigma_t(x), sigma_s(x) and sigma_bar, and a
    real collision then scatters by its phase or the grid's (``real_collision``).
    In an emitting grid every tentative collision adds weight Le(x) / sigma_bar to ``emitted``
    (whose mean is then the emission seen up to where the flight ends), and an emitting block's
    rate is at least EMISSION_POINTS_PER_BLOCK over its length, so that no emission goes unseen.
    """
    weight = wp.vec3(1.0, 1.0, 1.0)
    emitted = wp.vec3(0.0, 0.0, 0.0)
    st_max = max3(g.sigma_t)
    st_mean = (g.sigma_t[0] + g.sigma_t[1] + g.sigma_t[2]) / 3.0
    base_max = float(0.0)
    base_mean = float(0.0)
    if g.base_medium >= 0:
        base_max = max3(g.base_sigma_t)
        base_mean = (g.base_sigma_t[0] + g.base_sigma_t[1] + g.base_sigma_t[2]) / 3.0
    first = u_first
    w = majorant_begin(g, o, d, t0, t1)
    alive = w.alive != 0 and (st_max > 0.0 or base_max > 0.0 or g.emissive != 0)
    while alive:
        emax = float(0.0)
        if g.emissive != 0 and w.alive != 0:
            emax = block_emission(g, majorants, w)
        alive, s0, s1, dmax, dmin, w = majorant_next(g, majorants, w)
        sbar = dmax * st_max + base_max
        if emax > 0.0:
            sbar = wp.max(sbar, EMISSION_POINTS_PER_BLOCK / (s1 - s0))
        if alive and sbar > 0.0:
            u = first
            if first < 0.0:
                u = uniform(rng)
            t = s0 - wp.log(1.0 - u) / sbar
            if first >= 0.0:
                first = -1.0
                if t >= s1:
                    # past this block: the same number, as the residual of the exponential beyond it
                    first = wp.min(1.0 - (1.0 - u) * wp.exp(sbar * (s1 - s0)), ONE_MINUS_EPSILON)
                    first = wp.max(first, 0.0)
            while t < s1:
                x = o + d * t
                if emax > 0.0:
                    emitted = emitted + wp.cw_mul(weight, grid_emitted(g, x)) / sbar
                dens = grid_density(g, x)
                st_x_mean = base_mean + dens * st_mean
                if uniform(rng) < st_x_mean / sbar:
                    real_w, by_base = real_collision(g, weight, dens, st_mean, st_x_mean, rng)
                    return True, t, real_w, emitted, by_base
                st_x = g.sigma_t * dens
                if g.base_medium >= 0:
                    st_x = st_x + g.base_sigma_t
                weight = wp.cw_mul(weight, wp.vec3(sbar, sbar, sbar) - st_x) / (sbar - st_x_mean)
                t = t - wp.log(1.0 - uniform(rng)) / sbar
    return False, t1, weight, emitted, False
