"""The backward pass: a camera sample replayed, its parameter gradients added to a ``GradientData``.

Path replay (Vicini et al. 2021) in constant memory. Each camera sample is run
twice with the same random numbers: a primal run gives its radiance, split in
the camera walk's part (single scattering, emitters and surfaces seen) and the
continued path's; the adjoint run walks the same path again and, at every
factor of the estimate, adds dL/dI times the radiance that factor multiplies
times the factor's log-derivative. That radiance is "what is left": the
sample's total less what the walk has gathered before the factor. Nothing of
the path is stored.

Sampling is not differentiated. Every pdf (the technique's distance density,
the light choice, free flight, HG and cosine sampling, Russian roulette, MIS
weights) is held at the current parameters, so each technique's gradient
estimate is unbiased wherever its pdf is positive where the integrand's
derivative is: product techniques included.

Each estimate here is written as a function with a ``scatter`` flag, run the
same way (the same random numbers) in both runs; with ``scatter`` it also adds
its factors' gradients, ``adj`` being dL/dI times everything the factor
multiplies (the factor itself included). Where that is only known after the
estimate (a single-scattering term's own transmittances), the estimate is run
once for its value and replayed from a copy of the random state to scatter.

Grid media are differentiated by differential ratio tracking (Nimier-David et
al. 2022) at the block's bound times ``1 + MAJORANT_MARGIN``, with a floor
(``GradientData.grid_floor``) so that a trainable grid's empty voxels get a
gradient. The proof, and the limits (no gradient to empty voxels from multiple
scattering; the dome, textured mesh lights and surfaces carry no parameters),
are in docs/gradients.md.
"""

import warp as wp

import warpmedia.sampling as ws

from ..constants import FLOAT_INF, INV_PI
from ..device.gradients import GradientData
from ..device.structs import COUNTER_CROSSINGS, COUNTER_NONFINITE, LIGHT_DISTANT, LIGHT_DOME, GridDevice, SceneData
from .camera import CameraSample, camera_numbers, camera_ray, sample_state
from .dome import dome_radiance
from .geometry import facing_normal, occluded, offset_along
from .grid import (
    EMISSION_POINTS_PER_BLOCK,
    RATIO_TRACKING_ROULETTE,
    MajorantWalk,
    block_emission,
    grid_density,
    grid_emitted,
    majorant_begin,
    majorant_next,
    roulette_survival,
    segment_control_depth,
    to_box,
)
from .bsdf import LOBE_NONE, Bsdf, BsdfSample, eval_bsdf, is_broad, pdf_bsdf, sample_bsdf
from .integrator import (
    ROULETTE_MAX_SURVIVAL,
    ROULETTE_MIN_SURVIVAL,
    VERTEX_ESCAPED,
    VERTEX_MEDIUM,
    VERTEX_SURFACE,
    PathVertex,
    clip_to_seen_light,
    escaped_vertex,
    grid_scattering_vertex,
    lit_interval,
    mis_weight,
    near_light,
    near_light_sample,
    near_reach,
    sample_density,
    power_heuristic,
    scatter_density,
    scattering_vertex,
    segment_numbers_of,
    surface_vertex,
)
from .lights import (
    LightSample,
    cone_factor,
    first_visible_light,
    direction_to_light,
    distant_radiance_seen,
    dome_light_pdf,
    light_geometry,
    choose_light,
    point_query,
    reads_maps,
    sample_light,
    sample_light_from,
    sample_mapped_light,
    segment_query,
)
from .medium import (
    MAX_CROSSINGS,
    SEGMENT_BOUNDARY,
    SEGMENT_ESCAPE,
    SEGMENT_SURFACE,
    FreeFlight,
    MediumSegment,
    begin_free_flight,
    flight_through,
    grid_of,
    segment_transmittance,
    walk_begin,
    walk_next_segment,
)
from .qmc import PixelSample, segment_numbers, surface_numbers
from .render_kernel import distance_choice
from .rgb import all_finite, max3, mean3
from .rng import skip_draws, uniform, uniform3
from .scattering import medium_params
from .surface import bsdf_at, cosine_direction, is_layered, lambert_cosine, mapped_normal, shading_normal, surface_albedo, surface_emission

wp.set_module_options({"enable_backward": False})

# the tracking rate of the backward pass: a block's bound times 1 + this (every null factor stays above 0.2)
MAJORANT_MARGIN = wp.constant(0.25)
# a trainable grid's single-scattering delta tracking scatters with at least this probability per collision
REAL_COLLISION_FLOOR = wp.constant(0.1)

_CACHE = {}


# ---------------------------------------------------------------------------
# small pieces
# ---------------------------------------------------------------------------


@wp.func
def hg_dlog_g(cos_theta: float, g: float) -> float:
    """d log HG(cos_theta; g) / dg, for the HG of ``ws.hg_eval`` (the same clamp of its denominator)."""
    denom = wp.max(1.0 + g * g - 2.0 * g * cos_theta, 1.0e-12)
    return -2.0 * g / (1.0 - g * g) - 3.0 * (g - cos_theta) / denom


@wp.func
def phase_score_root(o: wp.vec3, d: wp.vec3, y: wp.vec3, g: float) -> float:
    """The t past which d log HG / dg, seen from o + t d toward y, changes sign: where cos = g (5 - g^2) / (3 + g^2)."""
    along = wp.dot(y - o, d)
    h = wp.length(y - (o + d * along))
    c = g * (5.0 - g * g) / (3.0 + g * g)
    return along - h * c / wp.sqrt(1.0 - c * c)


@wp.func
def is_zero(v: wp.vec3) -> wp.bool:
    return v[0] == 0.0 and v[1] == 0.0 and v[2] == 0.0


@wp.func
def sum3(v: wp.vec3) -> float:
    return v[0] + v[1] + v[2]


@wp.func
def safe_div(a: wp.vec3, b: wp.vec3) -> wp.vec3:
    """a / b per channel, 0 where b is 0."""
    return wp.vec3(wp.where(b[0] != 0.0, a[0] / b[0], 0.0), wp.where(b[1] != 0.0, a[1] / b[1], 0.0), wp.where(b[2] != 0.0, a[2] / b[2], 0.0))


@wp.func
def voxel_corner(shape: wp.vec3i, q: wp.vec3, corner: int):
    """(flat index, trilinear weight) of the corner-th of the 8 voxels around box point q; index -1 outside the grid."""
    fx = wp.floor(q[0])
    fy = wp.floor(q[1])
    fz = wp.floor(q[2])
    a = (corner >> 2) & 1
    b = (corner >> 1) & 1
    c = corner & 1
    i = int(fx) + a
    j = int(fy) + b
    k = int(fz) + c
    if i < 0 or i >= shape[0] or j < 0 or j >= shape[1] or k < 0 or k >= shape[2]:
        return -1, 0.0
    tx = q[0] - fx
    ty = q[1] - fy
    tz = q[2] - fz
    w = wp.where(a == 1, tx, 1.0 - tx) * wp.where(b == 1, ty, 1.0 - ty) * wp.where(c == 1, tz, 1.0 - tz)
    return (i * shape[1] + j) * shape[2] + k, w


@wp.func
def scatter_voxels(grads: wp.ref[GradientData], gi: int, g: wp.ref[GridDevice], p: wp.vec3, amount: float):
    """Add amount x (the trilinear weight of each voxel at world point p) to a trainable grid's voxels."""
    base = grads.grid_voxels[gi]
    if base < 0 or amount == 0.0:
        return
    shape = grads.grid_shape[gi]
    q = to_box(g, p)
    for corner in range(8):
        index, w = voxel_corner(shape, q, corner)
        if index >= 0:
            wp.atomic_add(grads.d_density, base + index, amount * w)


