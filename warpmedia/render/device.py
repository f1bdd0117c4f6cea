"""Device-side scene data and the building blocks of the integrator, as Warp functions.

The scene's structs, the pixel's random-number stream, the camera, surface
queries against the BVH, lights (sampling, cones, visibility) and the phase
function. The medium walk is in ``medium.py``, the estimator's steps in
``integrator.py``; nothing here depends on the distance-sampling technique.

Random numbers: a uint32 state passed to a ``@wp.func`` does not advance in the
caller, so functions that consume random numbers take the state and return the
advanced one.
"""

import warp as wp

import warpmedia.sampling as ws
from warpmedia import warp_codegen

from .dome import DomeData, dome_pdf, dome_radiance, sample_dome
from .grid import GridDevice
from .texture import SOURCE_CONSTANT, SOURCE_TEXTURE, SurfaceShading, TextureRecord, corner_value, texture_color, texture_scalar

wp.set_module_options({"enable_backward": False})
warp_codegen.install()  # struct arguments by reference (warpmedia/warp_codegen.py)

LIGHT_RECT = wp.constant(0)
LIGHT_DISK = wp.constant(1)
LIGHT_SPHERE = wp.constant(2)
LIGHT_POINT = wp.constant(3)
LIGHT_DISTANT = wp.constant(4)
LIGHT_TRIANGLE = wp.constant(5)
LIGHT_DOME = wp.constant(6)

# how many cut-out hits a closest-hit query looks past
MAX_CUTOUT_HITS = 64

# how many medium boundaries a ray may cross before it is given up
MAX_CROSSINGS = 64
# rays leave a surface this far along, relative to the scene's size (SceneData.epsilon)
RAY_EPSILON = 1.0e-5
# cone_interval needs a cone narrower than a half-space (pi / 2); the camera segments of wider
# spots are sampled whole, and cone_factor gives their unlit part zero weight
SPOT_CLIP_MAX_ANGLE = wp.constant(1.5)
INV_PI = wp.constant(0.3183098861837907)
TWO_PI = wp.constant(6.283185307179586)
FLOAT_INF = wp.constant(float("inf"))


@wp.struct
class Light:
    kind: wp.int32
    position: wp.vec3  # centre (rect, disk, sphere), point, or a triangle's first vertex
    axis_u: wp.vec3  # rect half-extent, or triangle edge 1
    axis_v: wp.vec3  # rect half-extent, or triangle edge 2
    normal: wp.vec3  # emitting side; for a distant light, the direction the light travels
    radius: wp.float32  # disk and sphere radius
    cos_half_angle: wp.float32  # distant light: cone of directions (1 for a delta light)
    radiance: wp.vec3  # Le; intensity (W/sr) for a point light; radiance or irradiance for a distant light
    area: wp.float32
    # a spot light's cone (UsdLux ShapingAPI): emission off spot_axis by more than cone_angle is zero,
    # and fades out smoothly from cone_start; cone_angle < 0 means no cone
    spot_axis: wp.vec3
    cone_angle: wp.float32
    cone_start: wp.float32
    textured_face: wp.int32  # 1 + a triangle light's triangle when its emission is textured; 0 otherwise


@wp.struct
class MediumData:
    sigma_t: wp.vec3
    sigma_s: wp.vec3
    g: wp.float32
    sampler_sigma_t: wp.float32  # the scalar extinction the distance samplers see
    grid: wp.int32  # -1: homogeneous; else an index into SceneData.grids (sigma_t, sigma_s at density 1)


@wp.struct
class CameraData:
    origin: wp.vec3
    right: wp.vec3  # world images of the camera's +X, +Y and +Z axes (not normalised)
    up: wp.vec3
    back: wp.vec3
    focal_length: wp.float32
    h_aperture: wp.float32
    v_aperture: wp.float32
    h_offset: wp.float32
    v_offset: wp.float32
    near: wp.float32
    far: wp.float32


