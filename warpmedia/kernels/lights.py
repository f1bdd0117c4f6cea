"""Lights on the device: choosing one, points on it, what it sends toward a point, and seeing it.

A light is chosen for a point or a camera segment (``LightQuery``): in a scene of at most
``CONTRIBUTION_MAX_LIGHTS`` lights by an estimate of what each gives there (``light_importance``,
mixed with a ``POWER_SHARE`` of the power CDF), above that by power alone (``choose_light``;
docs/sampling-math.md). Then a point
on it (``sample_light``, uniform in area; ``sample_light_from`` for next-event
estimation at a point x, which samples a sphere by the cone it subtends, and a
rect or disk that x is near by the solid angle it subtends: Urena et al.'s
spherical rectangle, the disk through its square). ``light_geometry`` is the cosine at
the light over r^2 over the point's area density, with a spot's cone
(UsdLux ShapingAPI, ``cone_factor``). Camera rays see the emitting side of area
lights (``first_visible_light``) and, escaping, the dome and distant lights.
"""

import warp as wp

import warpmedia.sampling as ws

from ..constants import FLOAT_INF, TWO_PI
from ..device.lights import CONTRIBUTION_MAX_LIGHTS
from ..device.structs import LIGHT_DISK, LIGHT_DISTANT, LIGHT_DOME, LIGHT_POINT, LIGHT_RECT, LIGHT_SPHERE, LIGHT_TRIANGLE, Light, SceneData
from .dome import dome_pdf, dome_radiance, sample_dome
from .surface import surface_emission

wp.set_module_options({"enable_backward": False})

# cone_interval needs a cone narrower than a half-space (pi / 2); the camera segments of wider
# spots are sampled whole, and cone_factor gives their unlit part zero weight
SPOT_CLIP_MAX_ANGLE = wp.constant(1.5)
# next-event estimation samples a rect or disk light by the solid angle it subtends from points nearer its
# centre than this many times its extent (half-diagonal, radius): there its cosine and r^2 vary over it, and
# area sampling's weight with them; farther, area sampling is as good and costs nothing (docs/decisions.md)
SOLID_ANGLE_NEAR = wp.constant(8.0)
# but a disk's within this many radii only: its solid angle is sampled through its circumscribed square, whose
# corners' directions give no point (1 - p of them, p -> pi/4 far off), a relative variance (1 - p) / p that
# area sampling's falls below from about one radius off its centre (docs/decisions.md)
DISK_SOLID_ANGLE_NEAR = wp.constant(1.0)


@wp.struct
class LightSample:
    """A point on a light (or a direction to a distant one) and what it emits toward the shading point."""

    position: wp.vec3
    normal: wp.vec3  # emitting side's normal; zero for a point light
    pdf: wp.float32  # area density (solid-angle density for distant lights; 1 for delta lights)
    radiance: wp.vec3
    distant: wp.int32
    direction: wp.vec3  # distant lights: unit direction toward the light
    spot_axis: wp.vec3
    cone_angle: wp.float32
    cone_start: wp.float32
    # a sample drawn by solid angle (a sphere's cone of directions, a rect's spherical rectangle, a disk's square):
    # 1 / its solid-angle density, which is G / pdf (times the spot's cone) without recomputing the cosine at the
    # light; 0 for the others. With solid_angle > 0, pdf = 0 means "no point" (a disk's square missed the disk)
    solid_angle: wp.float32


# the share of the power CDF in every choice by contribution: a light that the importance estimate
# misses (a spot's soft edge, an area light's cosine) keeps at least this share of its power's probability
POWER_SHARE = wp.constant(0.1)
# a point light's importance has this floor under its squared distance, and a camera segment's under its
# distance to the light: finite where the point or the ray passes through it
IMPORTANCE_MIN_DISTANCE = wp.constant(1.0e-6)


# the choice by contribution's importance of each light, computed once per choice
LightImportances = wp.types.vector(length=CONTRIBUTION_MAX_LIGHTS, dtype=wp.float32)