@wp.func
def scatter_emitted(grads: wp.ref[GradientData], gi: int, g: wp.ref[GridDevice], p: wp.vec3, amount: wp.vec3):
    """Add amount x (the trilinear weight of each voxel at world point p) to dL/d(emitted radiance) of a trainable emission."""
    base = grads.emission_voxels[gi]
    if base < 0:
        return
    shape = grads.grid_shape[gi]
    q = to_box(g, p)
    for corner in range(8):
        index, w = voxel_corner(shape, q, corner)
        if index >= 0:
            wp.atomic_add(grads.d_emitted, base + index, amount * w)


@wp.func
def scatter_real_collision(scene: wp.ref[SceneData], grads: wp.ref[GradientData], gi: int, medium: int, p: wp.vec3, dens: float, adj: wp.vec3):
    """The gradient of a grid's sigma_s(p) = sigma_s0 density(p) as a factor of everything ``adj`` weighs."""
    sig = scene.grids[gi].sigma_s
    wp.atomic_add(grads.d_sigma_s, medium, safe_div(adj, sig))
    if dens > 0.0:
        scatter_voxels(grads, gi, scene.grids[gi], p, sum3(adj) / dens)


# ---------------------------------------------------------------------------
# transmittance and free flight, differentiable
# ---------------------------------------------------------------------------


@wp.func
def grid_transmittance_g(
    scene: wp.ref[SceneData], grads: wp.ref[GradientData], gi: int, medium: int, o: wp.vec3, d: wp.vec3, t0: float, t1: float, adj: wp.vec3, scatter: wp.bool, rng: wp.ref[wp.uint32]
) -> wp.vec3:
    """Residual ratio tracking over [t0, t1] at the backward pass's rate, and with ``scatter`` its gradient.

    Factor k of the estimate is 1 - sigma_t0 (density(x_k) - control) / rate; the control
    (the block's minimum) and the rate are held, so d log f_k is the factor's own derivative
    over it, and the control's exp(-sigma_t0 control ds) gives -control ds per channel.
    """
    g = scene.grids[gi]
    st = g.sigma_t
    st_max = max3(st)
    scale = wp.where(st_max > 0.0, st_max, 1.0)
    floor = grads.grid_floor[gi]
    trainable = grads.grid_voxels[gi] >= 0
    tr = wp.vec3(1.0, 1.0, 1.0)
    d_st = wp.vec3(0.0, 0.0, 0.0)  # the sum of d log(factor) / d sigma_t0, per channel
    w = majorant_begin(g, o, d, t0, t1)
    alive = w.alive != 0
    while alive:
        alive, s0, s1, dmax, dmin, w = majorant_next(g, scene.majorants, w)
        if alive:
            ds = s1 - s0
            control = st * (dmin * ds)
            tr = wp.cw_mul(tr, wp.vec3(wp.exp(-control[0]), wp.exp(-control[1]), wp.exp(-control[2])))
            d_st = d_st - wp.vec3(dmin * ds, dmin * ds, dmin * ds)
            rate = scale * ((dmax - dmin) * (1.0 + MAJORANT_MARGIN) + floor)
            if rate > 0.0:
                t = s0 - wp.log(1.0 - uniform(rng)) / rate
                while t < s1:
                    x = o + d * t
                    residual = grid_density(g, x) - dmin
                    f = wp.vec3(1.0, 1.0, 1.0) - st * (residual / rate)
                    tr = wp.cw_mul(tr, f)
                    if scatter:
                        d_st = d_st - wp.cw_div(wp.vec3(residual, residual, residual), f) / rate
                        if trainable:
                            scatter_voxels(grads, gi, g, x, -sum3(wp.cw_div(wp.cw_mul(adj, st), f)) / rate)
                    t = t - wp.log(1.0 - uniform(rng)) / rate
            m = max3(tr)
            if m < RATIO_TRACKING_ROULETTE:
                # Russian roulette, its survival held: a path it ends has no value and no gradient
                survive = roulette_survival(m)
                if m <= 0.0 or uniform(rng) >= survive:
                    return wp.vec3(0.0, 0.0, 0.0)
                tr = tr / survive
    if scatter:
        wp.atomic_add(grads.d_sigma_t, medium, wp.cw_mul(adj, d_st))
    return tr


@wp.func
def block_emits(grads: wp.ref[GradientData], gi: int, g: wp.ref[GridDevice], majorants: wp.array(dtype=wp.float32), w: wp.ref[MajorantWalk]) -> wp.bool:
    """Whether the block the walk is at needs points for its emission (EMISSION_POINTS_PER_BLOCK over its length):
    where it emits, or everywhere in a trainable emission, whose voxels of 0 then get their gradient."""
    if g.emissive == 0 or w.alive == 0:
        return False
    return block_emission(g, majorants, w) > 0.0 or grads.emission_voxels[gi] >= 0


@wp.func
def tracking_rate(scale: float, dmax: float, floor: float, emits: wp.bool, s0: float, s1: float) -> float:
    """The backward pass's rate of points over a block [s0, s1]: its bound times 1 + MAJORANT_MARGIN plus the
    trainable floor (times sigma_t0's largest channel, ``scale``), and EMISSION_POINTS_PER_BLOCK over its length where it emits."""
    rate = scale * (dmax * (1.0 + MAJORANT_MARGIN) + floor)
    if emits and s1 > s0:
        rate = wp.max(rate, EMISSION_POINTS_PER_BLOCK / (s1 - s0))
    return rate


@wp.func
def grid_emission_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    gi: int,
    medium: int,
    o: wp.vec3,
    d: wp.vec3,
    t0: float,
    t1: float,
    adj: wp.vec3,
    total: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """``grid.grid_emission`` at the backward pass's rates; with ``scatter`` (``total`` its primal run's value,
    ``adj`` dL/dI times the throughput it is seen through) its gradient.

    Point k adds W_k Le(x_k) / rate, W_k the product of the null factors f_j = 1 - sigma_t0 density(x_j) / rate
    before it: Le's voxels get adj W_k / rate (trilinear), and each f_j's d log multiplies the points after it,
    ``total`` less what the points up to j added.
    """
    g = scene.grids[gi]
    st = g.sigma_t
    st_max = max3(st)
    scale = wp.where(st_max > 0.0, st_max, 1.0)
    floor = grads.grid_floor[gi]
    trainable = grads.grid_voxels[gi] >= 0
    gathered = wp.vec3(0.0, 0.0, 0.0)
    weight = wp.vec3(1.0, 1.0, 1.0)
    d_st = wp.vec3(0.0, 0.0, 0.0)  # dL/d sigma_t0
    w = majorant_begin(g, o, d, t0, t1)
    alive = w.alive != 0
    while alive:
        emits = block_emits(grads, gi, g, scene.majorants, w)
        alive, s0, s1, dmax, dmin, w = majorant_next(g, scene.majorants, w)
        rate = tracking_rate(scale, dmax, floor, emits, s0, s1)
        if alive and rate > 0.0:
            t = s0 - wp.log(1.0 - uniform(rng)) / rate
            while t < s1:
                x = o + d * t
                if emits:
                    gathered = gathered + wp.cw_mul(weight, grid_emitted(g, x)) / rate
                    if scatter:
                        scatter_emitted(grads, gi, g, x, wp.cw_mul(adj, weight) / rate)
                dens = grid_density(g, x)
                f = wp.vec3(1.0, 1.0, 1.0) - st * (dens / rate)
                weight = wp.cw_mul(weight, f)
                if scatter:
                    after = wp.cw_mul(adj, total - gathered)
                    d_st = d_st - wp.cw_div(after * dens, f) / rate
                    if trainable:
                        scatter_voxels(grads, gi, g, x, -sum3(wp.cw_div(wp.cw_mul(after, st), f)) / rate)
                t = t - wp.log(1.0 - uniform(rng)) / rate
            m = max3(weight)
            if m < RATIO_TRACKING_ROULETTE:
                survive = roulette_survival(m)
                if m <= 0.0 or uniform(rng) >= survive:
                    alive = wp.bool(False)
                else:
                    weight = weight / survive
    if scatter:
        wp.atomic_add(grads.d_sigma_t, medium, d_st)
    return gathered