@wp.struct
class SceneData:
    mesh: wp.uint64
    has_triangles: wp.int32
    has_opaque: wp.int32
    has_boundaries: wp.int32
    opaque_root: wp.int32
    boundary_root: wp.int32
    tri_material: wp.array(dtype=wp.int32)
    mat_shading: wp.array(dtype=SurfaceShading)  # one per material: constants, maps, medium
    # per-corner attributes, each a run of three entries per triangle, where some mesh has them (uvs as (s, t, 0))
    corners: wp.array(dtype=wp.vec3)
    corner_normal_offset: wp.int32
    corner_uv_offset: wp.int32
    corner_color_offset: wp.int32
    textures: wp.array(dtype=TextureRecord)
    texels: wp.array(dtype=wp.vec4)
    has_cutouts: wp.int32  # cut-out triangles are in BVH group 2, apart from the opaque ones
    cutout_root: wp.int32
    dome: DomeData
    dome_table: wp.array(dtype=wp.float32)
    media: wp.array(dtype=MediumData)
    grids: wp.array(dtype=GridDevice)  # grid media (render/grid.py)
    majorants: wp.array(dtype=wp.float32)  # every grid's majorant blocks, GridDevice.majorant_offset on
    global_medium: wp.int32  # -1: vacuum outside bounded media
    camera_medium: wp.int32
    lights: wp.array(dtype=Light)
    light_cdf: wp.array(dtype=wp.float32)
    light_count: wp.int32
    epsilon: wp.float32  # ray offset, relative to the scene's size
    camera: CameraData
    width: wp.int32
    height: wp.int32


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


@wp.struct
class Hit:
    """The closest surface along a ray: t is +inf when nothing is hit."""

    t: wp.float32
    normal: wp.vec3  # geometric normal, facing the front side
    front: wp.int32  # 1 when the ray arrived from the front side
    material: wp.int32
    face: wp.int32
    u: wp.float32  # wp.mesh_query_ray's barycentrics
    v: wp.float32


# ---------------------------------------------------------------------------
# random numbers and the pixel's sample stream
# ---------------------------------------------------------------------------


PCG_MULTIPLIER = wp.constant(wp.uint32(747796405))
PCG_INCREMENT = wp.constant(wp.uint32(2891336453))
PCG_OUTPUT = wp.constant(wp.uint32(277803737))
GOLDEN = wp.constant(wp.uint32(2654435761))


@wp.func
def hash_u32(x: wp.uint32) -> wp.uint32:
    """A PCG-style integer hash."""
    state = x * PCG_MULTIPLIER + PCG_INCREMENT
    word = ((state >> ((state >> wp.uint32(28)) + wp.uint32(4))) ^ state) * PCG_OUTPUT
    return (word >> wp.uint32(22)) ^ word


@wp.func
def sample_stream(seed: wp.int32, pixel: wp.int32, sample_index: wp.int32) -> wp.uint32:
    """The RNG state of one camera sample: a function of (seed, pixel, sample index) only."""
    h = hash_u32(wp.uint32(pixel) ^ hash_u32(wp.uint32(seed) * GOLDEN))
    return wp.rand_init(wp.int32(h), sample_index)


@wp.func(inline=True)
def skip_draws(rng: wp.uint32, count: int) -> wp.uint32:
    """The RNG state after ``count`` draws of wp.randf (whose step is this hash), without making the numbers."""
    state = rng
    for i in range(count):
        state = hash_u32(state)
    return state


# ---------------------------------------------------------------------------
# camera
# ---------------------------------------------------------------------------


@wp.func
def camera_ray_direction(cam: CameraData, width: int, height: int, px: float, py: float) -> wp.vec3:
    """The unit world direction through film position (px, py), in pixels from the top-left corner."""
    x = (2.0 * px / float(width) - 1.0) * cam.h_aperture * 0.5 + cam.h_offset
    y = (1.0 - 2.0 * py / float(height)) * cam.v_aperture * 0.5 + cam.v_offset
    return wp.normalize(cam.right * x + cam.up * y - cam.back * cam.focal_length)


@wp.func
def camera_clip(cam: CameraData, d: wp.vec3, depth: float) -> float:
    """The ray parameter at which direction d reaches ``depth`` along the optical axis."""
    axis = wp.normalize(-cam.back)
    c = wp.dot(d, axis)
    if c <= 0.0:
        return FLOAT_INF
    return depth / c


