"""The estimator: one camera sample's radiance (``camera_sample``), and the steps it is made of.

As pbrt-v4's ``VolPathIntegrator::Li`` and Mitsuba 3's ``volpath``, in one
place: the camera ray (``camera_ray``); the medium walk along it
(``medium.py``), with a single-scattering estimate per medium segment
(``single_scatter``: a light chosen for the segment, the part of the segment it can
reach, ``lit_interval``, a distance from the technique, weighed by
``in_scattered``); emitters seen directly (``clip_to_seen_light``); direct
light where the ray ends on a surface (``shade_camera_hit``); and for
max_depth > 1 the path continued from a free-flight vertex drawn along the
camera ray (``continue_path``).

The technique enters as three Warp functions, ``segment_distance``,
``tracks_distance`` and ``samples_distant_product``, that ``render_kernel.py``
builds per technique and passes in (``wp.Function`` parameters, resolved when the kernel compiles). The path's
later vertices come from ``free_flight`` (spectral MIS over RGB) with
next-event estimation (``direct_at_medium``, ``direct_at_surface``) at each, HG
and Lambert sampling, and Russian roulette. The first vertex gets no
next-event estimate: the single-scattering estimates already count those paths.
"""

import warp as wp

import warpmedia.sampling as ws

from ..constants import FLOAT_INF, INV_PI, PI, TWO_PI
from ..device.structs import COUNTER_CROSSINGS, LIGHT_DISK, LIGHT_DISTANT, LIGHT_DOME, LIGHT_POINT, LIGHT_RECT, LIGHT_SPHERE, Light, SceneData
from .camera import CameraSample, camera_ray
from .dome import dome_pdf, dome_radiance
from .geometry import facing_normal, offset_along
from .grid import grid_density, grid_emission, grid_flight
from .grid_sampling import sample_grid_distance
from .lights import (
    SPOT_CLIP_MAX_ANGLE,
    LightSample,
    cone_factor,
    cone_interval,
    direction_to_light,
    distant_radiance_seen,
    dome_light_pdf,
    first_visible_light,
    from_solid_angle,
    is_area_light,
    light_extent,
    light_geometry,
    choose_light,
    emitting_side,
    light_pick_probability,
    pick_light,
    point_query,
    reads_maps,
    sample_light,
    sample_light_from,
    sample_mapped_light,
    segment_query,
    solid_angle_pays,
)
from .medium import (
    MAX_CROSSINGS,
    SEGMENT_ESCAPE,
    SEGMENT_SURFACE,
    FreeFlight,
    MediumSegment,
    begin_free_flight,
    flight_through,
    grid_of,
    segment_transmittance,
    shadow_transmittance,
    stratified_shadow_transmittance,
    stratified_transmittance,
    transmittance_over,
    walk_begin,
    walk_next_segment,
)
from .qmc import PixelSample, continuous_mixture_u, segment_numbers, surface_bsdf_numbers, surface_numbers, transmittance_numbers
from .bsdf import LOBE_NONE, Bsdf, BsdfSample, eval_bsdf, is_broad, pdf_bsdf, sample_bsdf
from .rgb import max3, mean3
from .rng import skip_draws, uniform, uniform3
from .scattering import medium_params, phase_value
from .surface import bsdf_at, cosine_direction, is_layered, lambert_cosine, mapped_normal, shading_normal, surface_albedo, surface_emission

wp.set_module_options({"enable_backward": False})

# a uniform point on a sphere seen from inside its cone distance has a solid-angle density t^2 / (A cos),
# unbounded at grazing points: the MIS weight's density floors the cosine here (the other technique's
# weight is then ~1, which is what the true density gives)
SPHERE_COSINE_FLOOR = wp.constant(1.0e-6)

# Russian roulette from the third vertex on: survival is the path's largest channel, kept in this range
# (at least 5%, so that a dim path's weight grows at most 20x when it survives; at most 95%, so that
# every path can end)
ROULETTE_MIN_SURVIVAL = wp.constant(0.05)
ROULETTE_MAX_SURVIVAL = wp.constant(0.95)

VERTEX_ESCAPED = wp.constant(-1)
VERTEX_MEDIUM = wp.constant(0)
VERTEX_SURFACE = wp.constant(1)


@wp.struct
class PathVertex:
    """Where a free flight ended: a scattering point, a surface point, or nowhere (escaped)."""

    kind: wp.int32
    position: wp.vec3
    direction: wp.vec3  # the direction the path arrived along
    medium: wp.int32  # the medium the path is in at this vertex
    scatterer: wp.int32  # scattering points: the medium whose phase scatters (in a grid's box, maybe the global one)
    normal: wp.vec3  # surfaces: geometric normal, turned toward the arriving path
    shading: wp.vec3  # surfaces: shading normal, on the side of normal (normal itself without one)
    albedo: wp.vec3
    weight: wp.vec3  # transmittance x (sigma_s at a scattering point) / sampling density
    face: wp.int32  # surfaces: the triangle and wp.mesh_query_ray's barycentrics on it
    bu: wp.float32
    bv: wp.float32
    front: wp.int32  # surfaces: 1 when the path arrived from the front side
    emitted: wp.vec3  # the emission the flight saw on its way here (emitting grids), to multiply by the path's throughput


@wp.func(inline=True)
def scattering_vertex(scene: wp.ref[SceneData], position: wp.vec3, direction: wp.vec3, medium: wp.int32, tr: wp.vec3) -> PathVertex:
    """A free flight's scattering vertex, tr the transmittance to it: weight T sigma_s / mean(sigma_t T)."""
    m = scene.media[medium]
    v = PathVertex()
    v.kind = VERTEX_MEDIUM
    v.position = position
    v.direction = direction
    v.medium = medium
    v.scatterer = medium
    v.weight = wp.cw_mul(tr, m.sigma_s) / mean3(wp.cw_mul(tr, m.sigma_t))
    return v


@wp.func(inline=True)
def surface_vertex(scene: wp.ref[SceneData], seg: wp.ref[MediumSegment], direction: wp.vec3, tr: wp.vec3) -> PathVertex:
    """A free flight's vertex on the opaque surface that ends ``seg``: weight T / mean(T)."""
    v = PathVertex()
    v.kind = VERTEX_SURFACE
    v.position = seg.end_point
    v.direction = direction
    v.medium = seg.medium
    v.normal = facing_normal(seg.hit)
    v.shading = shading_normal(scene, seg.hit.face, seg.hit.u, seg.hit.v, v.normal)
    v.shading = mapped_normal(scene, seg.hit.face, seg.hit.u, seg.hit.v, v.shading, v.normal)
    v.albedo = surface_albedo(scene, seg.hit.face, seg.hit.u, seg.hit.v)
    v.weight = tr / mean3(tr)
    v.face = seg.hit.face
    v.bu = seg.hit.u
    v.bv = seg.hit.v
    v.front = seg.hit.front
    return v


@wp.func
def escaped_vertex(direction: wp.vec3, tr: wp.vec3) -> PathVertex:
    """A free flight that left the scene along direction: weight T / mean(T) (its probability of not scattering)."""
    v = PathVertex()
    v.kind = VERTEX_ESCAPED
    v.direction = direction
    m = mean3(tr)
    v.weight = wp.where(m > 0.0, 1.0 / m, 0.0) * tr
    return v


@wp.func
def grid_scattering_vertex(scene: wp.ref[SceneData], position: wp.vec3, direction: wp.vec3, medium: wp.int32, weight: wp.vec3) -> PathVertex:
    """A scattering vertex drawn by delta tracking in a grid medium, with its weight (the grid's phase)."""
    v = PathVertex()
    v.kind = VERTEX_MEDIUM
    v.position = position
    v.direction = direction
    v.medium = medium
    v.scatterer = medium
    v.weight = weight
    return v