@wp.func
def grid_flight_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    gi: int,
    medium: int,
    o: wp.vec3,
    d: wp.vec3,
    t0: float,
    t1: float,
    real_floor: float,
    adj: wp.vec3,
    emit_adj: wp.vec3,
    gather: wp.bool,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
):
    """Delta tracking over [t0, t1] at the backward pass's rate: (scattered, t, weight, density at t, emitted).

    A collision scatters with probability P = max(density sigma_t0_mean / rate, real_floor),
    weight sigma_s0 density / (rate P), of which the weight returned leaves out sigma_s0 density
    (the caller's factor); else it goes on with weight (rate - sigma_t0 density) / (rate (1 - P)).
    With ``gather`` every tentative collision adds weight Le / rate to ``emitted`` (as ``grid.grid_flight``).
    With ``scatter`` the gradients are added: ``adj`` weighs all after the flight's start (its emission
    included), ``emit_adj`` the emission (dL/dI times the throughput it is seen through).
    """
    g = scene.grids[gi]
    st = g.sigma_t
    st_max = max3(st)
    st_mean = mean3(st)
    scale = wp.where(st_max > 0.0, st_max, 1.0)
    floor = grads.grid_floor[gi]
    trainable = grads.grid_voxels[gi] >= 0
    weight = wp.vec3(1.0, 1.0, 1.0)
    emitted = wp.vec3(0.0, 0.0, 0.0)
    d_st = wp.vec3(0.0, 0.0, 0.0)  # dL/d sigma_t0
    w = majorant_begin(g, o, d, t0, t1)
    alive = w.alive != 0
    while alive:
        emits = gather and block_emits(grads, gi, g, scene.majorants, w)
        alive, s0, s1, dmax, dmin, w = majorant_next(g, scene.majorants, w)
        rate = tracking_rate(scale, dmax, floor, emits, s0, s1)
        if alive and rate > 0.0:
            t = s0 - wp.log(1.0 - uniform(rng)) / rate
            while t < s1:
                x = o + d * t
                if emits:
                    emitted = emitted + wp.cw_mul(weight, grid_emitted(g, x)) / rate
                    if scatter:
                        scatter_emitted(grads, gi, g, x, wp.cw_mul(emit_adj, weight) / rate)
                dens = grid_density(g, x)
                p = wp.max(dens * st_mean / rate, real_floor)
                if uniform(rng) < p:
                    if scatter:
                        wp.atomic_add(grads.d_sigma_t, medium, d_st)
                    return True, t, weight / (rate * p), dens, emitted
                f = wp.vec3(rate, rate, rate) - st * dens
                weight = wp.cw_mul(weight, f) / (rate * (1.0 - p))
                if scatter:
                    # f multiplies everything after the flight's start but the emission gathered up to here
                    after = adj - wp.cw_mul(emit_adj, emitted)
                    d_st = d_st - wp.cw_div(after * dens, f)
                    if trainable:
                        scatter_voxels(grads, gi, g, x, -sum3(wp.cw_div(wp.cw_mul(after, st), f)))
                t = t - wp.log(1.0 - uniform(rng)) / rate
    if scatter:
        wp.atomic_add(grads.d_sigma_t, medium, d_st)
    return False, t1, weight, 0.0, emitted


@wp.func
def transmittance_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    medium: wp.int32,
    o: wp.vec3,
    d: wp.vec3,
    t0: float,
    t1: float,
    length: float,
    adj: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """The RGB transmittance over [t0, t1] (``medium.transmittance_over``), and with ``scatter`` its gradient."""
    if medium < 0:
        return wp.vec3(1.0, 1.0, 1.0)
    gi = grid_of(scene, medium)
    if gi >= 0:
        return grid_transmittance_g(scene, grads, gi, medium, o, d, t0, t1, adj, scatter, rng)
    if scatter and length < FLOAT_INF:
        wp.atomic_add(grads.d_sigma_t, medium, -adj * length)
    return segment_transmittance(scene, medium, length)


@wp.func
def shadow_transmittance_g(
    scene: wp.ref[SceneData], grads: wp.ref[GradientData], x: wp.vec3, medium: wp.int32, d: wp.vec3, dist: float, adj: wp.vec3, scatter: wp.bool, rng: wp.ref[wp.uint32]
) -> wp.vec3:
    """``medium.shadow_transmittance`` at the backward pass's rates; with ``scatter`` (a replay of an
    unoccluded ray, whose occlusion test it skips) its gradient."""
    zero = wp.vec3(0.0, 0.0, 0.0)
    reach = dist * (1.0 - 2.0 * scene.epsilon)
    if not scatter:
        if occluded(scene, x, d, reach):
            return zero
    if scene.has_boundaries == 0:
        return transmittance_g(scene, grads, medium, x, d, 0.0, reach, reach, adj, scatter, rng)
    tr = wp.vec3(1.0, 1.0, 1.0)
    walk = walk_begin(x, d, 0.0, reach, medium, 1)
    for crossing in range(MAX_CROSSINGS):
        seg, walk = walk_next_segment(scene, walk)
        seg_tr = transmittance_g(scene, grads, seg.medium, x, d, seg.t0, seg.t1, seg.gap + seg.reach, adj, scatter, rng)
        tr = wp.cw_mul(tr, seg_tr)
        if seg.kind != SEGMENT_BOUNDARY:
            return tr
    if not scatter:
        wp.atomic_add(scene.counters, COUNTER_CROSSINGS, 1)
    return zero