# ---------------------------------------------------------------------------
# geometry queries
# ---------------------------------------------------------------------------


@wp.func
def no_hit() -> Hit:
    h = Hit()
    h.t = FLOAT_INF
    h.face = -1
    h.material = -1
    return h


@wp.func(inline=True)
def query_hit(scene: SceneData, o: wp.vec3, d: wp.vec3, max_t: float, root: int) -> Hit:
    """The closest triangle of the BVH subtree ``root`` (-1: all of them) along a ray."""
    h = no_hit()
    if scene.has_triangles == 0 or not (max_t > 0.0):
        return h
    if scene.has_cutouts != 0:
        return query_past_cutouts(scene, o, d, max_t, root)
    q = wp.mesh_query_ray(scene.mesh, o, d, wp.min(max_t, 3.0e38), root)
    if q.result:
        return hit_record(scene, q.t, q.face, q.u, q.v, q.normal, d)
    return h


@wp.func(inline=True)
def hit_record(scene: SceneData, t: float, face: int, u: float, v: float, normal: wp.vec3, d: wp.vec3) -> Hit:
    h = Hit()
    h.t = t
    h.face = face
    h.u = u
    h.v = v
    h.material = scene.tri_material[face]
    n = wp.normalize(normal)
    h.normal = n
    h.front = 0
    if wp.dot(n, d) < 0.0:
        h.front = 1
    return h


@wp.func(inline=True)
def cut_out(scene: SceneData, face: int, u: float, v: float) -> wp.bool:
    """Whether a hit on triangle ``face`` falls in a cut-out (opacity < opacityThreshold): rays pass it."""
    sh = scene.mat_shading[scene.tri_material[face]]
    if not (sh.opacity_threshold > 0.0):
        return False
    opacity = sh.opacity
    if sh.opacity_source == SOURCE_TEXTURE:
        opacity = texture_scalar(scene.texels, scene.textures[sh.opacity_texture], surface_uv(scene, face, u, v))
    return opacity < sh.opacity_threshold


@wp.func(inline=True)
def query_past_cutouts(scene: SceneData, o: wp.vec3, d: wp.vec3, max_t: float, root: int) -> Hit:
    """The closest hit that is not cut out: the query is repeated from just past each cut-out hit."""
    h = no_hit()
    base = float(0.0)
    q = wp.mesh_query_ray(scene.mesh, o, d, wp.min(max_t, 3.0e38), root)
    for k in range(MAX_CUTOUT_HITS):
        if not q.result:
            return h
        if not cut_out(scene, q.face, q.u, q.v):
            return hit_record(scene, base + q.t, q.face, q.u, q.v, q.normal, d)
        p = o + d * (base + q.t)
        base = base + q.t + offset_length(scene, p)
        if not (base < max_t):
            return h
        q = wp.mesh_query_ray(scene.mesh, o + d * base, d, wp.min(max_t - base, 3.0e38), root)
    return h


@wp.func(inline=True)
def closest_hit(scene: SceneData, o: wp.vec3, d: wp.vec3, max_t: float) -> Hit:
    return query_hit(scene, o, d, max_t, -1)


@wp.func(inline=True)
def boundary_hit(scene: SceneData, o: wp.vec3, d: wp.vec3, max_t: float) -> Hit:
    """The closest medium boundary along a ray (opaque surfaces ignored)."""
    if scene.has_boundaries == 0:
        return query_hit(scene, o, d, 0.0, -1)
    return query_hit(scene, o, d, max_t, scene.boundary_root)


@wp.func(inline=True)
def occluded(scene: SceneData, o: wp.vec3, d: wp.vec3, max_t: float) -> wp.bool:
    """Whether an opaque surface lies on the open segment o + t d, 0 < t < max_t."""
    if scene.has_opaque == 0 or not (max_t > 0.0):
        return False
    if scene.has_cutouts != 0:
        # opaque triangles by any hit (group 0), cut-out ones by closest hits past their holes (group 2)
        if scene.opaque_root >= 0 and wp.mesh_query_ray_anyhit(scene.mesh, o, d, wp.min(max_t, 3.0e38), scene.opaque_root):
            return True
        return query_hit(scene, o, d, max_t, scene.cutout_root).t < max_t
    if scene.has_boundaries == 0:
        return wp.mesh_query_ray_anyhit(scene.mesh, o, d, wp.min(max_t, 3.0e38))
    return wp.mesh_query_ray_anyhit(scene.mesh, o, d, wp.min(max_t, 3.0e38), scene.opaque_root)


