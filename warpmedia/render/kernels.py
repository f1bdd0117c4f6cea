"""The render kernel, generated per distance-sampling technique.

``render_kernel(iso, aniso, mis)`` builds (and caches) a kernel whose camera
segments use technique ``iso`` in isotropic media (g = 0) and ``aniso`` in the
others; with ``mis`` each camera segment instead draws from ``transmittance``
or the technique with probability 1/2 and weighs by the balance heuristic. Each
kernel is its own Warp module, so a render compiles only the technique it uses.

The estimator, per camera sample:

- walk the camera ray through its medium segments, up to the first opaque
  surface, the first visible area light, or infinity;
- in each segment, one single-scattering estimate: a light picked by power, a
  point on it, a distance from the technique (free flight for a distant
  light, or with ``distant_product`` techniques free flight times the
  light's transmittance: ``distant.py``), and a shadow ray through the
  media between;
- emitters seen directly, and direct light at the first opaque surface;
- for max_depth > 1, a free-flight path from a vertex drawn along the same
  camera ray (spectral MIS over the RGB channels), with next-event estimation
  at every later vertex, HG and Lambert sampling, and Russian roulette. The
  first vertex gets no next-event estimate: the single-scattering estimates
  above already count those paths.
"""

import warp as wp

import warpmedia.sampling as ws

from .device import (
    FLOAT_INF,
    LIGHT_DISTANT,
    MAX_CROSSINGS,
    SceneData,
    boundary_hit,
    camera_clip,
    camera_ray_direction,
    closest_hit,
    cone_factor,
    cone_interval,
    cosine_direction,
    direct_at_medium,
    direct_at_surface,
    distant_radiance_seen,
    emitted_toward,
    first_visible_light,
    is_boundary,
    light_geometry,
    light_pick_probability,
    max3,
    mean3,
    medium_after_crossing,
    medium_params,
    offset_along,
    offset_length,
    phase_value,
    pick_light,
    sample_light,
    sample_stream,
    segment_transmittance,
    shadow_transmittance,
)
from .distant import no_light_point, sample_distant_product

_CACHE = {}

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
    normal: wp.vec3  # surfaces: geometric normal, turned toward the arriving path
    albedo: wp.vec3
    weight: wp.vec3  # transmittance x (sigma_s at a scattering point) / sampling density


@wp.func
def free_flight(scene: SceneData, o: wp.vec3, d: wp.vec3, medium: wp.int32, rng: wp.uint32):
    """Trace a path ray to its next vertex, drawing the distance with spectral MIS over RGB.

    A channel c is chosen uniformly and exp(-sigma_t[c] t) is sampled; the
    density of the result is the mean over channels, which makes the weight
    T sigma_s / mean(sigma_t T) at a scattering point and T / mean(T) at a surface.
    """
    state = rng
    hero = wp.min(int(wp.randf(state) * 3.0), 2)
    depth_left = -wp.log(1.0 - wp.randf(state))  # optical depth to the scattering event, in channel hero
    v = PathVertex()
    v.kind = VERTEX_ESCAPED
    tr = wp.vec3(1.0, 1.0, 1.0)
    pos = o
    med = medium
    gap = float(0.0)  # the stretch of the new medium skipped by the last boundary offset
    for crossing in range(MAX_CROSSINGS):
        h = closest_hit(scene, pos, d, FLOAT_INF)
        if med >= 0:
            m = scene.media[med]
            sc = m.sigma_t[hero]
            if sc * (gap + h.t) >= depth_left:
                t = depth_left / sc
                tr_t = wp.cw_mul(tr, segment_transmittance(scene, med, t))
                v.kind = VERTEX_MEDIUM
                v.position = pos + d * (t - gap)
                v.direction = d
                v.medium = med
                v.weight = wp.cw_mul(tr_t, m.sigma_s) / mean3(wp.cw_mul(tr_t, m.sigma_t))
                return v, state
            depth_left = depth_left - sc * (gap + h.t)
        if h.t >= FLOAT_INF:
            return v, state
        tr = wp.cw_mul(tr, segment_transmittance(scene, med, gap + h.t))
        hit_point = pos + d * h.t
        if is_boundary(scene, h.material):
            med = medium_after_crossing(scene, h)
            gap = offset_length(scene, hit_point)
            pos = hit_point + d * gap
            continue
        v.kind = VERTEX_SURFACE
        v.position = hit_point
        v.direction = d
        v.medium = med
        v.normal = wp.where(h.front != 0, h.normal, -h.normal)
        v.albedo = scene.mat_albedo[h.material]
        v.weight = tr / mean3(tr)
        return v, state
    return v, state


