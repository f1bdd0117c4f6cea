"""Surface shading: a hit's uv, emission, albedo, shading normal (and normal map), the Lambert lobe, and the surface model's parameters.

Each material's ``SurfaceShading`` record says where each UsdPreviewSurface
input comes from (the material's constant, the mesh's per-corner colours or a
texture) and whether the mesh has per-corner shading normals.
"""

import warp as wp

import warpmedia.sampling as ws

from ..device.structs import SOURCE_CONSTANT, SOURCE_TEXTURE, WORKFLOW_SPECULAR, SceneData
from .bsdf import GGX_ALPHA_MIN, Bsdf
from .texture import corner_value, texture_color, texture_scalar

wp.set_module_options({"enable_backward": False})

# the smallest ng . ns the terminator term divides by (shading normals nearly at right angles to the surface)
NORMALS_COSINE_FLOOR = wp.constant(1.0e-6)


@wp.func
def surface_uv(scene: wp.ref[SceneData], face: int, u: float, v: float) -> wp.vec2:
    sh = scene.mat_shading[scene.tri_material[face]]
    if sh.has_uvs == 0:
        return wp.vec2(0.0, 0.0)
    st = corner_value(scene.corners, scene.corner_uv_offset, face, u, v)
    return wp.vec2(st[0], st[1])


@wp.func
def surface_emission(scene: wp.ref[SceneData], face: int, u: float, v: float) -> wp.vec3:
    """The radiance a surface emits toward its front at barycentrics (u, v) of triangle ``face``."""
    material = scene.tri_material[face]
    sh = scene.mat_shading[material]
    if sh.emission_source == SOURCE_TEXTURE:
        return texture_color(scene.texels, scene.textures[sh.emission_texture], surface_uv(scene, face, u, v))
    return sh.emission


@wp.func
def surface_albedo(scene: wp.ref[SceneData], face: int, u: float, v: float) -> wp.vec3:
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
def shading_normal(scene: wp.ref[SceneData], face: int, u: float, v: float, facing: wp.vec3) -> wp.vec3:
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
    g = wp.min(1.0, cos_g / (cos_s * wp.max(wp.dot(ng, ns), NORMALS_COSINE_FLOOR)))
    return cos_s * (g * (1.0 + g * (1.0 - g)))


@wp.func
def cosine_direction(n: wp.vec3, u1: float, u2: float) -> wp.vec3:
    """A direction about n with density cos / pi."""
    d = ws.lights.concentric_disk(u1, u2)
    z = wp.sqrt(wp.max(0.0, 1.0 - d[0] * d[0] - d[1] * d[1]))
    wx, wy = ws.frame_from(n)
    return wp.normalize(wx * d[0] + wy * d[1] + n * z)




@wp.func
def surface_scalar(scene: wp.ref[SceneData], texture: int, value: float, face: int, u: float, v: float) -> float:
    """A scalar input: its texture's value at the hit (texture >= 0), else the constant."""
    if texture < 0:
        return value
    return texture_scalar(scene.texels, scene.textures[texture], surface_uv(scene, face, u, v))


@wp.func
def mapped_normal(scene: wp.ref[SceneData], face: int, u: float, v: float, ns: wp.vec3, facing: wp.vec3) -> wp.vec3:
    """The shading normal bent by the material's tangent-space normal map (its texture already scaled and biased to [-1, 1]).

    The tangent frame follows the triangle's uv directions (dp/ds, its t part for the
    bitangent's handedness), made orthonormal about the shading normal ns.
    """
    sh = scene.mat_shading[scene.tri_material[face]]
    if sh.normal_texture < 0 or sh.has_uvs == 0:
        return ns
    m = wp.mesh_get(scene.mesh)
    p0 = m.points[m.indices[face * 3 + 0]]
    p1 = m.points[m.indices[face * 3 + 1]]
    p2 = m.points[m.indices[face * 3 + 2]]
    k = scene.corner_uv_offset + face * 3
    st0 = scene.corners[k]
    st1 = scene.corners[k + 1]
    st2 = scene.corners[k + 2]
    du1 = st1 - st0
    du2 = st2 - st0
    det = du1[0] * du2[1] - du1[1] * du2[0]
    if det == 0.0:
        return ns
    tangent = ((p1 - p0) * du2[1] - (p2 - p0) * du1[1]) / det
    bitangent = ((p2 - p0) * du1[0] - (p1 - p0) * du2[0]) / det
    # the map is authored about the front side's normal; ns faces the viewer
    front = ns
    tri_normal = wp.cross(p1 - p0, p2 - p0)
    if wp.dot(tri_normal, facing) < 0.0:
        front = -ns
    t = tangent - front * wp.dot(front, tangent)
    if not (wp.length_sq(t) > 0.0):
        return ns
    t = wp.normalize(t)
    b = wp.cross(front, t)
    if wp.dot(b, bitangent) < 0.0:
        b = -b
    c = texture_color(scene.texels, scene.textures[sh.normal_texture], surface_uv(scene, face, u, v))
    n = t * c[0] + b * c[1] + front * c[2]
    if not (wp.length_sq(n) > 0.0):
        return ns
    n = wp.normalize(n)
    if wp.dot(n, facing) < 0.0:
        n = -n
    return n