@wp.func
def medium_after_crossing(scene: SceneData, hit: Hit) -> wp.int32:
    """The medium on the far side of a boundary: inside it when entering through its front."""
    if hit.front != 0:
        return scene.mat_shading[hit.material].medium
    return scene.global_medium


@wp.func
def offset_length(scene: SceneData, p: wp.vec3) -> float:
    """How far past a surface at p a new ray starts, so that it does not hit that surface again."""
    return scene.epsilon * (1.0 + wp.max(wp.max(wp.abs(p[0]), wp.abs(p[1])), wp.abs(p[2])))


@wp.func
def offset_along(scene: SceneData, p: wp.vec3, d: wp.vec3) -> wp.vec3:
    return p + d * offset_length(scene, p)


@wp.func
def is_boundary(scene: SceneData, material: wp.int32) -> wp.bool:
    return scene.mat_shading[material].medium >= 0


# ---------------------------------------------------------------------------
# lights
# ---------------------------------------------------------------------------


@wp.func
def pick_light(scene: SceneData, u: float) -> int:
    """A light index drawn in proportion to power, by bisection of the CDF."""
    lo = int(0)
    hi = scene.light_count - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if scene.light_cdf[mid] <= u:
            lo = mid + 1
        else:
            hi = mid
    return lo


@wp.func
def dome_light_pdf(scene: SceneData, d: wp.vec3) -> float:
    """The solid-angle density with which next-event estimation draws direction d from the dome (0 without one)."""
    if scene.dome.present == 0:
        return 0.0
    return light_pick_probability(scene, scene.dome.light_index) * dome_pdf(scene.dome, scene.dome_table, d)


@wp.func
def light_pick_probability(scene: SceneData, index: int) -> float:
    if index == 0:
        return scene.light_cdf[0]
    return scene.light_cdf[index] - scene.light_cdf[index - 1]


@wp.func
def sample_cone(axis: wp.vec3, cos_max: float, u1: float, u2: float) -> wp.vec3:
    """Uniform direction in the cone of half-angle acos(cos_max) around the unit axis."""
    c = 1.0 - u1 * (1.0 - cos_max)
    s = wp.sqrt(wp.max(0.0, 1.0 - c * c))
    phi = TWO_PI * u2
    wx, wy = ws.frame_from(axis)
    return wp.normalize(wx * (s * wp.cos(phi)) + wy * (s * wp.sin(phi)) + axis * c)


@wp.func
def cone_factor(axis: wp.vec3, cone_angle: float, cone_start: float, emit_dir: wp.vec3) -> float:
    """ShapingAPI's cone: 1 inside cone_start, 0 beyond cone_angle, a smoothstep in angle between."""
    if cone_angle < 0.0:
        return 1.0
    off_axis = wp.acos(wp.clamp(wp.dot(axis, emit_dir), -1.0, 1.0))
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
def surface_uv(scene: SceneData, face: int, u: float, v: float) -> wp.vec2:
    sh = scene.mat_shading[scene.tri_material[face]]
    if sh.has_uvs == 0:
        return wp.vec2(0.0, 0.0)
    st = corner_value(scene.corners, scene.corner_uv_offset, face, u, v)
    return wp.vec2(st[0], st[1])


@wp.func
def surface_emission(scene: SceneData, face: int, u: float, v: float) -> wp.vec3:
    """The radiance a surface emits toward its front at barycentrics (u, v) of triangle ``face``."""
    material = scene.tri_material[face]
    sh = scene.mat_shading[material]
    if sh.emission_source == SOURCE_TEXTURE:
        return texture_color(scene.texels, scene.textures[sh.emission_texture], surface_uv(scene, face, u, v))
    return sh.emission


