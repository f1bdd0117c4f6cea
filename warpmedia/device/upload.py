"""Upload: a host Scene becomes the device's SceneData struct and the arrays it points to.

Triangles go into one wp.Mesh (opaque surfaces in group 0, medium boundaries in
group 1, cut-out surfaces in group 2); lights become ``Light`` records with a
power CDF and a strength each for light selection (``lights.py``); per-corner normals, uvs and
colours become flat arrays of three entries per triangle, images one texel
atlas (``textures.py``), a dome light its ``DomeData`` and sampling table
(``dome.py``), grid media ``wp.Volume``s with majorant blocks (``grids.py``).
The camera's medium is found with the BVH (``medium_at``).
"""

import numpy as np
import warp as wp

from ..constants import LUMINANCE, luminance
from ..scene.model import Mesh, Scene
from . import structs
from .dome import dome_data
from .grids import light_caches, upload_grids
from .lights import CONTRIBUTION_MAX_LIGHTS, choice_strength, new_light, upload_light, upload_mesh_lights
from .microfacet import albedo_table
from .structs import to_vec3
from .textures import TextureAtlas, surface_shading

# rays leave a surface this far along, relative to the scene's size (SceneData.epsilon)
RAY_EPSILON = 1.0e-5
SIGMA_T_MODES = ("mean", "max", "min", "luminance")
# how the kernels choose a light: by an estimate of its contribution at each point or camera segment (up to
# CONTRIBUTION_MAX_LIGHTS lights; the power CDF above), or by the power CDF alone
LIGHT_CHOICES = ("contribution", "power")
# the parity ray of medium_at: the diagonal, tilted off it, so that it misses the edges and vertices of boxes
PARITY_DIRECTION = np.array([0.5773502691896258, 0.5773502691896257, 0.5773502691896259]) + np.array([1e-3, -2e-3, 3e-3])
PARITY_DIRECTION /= np.linalg.norm(PARITY_DIRECTION)


def sampler_sigma_t(sigma_t, mode):
    """The distance samplers' scalar extinction, from a medium's RGB one."""
    if mode == "mean":
        return float(np.mean(sigma_t))
    if mode == "max":
        return float(np.max(sigma_t))
    if mode == "min":
        return float(np.min(sigma_t))
    if mode == "luminance":
        return float(LUMINANCE @ sigma_t)
    raise ValueError(f"unknown sigma_t mode {mode!r}; valid modes: {', '.join(SIGMA_T_MODES)}")


def fit_apertures(h_ap, v_ap, aspect, policy):
    """Apertures matched to the image aspect ratio as UsdRender's aspectRatioConformPolicy says."""
    wider = h_ap / v_ap < aspect  # the image is wider than the aperture
    if policy == "adjustApertureWidth" or (policy == "expandAperture" and wider) or (policy == "cropAperture" and not wider):
        return v_ap * aspect, v_ap
    if policy in ("adjustApertureHeight", "expandAperture", "cropAperture"):
        return h_ap, h_ap / aspect
    raise ValueError(f"unknown aspect ratio conform policy {policy!r}")


def rotation_quaternion(r):
    """The unit quaternion (x, y, z, w) of a 3x3 rotation matrix acting on column vectors."""
    w = np.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2.0
    x = np.copysign(np.sqrt(max(0.0, 1.0 + r[0, 0] - r[1, 1] - r[2, 2])) / 2.0, r[2, 1] - r[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1.0 - r[0, 0] + r[1, 1] - r[2, 2])) / 2.0, r[0, 2] - r[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1.0 - r[0, 0] - r[1, 1] + r[2, 2])) / 2.0, r[1, 0] - r[0, 1])
    q = np.array([x, y, z, w])
    return q / np.linalg.norm(q)


def camera_keys(motion):
    """CameraKeys of (K, 4, 4) row-vector local-to-world matrices: origin, rotation (nearest, by SVD) and axis lengths.

    Successive quaternions are kept in one hemisphere, so that slerp turns the short way.
    """
    keys, previous = [], None
    for m in np.asarray(motion, dtype=np.float64):
        axes = m[:3, :3]  # rows: the world images of the local axes
        scale = np.linalg.norm(axes, axis=1)
        u, _, vt = np.linalg.svd((axes / scale[:, None]).T)
        rotation = u @ vt
        if np.linalg.det(rotation) < 0:  # a mirrored camera: the mirror goes into the scale
            rotation[:, 2] = -rotation[:, 2]
            scale[2] = -scale[2]
        q = rotation_quaternion(rotation)
        if previous is not None and np.dot(q, previous) < 0:
            q = -q
        previous = q
        key = structs.CameraKey()
        key.origin = to_vec3(m[3, :3])
        key.rotation = wp.quat(*[float(v) for v in q])
        key.scale = to_vec3(scale)
        keys.append(key)
    return keys