@wp.func
def free_flight_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    o: wp.vec3,
    d: wp.vec3,
    medium: wp.int32,
    adj: wp.vec3,
    w_beta: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
) -> PathVertex:
    """``integrator.free_flight`` at the backward pass's rates; with ``scatter`` the gradient of the vertex's
    weight (its transmittances and sigma_s; its density, mean(sigma_t T), is held) and of the emission it
    gathers (``emitted``), ``adj`` weighing all after the flight's start, ``w_beta`` dL/dI times the
    throughput the emission is seen through."""
    flight = begin_free_flight(rng)
    escaped = PathVertex()
    escaped.kind = VERTEX_ESCAPED
    escaped.direction = d
    tr = wp.vec3(1.0, 1.0, 1.0)
    grid_w = wp.vec3(1.0, 1.0, 1.0)
    emitted = wp.vec3(0.0, 0.0, 0.0)
    # what the factors met from here on multiply: adj, less the emission gathered before them
    rest = adj
    walk = walk_begin(o, d, 0.0, FLOAT_INF, medium, 0)
    for crossing in range(MAX_CROSSINGS):
        seg, walk = walk_next_segment(scene, walk)
        length = seg.gap + seg.reach
        gi = grid_of(scene, seg.medium)
        if gi >= 0:
            prefix = wp.cw_mul(tr / mean3(tr), grid_w)
            emit_adj = wp.cw_mul(w_beta, prefix)
            scattered, t, w, dens, e = grid_flight_g(scene, grads, gi, seg.medium, o, d, seg.t0, seg.t1, 0.0, rest, emit_adj, True, scatter, rng)
            emitted = emitted + wp.cw_mul(prefix, e)
            rest = rest - wp.cw_mul(emit_adj, e)
            if scattered:
                x = o + d * t
                grid_w = wp.cw_mul(grid_w, w * dens)
                grid_w = wp.cw_mul(grid_w, scene.grids[gi].sigma_s)
                if scatter:
                    scatter_real_collision(scene, grads, gi, seg.medium, x, dens, rest)
                v = grid_scattering_vertex(scene, x, d, seg.medium, wp.cw_mul(tr / mean3(tr), grid_w))
                v.emitted = emitted
                return v
            grid_w = wp.cw_mul(grid_w, w)
        elif seg.medium >= 0:
            scattered, t, flight = flight_through(scene, flight, seg.medium, length)
            if scattered:
                tr_t = wp.cw_mul(tr, segment_transmittance(scene, seg.medium, t))
                v = scattering_vertex(scene, seg.start + d * (t - seg.gap), d, seg.medium, tr_t)
                v.weight = wp.cw_mul(v.weight, grid_w)
                v.emitted = emitted
                if scatter:
                    wp.atomic_add(grads.d_sigma_t, seg.medium, -rest * t)
                    wp.atomic_add(grads.d_sigma_s, seg.medium, safe_div(rest, scene.media[seg.medium].sigma_s))
                return v
        if gi < 0:
            tr = wp.cw_mul(tr, segment_transmittance(scene, seg.medium, length))
            if scatter and seg.medium >= 0 and length < FLOAT_INF:
                wp.atomic_add(grads.d_sigma_t, seg.medium, -rest * length)
        if seg.kind == SEGMENT_ESCAPE:
            v = escaped_vertex(d, tr)
            v.weight = wp.cw_mul(v.weight, grid_w)
            v.emitted = emitted
            return v
        if seg.kind == SEGMENT_SURFACE:
            v = surface_vertex(scene, seg, d, tr)
            v.weight = wp.cw_mul(v.weight, grid_w)
            v.emitted = emitted
            return v
    if not scatter:
        wp.atomic_add(scene.counters, COUNTER_CROSSINGS, 1)
    return escaped


# ---------------------------------------------------------------------------
# next-event estimation
# ---------------------------------------------------------------------------


@wp.func
def light_seen_from_g(scene: wp.ref[SceneData], x: wp.vec3, u: wp.vec3):
    """``integrator.light_seen_from``, with the light's index: (index, sample, direction, distance, G / pdf, pick, dome)."""
    q = point_query(x)
    index, pick = choose_light(scene, q, u[0])
    light = scene.lights[index]
    ls = sample_light_from(light, x, u[1], u[2])
    if reads_maps(light):
        ls = sample_mapped_light(scene, light, u[1], u[2])
    d, dist = direction_to_light(ls, x)
    return index, ls, d, dist, light_geometry(ls, d, dist), pick, light.kind == LIGHT_DOME


@wp.func
def add_radiance_gradient(scene: wp.ref[SceneData], grads: wp.ref[GradientData], index: int, value: wp.vec3):
    """dL/d(Light.radiance) of a light whose sample's radiance is its record's (not the dome, not a textured emitter)."""
    light = scene.lights[index]
    if not reads_maps(light):
        wp.atomic_add(grads.d_radiance, index, value)


@wp.func
def direct_at_medium_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    x: wp.vec3,
    medium: wp.int32,
    view_dir: wp.vec3,
    mis: wp.bool,
    adj: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """``integrator.direct_at_medium``; with ``scatter`` its gradient, ``adj`` being dL/dI times the path's throughput."""
    zero = wp.vec3(0.0, 0.0, 0.0)
    u = uniform3(rng)
    if scene.light_count == 0:
        return zero
    index, ls, d, dist, geometry, pick, dome = light_seen_from_g(scene, x, u)
    if geometry <= 0.0:
        return zero
    replay = rng
    tr = shadow_transmittance_g(scene, grads, x, medium, d, dist, zero, False, rng)
    cos_theta = wp.dot(-d, view_dir)
    g = scene.media[medium].g
    phase = ws.hg_eval(cos_theta, g)
    weight = geometry * phase / pick
    if mis and dome:
        weight = weight * power_heuristic(ls.pdf * pick, phase)
    value = wp.cw_mul(tr, ls.radiance) * weight
    if scatter:
        ae = wp.cw_mul(adj, value)
        add_radiance_gradient(scene, grads, index, wp.cw_mul(adj, tr) * weight)
        if not is_zero(ae):
            wp.atomic_add(grads.d_g, medium, sum3(ae) * hg_dlog_g(cos_theta, g))
            shadow_transmittance_g(scene, grads, x, medium, d, dist, ae, True, replay)
    return value


@wp.func
def surface_shadow_ray(scene: wp.ref[SceneData], x: wp.vec3, n: wp.vec3, ls: wp.ref[LightSample], d: wp.vec3, dist: float):
    """(start, direction, distance) of ``integrator.surface_shadow``'s ray: from x offset along n, aimed at the light point."""
    start = offset_along(scene, x, n)
    shadow_d = d
    shadow_dist = dist
    if dist < FLOAT_INF:
        to_light = ls.position - start
        shadow_dist = wp.length(to_light)
        shadow_d = to_light / shadow_dist
    return start, shadow_d, shadow_dist


@wp.func
def light_through_shadow_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    index: int,
    ls: wp.ref[LightSample],
    x: wp.vec3,
    n: wp.vec3,
    d: wp.vec3,
    dist: float,
    medium: wp.int32,
    factor: wp.vec3,
    adj: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """A surface's next-event estimate, its shadow transmittance x the light's radiance x ``factor`` (the
    surface's reflectance times G / pdf and MIS); with ``scatter`` the gradients of the radiance and the shadow."""
    zero = wp.vec3(0.0, 0.0, 0.0)
    start, shadow_d, shadow_dist = surface_shadow_ray(scene, x, n, ls, d, dist)
    replay = rng
    tr = shadow_transmittance_g(scene, grads, start, medium, shadow_d, shadow_dist, zero, False, rng)
    value = wp.cw_mul(wp.cw_mul(tr, ls.radiance), factor)
    if scatter:
        add_radiance_gradient(scene, grads, index, wp.cw_mul(wp.cw_mul(adj, tr), factor))
        ae = wp.cw_mul(adj, value)
        if not is_zero(ae):
            shadow_transmittance_g(scene, grads, start, medium, shadow_d, shadow_dist, ae, True, replay)
    return value


@wp.func
def direct_at_surface_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    x: wp.vec3,
    n: wp.vec3,
    ns: wp.vec3,
    albedo: wp.vec3,
    medium: wp.int32,
    mis: wp.bool,
    u: wp.vec3,
    adj: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """``integrator.direct_at_surface``; with ``scatter`` its gradient (the light's radiance, the shadow ray's media)."""
    zero = wp.vec3(0.0, 0.0, 0.0)
    if scene.light_count == 0:
        return zero
    index, ls, d, dist, geometry, pick, dome = light_seen_from_g(scene, x, u)
    cos_s = lambert_cosine(n, ns, d)
    if cos_s <= 0.0 or geometry <= 0.0:
        return zero
    weight = geometry * cos_s * INV_PI / pick
    if mis and dome:
        weight = weight * power_heuristic(ls.pdf * pick, wp.max(wp.dot(ns, d), 0.0) * INV_PI)
    return light_through_shadow_g(scene, grads, index, ls, x, n, d, dist, medium, albedo * weight, adj, scatter, rng)