@wp.func
def tracked_vertex(scene: wp.ref[SceneData], position: wp.vec3, direction: wp.vec3, medium: wp.int32, weight: wp.vec3, by_base: wp.bool) -> PathVertex:
    """A grid_flight's scattering vertex: by the grid's phase, or by the global medium's where that scattered (``by_base``)."""
    v = grid_scattering_vertex(scene, position, direction, medium, weight)
    if by_base:
        v.scatterer = scene.grids[grid_of(scene, medium)].base_medium
    return v


@wp.func
def free_flight(scene: wp.ref[SceneData], o: wp.vec3, d: wp.vec3, medium: wp.int32, rng: wp.ref[wp.uint32]) -> PathVertex:
    """Trace a path ray to its next vertex, the distance drawn with spectral MIS over RGB (``FreeFlight``).

    Grid segments are crossed by delta tracking (kernels/grid.py), independent of the
    flight, which carries its optical depth on through them; their weights multiply. The
    emission of emitting grids on the way is the vertex's ``emitted``.
    """
    flight = begin_free_flight(rng)
    escaped = PathVertex()
    escaped.kind = VERTEX_ESCAPED
    escaped.direction = d
    tr = wp.vec3(1.0, 1.0, 1.0)  # the homogeneous segments' transmittance
    grid_w = wp.vec3(1.0, 1.0, 1.0)  # delta tracking's weights through the grid segments
    emitted = wp.vec3(0.0, 0.0, 0.0)  # what the emitting grids crossed so far emit toward the path's start
    walk = walk_begin(o, d, 0.0, FLOAT_INF, medium, 0)
    for crossing in range(MAX_CROSSINGS):
        seg, walk = walk_next_segment(scene, walk)
        length = seg.gap + seg.reach
        gi = grid_of(scene, seg.medium)
        if gi >= 0:
            scattered, t, w, e, by_base = grid_flight(scene.grids[gi], scene.majorants, o, d, seg.t0, seg.t1, -1.0, rng)
            # the homogeneous segments before: passed with probability mean(tr), as the vertices' weights say
            emitted = emitted + wp.cw_mul(wp.cw_mul(tr / mean3(tr), grid_w), e)
            grid_w = wp.cw_mul(grid_w, w)
            if scattered:
                v = tracked_vertex(scene, o + d * t, d, seg.medium, wp.cw_mul(tr / mean3(tr), grid_w), by_base)
                v.emitted = emitted
                return v
        elif seg.medium >= 0:
            scattered, t, flight = flight_through(scene, flight, seg.medium, length)
            if scattered:
                tr_t = wp.cw_mul(tr, segment_transmittance(scene, seg.medium, t))
                v = scattering_vertex(scene, seg.start + d * (t - seg.gap), d, seg.medium, tr_t)
                v.weight = wp.cw_mul(v.weight, grid_w)
                v.emitted = emitted
                return v
        if gi < 0:
            tr = wp.cw_mul(tr, segment_transmittance(scene, seg.medium, length))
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
    wp.atomic_add(scene.counters, COUNTER_CROSSINGS, 1)  # given up: counted, and the renderer warns
    return escaped


# ---------------------------------------------------------------------------
# next-event estimation
# ---------------------------------------------------------------------------


@wp.func
def light_seen_from(scene: wp.ref[SceneData], x: wp.vec3, u: wp.vec3):
    """Next-event estimation's light sample at x: a light chosen for x (u[0], ``choose_light``) and a point on it (u[1], u[2]).

    Returns (sample, unit direction to it, distance, G / pdf, pick probability, whether it is the dome).
    G / pdf is 0 where nothing is lit, also in a scene without lights; callers draw
    the three numbers either way, so that the path's later draws do not move.
    """
    if scene.light_count == 0:
        return LightSample(), wp.vec3(0.0, 0.0, 1.0), 0.0, 0.0, 1.0, False
    q = point_query(x)
    index, pick = choose_light(scene, q, u[0])
    light = scene.lights[index]
    ls = sample_light_from(light, x, u[1], u[2])
    if reads_maps(light):
        ls = sample_mapped_light(scene, light, u[1], u[2])
    d, dist = direction_to_light(ls, x)
    return ls, d, dist, light_geometry(ls, d, dist), pick, light.kind == LIGHT_DOME


@wp.func
def power_heuristic(pdf_a: float, pdf_b: float) -> float:
    a = pdf_a * pdf_a
    return a / (a + pdf_b * pdf_b)


@wp.func
def direct_at_medium(
    scene: wp.ref[SceneData], x: wp.vec3, medium: wp.int32, scatterer: wp.int32, view_dir: wp.vec3, mis: wp.bool, rng: wp.ref[wp.uint32]
) -> wp.vec3:
    """Next-event estimate of in-scattered light at x in ``medium``, by the phase of ``scatterer`` (without sigma_s).

    With ``mis`` a dome sample is weighed by the power heuristic against phase sampling.
    """
    zero = wp.vec3(0.0, 0.0, 0.0)
    u = uniform3(rng)
    ls, d, dist, geometry, pick, dome = light_seen_from(scene, x, u)
    if geometry <= 0.0:
        return zero
    tr = shadow_transmittance(scene, x, medium, d, dist, rng)
    phase = phase_value(scene, scatterer, d, view_dir)
    weight = geometry * phase / pick
    if mis and dome:
        weight = weight * power_heuristic(ls.pdf * pick, phase)
    return wp.cw_mul(tr, ls.radiance) * weight


@wp.func
def surface_shadow(
    scene: wp.ref[SceneData], x: wp.vec3, n: wp.vec3, ls: wp.ref[LightSample], d: wp.vec3, dist: float, medium: wp.int32, rng: wp.ref[wp.uint32]
) -> wp.vec3:
    """The transmittance of a light sample's shadow ray from surface point x (n: the side it leaves by).

    A function of its own, not inlined: the Lambert and the layered estimates share one copy of the walk.
    """
    start = offset_along(scene, x, n)
    # the shadow ray is aimed at the light point from the offset start: aimed along d over dist, as from x,
    # it met the plane of a mesh light's own triangle before its stop-short margin at grazing angles
    shadow_d = d
    shadow_dist = dist
    if dist < FLOAT_INF:
        to_light = ls.position - start
        shadow_dist = wp.length(to_light)
        shadow_d = to_light / shadow_dist
    return shadow_transmittance(scene, start, medium, shadow_d, shadow_dist, rng)


@wp.func(inline=True)
def direct_at_surface(
    scene: wp.ref[SceneData], x: wp.vec3, n: wp.vec3, ns: wp.vec3, albedo: wp.vec3, medium: wp.int32, mis: wp.bool, u: wp.vec3, rng: wp.ref[wp.uint32]
) -> wp.vec3:
    """Next-event estimate of reflected light at a Lambert surface point (n faces the viewer, ns its shading normal).

    ``u``: the light sample's numbers (``light_seen_from``). Light below the geometric hemisphere gives
    nothing, whatever ns says; with ``mis`` a dome sample is weighed by the power heuristic against cosine sampling.
    """
    zero = wp.vec3(0.0, 0.0, 0.0)
    ls, d, dist, geometry, pick, dome = light_seen_from(scene, x, u)
    cos_s = lambert_cosine(n, ns, d)
    if cos_s <= 0.0 or geometry <= 0.0:
        return zero
    tr = surface_shadow(scene, x, n, ls, d, dist, medium, rng)
    weight = geometry * cos_s * INV_PI / pick
    if mis and dome:
        weight = weight * power_heuristic(ls.pdf * pick, wp.max(wp.dot(ns, d), 0.0) * INV_PI)
    return wp.cw_mul(wp.cw_mul(tr, ls.radiance), albedo) * weight