@wp.kernel(enable_backward=False)
def _group_roots_kernel(mesh: wp.uint64, roots: wp.array(dtype=wp.int32)):
    roots[0] = wp.mesh_get_group_root(mesh, 0)
    roots[1] = wp.mesh_get_group_root(mesh, 1)
    roots[2] = wp.mesh_get_group_root(mesh, 2)


@wp.kernel(enable_backward=False)
def _crossings_kernel(mesh: wp.uint64, point: wp.vec3, direction: wp.vec3, crossings: wp.array(dtype=wp.int32)):
    # thread k counts the crossings of the k-th boundary mesh (its group k)
    k = wp.tid()
    crossings[k] = wp.mesh_query_ray_count_intersections(mesh, point, direction, wp.mesh_get_group_root(mesh, k))


def medium_at(scene: Scene, point, device="cpu"):
    """The medium containing ``point``: the first bounded medium whose closed boundary encloses it, else global.

    A ray from the point crosses a closed mesh an odd number of times exactly when
    the point is inside; the BVH counts the crossings of every boundary mesh at once.
    """
    boundaries = [m for m in scene.meshes if m.interior_medium is not None and len(m.triangles)]
    if not boundaries:
        return scene.global_medium
    points, indices, groups, offset = [], [], [], 0
    for k, mesh in enumerate(boundaries):
        points.append(mesh.vertices)
        indices.append(mesh.triangles + offset)
        groups.append(np.full(len(mesh.triangles), k, dtype=np.int32))
        offset += len(mesh.vertices)
    bvh = wp.Mesh(
        points=wp.array(np.concatenate(points).astype(np.float32), dtype=wp.vec3, device=device),
        indices=wp.array(np.concatenate(indices).astype(np.int32).reshape(-1), dtype=wp.int32, device=device),
        groups=wp.array(np.concatenate(groups), dtype=wp.int32, device=device),
    )
    crossings = wp.zeros(len(boundaries), dtype=wp.int32, device=device)
    wp.launch(_crossings_kernel, dim=len(boundaries), inputs=[bvh.id, to_vec3(point), to_vec3(PARITY_DIRECTION), crossings], device=device)
    for mesh, count in zip(boundaries, crossings.numpy()):
        if count % 2 == 1:
            return mesh.interior_medium
    return scene.global_medium