@wp.struct
class LightQuery:
    """Where a light is chosen for: a point x (``point_query``) or a camera segment (``segment_query``).

    The choice and every density that divides by it take the same query, so that the probability in
    each weight is the one the choice used.
    """

    origin: wp.vec3  # the point, or the ray's origin
    direction: wp.vec3  # the ray's unit direction (segments)
    t0: wp.float32
    t1: wp.float32
    sigma_t: wp.float32  # a homogeneous medium's least extinction over the segment, 0 elsewhere
    segment: wp.int32


@wp.func
def point_query(x: wp.vec3) -> LightQuery:
    """The light choice at a point (next-event estimation at a surface or medium vertex, and its MIS densities)."""
    q = LightQuery()
    q.origin = x
    return q


@wp.func
def segment_query(scene: wp.ref[SceneData], o: wp.vec3, d: wp.vec3, t0: float, t1: float, medium: int) -> LightQuery:
    """The light choice for [t0, t1] of a camera ray o + t d in ``medium`` (single scattering)."""
    q = LightQuery()
    q.origin = o
    q.direction = d
    q.t0 = t0
    q.t1 = t1
    q.segment = 1
    m = scene.media[medium]
    if m.grid < 0:
        q.sigma_t = wp.min(wp.min(m.sigma_t[0], m.sigma_t[1]), m.sigma_t[2])
    return q


@wp.func
def choice_center_extent(light: wp.ref[Light]):
    """A local light's centre and the radius of a ball about it that holds it (a triangle's about its centroid)."""
    if light.kind == LIGHT_TRIANGLE:
        center = light.position + (light.axis_u + light.axis_v) / 3.0
        r0 = wp.length(light.position - center)
        r1 = wp.length(light.position + light.axis_u - center)
        r2 = wp.length(light.position + light.axis_v - center)
        return center, wp.max(r0, wp.max(r1, r2))
    if light.kind == LIGHT_POINT:
        return light.position, 0.0
    return light.position, light_extent(light)


@wp.func
def is_planar_light(light: wp.ref[Light]) -> wp.bool:
    return light.kind == LIGHT_RECT or light.kind == LIGHT_DISK or light.kind == LIGHT_TRIANGLE


@wp.func
def cone_bound(light: wp.ref[Light], center: wp.vec3, extent: float, x: wp.vec3) -> float:
    """An upper bound of a spot's ``cone_factor`` toward x over the ball (center, extent) that holds the light."""
    if light.cone_angle < 0.0:
        return 1.0
    w = x - center
    dist = wp.length(w)
    if dist <= extent:
        return 1.0
    spread = wp.asin(extent / dist)
    return cone_falloff(wp.acos(wp.clamp(wp.dot(light.spot_axis, w / dist), -1.0, 1.0)) - spread, light.cone_angle, light.cone_start)


@wp.func
def cosine_bound(normal: wp.vec3, w: wp.vec3, extent: float) -> float:
    """An upper bound of the cosine at a planar light toward x = centre + w, over the ball of radius extent; 0 behind it."""
    h = wp.dot(w, normal)
    if h <= 0.0:
        return 0.0
    dist = wp.length(w)
    if dist <= extent:
        return 1.0
    cos_c = h / dist
    sin_spread = extent / dist
    cos_spread = wp.sqrt(wp.max(1.0 - sin_spread * sin_spread, 0.0))
    if cos_c >= cos_spread:
        return 1.0
    sin_c = wp.sqrt(wp.max(1.0 - cos_c * cos_c, 0.0))
    return cos_c * cos_spread + sin_c * sin_spread


@wp.func
def emitting_side(light: wp.ref[Light], o: wp.vec3, d: wp.vec3, height: float, t0: float, t1: float) -> wp.vec2:
    """The part of [t0, t1] of the ray o + t d at least ``height`` above a planar light's plane, on its emitting side (ends crossed: none)."""
    h0 = wp.dot(o - light.position, light.normal) - height
    dn = wp.dot(d, light.normal)
    lo = t0
    hi = t1
    if dn > 0.0:
        lo = wp.max(lo, -h0 / dn)
    elif dn < 0.0:
        hi = wp.min(hi, -h0 / dn)
    elif h0 <= 0.0:
        return wp.vec2(1.0, 0.0)
    return wp.vec2(lo, hi)