@wp.func
def light_density(scene: wp.ref[SceneData], index: int, x: wp.vec3, d: wp.vec3, t: float) -> float:
    """The solid-angle density with which next-event estimation at x draws direction d to light ``index``, met at distance t.

    0 for the delta lights (points, distant lights of angle 0), which only next-event estimation reaches.
    """
    light = scene.lights[index]
    q = point_query(x)
    pick = light_pick_probability(scene, q, index)
    if light.kind == LIGHT_DOME:
        return pick * dome_pdf(scene.dome, scene.dome_table, d)
    if light.kind == LIGHT_POINT:
        return 0.0
    if light.kind == LIGHT_DISTANT:
        if light.cos_half_angle >= 1.0:
            return 0.0
        return pick / (TWO_PI * (1.0 - light.cos_half_angle))
    if light.kind == LIGHT_SPHERE:
        to_center = light.position - x
        r2 = light.radius * light.radius
        if wp.dot(to_center, to_center) > r2 * ws.SPHERE_CONE_MIN_DISTANCE2:
            return pick / ws.sphere_cone(light.position, light.radius, x)[1]
        p = x + d * t
        cos_light = wp.abs(wp.dot(wp.normalize(p - light.position), d))
        return pick * t * t / (4.0 * PI * r2 * wp.max(cos_light, SPHERE_COSINE_FLOOR))
    if solid_angle_pays(light, x):
        # sample_light_from draws this light uniformly in a solid angle from x: its rectangle's, or its disk's square's
        solid_angle = float(0.0)
        if light.kind == LIGHT_RECT:
            solid_angle = ws.rect_solid_angle(light.position, light.axis_u, light.axis_v, x)
        else:
            solid_angle = ws.disk_square(light.position, light.normal, light.radius, x).solid_angle
        if solid_angle > 0.0:
            return pick / solid_angle
    area = float(0.0)
    normal = light.normal
    if light.kind == LIGHT_RECT:
        area = 4.0 * wp.length(wp.cross(light.axis_u, light.axis_v))
    elif light.kind == LIGHT_DISK:
        area = PI * light.radius * light.radius
    else:
        area = 0.5 * wp.length(wp.cross(light.axis_u, light.axis_v))
    cos_light = wp.abs(wp.dot(normal, d))
    if not (cos_light > 0.0 and area > 0.0):
        return 0.0
    return pick * t * t / (area * cos_light)


@wp.func
def sample_density(scene: wp.ref[SceneData], u_pick: float, ls: wp.ref[LightSample], x: wp.vec3, d: wp.vec3, dist: float) -> float:
    """light_density of a next-event sample drawn with the choice number u_pick (the light it picked)."""
    if scene.light_count == 0:
        return 0.0
    q = point_query(x)
    return light_density(scene, pick_light(scene, q, u_pick), x, d, dist)


@wp.func
def direct_at_layered(
    scene: wp.ref[SceneData], x: wp.vec3, n: wp.vec3, ns: wp.vec3, wo: wp.vec3, b: wp.ref[Bsdf], medium: wp.int32, mis: wp.bool, u: wp.vec3, rng: wp.ref[wp.uint32]
) -> wp.vec3:
    """Next-event estimate of reflected light at a surface of the layered model (``kernels/bsdf.py``).

    With ``mis`` every light's sample is weighed by the power heuristic against the BSDF's own
    sampling, which ``emitter_seen`` estimates beside it; delta lights keep weight 1.
    """
    zero = wp.vec3(0.0, 0.0, 0.0)
    ls, d, dist, geometry, pick, dome = light_seen_from(scene, x, u)
    if geometry <= 0.0:
        return zero
    f = eval_bsdf(scene.ggx_albedo, b, n, ns, wo, d)
    if not (max3(f) > 0.0):
        return zero
    tr = surface_shadow(scene, x, n, ls, d, dist, medium, rng)
    weight = geometry / pick
    if mis:
        p_light = sample_density(scene, u[0], ls, x, d, dist)
        if p_light > 0.0:
            weight = weight * power_heuristic(p_light, pdf_bsdf(scene.ggx_albedo, b, n, ns, wo, d))
    return wp.cw_mul(wp.cw_mul(tr, ls.radiance), f) * weight


@wp.func
def emitter_seen(scene: wp.ref[SceneData], x: wp.vec3, n: wp.vec3, s: wp.ref[BsdfSample], medium: wp.int32, rng: wp.ref[wp.uint32]) -> wp.vec3:
    """The BSDF-sampling half of MIS at a surface point x: the light the sampled direction meets first, times
    its transmittance and f cos / pdf, weighed by the power heuristic against next-event estimation.

    The ray goes through media and medium boundaries to the first opaque surface (an emitter's front
    counts), an area light on the way, or the dome and distant lights beyond everything.
    """
    zero = wp.vec3(0.0, 0.0, 0.0)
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
            tr = wp.cw_mul(tr, transmittance_over(scene, seg.medium, o, d, seg.t0, t, t - seg.t0, rng))
            light = scene.lights[index]
            le = light.radiance * cone_factor(light.spot_axis, light.cone_angle, light.cone_start, -d)
            return wp.cw_mul(wp.cw_mul(tr, le), s.weight) * mis_weight(scene, s, index, x, d, t)
        if seg.kind == SEGMENT_ESCAPE:
            tr = wp.cw_mul(tr, transmittance_over(scene, seg.medium, o, d, seg.t0, FLOAT_INF, FLOAT_INF, rng))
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
                        total = total + light.radiance * mis_weight(scene, s, i, x, d, FLOAT_INF)
            return wp.cw_mul(wp.cw_mul(tr, total), s.weight)
        tr = wp.cw_mul(tr, transmittance_over(scene, seg.medium, o, d, seg.t0, seg.t1, seg.gap + seg.reach, rng))
        if seg.kind == SEGMENT_SURFACE:
            index = scene.tri_light[seg.hit.face]
            if seg.hit.front == 0 or index < 0:
                return zero
            le = surface_emission(scene, seg.hit.face, seg.hit.u, seg.hit.v)
            return wp.cw_mul(wp.cw_mul(tr, le), s.weight) * mis_weight(scene, s, index, x, d, seg.t1)
    return zero


@wp.func
def mis_weight(scene: wp.ref[SceneData], s: wp.ref[BsdfSample], index: int, x: wp.vec3, d: wp.vec3, t: float) -> float:
    """The power heuristic's weight of a BSDF sample that met light ``index`` (1 for a delta lobe, which lights cannot sample)."""
    if s.delta != 0:
        return 1.0
    return power_heuristic(s.pdf, light_density(scene, index, x, d, t))


# ---------------------------------------------------------------------------
# the camera ray
# ---------------------------------------------------------------------------


@wp.func
def clip_to_seen_light(scene: wp.ref[SceneData], seg: wp.ref[MediumSegment], d: wp.vec3):
    """The segment cut where the camera ray first sees an area light, and that light's index (-1: none)."""
    seen = first_visible_light(scene, seg.start, d, seg.t1 - seg.start_t)
    index = int(seen[1])
    clipped = seg
    if index >= 0:
        clipped.t1 = seg.start_t + seen[0]
        clipped.end_outward = wp.vec3(0.0, 0.0, 0.0)
    return clipped, index