@wp.func
def surface_albedo(scene: SceneData, face: int, u: float, v: float) -> wp.vec3:
    """The Lambert reflectance at barycentrics (u, v) of triangle ``face``: constant, displayColor or texture."""
    material = scene.tri_material[face]
    sh = scene.mat_shading[material]
    if sh.diffuse_source == SOURCE_TEXTURE:
        c = texture_color(scene.texels, scene.textures[sh.diffuse_texture], surface_uv(scene, face, u, v))
        return wp.vec3(wp.clamp(c[0], 0.0, 1.0), wp.clamp(c[1], 0.0, 1.0), wp.clamp(c[2], 0.0, 1.0))
    if sh.diffuse_source != SOURCE_CONSTANT:
        c = corner_value(scene.corners, scene.corner_color_offset, face, u, v)
        return wp.vec3(wp.clamp(c[0], 0.0, 1.0), wp.clamp(c[1], 0.0, 1.0), wp.clamp(c[2], 0.0, 1.0))
    return sh.albedo


@wp.func
def shading_normal(scene: SceneData, face: int, u: float, v: float, facing: wp.vec3) -> wp.vec3:
    """The interpolated shading normal, on the side of the geometric normal ``facing`` (``facing`` itself without one)."""
    sh = scene.mat_shading[scene.tri_material[face]]
    if sh.shading_normals == 0:
        return facing
    n = corner_value(scene.corners, scene.corner_normal_offset, face, u, v)
    length = wp.length(n)
    if not (length > 0.0):
        return facing
    n = n / length
    if wp.dot(n, facing) < 0.0:
        n = -n
    return n


@wp.func
def lambert_cosine(ng: wp.vec3, ns: wp.vec3, wi: wp.vec3) -> float:
    """The Lambert lobe's cosine toward wi with shading normal ns: 0 below either hemisphere.

    Where ns differs from ng, the shadow terminator is softened by Chiang et al.'s
    (2019) shadowing term, G = min(1, ng.wi / (ns.wi ng.ns)), weight -G^3 + G^2 + G.
    """
    cos_g = wp.dot(ng, wi)
    if ns[0] == ng[0] and ns[1] == ng[1] and ns[2] == ng[2]:
        return cos_g
    cos_s = wp.dot(ns, wi)
    if cos_g <= 0.0 or cos_s <= 0.0:
        return 0.0
    g = wp.min(1.0, cos_g / (cos_s * wp.max(wp.dot(ng, ns), 1.0e-6)))
    return cos_s * (g * (1.0 + g * (1.0 - g)))


@wp.func
def triangle_barycentrics(light: Light, p: wp.vec3) -> wp.vec2:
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
def reads_maps(light: Light) -> wp.bool:
    """Whether a light's samples need the scene's maps: the dome, and triangles of a textured emitter."""
    return light.kind == LIGHT_DOME or light.textured_face > 0


@wp.func
def sample_mapped_light(scene: SceneData, light: Light, u1: float, u2: float) -> LightSample:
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
def sample_light(light: Light, u1: float, u2: float) -> LightSample:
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
            ls.direction = sample_cone(toward, light.cos_half_angle, u1, u2)
            ls.pdf = 1.0 / (TWO_PI * (1.0 - light.cos_half_angle))
    return ls


@wp.func
def sample_light_from(light: Light, x: wp.vec3, u1: float, u2: float) -> LightSample:
    """A light sample for next-event estimation at x: for a sphere seen from outside, uniform in the
    cone of directions it subtends (half the points of uniform area sampling are on its far side).
    The pdf stays in area measure: pdf_solid_angle * cos_light / r^2.
    """
    if light.kind != LIGHT_SPHERE:
        return sample_light(light, u1, u2)
    to_center = light.position - x
    dist2 = wp.dot(to_center, to_center)
    r2 = light.radius * light.radius
    if dist2 <= r2 * 1.0001:
        return sample_light(light, u1, u2)
    dist = wp.sqrt(dist2)
    axis = to_center / dist
    sin2_max = r2 / dist2
    cos_max = wp.sqrt(wp.max(0.0, 1.0 - sin2_max))
    one_minus_cos_max = sin2_max / (1.0 + cos_max)
    d = sample_cone(axis, cos_max, u1, u2)
    # the near intersection of x + s d with the sphere (tangent when rounding misses it)
    b = wp.dot(to_center, d)
    disc = b * b - (dist2 - r2)
    s = b - wp.sqrt(wp.max(disc, 0.0))
    ls = sample_light(light, u1, u2)
    ls.position = x + d * s
    ls.normal = wp.normalize(ls.position - light.position)
    cos_light = wp.max(-wp.dot(ls.normal, d), 1.0e-6)
    ls.pdf = cos_light / (s * s * TWO_PI * one_minus_cos_max)
    return ls