@wp.func
def effective_length(length: float, sigma_t: float) -> float:
    """The integral of exp(-sigma_t s) over [0, length]: the length, or less where extinction makes the far part negligible."""
    x = sigma_t * length
    if x < 1.0e-3:
        return length * (1.0 - 0.5 * x)
    return (1.0 - wp.exp(-x)) / sigma_t


@wp.func
def light_importance(scene: wp.ref[SceneData], index: int, q: wp.ref[LightQuery]) -> float:
    """An estimate of the unoccluded light that light ``index`` sends to the query's point (fluence) or along its segment.

    ``scene.light_strength`` holds each light's scale (device/lights.py: choice_strength). At a point:
    a dome or distant light its strength (no falloff); a local light its strength over max(d^2, extent^2),
    times a bound of its spot cone and, for a planar light, of its cosine (0 behind it). On a segment: the
    integral of that over the segment, by the equi-angular normalisation (theta_b - theta_a) / h with h at
    least the light's extent, on the part of the segment in front of a planar light and inside a spot's
    cone widened to hold the light; a dome or distant light its strength times the segment's length, where
    a homogeneous medium's extinction shortens it (``effective_length``).
    """
    light = scene.lights[index]
    strength = scene.light_strength[index]
    if not (strength > 0.0):
        return 0.0
    if light.kind == LIGHT_DOME or light.kind == LIGHT_DISTANT:
        if q.segment == 0:
            return strength
        return strength * effective_length(q.t1 - q.t0, q.sigma_t)
    center, extent = choice_center_extent(light)
    planar = is_planar_light(light)
    if q.segment == 0:
        w = q.origin - center
        bound = cone_bound(light, center, extent, q.origin)
        if planar:
            bound = bound * cosine_bound(light.normal, w, extent)
        return strength * bound / wp.max(wp.max(wp.dot(w, w), extent * extent), IMPORTANCE_MIN_DISTANCE * IMPORTANCE_MIN_DISTANCE)
    o = q.origin
    d = q.direction
    lo = q.t0
    hi = q.t1
    if planar:
        side = emitting_side(light, o, d, 0.0, lo, hi)
        lo = side[0]
        hi = side[1]
    if light.cone_angle >= 0.0 and light.cone_angle < SPOT_CLIP_MAX_ANGLE and hi > lo:
        # the cone from an apex this far behind the centre holds every point's cone of the light
        apex = center - light.spot_axis * (extent / wp.sin(light.cone_angle))
        lit = cone_interval(o, d, apex, light.spot_axis, light.cone_angle, lo, hi)
        lo = lit[0]
        hi = lit[1]
    if not (hi > lo):
        return 0.0
    tc = wp.dot(center - o, d)
    h = wp.max(wp.length(center - (o + d * tc)), wp.max(extent, IMPORTANCE_MIN_DISTANCE))
    return strength * (wp.atan((hi - tc) / h) - wp.atan((lo - tc) / h)) / h


@wp.func
def power_pick_probability(scene: wp.ref[SceneData], index: int) -> float:
    """The probability of light ``index`` in the power CDF."""
    if index == 0:
        return scene.light_cdf[0]
    return scene.light_cdf[index] - scene.light_cdf[index - 1]


@wp.func
def importance_scale(scene: wp.ref[SceneData], q: wp.ref[LightQuery]) -> float:
    """(1 - POWER_SHARE) / the lights' total importance for q; 0 where the choice is by power alone.

    By power alone: a scene of more than CONTRIBUTION_MAX_LIGHTS lights (``light_choice`` 0), and a query
    whose total is 0 or not finite.
    """
    if scene.light_choice == 0:
        return 0.0
    total = float(0.0)
    for i in range(scene.light_count):
        total = total + light_importance(scene, i, q)
    if not (total > 0.0 and total < FLOAT_INF):
        return 0.0
    return (1.0 - POWER_SHARE) / total


@wp.func
def mixed_probability(scene: wp.ref[SceneData], q: wp.ref[LightQuery], index: int, scale: float) -> float:
    if scale == 0.0:
        return power_pick_probability(scene, index)
    return light_importance(scene, index, q) * scale + POWER_SHARE * power_pick_probability(scene, index)