@wp.func
def continue_path(scene: SceneData, first: PathVertex, throughput: wp.vec3, max_depth: int, rng: wp.uint32):
    """Radiance of the paths through ``first`` with 2 to max_depth vertices (next-event estimation from the second)."""
    state = rng
    total = wp.vec3(0.0, 0.0, 0.0)
    beta = throughput
    v = first
    for depth in range(2, max_depth + 1):
        origin = v.position
        d = wp.vec3()
        if v.kind == VERTEX_MEDIUM:
            u1 = wp.randf(state)
            u2 = wp.randf(state)
            d = ws.hg_sample(v.direction, scene.media[v.medium].g, u1, u2)
        else:
            u1 = wp.randf(state)
            u2 = wp.randf(state)
            d = cosine_direction(v.normal, u1, u2)
            beta = wp.cw_mul(beta, v.albedo)
            origin = offset_along(scene, v.position, v.normal)
        nxt, state = free_flight(scene, origin, d, v.medium, state)
        if nxt.kind == VERTEX_ESCAPED:
            break
        beta = wp.cw_mul(beta, nxt.weight)
        if nxt.kind == VERTEX_MEDIUM:
            direct, state = direct_at_medium(scene, nxt.position, nxt.medium, -d, state)
            total = total + wp.cw_mul(beta, direct)
        else:
            direct, state = direct_at_surface(scene, nxt.position, nxt.normal, nxt.albedo, nxt.medium, state)
            total = total + wp.cw_mul(beta, direct)
        if depth >= 3:
            survive = wp.clamp(max3(beta), 0.05, 0.95)
            if wp.randf(state) >= survive:
                break
            beta = beta / survive
        v = nxt
    return total, state


