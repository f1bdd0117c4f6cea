"""The device's scene data: the Warp structs that upload fills and the kernels read.

``SceneData`` is the one launch argument that points at everything else: the
triangles' BVH and materials, the texel atlas, the media and grids, the lights
with their selection CDF, the dome and the camera. The records here are plain
data; the functions that read them are in ``warpmedia.kernels``, the code that
fills them in ``upload.py`` and its helpers.
"""

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})

# Light.kind
LIGHT_RECT = wp.constant(0)
LIGHT_DISK = wp.constant(1)
LIGHT_SPHERE = wp.constant(2)
LIGHT_POINT = wp.constant(3)
LIGHT_DISTANT = wp.constant(4)
LIGHT_TRIANGLE = wp.constant(5)
LIGHT_DOME = wp.constant(6)

# where a surface input comes from (SurfaceShading.*_source)
SOURCE_CONSTANT = wp.constant(0)  # the material's constant (SurfaceShading.albedo, .emission, .opacity)
SOURCE_COLORS = wp.constant(1)  # the mesh's per-corner displayColor
SOURCE_TEXTURE = wp.constant(2)  # a texture record

# SurfaceShading.workflow
WORKFLOW_METALLIC = wp.constant(0)
WORKFLOW_SPECULAR = wp.constant(1)

# TextureRecord.wrap_s and wrap_t
WRAP_REPEAT = wp.constant(0)
WRAP_CLAMP = wp.constant(1)
WRAP_MIRROR = wp.constant(2)
WRAP_BLACK = wp.constant(3)

# which of a texture's channels an input reads (UsdUVTexture's outputs); CHANNEL_RGB keeps all three
CHANNEL_RGB = wp.constant(-1)

# SceneData.counters: what a render counts and reports (the renderer warns about the last two)
COUNTER_NONFINITE = wp.constant(0)  # camera samples dropped because they were not finite
COUNTER_CROSSINGS = wp.constant(1)  # rays that crossed MAX_CROSSINGS medium boundaries and were given up there
COUNTER_CUTOUT_HITS = wp.constant(2)  # closest-hit queries that looked past MAX_CUTOUT_HITS cut-out hits and stopped
COUNTER_OUTLIERS = wp.constant(3)  # camera samples of over OUTLIER_FACTOR times their pixel's mean so far (render_kernel.py)
COUNTERS = 4


@wp.struct
class TextureRecord:
    offset: wp.int32  # the first texel in the atlas (rows top to bottom, RGBA)
    width: wp.int32
    height: wp.int32
    wrap_s: wp.int32
    wrap_t: wp.int32
    channel: wp.int32  # CHANNEL_RGB, or 0..3 for r, g, b, a broadcast
    scale: wp.vec4
    bias: wp.vec4
    st_row0: wp.vec3  # UsdTransform2d as a 3x3 matrix applied to the row vector (s, t, 1)
    st_row1: wp.vec3
    st_row2: wp.vec3


@wp.struct
class SurfaceShading:
    """A material: its constants, where each UsdPreviewSurface input comes from, and whether it bounds a medium."""

    albedo: wp.vec3
    emission: wp.vec3
    medium: wp.int32  # -1: opaque surface; else the medium inside this boundary
    diffuse_source: wp.int32
    diffuse_texture: wp.int32
    emission_source: wp.int32
    emission_texture: wp.int32
    opacity_source: wp.int32
    opacity_texture: wp.int32
    opacity: wp.float32
    opacity_threshold: wp.float32  # > 0: a cut-out where opacity < threshold
    shading_normals: wp.int32  # 1: SceneData.corners holds this mesh's per-corner shading normals
    has_uvs: wp.int32
    # the surface model beyond Lambert (kernels/bsdf.py); specular 0 keeps the Lambert surface alone
    specular: wp.int32
    workflow: wp.int32  # WORKFLOW_METALLIC or WORKFLOW_SPECULAR (UsdPreviewSurface's useSpecularWorkflow)
    metallic: wp.float32
    metallic_texture: wp.int32  # -1: the constant; else a texture record (its scalar output)
    roughness: wp.float32
    roughness_texture: wp.int32
    specular_color: wp.vec3  # the specular workflow's F0 (F90 is white), or a tint of the metallic workflow's dielectric F0
    specular_texture: wp.int32
    ior: wp.float32
    coat: wp.float32
    coat_roughness: wp.float32
    coat_ior: wp.float32
    transmission: wp.float32  # the share of the base that refracts: 1 - opacity (UsdPreviewSurface), OmniGlass 1
    transmission_texture: wp.int32  # an opacity texture: transmission = 1 - its value
    tint: wp.vec3
    thin: wp.int32  # transmitted straight through, as a thin sheet (doubleSided, or thin_walled)
    normal_texture: wp.int32  # a tangent-space normal map (after its scale and bias), -1: none