@wp.func
def choose_light(scene: wp.ref[SceneData], q: wp.ref[LightQuery], u: float):
    """(index, probability) of a light chosen for q with the number u: by contribution, or by power (``importance_scale``'s rule).

    The index is the first whose running sum of probabilities passes u, among lights of positive
    probability (the last of them where rounding leaves the sum short of u).
    """
    importance = LightImportances()
    total = float(0.0)
    if scene.light_choice != 0:
        for i in range(scene.light_count):
            importance[i] = light_importance(scene, i, q)
            total = total + importance[i]
    if not (total > 0.0 and total < FLOAT_INF):
        index = ws.pick_by_cdf(scene.light_cdf, 0, scene.light_count, u)
        return index, power_pick_probability(scene, index)
    scale = (1.0 - POWER_SHARE) / total
    running = float(0.0)
    chosen = int(-1)
    chosen_p = float(0.0)
    found = int(0)
    for i in range(scene.light_count):
        # as mixed_probability, from the importance computed once
        p = importance[i] * scale + POWER_SHARE * power_pick_probability(scene, i)
        running = running + p
        if p > 0.0 and found == 0:
            chosen = i
            chosen_p = p
            if u < running:
                found = 1
    return chosen, chosen_p


@wp.func
def pick_light(scene: wp.ref[SceneData], q: wp.ref[LightQuery], u: float) -> int:
    """The index ``choose_light`` draws for q with the number u."""
    index, p = choose_light(scene, q, u)
    return index


@wp.func
def light_pick_probability(scene: wp.ref[SceneData], q: wp.ref[LightQuery], index: int) -> float:
    """The probability with which ``choose_light`` draws light ``index`` for q."""
    return mixed_probability(scene, q, index, importance_scale(scene, q))


@wp.func
def dome_light_pdf(scene: wp.ref[SceneData], x: wp.vec3, d: wp.vec3) -> float:
    """The solid-angle density with which next-event estimation at x draws direction d from the dome (0 without one)."""
    if scene.dome.present == 0:
        return 0.0
    q = point_query(x)
    return light_pick_probability(scene, q, scene.dome.light_index) * dome_pdf(scene.dome, scene.dome_table, d)


@wp.func
def cone_factor(axis: wp.vec3, cone_angle: float, cone_start: float, emit_dir: wp.vec3) -> float:
    """ShapingAPI's cone: 1 inside cone_start, 0 beyond cone_angle, a smoothstep in angle between."""
    if cone_angle < 0.0:
        return 1.0
    return cone_falloff(wp.acos(wp.clamp(wp.dot(axis, emit_dir), -1.0, 1.0)), cone_angle, cone_start)


@wp.func
def cone_falloff(off_axis: float, cone_angle: float, cone_start: float) -> float:
    """A spot's emission at an angle off_axis from its axis: 1 inside cone_start, 0 beyond cone_angle, a smoothstep between."""
    if off_axis > cone_angle:
        return 0.0
    if off_axis <= cone_start:
        return 1.0
    x = (off_axis - cone_start) / (cone_angle - cone_start)
    return 1.0 - x * x * (3.0 - 2.0 * x)