@wp.func
def lit_interval(o: wp.vec3, d: wp.vec3, light: wp.ref[Light], ls: wp.ref[LightSample], t0: float, t1: float) -> wp.vec2:
    """The part of [t0, t1] that a light sample can reach: all of it, or a spot's cone (empty when its ends cross)."""
    if light.cone_angle >= 0.0 and light.cone_angle < SPOT_CLIP_MAX_ANGLE:
        return cone_interval(o, d, ls.position, light.spot_axis, light.cone_angle, t0, t1)
    return wp.vec2(t0, t1)


@wp.func(inline=True)
def in_scattered(
    scene: wp.ref[SceneData],
    o: wp.vec3,
    d: wp.vec3,
    seg: wp.ref[MediumSegment],
    ls: wp.ref[LightSample],
    pick: float,
    t: float,
    geometry: float,
    u_tr: wp.vec2,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """The single-scattering estimate at o + t d: light from ``ls`` through its shadow ray, then to the camera.

    ``pick``: the probability of having picked the light; the camera's transmittance runs from the segment's start.
    ``geometry``: G over the density of (t, the light point), formed where its factors cancel: the
    technique's own ``DistanceSample.weight`` over the point's density (``single_scatter``), or the
    solid-angle orders' (``near_light_scatter``). A G recomputed here at the float32 point carries a
    rounding error that the pdf, vanishing with the cosine at the lit range's ends, does not share (a
    sample there would weigh 1e9 times its pixel). The spot's cone is applied here. In a grid medium both
    transmittances are ratio-tracking estimates and sigma_s is the density's at x: unbiased for any
    distance pdf that is positive where the integrand is. sigma_s and the phase are ``seg.scatterer``'s,
    the transmittances ``seg.medium``'s. ``u_tr``: the first march offsets of the camera's and the shadow
    ray's grid transmittance estimates (Sobol' numbers), negative for the stream's.
    """
    zero = wp.vec3(0.0, 0.0, 0.0)
    m = scene.media[seg.scatterer]
    x = o + d * t
    to_light, dist = direction_to_light(ls, x)
    g = geometry * cone_factor(ls.spot_axis, ls.cone_angle, ls.cone_start, -to_light)
    if not (g > 0.0):
        return zero
    sigma_s = m.sigma_s
    gi = grid_of(scene, seg.scatterer)
    if gi >= 0:
        sigma_s = sigma_s * grid_density(scene.grids[gi], x)
        if not (mean3(sigma_s) > 0.0):
            return zero
    tr_light = stratified_shadow_transmittance(scene, x, seg.medium, to_light, dist, u_tr[1], rng)
    tr_camera = stratified_transmittance(scene, seg.medium, o, d, seg.t0, t, t - seg.t0, u_tr[0], rng)
    weight = g * phase_value(scene, seg.scatterer, to_light, -d) / pick
    return wp.cw_mul(wp.cw_mul(wp.cw_mul(tr_camera, sigma_s), tr_light), ls.radiance) * weight


# ---------------------------------------------------------------------------
# camera segments near an area light: the point by solid angle, in two orders
# ---------------------------------------------------------------------------

# a camera segment passing nearer a rect or disk light's centre than this many times its extent (light_extent)
# is estimated by near_light_scatter; farther, the point by area and the distance by the technique. A sphere's
# segments are near at every distance: its cone beats its area everywhere (benchmarks/results/near_light_orders.md)
NEAR_SEGMENT = wp.constant(8.0)
# a disk's segments within this many radii only: beyond, its square's rejected corners cost more variance than
# the solid angle saves, and area sampling wins (benchmarks/results/near_light_orders.md, between 1 and 2 radii)
NEAR_DISK_SEGMENT = wp.constant(1.5)
# the point-free distance density of the second order is the technique's own for a virtual point this many
# extents behind a planar light's centre (a sphere's centre, isotropic): T, the phase and the cosine toward
# the light, and 1 / r^2 softened where the light's solid angle stops growing as 1 / r^2
NEAR_VIRTUAL_DEPTH = wp.constant(0.7)
# the first order's reference point is at least this many extents above a planar light's plane: closer, its
# spherical rectangle degenerates (seen edge-on) and the point's density with it
NEAR_REFERENCE_HEIGHT = wp.constant(0.25)
# the probability of the first order (point first) on a segment that passes q extents from a planar light's
# centre: NEAR_FIRST_LOW + NEAR_FIRST_PHASE |g| up to q = 1/2 (the distance first wins there in isotropic
# media, where no phase concentrates the light's directions), rising linearly to 1 at q = 2; the second order
# alone on a sphere's segments (benchmarks/results/near_light_orders.md)
NEAR_FIRST_LOW = wp.constant(0.25)
NEAR_FIRST_PHASE = wp.constant(0.5)


@wp.struct
class NearLight:
    """A camera segment near an area light, and what its two orders of sampling need (``near_light``).

    All of it depends on the segment and the light alone, so that both orders' densities are exact.
    """

    t_begin: wp.float32  # the part of the segment on the light's emitting side (all of it for a sphere)
    t_end: wp.float32
    virtual_point: wp.vec3  # the point and normal of the point-free distance density
    virtual_normal: wp.vec3
    has_reference: wp.int32  # 1: the first order draws its point by solid angle from ``reference``
    reference: ws.SphericalRect  # a rect's (a disk's square's) spherical rectangle from the reference point
    share_point_first: wp.float32


@wp.func
def light_solid_angle(light: wp.ref[Light], x: wp.vec3) -> float:
    """The solid angle that the second order's point sampler covers from x: the rect's, the disk's square's, the sphere's cone (0 from inside it)."""
    if light.kind == LIGHT_RECT:
        return ws.rect_solid_angle(light.position, light.axis_u, light.axis_v, x)
    if light.kind == LIGHT_DISK:
        return ws.disk_square(light.position, light.normal, light.radius, x).solid_angle
    to_center = light.position - x
    if wp.dot(to_center, to_center) <= light.radius * light.radius * ws.SPHERE_CONE_MIN_DISTANCE2:
        return 0.0
    return ws.sphere_cone(light.position, light.radius, x)[1]


@wp.func
def near_reach(light: wp.ref[Light]) -> float:
    """How near a rect's or disk's centre, in extents, a camera segment takes ``near_light_scatter``: NEAR_SEGMENT, a disk's NEAR_DISK_SEGMENT."""
    return wp.where(light.kind == LIGHT_DISK, NEAR_DISK_SEGMENT, NEAR_SEGMENT)


@wp.func
def near_light(light: wp.ref[Light], o: wp.vec3, d: wp.vec3, t0: float, t1: float, g: float, reach: float):
    """Whether [t0, t1] of o + t d is estimated by ``near_light_scatter`` for this light, and its NearLight.

    Rect and disk lights without a spot cone, where the segment's emitting side passes within ``reach``
    extents of the centre (the renderer's: ``near_reach``); sphere lights without a spot cone, at any distance. ``g``: the medium's anisotropy.
    """
    near = NearLight()
    if not is_area_light(light) or light.cone_angle >= 0.0:
        return False, near
    extent = light_extent(light)
    lit = wp.vec2(t0, t1)
    if light.kind != LIGHT_SPHERE:
        lit = emitting_side(light, o, d, 0.0, t0, t1)
    if not (lit[1] > lit[0]):
        return False, near
    foot = wp.dot(light.position - o, d)
    closest = o + d * wp.clamp(foot, lit[0], lit[1]) - light.position
    q = wp.sqrt(wp.dot(closest, closest)) / extent
    if light.kind != LIGHT_SPHERE and q >= reach:
        return False, near
    near.t_begin = lit[0]
    near.t_end = lit[1]
    near.virtual_point = light.position
    if light.kind == LIGHT_SPHERE:
        return True, near  # share_point_first 0
    near.virtual_point = light.position - light.normal * (NEAR_VIRTUAL_DEPTH * extent)
    near.virtual_normal = light.normal
    low = NEAR_FIRST_LOW + NEAR_FIRST_PHASE * wp.abs(g)
    near.share_point_first = wp.clamp(low + (1.0 - low) * (q - 0.5) / 1.5, low, 1.0)
    high = emitting_side(light, o, d, NEAR_REFERENCE_HEIGHT * extent, lit[0], lit[1])
    if high[1] > high[0]:
        x_ref = o + d * wp.clamp(foot, high[0], high[1])
        if light.kind == LIGHT_RECT:
            near.reference = ws.spherical_rect(light.position, light.axis_u, light.axis_v, x_ref)
        else:
            near.reference = ws.disk_square(light.position, light.normal, light.radius, x_ref)
        near.has_reference = wp.where(near.reference.solid_angle > 0.0, 1, 0)
    return True, near


@wp.func
def reference_point_pdf(light: wp.ref[Light], near: wp.ref[NearLight], y: wp.vec3) -> float:
    """The first order's area density of the light point y: by solid angle from the reference point, or uniform in area."""
    if near.has_reference != 0:
        return ws.solid_angle_area_pdf(near.reference.origin, y, light.normal, near.reference.solid_angle)
    return 1.0 / light.area


@wp.func
def near_light_sample(
    scene: wp.ref[SceneData],
    o: wp.vec3,
    d: wp.vec3,
    seg: wp.ref[MediumSegment],
    light: wp.ref[Light],
    near: wp.ref[NearLight],
    params: ws.MediumParams,
    u: wp.vec4,
    sobol: int,
    segment_distance: wp.Function,
    segment_pdf: wp.Function,
):
    """(light sample, t, G over their density) on a camera segment near an area light: two orders, one-sample MIS.

    Point first (the paper's order): the point by solid angle from the reference point, a point of the
    segment (``near_light``), else by area; then the distance from the technique for that point. Distance
    first: the distance from a point-free density toward the light, the technique's own for a virtual
    point behind the light (``NEAR_VIRTUAL_DEPTH``), on the emitting side's part of the segment; then the
    point by solid angle from the scattering point, which makes G / pdf the light's solid angle there.
    The order is drawn with probability ``share_point_first`` from the distance's number (each piece
    keeps a stratum of it), and the sample is weighed by the balance heuristic, f / (c_A p_A + c_B p_B),
    with both densities divided by G, so that no weight has a G of its own to cancel. G over the
    density is 0 where there is no sample. The forward pass (``near_light_scatter``) and the backward
    pass (``kernels/gradient.py``) share it, so that both estimate with the same samples.
    """
    share = near.share_point_first
    u_t = u[3]
    if sobol != 0:
        u_t = continuous_mixture_u(u_t, share)
    ray = ws.RaySegment(origin=o, direction=d, tmin=seg.t0, tmax=seg.t1)
    lit_ray = ws.RaySegment(origin=o, direction=d, tmin=near.t_begin, tmax=near.t_end)
    ls = sample_light(light, u[1], u[2])
    t = float(0.0)
    # the two orders' densities over G: c_A p_point p_t / G, and c_B p_t / the solid angle
    first = float(0.0)
    second = float(0.0)
    if u_t < share:
        if near.has_reference != 0:
            y = ws.spherical_rect_point(near.reference, u[1], u[2])
            off = y - light.position
            if light.kind == LIGHT_DISK and wp.dot(off, off) > light.radius * light.radius:
                return ls, t, 0.0  # the disk's square sampled past the disk
            ls.position = y
            ls.pdf = ws.solid_angle_area_pdf(near.reference.origin, y, light.normal, near.reference.solid_angle)
        ds = segment_distance(scene, ray, params, ls, seg, wp.min(u_t / share, ws.ONE_MINUS_EPSILON), sobol)
        if not (ds.pdf > 0.0 and ds.weight > 0.0 and ls.pdf > 0.0):
            return ls, t, 0.0
        t = ds.t
        first = share * ls.pdf / ds.weight
        if share < 1.0:
            if t < near.t_begin or t > near.t_end:
                # off the light's emitting side, where the integrand is 0 but for rounding at its plane: there
                # the second order's density is unbounded (the solid angle vanishes) and the MIS weight 0
                return ls, t, 0.0
            solid_angle = light_solid_angle(light, o + d * t)
            if not (solid_angle > 0.0):
                return ls, t, 0.0
            second = (1.0 - share) * segment_pdf(scene, lit_ray, params, near.virtual_point, near.virtual_normal, t) / solid_angle
    else:
        virtual = ls
        virtual.position = near.virtual_point
        virtual.normal = near.virtual_normal
        dv = segment_distance(scene, lit_ray, params, virtual, seg, wp.min((u_t - share) / (1.0 - share), ws.ONE_MINUS_EPSILON), sobol)
        if not (dv.pdf > 0.0):
            return ls, t, 0.0
        t = dv.t
        x = o + d * t
        s = ws.SolidAngleSample()
        if light.kind == LIGHT_RECT:
            s = ws.sample_rect_solid_angle(light.position, light.axis_u, light.axis_v, light.normal, x, u[1], u[2])
        elif light.kind == LIGHT_DISK:
            s = ws.sample_disk_solid_angle(light.position, light.normal, light.radius, x, u[1], u[2])
        else:
            s = ws.sample_sphere_solid_angle(light.position, light.radius, x, u[1], u[2])
        if not (s.pdf > 0.0):
            return ls, t, 0.0
        ls = from_solid_angle(ls, s)
        second = (1.0 - share) * dv.pdf / s.solid_angle
        if share > 0.0:
            w = x - s.position
            r2 = wp.dot(w, w)
            g = wp.dot(s.normal, w) / (r2 * wp.sqrt(r2))
            if g > 0.0:
                first = share * reference_point_pdf(light, near, s.position) * segment_pdf(scene, ray, params, s.position, s.normal, t) / g
    if not (first + second > 0.0):
        return ls, t, 0.0
    return ls, t, 1.0 / (first + second)


@wp.func
def near_light_scatter(
    scene: wp.ref[SceneData],
    o: wp.vec3,
    d: wp.vec3,
    seg: wp.ref[MediumSegment],
    light: wp.ref[Light],
    pick: float,
    near: wp.ref[NearLight],
    params: ws.MediumParams,
    u: wp.vec4,
    u_tr: wp.vec2,
    sobol: int,
    rng: wp.ref[wp.uint32],
    segment_distance: wp.Function,
    segment_pdf: wp.Function,
) -> wp.vec3:
    """Single scattering on a camera segment near an area light, from ``near_light_sample``'s (point, distance)."""
    ls, t, geometry = near_light_sample(scene, o, d, seg, light, near, params, u, sobol, segment_distance, segment_pdf)
    if not (geometry > 0.0):
        return wp.vec3(0.0, 0.0, 0.0)
    return in_scattered(scene, o, d, seg, ls, pick, t, geometry, u_tr, rng)


@wp.func
def point_after_distance(light: wp.ref[Light]) -> wp.bool:
    """Whether a camera segment in a grid may draw the light's point after its distance: an area light whose
    lit interval does not depend on the point (no spot cone clipping it) and whose point needs no texture map."""
    clipped = light.cone_angle >= 0.0 and light.cone_angle < SPOT_CLIP_MAX_ANGLE
    return is_area_light(light) and not clipped and not reads_maps(light)


@wp.func
def in_scattered_tracked(
    scene: wp.ref[SceneData],
    o: wp.vec3,
    d: wp.vec3,
    seg: wp.ref[MediumSegment],
    ls: wp.ref[LightSample],
    pick: float,
    t: float,
    weight: wp.vec3,
    u_shadow: float,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """The single-scattering estimate at a point o + t d that delta tracking drew in a grid, with its weight.

    ``weight`` stands for T sigma_s / pdf (kernels/grid.py: grid_flight), so the camera's
    transmittance and the distance's density are in it already.
    """
    zero = wp.vec3(0.0, 0.0, 0.0)
    x = o + d * t
    to_light, dist = direction_to_light(ls, x)
    geometry = light_geometry(ls, to_light, dist)
    if geometry <= 0.0:
        return zero
    tr_light = stratified_shadow_transmittance(scene, x, seg.medium, to_light, dist, u_shadow, rng)
    return wp.cw_mul(wp.cw_mul(weight, tr_light), ls.radiance) * (geometry * phase_value(scene, seg.scatterer, to_light, -d) / pick)


@wp.func
def shade_camera_hit(
    scene: wp.ref[SceneData],
    seg: wp.ref[MediumSegment],
    d: wp.vec3,
    beta: wp.vec3,
    radiance: wp.vec3,
    u: wp.vec3,
    qs: PixelSample,
    sobol: int,
    rng: wp.ref[wp.uint32],
) -> wp.vec3:
    """The radiance with the camera ray's (direction d) opaque hit added: its emission (front side) and its direct light (numbers ``u``).

    Lambert surfaces and, without a dome, broad layered ones (``bsdf.is_broad``: rough and weak specular)
    take next-event estimation alone, which is unbiased as every emitter is a light it samples; other
    layered surfaces MIS between a light sample and a BSDF sample (its numbers Sobol' points of ``qs``
    where ``sobol``, else three more from the stream).
    """
    total = radiance
    h = seg.hit
    if h.front != 0:
        total = total + wp.cw_mul(beta, surface_emission(scene, h.face, h.u, h.v))
    albedo = surface_albedo(scene, h.face, h.u, h.v)
    n = facing_normal(h)
    ns = shading_normal(scene, h.face, h.u, h.v, n)
    if not is_layered(scene, h.face):
        direct = direct_at_surface(scene, seg.end_point, n, ns, albedo, seg.medium, False, u, rng)
        return total + wp.cw_mul(beta, direct)
    # the layered model: light sampling and BSDF sampling, weighed by the power heuristic
    ns = mapped_normal(scene, h.face, h.u, h.v, ns, n)
    b = bsdf_at(scene, h.face, h.u, h.v, albedo, h.front)
    wo = -d
    # a dome is a light that the BSDF's sample meets often and the light's sample can miss where the
    # surface reflects most: there MIS stays, whatever the surface
    mis = scene.dome.present != 0 or not is_broad(b)
    direct = direct_at_layered(scene, seg.end_point, n, ns, wo, b, seg.medium, mis, u, rng)
    if mis:
        ub = wp.vec3()
        if sobol != 0:
            ub = surface_bsdf_numbers(qs)
        else:
            ub = uniform3(rng)
        s = sample_bsdf(scene.ggx_albedo, b, n, ns, wo, ub)
        if s.lobe != LOBE_NONE:
            direct = direct + emitter_seen(scene, seg.end_point, n, s, seg.medium, rng)
    return total + wp.cw_mul(beta, direct)


# ---------------------------------------------------------------------------
# paths of more than one vertex
# ---------------------------------------------------------------------------


@wp.func
def scatter_density(scene: wp.ref[SceneData], v: wp.ref[PathVertex], d: wp.vec3) -> float:
    """The solid-angle density with which continue_path draws direction d at vertex v (HG, or cosine about the shading normal)."""
    if v.kind == VERTEX_MEDIUM:
        return phase_value(scene, v.scatterer, d, -v.direction)
    return wp.max(wp.dot(v.shading, d), 0.0) * INV_PI


@wp.func
def continue_path(scene: wp.ref[SceneData], first: wp.ref[PathVertex], throughput: wp.vec3, max_depth: int, rng: wp.ref[wp.uint32]) -> wp.vec3:
    """Radiance of the paths through ``first`` with 2 to max_depth vertices (next-event estimation from the second)."""
    total = wp.vec3(0.0, 0.0, 0.0)
    beta = throughput
    v = first
    for depth in range(2, max_depth + 1):
        origin = v.position
        u1 = uniform(rng)
        u2 = uniform(rng)
        d = wp.vec3()
        layered = v.kind == VERTEX_SURFACE and is_layered(scene, v.face)
        if v.kind == VERTEX_MEDIUM:
            d = ws.hg_sample(v.direction, scene.media[v.scatterer].g, u1, u2)
        elif not layered:
            d = cosine_direction(v.shading, u1, u2)
            beta = wp.cw_mul(beta, v.albedo)
            cos_s = wp.dot(v.shading, d)
            if not (v.shading[0] == v.normal[0] and v.shading[1] == v.normal[1] and v.shading[2] == v.normal[2]):
                # below the geometric surface nothing is reflected; above it, the terminator's shadowing
                beta = beta * wp.where(cos_s > 0.0, lambert_cosine(v.normal, v.shading, d) / cos_s, 0.0)
            origin = offset_along(scene, v.position, v.normal)
        else:
            b = bsdf_at(scene, v.face, v.bu, v.bv, v.albedo, v.front)
            s = sample_bsdf(scene.ggx_albedo, b, v.normal, v.shading, -v.direction, wp.vec3(uniform(rng), u1, u2))
            if s.lobe == LOBE_NONE:
                break
            if depth > 2:
                # the BSDF's half of MIS for the lights next-event estimation sampled at v (the first vertex's
                # direct light is the camera hit's own estimate)
                total = total + wp.cw_mul(beta, emitter_seen(scene, v.position, v.normal, s, v.medium, rng))
            d = s.direction
            beta = wp.cw_mul(beta, s.weight)
            origin = offset_along(scene, v.position, wp.where(wp.dot(d, v.normal) >= 0.0, v.normal, -v.normal))
        nxt = free_flight(scene, origin, d, v.medium, rng)
        total = total + wp.cw_mul(beta, nxt.emitted)
        if nxt.kind == VERTEX_ESCAPED:
            # the dome seen by a path ray; the first vertex's direct light was estimated by next-event alone,
            # and a layered surface's BSDF sample met it in emitter_seen
            if depth > 2 and scene.dome.present != 0 and not layered:
                seen = wp.cw_mul(wp.cw_mul(beta, nxt.weight), dome_radiance(scene.dome, scene.textures, scene.texels, d))
                total = total + seen * power_heuristic(scatter_density(scene, v, d), dome_light_pdf(scene, v.position, d))
            break
        beta = wp.cw_mul(beta, nxt.weight)
        # MIS against the dome only where the path goes on to sample the complementary escape
        mis = depth < max_depth
        if nxt.kind == VERTEX_MEDIUM:
            direct = direct_at_medium(scene, nxt.position, nxt.medium, nxt.scatterer, -d, mis, rng)
            total = total + wp.cw_mul(beta, direct)
        elif not is_layered(scene, nxt.face):
            u = uniform3(rng)
            direct = direct_at_surface(scene, nxt.position, nxt.normal, nxt.shading, nxt.albedo, nxt.medium, mis, u, rng)
            total = total + wp.cw_mul(beta, direct)
        else:
            u = uniform3(rng)
            b = bsdf_at(scene, nxt.face, nxt.bu, nxt.bv, nxt.albedo, nxt.front)
            direct = direct_at_layered(scene, nxt.position, nxt.normal, nxt.shading, -d, b, nxt.medium, mis, u, rng)
            total = total + wp.cw_mul(beta, direct)
        if depth >= 3:
            survive = wp.clamp(max3(beta), ROULETTE_MIN_SURVIVAL, ROULETTE_MAX_SURVIVAL)
            if uniform(rng) >= survive:
                break
            beta = beta / survive
        v = nxt
    return total


# ---------------------------------------------------------------------------
# the estimator: one camera sample
# ---------------------------------------------------------------------------


@wp.func(inline=True)
def segment_numbers_of(qs: PixelSample, crossing: int, first_numbers: wp.vec4, sobol: int, rng: wp.ref[wp.uint32]) -> wp.vec4:
    """(light choice, light point u1, u2, distance) of camera segment ``crossing``: Sobol' points, or the stream.

    ``first_numbers``: with Sobol' points, ``segment_numbers(qs, 0)``, which the caller makes early.
    """
    if sobol != 0:
        if crossing > 0:
            return segment_numbers(qs, crossing)
        return first_numbers
    u_pick = uniform(rng)
    u1 = uniform(rng)
    u2 = uniform(rng)
    u_dist = uniform(rng)
    return wp.vec4(u_pick, u1, u2, u_dist)


@wp.func
def segment_scatter(
    scene: wp.ref[SceneData],
    o: wp.vec3,
    d: wp.vec3,
    seg: wp.ref[MediumSegment],
    u: wp.vec4,
    u_tr: wp.vec2,
    sobol: int,
    rng: wp.ref[wp.uint32],
    segment_distance: wp.Function,
    segment_pdf: wp.Function,
    tracks_distance: wp.Function,
    samples_distant_product: wp.Function,
) -> wp.vec3:
    """One estimate of the light that ``seg.scatterer`` scatters once toward the camera on [seg.t0, seg.t1] of the camera ray o + t d.

    A light chosen for the segment [seg.t0, seg.t1] (u[0], ``choose_light``). In a homogeneous medium near an area light (``near_light``), the
    point on it by solid angle and the distance, in two orders combined by MIS (``near_light_scatter``).
    Elsewhere a point on it by area (u[1], u[2]); the part of the segment that point lights
    (``lit_interval``); a distance there from the technique, ``segment_distance(scene, ray, params, ls,
    seg, u[3], sobol)``, weighed by ``in_scattered``; in a grid, block by block (``sample_grid_distance``).
    Where the technique is free flight alone (``tracks_distance(params)``), or the light is distant and the
    technique samples free flight for it (not ``samples_distant_product(params)``), a grid is crossed by
    delta tracking; its collisions by a global medium in the box are dropped (single_scatter estimates
    that medium's part on its own).
    """
    zero = wp.vec3(0.0, 0.0, 0.0)
    if scene.light_count == 0 or mean3(scene.media[seg.scatterer].sigma_s) <= 0.0 or not (seg.t1 > seg.t0):
        return zero
    q = segment_query(scene, o, d, seg.t0, seg.t1, seg.scatterer)
    index, pick = choose_light(scene, q, u[0])
    light = scene.lights[index]
    ls = sample_light(light, u[1], u[2])
    if reads_maps(light):
        ls = sample_mapped_light(scene, light, u[1], u[2])
    lit = lit_interval(o, d, light, ls, seg.t0, seg.t1)
    if not (lit[1] > lit[0]):
        return zero
    ray = ws.RaySegment(origin=o, direction=d, tmin=lit[0], tmax=lit[1])
    params = medium_params(scene, seg.scatterer)
    gi = grid_of(scene, seg.scatterer)
    if gi >= 0 and (tracks_distance(params) or (ls.distant != 0 and not samples_distant_product(params))):
        # free-flight sampling in a grid is delta tracking: its density is sigma_t(x) T(x), its weight
        # T sigma_s / pdf; the camera's transmittance up to the lit interval by the telescoping estimate
        # the segment's distance number draws the first tentative collision (stratified with Sobol' points)
        scattered, t, w, unused, by_base = grid_flight(scene.grids[gi], scene.majorants, o, d, lit[0], lit[1], u[3], rng)
        if not scattered or by_base:
            return zero
        before = transmittance_over(scene, seg.medium, o, d, seg.t0, lit[0], lit[0] - seg.t0, rng)
        if point_after_distance(light):
            # the distance did not depend on the point: draw it as next-event estimation does, by solid angle from x
            ls = sample_light_from(light, o + d * t, u[1], u[2])
        return in_scattered_tracked(scene, o, d, seg, ls, pick, t, wp.cw_mul(before, w), u_tr[1], rng)
    if gi >= 0 and point_after_distance(light) and (light.kind == LIGHT_SPHERE or light.kind == LIGHT_RECT or light.kind == LIGHT_DISK):
        # an area lamp in a grid: the distance first, from the block sampler toward a point-free virtual point
        # (a sphere's centre; behind a rect or disk, on segments near it), then the point by solid angle from x,
        # so that G / pdf is the solid angle there (near_light_scatter's second order, without its MIS)
        virtual = ls
        virtual.position = light.position
        virtual.normal = wp.vec3(0.0, 0.0, 0.0)
        t_begin = lit[0]
        t_end = lit[1]
        after = light.kind == LIGHT_SPHERE
        if not after:
            is_near, near = near_light(light, o, d, lit[0], lit[1], params.g, near_reach(light))
            if is_near:
                after = True
                virtual.position = near.virtual_point
                virtual.normal = near.virtual_normal
                t_begin = near.t_begin
                t_end = near.t_end
        if after:
            dv = sample_grid_distance(scene, gi, index, o, d, t_begin, t_end, virtual, params, seg, u[3], sobol, segment_distance)
            if not (dv.pdf > 0.0):
                return zero
            x = o + d * dv.t
            s = ws.SolidAngleSample()
            if light.kind == LIGHT_RECT:
                s = ws.sample_rect_solid_angle(light.position, light.axis_u, light.axis_v, light.normal, x, u[1], u[2])
            elif light.kind == LIGHT_DISK:
                s = ws.sample_disk_solid_angle(light.position, light.normal, light.radius, x, u[1], u[2])
            else:
                s = ws.sample_sphere_solid_angle(light.position, light.radius, x, u[1], u[2])
            if not (s.pdf > 0.0):
                return zero  # x inside a sphere, or a disk's square sampled past the disk
            point = from_solid_angle(ls, s)
            return in_scattered(scene, o, d, seg, point, pick, dv.t, s.solid_angle / dv.pdf, u_tr, rng)
    if gi < 0:
        # near an area light, in a homogeneous medium: the two orders of point and distance by MIS (the block
        # sampler of a grid has no density for a given light point, which the second order's weight needs)
        is_near, near = near_light(light, o, d, seg.t0, seg.t1, params.g, near_reach(light))
        if is_near:
            return near_light_scatter(scene, o, d, seg, light, pick, near, params, u, u_tr, sobol, rng, segment_distance, segment_pdf)
    ds = ws.DistanceSample()
    if gi >= 0:
        # a grid: a block by its share of the product, then the technique in its control medium (grid_sampling.py)
        ds = sample_grid_distance(scene, gi, index, o, d, lit[0], lit[1], ls, params, seg, u[3], sobol, segment_distance)
    else:
        ds = segment_distance(scene, ray, params, ls, seg, u[3], sobol)
    if not (ds.pdf > 0.0):
        return zero
    return in_scattered(scene, o, d, seg, ls, pick, ds.t, ds.weight / ls.pdf, u_tr, rng)


@wp.func(inline=True)
def single_scatter(
    scene: wp.ref[SceneData],
    o: wp.vec3,
    d: wp.vec3,
    seg: wp.ref[MediumSegment],
    u: wp.vec4,
    u_tr: wp.vec2,
    sobol: int,
    rng: wp.ref[wp.uint32],
    segment_distance: wp.Function,
    segment_pdf: wp.Function,
    tracks_distance: wp.Function,
    samples_distant_product: wp.Function,
) -> wp.vec3:
    """One estimate of the light scattered once toward the camera on [seg.t0, seg.t1] of the camera ray o + t d.

    The segment's medium's part (``segment_scatter``, numbers ``u`` and ``u_tr``); in a grid's box that a global medium
    fills too, plus the global medium's part, estimated as in a homogeneous medium with its own numbers from
    the stream and the transmittances of the two together (single scattering is a sum over the two).
    """
    total = segment_scatter(scene, o, d, seg, u, u_tr, sobol, rng, segment_distance, segment_pdf, tracks_distance, samples_distant_product)
    gi = grid_of(scene, seg.medium)
    if gi >= 0:
        base = scene.grids[gi].base_medium
        if base >= 0:
            base_seg = seg
            base_seg.scatterer = base
            u_pick = uniform(rng)
            u1 = uniform(rng)
            u2 = uniform(rng)
            u_base = wp.vec4(u_pick, u1, u2, uniform(rng))
            stream = wp.vec2(-1.0, -1.0)
            total = total + segment_scatter(scene, o, d, base_seg, u_base, stream, 0, rng, segment_distance, segment_pdf, tracks_distance, samples_distant_product)
    return total


@wp.func(inline=True)
def camera_sample(
    scene: wp.ref[SceneData],
    cs: CameraSample,
    max_depth: int,
    qs: PixelSample,
    sobol: int,
    rng: wp.ref[wp.uint32],
    segment_distance: wp.Function,
    segment_pdf: wp.Function,
    tracks_distance: wp.Function,
    samples_distant_product: wp.Function,
) -> wp.vec3:
    """The radiance of camera sample ``cs`` (film position, lens point, time): the estimator.

    Along the camera ray's medium walk, each medium segment adds its single-scattering estimate
    (``single_scatter``) and multiplies the throughput by its transmittance; the walk ends at an emitter
    seen directly, at the background, or on a surface (its emission and direct light). For max_depth > 1
    a free-flight vertex is drawn along the same ray, and the path goes on from it (``continue_path``).
    ``sobol``: whether the decisions that stratify take Sobol' points (``qs``) or the stream's numbers.
    """
    # the Sobol' numbers of the first camera segment and of a surface hit, before the BVH query: they
    # depend on the sample alone, and their chains of integer hashes then overlap the traversal
    first_numbers = wp.vec4()
    hit_numbers = wp.vec3()
    if sobol != 0:
        first_numbers = segment_numbers(qs, 0)
        hit_numbers = surface_numbers(qs)
    o, d, t_near, t_far = camera_ray(scene, cs)
    radiance = wp.vec3(0.0, 0.0, 0.0)
    beta = wp.vec3(1.0, 1.0, 1.0)
    # the first free-flight vertex along the camera ray, for paths of two vertices and more; at max_depth 1
    # its two numbers are skipped unused, so that the draws after them are the same at every depth
    flight = FreeFlight()
    if max_depth > 1:
        flight = begin_free_flight(rng)
    else:
        skip_draws(rng, 2)
    first = PathVertex()
    first.kind = VERTEX_ESCAPED
    track = max_depth > 1
    flight_tr = wp.vec3(1.0, 1.0, 1.0)  # the first vertex's flight: homogeneous segments' transmittance
    grid_w = wp.vec3(1.0, 1.0, 1.0)  # and delta tracking's weights through grid segments
    walk = walk_begin(o + d * t_near, d, t_near, t_far, scene.camera_medium, 0)
    ended = wp.bool(False)
    for crossing in range(MAX_CROSSINGS):
        seg, walk = walk_next_segment(scene, walk)
        seg, light_index = clip_to_seen_light(scene, seg, d)
        if seg.medium >= 0:
            u = segment_numbers_of(qs, crossing, first_numbers, sobol, rng)
            u_tr = wp.vec2(-1.0, -1.0)
            if sobol != 0 and grid_of(scene, seg.medium) >= 0:
                u_tr = transmittance_numbers(qs, crossing)
            ss = single_scatter(scene, o, d, seg, u, u_tr, sobol, rng, segment_distance, segment_pdf, tracks_distance, samples_distant_product)
            radiance = radiance + wp.cw_mul(beta, ss)
            length = seg.t1 - seg.t0
            gi = grid_of(scene, seg.medium)
            if gi >= 0:
                # what an emitting grid emits toward the camera (its own estimate: the flight's is for paths)
                radiance = radiance + wp.cw_mul(beta, grid_emission(scene.grids[gi], scene.majorants, o, d, seg.t0, seg.t1, rng))
            if track:
                if gi >= 0:
                    scattered, t, w, unused, by_base = grid_flight(scene.grids[gi], scene.majorants, o, d, seg.t0, seg.t1, -1.0, rng)
                    grid_w = wp.cw_mul(grid_w, w)
                    if scattered:
                        first = tracked_vertex(scene, o + d * t, d, seg.medium, wp.cw_mul(flight_tr / mean3(flight_tr), grid_w), by_base)
                        track = False
                else:
                    scattered, t, flight = flight_through(scene, flight, seg.medium, length)
                    if scattered:
                        tr_t = wp.cw_mul(flight_tr, segment_transmittance(scene, seg.medium, t))
                        first = scattering_vertex(scene, o + d * (seg.t0 + t), d, seg.medium, tr_t)
                        first.weight = wp.cw_mul(first.weight, grid_w)
                        track = False
            seg_tr = transmittance_over(scene, seg.medium, o, d, seg.t0, seg.t1, length, rng)
            beta = wp.cw_mul(beta, seg_tr)
            if gi < 0:
                flight_tr = wp.cw_mul(flight_tr, seg_tr)
        if light_index >= 0:
            light = scene.lights[light_index]
            shaping = cone_factor(light.spot_axis, light.cone_angle, light.cone_start, -d)
            radiance = radiance + wp.cw_mul(beta, light.radiance) * shaping
            ended = True
            break
        if seg.kind == SEGMENT_ESCAPE:
            if t_far >= FLOAT_INF:
                radiance = radiance + wp.cw_mul(beta, distant_radiance_seen(scene, d))
            elif scene.dome.present != 0:
                # the dome is the background beyond the far clip too, through what lies past it: surfaces
                # block it, and the media on to infinity (bounded ones and grids included) attenuate it
                beyond = shadow_transmittance(scene, o + d * t_far, seg.medium, d, FLOAT_INF, rng)
                radiance = radiance + wp.cw_mul(wp.cw_mul(beta, beyond), dome_radiance(scene.dome, scene.textures, scene.texels, d))
            ended = True
            break
        if seg.kind == SEGMENT_SURFACE:
            u_hit = hit_numbers
            if sobol == 0:
                u_hit = uniform3(rng)
            radiance = shade_camera_hit(scene, seg, d, beta, radiance, u_hit, qs, sobol, rng)
            if track:
                first = surface_vertex(scene, seg, d, flight_tr)
                first.weight = wp.cw_mul(first.weight, grid_w)
            ended = True
            break
    if not ended:
        wp.atomic_add(scene.counters, COUNTER_CROSSINGS, 1)  # given up: counted, and the renderer warns

    if max_depth > 1 and first.kind != VERTEX_ESCAPED:
        radiance = radiance + continue_path(scene, first, first.weight, max_depth, rng)
    return radiance