def render_kernel(iso_technique, aniso_technique, mis=False):
    """The render kernel for a pair of techniques (compiled on first launch, then cached by Warp)."""
    key = (iso_technique, aniso_technique, bool(mis))
    if key in _CACHE:
        return _CACHE[key]
    iso_sample, iso_pdf = ws.technique_functions(iso_technique)
    aniso_sample, aniso_pdf = ws.technique_functions(aniso_technique)
    use_mis = bool(mis)
    same = iso_technique == aniso_technique
    iso_distant = ws.TECHNIQUE_INFO[iso_technique].distant_product
    aniso_distant = ws.TECHNIQUE_INFO[aniso_technique].distant_product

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
        scene: SceneData, ray: ws.RaySegment, medium: ws.MediumParams, toward: wp.vec3, start_outward: wp.vec3, end_outward: wp.vec3, u: float
    ) -> ws.DistanceSample:
        """Free flight, times the light's transmittance where this medium's technique asks for it (render/distant.py).

        The product is compiled only into kernels whose techniques ask for it.
        """
        if wp.static(iso_distant or aniso_distant):
            applies = wp.static(aniso_distant)
            if medium.g == 0.0:
                applies = wp.static(iso_distant)
            if applies:
                return sample_distant_product(scene, ray, medium, toward, start_outward, end_outward, u)
        return ws.sample_transmittance(ray, no_light_point(ray), medium, u)

    @wp.func
    def camera_segment_sample(ray: ws.RaySegment, light: ws.LightPoint, medium: ws.MediumParams, u: float) -> ws.DistanceSample:
        if wp.static(use_mis):
            # one-sample MIS, balance heuristic, between free-flight and the technique
            ds = ws.DistanceSample()
            if u < 0.5:
                ds = ws.sample_transmittance(ray, light, medium, wp.min(2.0 * u, 0.99999994))
            else:
                ds = technique_sample(ray, light, medium, wp.min(2.0 * u - 1.0, 0.99999994))
            if not (ds.pdf > 0.0):
                return ds  # "no sample": the technique finds nothing lit, so the integrand is zero here
            ds.pdf = 0.5 * (ws.pdf_transmittance(ray, light, medium, ds.t) + technique_pdf(ray, light, medium, ds.t))
            return ds
        return technique_sample(ray, light, medium, u)

    @wp.func
    def single_scatter(
        scene: SceneData, o: wp.vec3, d: wp.vec3, t0: float, t1: float, medium: wp.int32, start_outward: wp.vec3, end_outward: wp.vec3, rng: wp.uint32
    ):
        """One estimate of the light scattered once toward the camera on [t0, t1] of medium ``medium``.

        start_outward and end_outward: the medium's outward normal at the ends that lie on its boundary, else 0.
        """
        state = rng
        u_pick = wp.randf(state)
        u1 = wp.randf(state)
        u2 = wp.randf(state)
        u_dist = wp.randf(state)
        zero = wp.vec3(0.0, 0.0, 0.0)
        m = scene.media[medium]
        if scene.light_count == 0 or mean3(m.sigma_s) <= 0.0 or not (t1 > t0):
            return zero, state
        index = pick_light(scene, u_pick)
        light = scene.lights[index]
        ls = sample_light(light, u1, u2)
        lo = t0
        hi = t1
        if light.cone_angle >= 0.0 and light.cone_angle < 1.5:
            # a spot lights only the part of the segment inside its cone: sample that part
            span = cone_interval(o, d, ls.position, light.spot_axis, light.cone_angle, t0, t1)
            lo = span[0]
            hi = span[1]
            if not (hi > lo):
                return zero, state
        ray = ws.RaySegment(origin=o, direction=d, tmin=lo, tmax=hi)
        params = medium_params(scene, medium)
        ds = ws.DistanceSample()
        if light.kind == LIGHT_DISTANT:
            # the light point is at infinity: of the techniques only free-flight sampling applies, alone
            # or times the light's transmittance
            ds = distant_light_sample(scene, ray, params, ls.direction, start_outward, end_outward, u_dist)
        else:
            ds = camera_segment_sample(ray, ws.LightPoint(position=ls.position, normal=ls.normal), params, u_dist)
        if not (ds.pdf > 0.0):
            return zero, state
        x = o + d * ds.t
        dd = emitted_toward(ls, x)
        to_light = wp.vec3(dd[0], dd[1], dd[2])
        geometry = light_geometry(ls, to_light, dd[3])
        if geometry <= 0.0:
            return zero, state
        tr_light = shadow_transmittance(scene, x, medium, to_light, dd[3])
        tr_camera = segment_transmittance(scene, medium, ds.t - t0)  # from the segment's start, not the cone's
        weight = geometry * phase_value(scene, medium, to_light, -d) / (ds.pdf * light_pick_probability(scene, index))
        return wp.cw_mul(wp.cw_mul(wp.cw_mul(tr_camera, m.sigma_s), tr_light), ls.radiance) * weight, state

    @wp.func
    def camera_sample(scene: SceneData, px: float, py: float, max_depth: int, rng: wp.uint32):
        state = rng
        cam = scene.camera
        d = camera_ray_direction(cam, scene.width, scene.height, px, py)
        o = cam.origin
        t_far = camera_clip(cam, d, cam.far)
        seg_start = wp.min(camera_clip(cam, d, cam.near), t_far)
        pos = o + d * seg_start
        med = scene.camera_medium
        radiance = wp.vec3(0.0, 0.0, 0.0)
        beta = wp.vec3(1.0, 1.0, 1.0)

        # the first free-flight vertex along the camera ray, for paths of two vertices and more
        hero = wp.min(int(wp.randf(state) * 3.0), 2)
        depth_left = -wp.log(1.0 - wp.randf(state))
        first = PathVertex()
        first.kind = VERTEX_ESCAPED
        track = max_depth > 1

        pos_t = seg_start  # the ray parameter of pos, which sits just past the last boundary
        start_outward = wp.vec3(0.0, 0.0, 0.0)  # the current medium's outward normal where the segment began, if a boundary
        for crossing in range(MAX_CROSSINGS):
            h = closest_hit(scene, pos, d, t_far - pos_t)
            seg_end = wp.min(pos_t + h.t, t_far)
            seen = first_visible_light(scene, pos, d, seg_end - pos_t)
            light_index = int(seen[1])
            if light_index >= 0:
                seg_end = pos_t + seen[0]
            if med >= 0:
                end_outward = wp.vec3(0.0, 0.0, 0.0)
                if light_index < 0 and pos_t + h.t < t_far:
                    if is_boundary(scene, h.material):
                        # through the front of a boundary the medium is outside it: its outward normal is -normal
                        end_outward = wp.where(h.front != 0, -h.normal, h.normal)
                ss, state = single_scatter(scene, o, d, seg_start, seg_end, med, start_outward, end_outward, state)
                radiance = radiance + wp.cw_mul(beta, ss)
                m = scene.media[med]
                if track:
                    sc = m.sigma_t[hero]
                    length = seg_end - seg_start
                    if sc * length >= depth_left:
                        t = depth_left / sc
                        tr_t = wp.cw_mul(beta, segment_transmittance(scene, med, t))
                        first.kind = VERTEX_MEDIUM
                        first.position = o + d * (seg_start + t)
                        first.direction = d
                        first.medium = med
                        first.weight = wp.cw_mul(tr_t, m.sigma_s) / mean3(wp.cw_mul(tr_t, m.sigma_t))
                        track = False
                    else:
                        depth_left = depth_left - sc * length
                beta = wp.cw_mul(beta, segment_transmittance(scene, med, seg_end - seg_start))
            if light_index >= 0:
                seen_light = scene.lights[light_index]
                shaping = cone_factor(seen_light.spot_axis, seen_light.cone_angle, seen_light.cone_start, -d)
                radiance = radiance + wp.cw_mul(beta, seen_light.radiance) * shaping
                break
            if h.t >= FLOAT_INF or pos_t + h.t >= t_far:
                if t_far >= FLOAT_INF:
                    radiance = radiance + wp.cw_mul(beta, distant_radiance_seen(scene, d))
                break
            hit_point = pos + d * h.t
            if is_boundary(scene, h.material):
                med = medium_after_crossing(scene, h)
                gap = offset_length(scene, hit_point)
                pos = hit_point + d * gap
                pos_t = seg_end + gap
                seg_start = seg_end
                start_outward = wp.where(h.front != 0, h.normal, -h.normal)
                continue
            n = wp.where(h.front != 0, h.normal, -h.normal)
            if h.front != 0:
                radiance = radiance + wp.cw_mul(beta, scene.mat_emission[h.material])
            albedo = scene.mat_albedo[h.material]
            direct, state = direct_at_surface(scene, hit_point, n, albedo, med, state)
            radiance = radiance + wp.cw_mul(beta, direct)
            if track:
                first.kind = VERTEX_SURFACE
                first.position = hit_point
                first.direction = d
                first.medium = med
                first.normal = n
                first.albedo = albedo
                first.weight = beta / mean3(beta)
            break

        if max_depth > 1 and first.kind != VERTEX_ESCAPED:
            more, state = continue_path(scene, first, first.weight, max_depth, state)
            radiance = radiance + more
        return radiance, state

    @wp.kernel(enable_backward=False, module="unique")
    def render(
        scene: SceneData,
        seed: int,
        first_pixel: int,
        sample_start: int,
        sample_count: int,
        max_depth: int,
        out: wp.array(dtype=wp.vec3),
        nonfinite: wp.array(dtype=wp.int32),
    ):
        tid = wp.tid()
        pixel = first_pixel + tid
        px = float(pixel % scene.width)
        py = float(pixel // scene.width)
        total = wp.vec3(0.0, 0.0, 0.0)
        for s in range(sample_count):
            rng = sample_stream(seed, pixel, sample_start + s)
            jx = wp.randf(rng)
            jy = wp.randf(rng)
            value, rng = camera_sample(scene, px + jx, py + jy, max_depth, rng)
            # a non-finite sample would poison the pixel for good: it is dropped, and counted
            if wp.isfinite(value):
                total = total + value
            else:
                wp.atomic_add(nonfinite, 0, 1)
        out[pixel] = total

    _CACHE[key] = render
    return render