@wp.func
def cone_interval(o: wp.vec3, d: wp.vec3, apex: wp.vec3, axis: wp.vec3, cone_angle: float, t0: float, t1: float) -> wp.vec2:
    """The part of [t0, t1] of the ray o + t d inside the cone (apex, axis, half-angle cone_angle < pi/2).

    A cone narrower than a half-space is convex, so the part is one interval;
    it is empty when its ends cross.
    """
    c = wp.cos(cone_angle)
    c2 = c * c
    w = o - apex
    wa = wp.dot(w, axis)
    da = wp.dot(d, axis)
    qa = da * da - c2
    qb = 2.0 * (wa * da - c2 * wp.dot(w, d))
    qc = wa * wa - c2 * wp.dot(w, w)
    lo = t0
    hi = t1
    # the nappe that opens along the axis: w.a + t d.a >= 0
    if da > 0.0:
        lo = wp.max(lo, -wa / da)
    elif da < 0.0:
        hi = wp.min(hi, -wa / da)
    elif wa < 0.0:
        return wp.vec2(1.0, 0.0)
    disc = qb * qb - 4.0 * qa * qc
    if wp.abs(qa) < 1.0e-12:
        # the ray runs parallel to the cone's side: the quadratic is linear
        if qb > 0.0:
            lo = wp.max(lo, -qc / qb)
        elif qb < 0.0:
            hi = wp.min(hi, -qc / qb)
        elif qc < 0.0:
            return wp.vec2(1.0, 0.0)
        return wp.vec2(lo, hi)
    if disc < 0.0:
        if qa < 0.0:
            return wp.vec2(1.0, 0.0)  # always outside
        return wp.vec2(lo, hi)  # always inside the double cone: the nappe test decides
    root = wp.sqrt(disc)
    q = -0.5 * (qb + wp.where(qb >= 0.0, root, -root))
    r0 = q / qa
    r1 = qc / q
    if q == 0.0:
        r1 = r0
    ra = wp.min(r0, r1)
    rb = wp.max(r0, r1)
    if qa < 0.0:
        lo = wp.max(lo, ra)
        hi = wp.min(hi, rb)
    else:
        # inside the double cone outside the roots: the nappe constraint keeps one side
        if lo >= ra:
            lo = wp.max(lo, rb)
        else:
            hi = wp.min(hi, ra)
    return wp.vec2(lo, hi)


@wp.func
def triangle_barycentrics(light: wp.ref[Light], p: wp.vec3) -> wp.vec2:
    """wp.mesh_query_ray's (u, v) of a point p on a triangle light (the weights of its corners 0 and 1)."""
    w = p - light.position
    d00 = wp.dot(light.axis_u, light.axis_u)
    d01 = wp.dot(light.axis_u, light.axis_v)
    d11 = wp.dot(light.axis_v, light.axis_v)
    d20 = wp.dot(w, light.axis_u)
    d21 = wp.dot(w, light.axis_v)
    denom = d00 * d11 - d01 * d01
    b1 = (d11 * d20 - d01 * d21) / denom
    b2 = (d00 * d21 - d01 * d20) / denom
    return wp.vec2(1.0 - b1 - b2, b1)


@wp.func
def reads_maps(light: wp.ref[Light]) -> wp.bool:
    """Whether a light's samples need the scene's maps: the dome, and triangles of a textured emitter."""
    return light.kind == LIGHT_DOME or light.textured_face > 0


@wp.func
def sample_mapped_light(scene: wp.ref[SceneData], light: wp.ref[Light], u1: float, u2: float) -> LightSample:
    """A sample of a light that ``reads_maps``: a dome direction, or a point on a textured emitter with its radiance there.

    Kept apart from ``sample_light`` so that the other lights' samples do not take the scene.
    """
    if light.kind == LIGHT_DOME:
        ls = LightSample()
        ds = sample_dome(scene.dome, scene.textures, scene.texels, scene.dome_table, u1, u2)
        ls.distant = 1
        ls.direction = ds.direction
        ls.pdf = ds.pdf
        ls.radiance = ds.radiance
        ls.cone_angle = -1.0
        if not (ds.pdf > 0.0):
            ls.pdf = 1.0
            ls.radiance = wp.vec3(0.0, 0.0, 0.0)
        return ls
    ls = sample_light(light, u1, u2)
    bary = triangle_barycentrics(light, ls.position)
    ls.radiance = surface_emission(scene, light.textured_face - 1, bary[0], bary[1])
    return ls