@wp.func
def direct_at_layered_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    x: wp.vec3,
    n: wp.vec3,
    ns: wp.vec3,
    wo: wp.vec3,
    b: wp.ref[Bsdf],
    medium: wp.int32,
    mis: wp.bool,
    u: wp.vec3,
    adj: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """``integrator.direct_at_layered``; with ``scatter`` its gradient (the BSDF is not a parameter)."""
    zero = wp.vec3(0.0, 0.0, 0.0)
    if scene.light_count == 0:
        return zero
    index, ls, d, dist, geometry, pick, dome = light_seen_from_g(scene, x, u)
    if geometry <= 0.0:
        return zero
    f = eval_bsdf(scene.ggx_albedo, b, n, ns, wo, d)
    if not (max3(f) > 0.0):
        return zero
    weight = geometry / pick
    if mis:
        p_light = sample_density(scene, u[0], ls, x, d, dist)
        if p_light > 0.0:
            weight = weight * power_heuristic(p_light, pdf_bsdf(scene.ggx_albedo, b, n, ns, wo, d))
    return light_through_shadow_g(scene, grads, index, ls, x, n, d, dist, medium, f * weight, adj, scatter, rng)


@wp.func
def emitter_seen_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    x: wp.vec3,
    n: wp.vec3,
    s: wp.ref[BsdfSample],
    medium: wp.int32,
    adj: wp.vec3,
    value: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """``integrator.emitter_seen``; with ``scatter`` (a replay, ``value`` its primal run's result) its gradient:
    every transmittance on the way multiplies the whole value, and the light met gets its radiance's."""
    zero = wp.vec3(0.0, 0.0, 0.0)
    ae = wp.cw_mul(adj, value)
    d = s.direction
    side = wp.where(wp.dot(d, n) >= 0.0, n, -n)
    o = offset_along(scene, x, side)
    tr = wp.vec3(1.0, 1.0, 1.0)
    walk = walk_begin(o, d, 0.0, FLOAT_INF, medium, 0)
    for crossing in range(MAX_CROSSINGS):
        seg, walk = walk_next_segment(scene, walk)
        seen = first_visible_light(scene, seg.start, d, seg.t1 - seg.start_t)
        index = int(seen[1])
        if index >= 0:
            t = seg.start_t + seen[0]
            tr = wp.cw_mul(tr, transmittance_g(scene, grads, seg.medium, o, d, seg.t0, t, t - seg.t0, ae, scatter, rng))
            light = scene.lights[index]
            shaping = cone_factor(light.spot_axis, light.cone_angle, light.cone_start, -d)
            weight = mis_weight(scene, s, index, x, d, t)
            if scatter:
                add_radiance_gradient(scene, grads, index, wp.cw_mul(wp.cw_mul(adj, tr), s.weight) * (shaping * weight))
            return wp.cw_mul(wp.cw_mul(tr, light.radiance * shaping), s.weight) * weight
        if seg.kind == SEGMENT_ESCAPE:
            tr = wp.cw_mul(tr, transmittance_g(scene, grads, seg.medium, o, d, seg.t0, FLOAT_INF, FLOAT_INF, ae, scatter, rng))
            if not (max3(tr) > 0.0):
                return zero
            total = zero
            if scene.dome.present != 0:
                dome_le = dome_radiance(scene.dome, scene.textures, scene.texels, d)
                total = total + dome_le * mis_weight(scene, s, scene.dome.light_index, x, d, FLOAT_INF)
            for i in range(scene.light_count):
                light = scene.lights[i]
                if light.kind == LIGHT_DISTANT and light.cos_half_angle < 1.0:
                    if wp.dot(-light.normal, d) >= light.cos_half_angle:
                        weight = mis_weight(scene, s, i, x, d, FLOAT_INF)
                        total = total + light.radiance * weight
                        if scatter:
                            wp.atomic_add(grads.d_radiance, i, wp.cw_mul(wp.cw_mul(adj, tr), s.weight) * weight)
            return wp.cw_mul(wp.cw_mul(tr, total), s.weight)
        tr = wp.cw_mul(tr, transmittance_g(scene, grads, seg.medium, o, d, seg.t0, seg.t1, seg.gap + seg.reach, ae, scatter, rng))
        if seg.kind == SEGMENT_SURFACE:
            index = scene.tri_light[seg.hit.face]
            if seg.hit.front == 0 or index < 0:
                return zero
            le = surface_emission(scene, seg.hit.face, seg.hit.u, seg.hit.v)
            return wp.cw_mul(wp.cw_mul(tr, le), s.weight) * mis_weight(scene, s, index, x, d, seg.t1)
    return zero


@wp.func
def emitter_seen_with_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    x: wp.vec3,
    n: wp.vec3,
    s: wp.ref[BsdfSample],
    medium: wp.int32,
    adj: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """``emitter_seen_g`` run for its value and, with ``scatter``, replayed from a copy of the random state for its gradient."""
    zero = wp.vec3(0.0, 0.0, 0.0)
    replay = rng
    value = emitter_seen_g(scene, grads, x, n, s, medium, zero, zero, False, rng)
    if scatter and not is_zero(value):
        emitter_seen_g(scene, grads, x, n, s, medium, adj, value, True, replay)
    return value


@wp.func
def shade_camera_hit_g(
    scene: wp.ref[SceneData], grads: wp.ref[GradientData], seg: wp.ref[MediumSegment], d: wp.vec3, u: wp.vec3, adj: wp.vec3, scatter: wp.bool, rng: wp.ref[wp.uint32]
) -> wp.vec3:
    """``integrator.shade_camera_hit``'s emission and direct light (without the throughput before the hit, which
    ``adj`` holds); with ``scatter`` its gradient. Layered surfaces as there: NEE alone where broad without a dome, else MIS."""
    h = seg.hit
    radiance = wp.vec3(0.0, 0.0, 0.0)
    if h.front != 0:
        radiance = surface_emission(scene, h.face, h.u, h.v)
    albedo = surface_albedo(scene, h.face, h.u, h.v)
    n = facing_normal(h)
    ns = shading_normal(scene, h.face, h.u, h.v, n)
    if not is_layered(scene, h.face):
        return radiance + direct_at_surface_g(scene, grads, seg.end_point, n, ns, albedo, seg.medium, False, u, adj, scatter, rng)
    ns = mapped_normal(scene, h.face, h.u, h.v, ns, n)
    b = bsdf_at(scene, h.face, h.u, h.v, albedo, h.front)
    wo = -d
    mis = scene.dome.present != 0 or not is_broad(b)
    direct = direct_at_layered_g(scene, grads, seg.end_point, n, ns, wo, b, seg.medium, mis, u, adj, scatter, rng)
    if mis:
        s = sample_bsdf(scene.ggx_albedo, b, n, ns, wo, uniform3(rng))
        if s.lobe != LOBE_NONE:
            direct = direct + emitter_seen_with_g(scene, grads, seg.end_point, n, s, seg.medium, adj, scatter, rng)
    return radiance + direct


# ---------------------------------------------------------------------------
# single scattering on a camera segment
# ---------------------------------------------------------------------------