@wp.func
def is_layered(scene: wp.ref[SceneData], face: int) -> wp.bool:
    """Whether a triangle's material is more than Lambert (its light is then sampled with MIS against the BSDF)."""
    return scene.mat_shading[scene.tri_material[face]].specular != 0


@wp.func
def bsdf_at(scene: wp.ref[SceneData], face: int, u: float, v: float, albedo: wp.vec3, front: int) -> Bsdf:
    """The surface model's parameters at barycentrics (u, v) of triangle ``face``, as UsdPreviewSurface's workflows define them.

    ``albedo`` is the hit's diffuseColor (``surface_albedo``); ``front``: whether the path arrives from the front.
    Metallic workflow: a metal's F0 is the albedo (F90 white), the dielectric layer's
    F0 = ((1 - ior) / (1 + ior))^2 mix(1, albedo, metallic) and F90 = mix(1, albedo, metallic), both
    weighed by specular_color; the base weighs 1 - metallic. Specular workflow: F0 = specular_color, F90 white.
    """
    sh = scene.mat_shading[scene.tri_material[face]]
    b = Bsdf()
    b.base = albedo
    b.specular = sh.specular
    b.tint = sh.tint
    b.entering = front
    b.eta = sh.ior
    b.thin = sh.thin
    if sh.specular == 0:
        return b
    one = wp.vec3(1.0, 1.0, 1.0)
    roughness = wp.clamp(surface_scalar(scene, sh.roughness_texture, sh.roughness, face, u, v), 0.0, 1.0)
    b.alpha = wp.max(roughness * roughness, GGX_ALPHA_MIN)
    b.coat = wp.clamp(sh.coat, 0.0, 1.0)
    b.coat_alpha = wp.max(sh.coat_roughness * sh.coat_roughness, GGX_ALPHA_MIN)
    rc = (1.0 - sh.coat_ior) / (1.0 + sh.coat_ior)
    b.coat_f0 = rc * rc
    b.transmission = wp.clamp(sh.transmission, 0.0, 1.0)
    if sh.transmission_texture >= 0:
        b.transmission = 1.0 - wp.clamp(texture_scalar(scene.texels, scene.textures[sh.transmission_texture], surface_uv(scene, face, u, v)), 0.0, 1.0)
    color = sh.specular_color
    if sh.specular_texture >= 0:
        color = texture_color(scene.texels, scene.textures[sh.specular_texture], surface_uv(scene, face, u, v))
    if sh.workflow == WORKFLOW_SPECULAR:
        b.layer_f0 = color
        b.layer_f90 = one
        b.base_weight = 1.0
        return b
    metallic = wp.clamp(surface_scalar(scene, sh.metallic_texture, sh.metallic, face, u, v), 0.0, 1.0)
    r = (1.0 - sh.ior) / (1.0 + sh.ior)
    tinted = one * (1.0 - metallic) + albedo * metallic
    b.layer_f0 = wp.cw_mul(tinted * (r * r), color)
    b.layer_f90 = wp.cw_mul(tinted, color)
    b.metal = metallic
    b.metal_f0 = albedo
    b.metal_f90 = one
    b.base_weight = 1.0 - metallic
    return b