@wp.func
def sample_light(light: wp.ref[Light], u1: float, u2: float) -> LightSample:
    ls = LightSample()
    ls.radiance = light.radiance
    ls.distant = 0
    ls.spot_axis = light.spot_axis
    ls.cone_angle = light.cone_angle
    ls.cone_start = light.cone_start
    if light.kind == LIGHT_RECT:
        a = ws.sample_rect(light.position, light.axis_u, light.axis_v, light.normal, u1, u2)
        ls.position = a.position
        ls.normal = a.normal
        ls.pdf = a.pdf
    elif light.kind == LIGHT_DISK:
        a = ws.sample_disk(light.position, light.normal, light.radius, u1, u2)
        ls.position = a.position
        ls.normal = a.normal
        ls.pdf = a.pdf
    elif light.kind == LIGHT_SPHERE:
        a = ws.sample_sphere(light.position, light.radius, u1, u2)
        ls.position = a.position
        ls.normal = a.normal
        ls.pdf = a.pdf
    elif light.kind == LIGHT_TRIANGLE:
        a = ws.sample_triangle(light.position, light.position + light.axis_u, light.position + light.axis_v, u1, u2)
        ls.position = a.position
        ls.normal = a.normal
        ls.pdf = a.pdf
    elif light.kind == LIGHT_POINT:
        ls.position = light.position
        ls.normal = wp.vec3(0.0, 0.0, 0.0)
        ls.pdf = 1.0
    else:
        ls.distant = 1
        toward = -light.normal
        ls.pdf = 1.0
        ls.direction = toward
        if light.cos_half_angle < 1.0:
            ls.direction = ws.sample_cone(toward, 1.0 - light.cos_half_angle, u1, u2)
            ls.pdf = 1.0 / (TWO_PI * (1.0 - light.cos_half_angle))
    return ls


@wp.func
def light_extent(light: wp.ref[Light]) -> float:
    """The radius of a sphere about an area light's centre that holds it: a rect's half-diagonal, a disk's or sphere's radius."""
    if light.kind == LIGHT_RECT:
        return wp.sqrt(wp.length_sq(light.axis_u) + wp.length_sq(light.axis_v))
    return light.radius


@wp.func
def solid_angle_pays(light: wp.ref[Light], x: wp.vec3) -> wp.bool:
    """Whether next-event estimation at x samples a rect or disk light by solid angle: x on its emitting side, near it."""
    if light.kind != LIGHT_RECT and light.kind != LIGHT_DISK:
        return False
    w = x - light.position
    near = wp.where(light.kind == LIGHT_DISK, DISK_SOLID_ANGLE_NEAR, SOLID_ANGLE_NEAR) * light_extent(light)
    return wp.dot(w, light.normal) > 0.0 and wp.dot(w, w) < near * near


@wp.func
def from_solid_angle(ls: LightSample, s: ws.SolidAngleSample) -> LightSample:
    """A light's sample with its point from a solid-angle sampler."""
    out = ls
    out.position = s.position
    out.normal = s.normal
    out.pdf = s.pdf
    out.solid_angle = s.solid_angle
    return out


@wp.func
def sample_light_from(light: wp.ref[Light], x: wp.vec3, u1: float, u2: float) -> LightSample:
    """A light sample for next-event estimation at x: by the solid angle the light subtends where that pays.

    A sphere seen from outside: uniform in its cone of directions (half the points of uniform area
    sampling are on its far side). A rect or disk that x is near, on its emitting side
    (``solid_angle_pays``): uniform in its spherical rectangle, or its square's. The pdf stays in area
    measure, and ``solid_angle`` holds G / pdf = 1 / pdf_solid_angle (ws.SolidAngleSample).
    """
    ls = sample_light(light, u1, u2)
    if light.kind == LIGHT_SPHERE:
        s = ws.sample_sphere_solid_angle(light.position, light.radius, x, u1, u2)
        if s.pdf > 0.0:
            return from_solid_angle(ls, s)
        return ls  # x on or inside the sphere: its area
    if solid_angle_pays(light, x):
        s = ws.SolidAngleSample()
        if light.kind == LIGHT_RECT:
            s = ws.sample_rect_solid_angle(light.position, light.axis_u, light.axis_v, light.normal, x, u1, u2)
        else:
            s = ws.sample_disk_solid_angle(light.position, light.normal, light.radius, x, u1, u2)
        if s.solid_angle > 0.0:
            return from_solid_angle(ls, s)
    return ls