@wp.func
def in_scattered_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    o: wp.vec3,
    d: wp.vec3,
    seg_medium: wp.int32,
    seg_t0: float,
    index: int,
    ls: wp.ref[LightSample],
    pick: float,
    t: float,
    geometry: float,
    before: wp.vec3,
    adj: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """``integrator.in_scattered`` at o + t d, and with ``scatter`` the gradient of every factor.

    ``geometry``: G over the density of (t, the light point), formed where its factors cancel, as the
    forward pass takes it (the technique's ``DistanceSample.weight`` over the point's density, or
    ``near_light_sample``'s), or 0 for a point delta tracking drew (G at t, its density in ``before``). ``before`` multiplies the estimate (1 on the technique's path). sigma_s(x) is a factor of
    its own, so that a medium or voxel of zero sigma_s still gets its gradient.
    """
    zero = wp.vec3(0.0, 0.0, 0.0)
    m = scene.media[seg_medium]
    x = o + d * t
    to_light, dist = direction_to_light(ls, x)
    if geometry > 0.0:
        geometry = geometry * cone_factor(ls.spot_axis, ls.cone_angle, ls.cone_start, -to_light)
    else:
        geometry = light_geometry(ls, to_light, dist)
    if not (geometry > 0.0):
        return zero
    sigma_s = m.sigma_s
    gi = grid_of(scene, seg_medium)
    dens = float(1.0)
    if gi >= 0:
        dens = grid_density(scene.grids[gi], x)
        if dens <= 0.0 and grads.grid_voxels[gi] < 0:
            return zero  # no density here, and none that could grow
    light_state = rng
    tr_light = shadow_transmittance_g(scene, grads, x, seg_medium, to_light, dist, zero, False, rng)
    camera_state = rng
    tr_camera = transmittance_g(scene, grads, seg_medium, o, d, seg_t0, t, t - seg_t0, zero, False, rng)
    cos_theta = wp.dot(to_light, d)
    phase = ws.hg_eval(cos_theta, m.g)
    base = geometry * phase / pick
    paths = wp.cw_mul(wp.cw_mul(tr_camera, before), tr_light)
    rest = wp.cw_mul(paths, ls.radiance) * base  # the estimate without sigma_s(x)
    value = wp.cw_mul(rest, sigma_s) * dens
    if scatter:
        ar = wp.cw_mul(adj, rest)
        if gi >= 0:
            wp.atomic_add(grads.d_sigma_s, seg_medium, ar * dens)
            scatter_voxels(grads, gi, scene.grids[gi], x, wp.dot(ar, sigma_s))
        else:
            wp.atomic_add(grads.d_sigma_s, seg_medium, ar)
        add_radiance_gradient(scene, grads, index, wp.cw_mul(adj, wp.cw_mul(paths, sigma_s)) * (dens * base))
        ae = wp.cw_mul(adj, value)
        if not is_zero(ae):
            wp.atomic_add(grads.d_g, seg_medium, sum3(ae) * hg_dlog_g(cos_theta, m.g))
            shadow_transmittance_g(scene, grads, x, seg_medium, to_light, dist, ae, True, light_state)
            transmittance_g(scene, grads, seg_medium, o, d, seg_t0, t, t - seg_t0, ae, True, camera_state)
    return value


@wp.func
def single_scatter_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    o: wp.vec3,
    d: wp.vec3,
    seg: wp.ref[MediumSegment],
    u: wp.vec4,
    sobol: int,
    adj: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
    segment_distance: wp.Function,
    segment_pdf: wp.Function,
    tracks_distance: wp.Function,
) -> wp.vec3:
    """``integrator.single_scatter``, and with ``scatter`` its gradient; ``adj`` is dL/dI times the camera's throughput.

    It does not stop where sigma_s is 0: the estimate is 0 there, its derivative in sigma_s is not.
    Where the light point comes first, one distance on each side of d log HG / dg's sign change.
    A trainable grid's control extinction has its floor, so that the technique samples its empty parts too.
    """
    zero = wp.vec3(0.0, 0.0, 0.0)
    seg_medium = seg.medium
    seg_t0 = seg.t0
    if scene.light_count == 0 or not (seg.t1 > seg.t0):
        return zero
    q = segment_query(scene, o, d, seg.t0, seg.t1, seg_medium)
    index, pick = choose_light(scene, q, u[0])
    light = scene.lights[index]
    ls = sample_light(light, u[1], u[2])
    if reads_maps(light):
        ls = sample_mapped_light(scene, light, u[1], u[2])
    lit = lit_interval(o, d, light, ls, seg.t0, seg.t1)
    if not (lit[1] > lit[0]):
        return zero
    ray = ws.RaySegment(origin=o, direction=d, tmin=lit[0], tmax=lit[1])
    params = medium_params(scene, seg_medium)
    gi = grid_of(scene, seg_medium)
    if gi >= 0 and (ls.distant != 0 or tracks_distance(params)):
        # delta tracking over the lit interval; the camera's transmittance up to it by ratio tracking
        real_floor = wp.where(grads.grid_voxels[gi] >= 0, REAL_COLLISION_FLOOR, 0.0)
        flight_state = rng
        scattered, t, w, dens, unused = grid_flight_g(scene, grads, gi, seg_medium, o, d, lit[0], lit[1], real_floor, zero, zero, False, False, rng)
        if not scattered:
            return zero
        before_state = rng
        before = transmittance_g(scene, grads, seg_medium, o, d, seg_t0, lit[0], lit[0] - seg_t0, zero, False, rng)
        # in_scattered_g at t with "pdf" 1 / dens: its sigma_s(x) = sigma_s0 dens then stands for sigma_s0 dens / (rate P)
        value = in_scattered_g(scene, grads, o, d, seg_medium, t, index, ls, pick, t, 0.0, wp.cw_mul(before, w), adj, scatter, rng)
        if scatter:
            ae = wp.cw_mul(adj, value)
            if not is_zero(ae):
                grid_flight_g(scene, grads, gi, seg_medium, o, d, lit[0], lit[1], real_floor, ae, zero, False, True, flight_state)
                transmittance_g(scene, grads, seg_medium, o, d, seg_t0, lit[0], lit[0] - seg_t0, ae, True, before_state)
        return value
    if gi >= 0:
        depth = segment_control_depth(scene.grids[gi], scene.majorants, o, d, lit[0], lit[1])
        if grads.grid_voxels[gi] >= 0:
            depth = wp.max(depth, grads.grid_floor[gi] * (lit[1] - lit[0]))
        if not (depth > 0.0):
            return zero
        params.sigma_t = params.sigma_t * depth / (lit[1] - lit[0])
    else:
        # near an area light, the forward pass's two orders of point and distance (its samples, its weights)
        is_near, near = near_light(light, o, d, seg.t0, seg.t1, params.g, near_reach(light))
        if is_near:
            near_ls, t, geometry = near_light_sample(scene, o, d, seg, light, near, params, u, sobol, segment_distance, segment_pdf)
            if not (geometry > 0.0):
                return zero
            return in_scattered_g(scene, grads, o, d, seg_medium, seg_t0, index, near_ls, pick, t, geometry, wp.vec3(1.0, 1.0, 1.0), adj, scatter, rng)
    sides = 1
    split = lit[1]
    if gi < 0 and ls.distant == 0 and not tracks_distance(params):
        split = phase_score_root(o, d, ls.position, params.g)
        if split > lit[0] and split < lit[1]:
            sides = 2
    value = zero
    for side in range(sides):
        part = ray
        if sides == 2:
            # one distance on each side of d log HG / dg's sign change (stratified by it): the sign's
            # flips along the segment were most of g's gradient variance; free flight stays Mitsuba's estimator
            part = ws.RaySegment(origin=o, direction=d, tmin=wp.where(side == 0, lit[0], split), tmax=wp.where(side == 0, split, lit[1]))
        ds = ws.DistanceSample()
        ds = segment_distance(scene, part, params, ls, seg, u[3], sobol)
        if ds.pdf > 0.0:
            value += in_scattered_g(scene, grads, o, d, seg_medium, seg_t0, index, ls, pick, ds.t, ds.weight / ls.pdf, wp.vec3(1.0, 1.0, 1.0), adj, scatter, rng)
    return value