@wp.struct
class DomeData:
    present: wp.int32
    light_index: wp.int32  # its entry in SceneData.lights
    radiance: wp.vec3  # colour x intensity x 2^exposure
    textured: wp.int32
    texture: wp.int32  # its map's record in SceneData.textures
    axis_x: wp.vec3  # the dome frame's axes in world space (orthonormal)
    axis_y: wp.vec3
    axis_z: wp.vec3
    width: wp.int32  # the distribution's grid: one cell per texel
    height: wp.int32
    # the distribution's table (SceneData.dome_table), three runs one after the other: the cell weights
    # (rows top to bottom, mean 1), the rows' CDF (height + 1 entries), each row's CDF (width + 1 entries)
    marginal_offset: wp.int32
    conditional_offset: wp.int32


@wp.struct
class GridDevice:
    volume: wp.uint64
    world_to_box: wp.mat33  # q = world_to_box p + box_offset (column vectors)
    box_offset: wp.vec3
    box_max: wp.vec3  # n - 1 per axis: the box is [0, box_max]
    res: wp.vec3i  # majorant grid resolution
    block: wp.float32  # cells per majorant block
    majorant_offset: wp.int32  # this grid's first block in the shared array of (max, min, mean) triples
    sigma_t: wp.vec3  # coefficients at density 1
    sigma_s: wp.vec3
    cache_cells: wp.vec3i  # the light-side cache's cells per axis over the box (SceneData.light_cache)
    emissive: wp.int32  # 1: ``emission`` holds the radiance per unit length (a vec3 volume on the density's voxels)
    emission: wp.uint64
    # the global medium, which fills the box too and adds to the grid there (zero and -1 without one)
    base_sigma_t: wp.vec3
    base_sigma_s: wp.vec3
    base_medium: wp.int32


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
class CameraKey:
    """The camera's local-to-world transform at one time of the shutter interval, decomposed for interpolation."""

    origin: wp.vec3
    rotation: wp.quat
    scale: wp.vec3  # the lengths of the world images of the camera's +X, +Y and +Z axes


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
    # the thin lens: its radius and the distance of the plane in focus, in the camera's local units (0: a pinhole)
    lens_radius: wp.float32
    focus_distance: wp.float32
    # a moving camera: key_count > 1 transforms at evenly spaced times from shutter open to close (else origin, right,
    # up and back above hold for the whole shutter)
    key_count: wp.int32
    keys: wp.array(dtype=CameraKey)


@wp.struct
class SceneData:
    mesh: wp.uint64
    has_triangles: wp.int32
    has_opaque: wp.int32
    has_boundaries: wp.int32
    opaque_root: wp.int32
    boundary_root: wp.int32
    tri_material: wp.array(dtype=wp.int32)
    tri_light: wp.array(dtype=wp.int32)  # each triangle's entry in lights when it emits, else -1 (MIS for surfaces seen by paths)
    ggx_albedo: wp.array(dtype=wp.float32)  # the surface model's albedo tables (device/microfacet.py)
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
    grids: wp.array(dtype=GridDevice)  # grid media (kernels/grid.py)
    majorants: wp.array(dtype=wp.float32)  # every grid's (max, min, mean) blocks, GridDevice.majorant_offset on
    # the light-side caches: the control transmittance toward a light at a lattice of nodes over a grid's
    # box; cache_slot[grid * light_count + light] is the first node's index, -1 where there is none
    light_cache: wp.array(dtype=wp.float32)
    cache_slot: wp.array(dtype=wp.int32)
    global_medium: wp.int32  # -1: vacuum outside bounded media
    camera_medium: wp.int32
    lights: wp.array(dtype=Light)
    light_cdf: wp.array(dtype=wp.float32)  # the choice by power
    light_strength: wp.array(dtype=wp.float32)  # each light's scale in the choice by contribution (kernels/lights.py)
    light_choice: wp.int32  # 1: lights chosen by contribution at each point or segment; 0: by power alone
    light_count: wp.int32
    epsilon: wp.float32  # ray offset, relative to the scene's size
    camera: CameraData
    width: wp.int32
    height: wp.int32
    # COUNTERS event counts, added to without atomics on the CPU: each concurrent launch has its own array
    counters: wp.array(dtype=wp.int32)




def to_vec3(a):
    """A wp.vec3 of a host 3-vector (anything NumPy reads as three numbers)."""
    return wp.vec3(*[float(x) for x in np.asarray(a, dtype=np.float64).reshape(3)])