class DeviceScene:
    """A Scene uploaded to a Warp device: the SceneData struct and the arrays it points to."""

    def __init__(self, scene: Scene, resolution=None, device="cpu", sigma_t_mode="mean", light_choice="contribution"):
        if light_choice not in LIGHT_CHOICES:
            raise ValueError(f"unknown light choice {light_choice!r}; valid: {', '.join(LIGHT_CHOICES)}")
        scene.validate()
        self.device = device
        width, height = resolution if resolution is not None else scene.camera.resolution
        self.width, self.height = int(width), int(height)
        lo, hi = scene.bounds()
        self.radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 1e-6)

        # triangles: one wp.Mesh, opaque surfaces in group 0, medium boundaries in group 1, cut-outs in group 2
        points, indices, materials, groups = [], [], [], []
        shading = []  # one SurfaceShading record per material
        self.atlas = atlas = TextureAtlas()
        corners = {"normal": [], "uv": [], "color": []}
        used = {"normal": False, "uv": False, "color": False}
        self.first_triangle = {}  # id(mesh) -> its first triangle in the wp.Mesh
        offset = triangles = 0
        for k, mesh in enumerate(scene.meshes):
            if not len(mesh.triangles):
                continue
            self.first_triangle[id(mesh)] = triangles
            points.append(mesh.vertices)
            indices.append(mesh.triangles + offset)
            offset += len(mesh.vertices)
            materials.append(np.full(len(mesh.triangles), len(shading), dtype=np.int32))
            boundary = mesh.interior_medium is not None
            sh = surface_shading(mesh, atlas)
            sh.albedo = to_vec3(mesh.albedo)
            sh.emission = to_vec3(np.zeros(3) if boundary else mesh.emission)
            sh.medium = int(mesh.interior_medium) if boundary else -1
            groups.append(np.full(len(mesh.triangles), 1 if boundary else (2 if sh.opacity_threshold > 0 else 0), dtype=np.int32))
            shading.append(sh)
            n = len(mesh.triangles)
            for name, values, index, width, wanted in (
                ("normal", mesh.normals, mesh.normal_indices, 3, sh.shading_normals),
                ("uv", mesh.uvs, mesh.uv_indices, 2, sh.has_uvs),
                ("color", mesh.colors, mesh.color_indices, 3, sh.diffuse_source == structs.SOURCE_COLORS),
            ):
                if wanted and values is not None:
                    corners[name].append((triangles, values[index].reshape(-1, width)))
                    used[name] = True
            triangles += n
        # one run of three entries per triangle for each attribute some mesh has (uvs as (s, t, 0)), one placeholder else
        runs, offsets = [np.zeros((1, 3), dtype=np.float32)], {}
        size = 1
        for name in ("normal", "uv", "color"):
            offsets[name] = size if used[name] else 0
            if used[name]:
                a = np.zeros((3 * triangles, 3), dtype=np.float32)
                for first, values in corners[name]:
                    a[3 * first : 3 * first + len(values), : values.shape[1]] = values
                runs.append(a)
                size += len(a)
        self.corners = np.concatenate(runs)
        data = structs.SceneData()
        data.corner_normal_offset, data.corner_uv_offset, data.corner_color_offset = offsets["normal"], offsets["uv"], offsets["color"]
        self.triangle_count = int(sum(len(i) for i in indices))
        if self.triangle_count:
            grp = np.concatenate(groups)
            self.mesh = wp.Mesh(
                points=wp.array(np.concatenate(points).astype(np.float32), dtype=wp.vec3, device=device),
                indices=wp.array(np.concatenate(indices).astype(np.int32).reshape(-1), dtype=wp.int32, device=device),
                groups=wp.array(grp, dtype=wp.int32, device=device),
                bvh_constructor="sah",
            )
            data.mesh = self.mesh.id
            data.has_triangles = 1
            data.has_opaque = int(np.any(grp == 0) or np.any(grp == 2))
            data.has_boundaries = int(np.any(grp == 1))
            data.has_cutouts = int(np.any(grp == 2))
            roots = wp.zeros(3, dtype=wp.int32, device=device)
            wp.launch(_group_roots_kernel, dim=1, inputs=[self.mesh.id, roots], device=device)
            data.opaque_root, data.boundary_root, data.cutout_root = (int(r) for r in roots.numpy())
            if not np.any(grp == 0):
                data.opaque_root = -1
            tri_material = np.concatenate(materials)
        else:
            self.mesh = None
            data.mesh = wp.uint64(0)
            data.has_triangles = data.has_opaque = data.has_boundaries = data.has_cutouts = 0
            data.opaque_root = data.boundary_root = data.cutout_root = -1
            tri_material = np.zeros(1, dtype=np.int32)
            shading = [surface_shading(Mesh(np.zeros((0, 3)), np.zeros((0, 3))), atlas)]
            shading[0].medium = -1
        self.arrays = dict(
            tri_material=wp.array(tri_material, dtype=wp.int32, device=device),
            mat_shading=wp.array(shading, dtype=structs.SurfaceShading, device=device),
            corners=wp.array(self.corners, dtype=wp.vec3, device=device),
        )

        media = []
        grid_index, self.arrays["grids"], self.arrays["majorants"], self._grid_volumes = upload_grids(scene.media or [], device, scene.global_medium)
        for m, grid in zip(scene.media or [], grid_index):
            md = structs.MediumData()
            md.grid = grid
            md.sigma_t = to_vec3(m.sigma_t)
            md.sigma_s = to_vec3(m.sigma_s)
            md.g = float(m.g)
            md.sampler_sigma_t = sampler_sigma_t(m.sigma_t, sigma_t_mode)
            media.append(md)
        if not media:
            media.append(structs.MediumData())
            media[0].grid = -1
        self.arrays["media"] = wp.array(media, dtype=structs.MediumData, device=device)

        lights, power = self._lights(scene, shading)
        # each emitting triangle's light record, for the MIS weight of a path that meets it
        tri_light = np.full(max(len(tri_material), 1), -1, dtype=np.int32)
        k = len(scene.lights)
        for mesh in scene.meshes:
            if mesh.is_emissive and id(mesh) in self.first_triangle:
                lit = np.nonzero(mesh.triangle_areas() > 0)[0]
                tri_light[self.first_triangle[id(mesh)] + lit] = k + np.arange(len(lit))
                k += len(lit)
        self.arrays["tri_light"] = wp.array(tri_light, dtype=wp.int32, device=device)
        self.arrays["ggx_albedo"] = wp.array(albedo_table(), dtype=wp.float32, device=device)
        self.dome, dome_table = dome_data(scene, atlas, len(lights))
        dome_mean = None
        self.arrays["dome_table"] = wp.array(dome_table, dtype=wp.float32, device=device)
        if scene.dome_lights:
            d = new_light(structs.LIGHT_DOME)
            d.radiance = to_vec3(scene.dome_lights[0].radiance)
            lights.append(d)
            # the flux a dome of its mean radiance sends through the scene's bounding disk
            mean = np.asarray(scene.dome_lights[0].radiance, dtype=np.float64)
            if self.dome.textured:
                record = atlas.records[self.dome.texture]
                mean = mean * atlas.texels()[record.offset : record.offset + record.width * record.height, :3].mean(axis=0)
            power = np.append(power, max(np.pi * luminance(mean) * np.pi * self.radius**2, 0.0))
            if power.sum() <= 0:
                power = np.ones(len(power))
            dome_mean = mean
        self.light_count = len(lights)
        strength = [choice_strength(d, dome_mean if d.kind == structs.LIGHT_DOME else None) for d in lights]
        if not lights:
            placeholder = structs.Light()
            placeholder.cone_angle = -1.0
            lights, power, strength = [placeholder], np.ones(1), [0.0]
        self.light_choice = light_choice
        by_contribution = light_choice == "contribution" and 1 < self.light_count <= CONTRIBUTION_MAX_LIGHTS
        cdf = np.cumsum(power) / np.sum(power)
        cdf[-1] = 1.0
        self.arrays["lights"] = wp.array(lights, dtype=structs.Light, device=device)
        cache, slots = light_caches(scene.media or [], grid_index, lights, power, lambda m: sampler_sigma_t(m.sigma_t, sigma_t_mode))
        self.arrays["light_cache"] = wp.array(cache, dtype=wp.float32, device=device)
        self.arrays["cache_slot"] = wp.array(slots, dtype=wp.int32, device=device)
        self.arrays["light_cdf"] = wp.array(cdf.astype(np.float32), dtype=wp.float32, device=device)
        self.arrays["light_strength"] = wp.array(np.asarray(strength, dtype=np.float32), dtype=wp.float32, device=device)

        self.arrays["textures"] = wp.array(atlas.records or [structs.TextureRecord()], dtype=structs.TextureRecord, device=device)
        self.arrays["texels"] = wp.array(atlas.texels(), dtype=wp.vec4, device=device)
        for name, arr in self.arrays.items():
            setattr(data, name, arr)
        data.dome = self.dome
        data.global_medium = -1 if scene.global_medium is None else int(scene.global_medium)
        cam_medium = medium_at(scene, scene.camera.to_world[3, :3], device=device)
        data.camera_medium = -1 if cam_medium is None else int(cam_medium)
        data.light_count = self.light_count
        data.light_choice = 1 if by_contribution else 0
        data.epsilon = RAY_EPSILON
        data.camera = self._camera(scene.camera)
        data.width = self.width
        data.height = self.height
        data.counters = wp.zeros(structs.COUNTERS, dtype=wp.int32, device=device)
        self.data = data

    def with_counters(self, counters):
        """A copy of ``data`` that counts into ``counters`` (COUNTERS int32): one per launch that runs beside others."""
        copy = structs.SceneData()
        copy.assign(self.data)
        copy.counters = counters
        return copy

    def _camera(self, cam):
        m = np.asarray(cam.to_world, dtype=np.float64)
        c = structs.CameraData()
        c.origin = to_vec3(m[3, :3])
        c.right, c.up, c.back = to_vec3(m[0, :3]), to_vec3(m[1, :3]), to_vec3(m[2, :3])
        h_ap, v_ap = fit_apertures(float(cam.horizontal_aperture), float(cam.vertical_aperture), self.width / self.height, cam.conform)
        c.focal_length = float(cam.focal_length)
        c.h_aperture, c.v_aperture = h_ap, v_ap
        c.h_offset, c.v_offset = float(cam.horizontal_aperture_offset), float(cam.vertical_aperture_offset)
        c.near = float(cam.near)
        c.far = float(cam.far)
        c.lens_radius = float(cam.lens_radius)
        c.focus_distance = float(cam.focus_distance)
        keys = [structs.CameraKey()] if cam.motion is None else camera_keys(cam.motion)
        c.key_count = 0 if cam.motion is None else len(keys)
        self.camera_keys = c.keys = wp.array(keys, dtype=structs.CameraKey, device=self.device)  # kept alive with the struct
        return c

    def _lights(self, scene, shading):
        """Device lights and their powers (luminance of the emitted flux)."""
        lights, power = [], []
        for light in scene.lights:
            d, flux = upload_light(light, self.radius)
            lights.append(d)
            power.append(flux)
        triangles, triangle_power = upload_mesh_lights(scene.meshes, self.first_triangle, shading)
        lights += triangles
        power = np.maximum(np.asarray(power + triangle_power, dtype=np.float64), 0.0)
        if len(power) and power.sum() <= 0:
            power = np.ones(len(power))
        return lights, power