# ---------------------------------------------------------------------------
# paths of more than one vertex
# ---------------------------------------------------------------------------


@wp.func
def continue_path_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    first: wp.ref[PathVertex],
    throughput: wp.vec3,
    max_depth: int,
    w: wp.vec3,
    path_total: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """``integrator.continue_path``; with ``scatter`` its gradient, ``path_total`` being its primal run's radiance.

    At each vertex what is left (``path_total`` less what the path has gathered) is what the
    direction's phase value and the next flight's weight multiply.
    """
    total = wp.vec3(0.0, 0.0, 0.0)
    beta = throughput
    v = first
    for depth in range(2, max_depth + 1):
        left = wp.cw_mul(w, path_total - total)
        origin = v.position
        u1 = uniform(rng)
        u2 = uniform(rng)
        d = wp.vec3()
        layered = v.kind == VERTEX_SURFACE and is_layered(scene, v.face)
        if v.kind == VERTEX_MEDIUM:
            g = scene.media[v.medium].g
            d = ws.hg_sample(v.direction, g, u1, u2)
            if scatter:
                # HG sampling's weight is rho / pdf with the pdf held: its gradient is rho's
                wp.atomic_add(grads.d_g, v.medium, sum3(left) * hg_dlog_g(wp.dot(d, v.direction), g))
        elif not layered:
            d = cosine_direction(v.shading, u1, u2)
            beta = wp.cw_mul(beta, v.albedo)
            cos_s = wp.dot(v.shading, d)
            if not (v.shading[0] == v.normal[0] and v.shading[1] == v.normal[1] and v.shading[2] == v.normal[2]):
                beta = beta * wp.where(cos_s > 0.0, lambert_cosine(v.normal, v.shading, d) / cos_s, 0.0)
            origin = offset_along(scene, v.position, v.normal)
        else:
            b = bsdf_at(scene, v.face, v.bu, v.bv, v.albedo, v.front)
            s = sample_bsdf(scene.ggx_albedo, b, v.normal, v.shading, -v.direction, wp.vec3(uniform(rng), u1, u2))
            if s.lobe == LOBE_NONE:
                break
            if depth > 2:
                seen = wp.cw_mul(beta, emitter_seen_with_g(scene, grads, v.position, v.normal, s, v.medium, wp.cw_mul(w, beta), scatter, rng))
                total = total + seen
                left = left - wp.cw_mul(w, seen)  # the BSDF ray's emitter is not after the flight
            d = s.direction
            beta = wp.cw_mul(beta, s.weight)
            origin = offset_along(scene, v.position, wp.where(wp.dot(d, v.normal) >= 0.0, v.normal, -v.normal))
        nxt = free_flight_g(scene, grads, origin, d, v.medium, left, wp.cw_mul(w, beta), scatter, rng)
        total = total + wp.cw_mul(beta, nxt.emitted)
        if nxt.kind == VERTEX_ESCAPED:
            if depth > 2 and scene.dome.present != 0 and not layered:
                seen = wp.cw_mul(wp.cw_mul(beta, nxt.weight), dome_radiance(scene.dome, scene.textures, scene.texels, d))
                total = total + seen * power_heuristic(scatter_density(scene, v, d), dome_light_pdf(scene, v.position, d))
            break
        beta = wp.cw_mul(beta, nxt.weight)
        mis = depth < max_depth
        if nxt.kind == VERTEX_MEDIUM:
            direct = direct_at_medium_g(scene, grads, nxt.position, nxt.medium, -d, mis, wp.cw_mul(w, beta), scatter, rng)
            total = total + wp.cw_mul(beta, direct)
        elif not is_layered(scene, nxt.face):
            u = uniform3(rng)
            direct = direct_at_surface_g(scene, grads, nxt.position, nxt.normal, nxt.shading, nxt.albedo, nxt.medium, mis, u, wp.cw_mul(w, beta), scatter, rng)
            total = total + wp.cw_mul(beta, direct)
        else:
            u = uniform3(rng)
            b = bsdf_at(scene, nxt.face, nxt.bu, nxt.bv, nxt.albedo, nxt.front)
            direct = direct_at_layered_g(scene, grads, nxt.position, nxt.normal, nxt.shading, -d, b, nxt.medium, mis, u, wp.cw_mul(w, beta), scatter, rng)
            total = total + wp.cw_mul(beta, direct)
        if depth >= 3:
            survive = wp.clamp(max3(beta), ROULETTE_MIN_SURVIVAL, ROULETTE_MAX_SURVIVAL)
            if uniform(rng) >= survive:
                break
            beta = beta / survive
        v = nxt
    return total


# ---------------------------------------------------------------------------
# one camera sample
# ---------------------------------------------------------------------------