@wp.func
def direction_to_light(ls: LightSample, x: wp.vec3):
    """The unit direction from x to a light sample, and its distance (+inf for a distant light)."""
    if ls.distant != 0:
        return ls.direction, FLOAT_INF
    to_light = ls.position - x
    dist = wp.sqrt(wp.dot(to_light, to_light))
    return to_light / dist, dist


@wp.func
def light_geometry(ls: LightSample, d: wp.vec3, dist: float) -> float:
    """G / pdf: cosine at the light (and its spot cone) over r^2 over the area pdf (1/pdf for distant lights)."""
    if ls.distant != 0:
        return 1.0 / ls.pdf
    cosine = float(1.0)
    if wp.length_sq(ls.normal) > 0.0:
        cosine = wp.max(-wp.dot(ls.normal, d), 0.0)
    return cosine * cone_factor(ls.spot_axis, ls.cone_angle, ls.cone_start, -d) / (dist * dist * ls.pdf)


@wp.func
def intersect_light(light: Light, o: wp.vec3, d: wp.vec3, max_t: float) -> float:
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
def first_visible_light(scene: SceneData, o: wp.vec3, d: wp.vec3, max_t: float) -> wp.vec2:
    """(t, light index) of the nearest area light a ray sees before max_t; index -1 if none."""
    best_t = max_t
    best = int(-1)
    for i in range(scene.light_count):
        light = scene.lights[i]
        if light.kind <= LIGHT_SPHERE:
            t = intersect_light(light, o, d, best_t)
            if t < best_t:
                best_t = t
                best = i
    return wp.vec2(best_t, float(best))


@wp.func
def distant_radiance_seen(scene: SceneData, d: wp.vec3) -> wp.vec3:
    """Radiance of the dome and of the distant lights whose cones contain direction d (escaping rays)."""
    total = dome_radiance(scene.dome, scene.textures, scene.texels, d)
    for i in range(scene.light_count):
        light = scene.lights[i]
        if light.kind == LIGHT_DISTANT and light.cos_half_angle < 1.0:
            if wp.dot(-light.normal, d) >= light.cos_half_angle:
                total = total + light.radiance
    return total


# ---------------------------------------------------------------------------
# scattering
# ---------------------------------------------------------------------------


@wp.func
def medium_params(scene: SceneData, medium: wp.int32) -> ws.MediumParams:
    m = scene.media[medium]
    return ws.MediumParams(sigma_t=m.sampler_sigma_t, g=m.g)


@wp.func
def phase_value(scene: SceneData, medium: wp.int32, light_dir: wp.vec3, view_dir: wp.vec3) -> float:
    """HG for light arriving along -light_dir (from the light toward x) and leaving along view_dir."""
    return ws.hg_eval(wp.dot(-light_dir, view_dir), scene.media[medium].g)


@wp.func
def cosine_direction(n: wp.vec3, u1: float, u2: float) -> wp.vec3:
    """A direction about n with density cos / pi."""
    d = ws.lights.concentric_disk(u1, u2)
    z = wp.sqrt(wp.max(0.0, 1.0 - d[0] * d[0] - d[1] * d[1]))
    wx, wy = ws.frame_from(n)
    return wp.normalize(wx * d[0] + wy * d[1] + n * z)


@wp.func
def mean3(v: wp.vec3) -> float:
    return (v[0] + v[1] + v[2]) / 3.0


@wp.func
def max3(v: wp.vec3) -> float:
    return wp.max(wp.max(v[0], v[1]), v[2])