@wp.func
def direction_to_light(ls: wp.ref[LightSample], x: wp.vec3):
    """The unit direction from x to a light sample, and its distance (+inf for a distant light)."""
    if ls.distant != 0:
        return ls.direction, FLOAT_INF
    to_light = ls.position - x
    dist = wp.sqrt(wp.dot(to_light, to_light))
    return to_light / dist, dist


@wp.func
def light_geometry(ls: wp.ref[LightSample], d: wp.vec3, dist: float) -> float:
    """G / pdf: cosine at the light (and its spot cone) over r^2 over the area pdf (1/pdf for distant lights)."""
    if ls.distant != 0:
        return 1.0 / ls.pdf
    if ls.solid_angle > 0.0:
        if not (ls.pdf > 0.0):
            return 0.0  # a disk's square sampled a direction past the disk
        return ls.solid_angle * cone_factor(ls.spot_axis, ls.cone_angle, ls.cone_start, -d)
    cosine = float(1.0)
    if wp.length_sq(ls.normal) > 0.0:
        cosine = wp.max(-wp.dot(ls.normal, d), 0.0)
    return cosine * cone_factor(ls.spot_axis, ls.cone_angle, ls.cone_start, -d) / (dist * dist * ls.pdf)


@wp.func
def is_area_light(light: wp.ref[Light]) -> wp.bool:
    """Whether camera rays can see a light's own surface: rect, disk and sphere lights (mesh lights are triangles of the BVH)."""
    return light.kind == LIGHT_RECT or light.kind == LIGHT_DISK or light.kind == LIGHT_SPHERE


@wp.func
def intersect_light(light: wp.ref[Light], o: wp.vec3, d: wp.vec3, max_t: float) -> float:
    """Where a camera ray meets the emitting side of an area light (rect, disk, sphere), or +inf."""
    if light.kind == LIGHT_RECT or light.kind == LIGHT_DISK:
        denom = wp.dot(d, light.normal)
        if denom >= 0.0:
            return FLOAT_INF  # parallel, or arriving at the back
        t = wp.dot(light.position - o, light.normal) / denom
        if not (t > 0.0 and t < max_t):
            return FLOAT_INF
        q = o + d * t - light.position
        if light.kind == LIGHT_DISK:
            if wp.length_sq(q) > light.radius * light.radius:
                return FLOAT_INF
            return t
        x = wp.dot(q, light.axis_u) / wp.length_sq(light.axis_u)
        y = wp.dot(q, light.axis_v) / wp.length_sq(light.axis_v)
        if wp.abs(x) > 1.0 or wp.abs(y) > 1.0:
            return FLOAT_INF
        return t
    if light.kind == LIGHT_SPHERE:
        oc = o - light.position
        b = wp.dot(oc, d)
        c = wp.dot(oc, oc) - light.radius * light.radius
        if c <= 0.0:
            return FLOAT_INF  # inside the sphere: its outward emission is not seen
        disc = b * b - c
        if disc < 0.0:
            return FLOAT_INF
        t = -b - wp.sqrt(disc)
        if t > 0.0 and t < max_t:
            return t
    return FLOAT_INF


@wp.func
def first_visible_light(scene: wp.ref[SceneData], o: wp.vec3, d: wp.vec3, max_t: float) -> wp.vec2:
    """(t, light index) of the nearest area light a ray sees before max_t; index -1 if none."""
    best_t = max_t
    best = int(-1)
    for i in range(scene.light_count):
        light = scene.lights[i]
        if is_area_light(light):
            t = intersect_light(light, o, d, best_t)
            if t < best_t:
                best_t = t
                best = i
    return wp.vec2(best_t, float(best))


@wp.func
def distant_radiance_seen(scene: wp.ref[SceneData], d: wp.vec3) -> wp.vec3:
    """Radiance of the dome and of the distant lights whose cones contain direction d (escaping rays)."""
    total = dome_radiance(scene.dome, scene.textures, scene.texels, d)
    for i in range(scene.light_count):
        light = scene.lights[i]
        if light.kind == LIGHT_DISTANT and light.cos_half_angle < 1.0:
            if wp.dot(-light.normal, d) >= light.cos_half_angle:
                total = total + light.radiance
    return total