@wp.func
def camera_sample_g(
    scene: wp.ref[SceneData],
    grads: wp.ref[GradientData],
    cs: CameraSample,
    max_depth: int,
    qs: PixelSample,
    sobol: int,
    w: wp.vec3,
    camera_total: wp.vec3,
    path_total: wp.vec3,
    scatter: wp.bool,
    rng: wp.ref[wp.uint32],
    segment_distance: wp.Function,
    segment_pdf: wp.Function,
    tracks_distance: wp.Function,
):
    """``integrator.camera_sample`` at the backward pass's rates: (the camera walk's radiance, the continued path's).

    With ``scatter`` (the adjoint run; ``camera_total`` and ``path_total`` from the primal run)
    it adds dL/dparameter for dL/dI = ``w``. A camera segment's transmittance multiplies what is
    left of the walk's radiance, and, where the path's first vertex lies beyond it in a
    homogeneous medium, the continued path too; the first vertex's own factors (its flight's
    transmittance and sigma_s) multiply the continued path alone.
    """
    first_numbers = wp.vec4()
    hit_numbers = wp.vec3()
    if sobol != 0:
        first_numbers = segment_numbers(qs, 0)
        hit_numbers = surface_numbers(qs)
    zero = wp.vec3(0.0, 0.0, 0.0)
    o, d, t_near, t_far = camera_ray(scene, cs)
    radiance = wp.vec3(0.0, 0.0, 0.0)
    beta = wp.vec3(1.0, 1.0, 1.0)
    flight = FreeFlight()
    if max_depth > 1:
        flight = begin_free_flight(rng)
    else:
        skip_draws(rng, 2)
    first = PathVertex()
    first.kind = VERTEX_ESCAPED
    track = max_depth > 1
    flight_tr = wp.vec3(1.0, 1.0, 1.0)
    grid_w = wp.vec3(1.0, 1.0, 1.0)
    path_adj = wp.cw_mul(w, path_total)
    walk = walk_begin(o + d * t_near, d, t_near, t_far, scene.camera_medium, 0)
    ended = wp.bool(False)
    for crossing in range(MAX_CROSSINGS):
        seg, walk = walk_next_segment(scene, walk)
        seg, light_index = clip_to_seen_light(scene, seg, d)
        if seg.medium >= 0:
            u = segment_numbers_of(qs, crossing, first_numbers, sobol, rng)
            ss = single_scatter_g(scene, grads, o, d, seg, u, sobol, wp.cw_mul(w, beta), scatter, rng, segment_distance, segment_pdf, tracks_distance)
            radiance = radiance + wp.cw_mul(beta, ss)
            length = seg.t1 - seg.t0
            gi = grid_of(scene, seg.medium)
            if gi >= 0:
                if scene.grids[gi].emissive != 0:
                    replay = rng
                    e = grid_emission_g(scene, grads, gi, seg.medium, o, d, seg.t0, seg.t1, zero, zero, False, rng)
                    radiance = radiance + wp.cw_mul(beta, e)
                    if scatter and (grads.emission_voxels[gi] >= 0 or not is_zero(e)):
                        grid_emission_g(scene, grads, gi, seg.medium, o, d, seg.t0, seg.t1, wp.cw_mul(w, beta), e, True, replay)
            if track:
                if gi >= 0:
                    scattered, t, fw, dens, unused = grid_flight_g(scene, grads, gi, seg.medium, o, d, seg.t0, seg.t1, 0.0, path_adj, zero, False, scatter, rng)
                    grid_w = wp.cw_mul(grid_w, fw)
                    if scattered:
                        x = o + d * t
                        grid_w = wp.cw_mul(grid_w, scene.grids[gi].sigma_s) * dens
                        if scatter:
                            scatter_real_collision(scene, grads, gi, seg.medium, x, dens, path_adj)
                        first = grid_scattering_vertex(scene, x, d, seg.medium, wp.cw_mul(flight_tr / mean3(flight_tr), grid_w))
                        track = False
                else:
                    scattered, t, flight = flight_through(scene, flight, seg.medium, length)
                    if scattered:
                        tr_t = wp.cw_mul(flight_tr, segment_transmittance(scene, seg.medium, t))
                        first = scattering_vertex(scene, o + d * (seg.t0 + t), d, seg.medium, tr_t)
                        first.weight = wp.cw_mul(first.weight, grid_w)
                        if scatter:
                            wp.atomic_add(grads.d_sigma_t, seg.medium, -path_adj * t)
                            wp.atomic_add(grads.d_sigma_s, seg.medium, safe_div(path_adj, scene.media[seg.medium].sigma_s))
                        track = False
            left = wp.cw_mul(w, camera_total - radiance)
            if gi < 0 and track:
                left = left + path_adj
            seg_tr = transmittance_g(scene, grads, seg.medium, o, d, seg.t0, seg.t1, length, left, scatter, rng)
            beta = wp.cw_mul(beta, seg_tr)
            if gi < 0:
                flight_tr = wp.cw_mul(flight_tr, seg_tr)
        if light_index >= 0:
            light = scene.lights[light_index]
            shaping = cone_factor(light.spot_axis, light.cone_angle, light.cone_start, -d)
            radiance = radiance + wp.cw_mul(beta, light.radiance) * shaping
            if scatter:
                wp.atomic_add(grads.d_radiance, light_index, wp.cw_mul(w, beta) * shaping)
            ended = True
            break
        if seg.kind == SEGMENT_ESCAPE:
            if t_far >= FLOAT_INF:
                radiance = radiance + wp.cw_mul(beta, distant_radiance_seen(scene, d))
                if scatter:
                    for i in range(scene.light_count):
                        light = scene.lights[i]
                        if light.kind == LIGHT_DISTANT and light.cos_half_angle < 1.0:
                            if wp.dot(-light.normal, d) >= light.cos_half_angle:
                                wp.atomic_add(grads.d_radiance, i, wp.cw_mul(w, beta))
            elif scene.dome.present != 0:
                replay = rng
                beyond = shadow_transmittance_g(scene, grads, o + d * t_far, seg.medium, d, FLOAT_INF, zero, False, rng)
                seen = wp.cw_mul(wp.cw_mul(beta, beyond), dome_radiance(scene.dome, scene.textures, scene.texels, d))
                radiance = radiance + seen
                if scatter and not is_zero(seen):
                    shadow_transmittance_g(scene, grads, o + d * t_far, seg.medium, d, FLOAT_INF, wp.cw_mul(w, seen), True, replay)
            ended = True
            break
        if seg.kind == SEGMENT_SURFACE:
            u_hit = hit_numbers
            if sobol == 0:
                u_hit = uniform3(rng)
            radiance = radiance + wp.cw_mul(beta, shade_camera_hit_g(scene, grads, seg, d, u_hit, wp.cw_mul(w, beta), scatter, rng))
            if track:
                first = surface_vertex(scene, seg, d, flight_tr)
                first.weight = wp.cw_mul(first.weight, grid_w)
            ended = True
            break
    if not ended and not scatter:
        wp.atomic_add(scene.counters, COUNTER_CROSSINGS, 1)
    path = wp.vec3(0.0, 0.0, 0.0)
    if max_depth > 1 and first.kind != VERTEX_ESCAPED:
        path = continue_path_g(scene, grads, first, first.weight, max_depth, w, path_total, scatter, rng)
    return radiance, path


# ---------------------------------------------------------------------------
# the kernel
# ---------------------------------------------------------------------------


def gradient_inputs(data, grads, seed, first_pixel, n_pixels, pixels_per_task, sample_start, sample_count, max_depth, sobol, d_image, inv_spp):
    """The gradient kernel's inputs, in its order; launch it over ``task_count(n_pixels, pixels_per_task)`` tasks."""
    return [data, grads, seed, first_pixel, first_pixel + n_pixels, pixels_per_task, sample_start, sample_count, max_depth, sobol, d_image, inv_spp]


def gradient_kernel(iso_technique, aniso_technique, mis=False):
    """The backward kernel for a pair of techniques (the render kernel's distance choice; compiled on first launch)."""
    key = (iso_technique, aniso_technique, bool(mis))
    if key in _CACHE:
        return _CACHE[key]
    choice = distance_choice(iso_technique, aniso_technique, mis)
    segment_distance, segment_pdf, tracks_distance = choice.segment_distance, choice.segment_pdf, choice.tracks_distance

    @wp.kernel(enable_backward=False, module="unique")
    def gradient(
        scene: SceneData,
        grads: GradientData,
        seed: int,
        first_pixel: int,
        pixel_end: int,
        pixels_per_task: int,
        sample_start: int,
        sample_count: int,
        max_depth: int,
        sobol: int,
        d_image: wp.array(dtype=wp.vec3),
        inv_spp: float,
    ):
        # each sample twice from the same numbers: the primal run's radiance, then the adjoint run
        tid = wp.tid()
        begin = first_pixel + tid * pixels_per_task
        zero = wp.vec3(0.0, 0.0, 0.0)
        for pixel in range(begin, wp.min(begin + pixels_per_task, pixel_end)):
            w = d_image[pixel] * inv_spp
            if not is_zero(w):
                px = float(pixel % scene.width)
                py = float(pixel // scene.width)
                for s in range(sample_count):
                    rng, qs = sample_state(seed, pixel, sample_start + s, sobol)
                    cs = camera_numbers(scene, px, py, qs, sobol, rng)
                    camera, path = camera_sample_g(scene, grads, cs, max_depth, qs, sobol, zero, zero, zero, False, rng, segment_distance, segment_pdf, tracks_distance)
                    if all_finite(camera) and all_finite(path):
                        # the adjoint run replays the same numbers: the stream again, the camera's draws again
                        rng, qs = sample_state(seed, pixel, sample_start + s, sobol)
                        cs = camera_numbers(scene, px, py, qs, sobol, rng)
                        camera_sample_g(scene, grads, cs, max_depth, qs, sobol, w, camera, path, True, rng, segment_distance, segment_pdf, tracks_distance)
                    else:
                        wp.atomic_add(scene.counters, COUNTER_NONFINITE, 1)

    _CACHE[key] = gradient
    return gradient
