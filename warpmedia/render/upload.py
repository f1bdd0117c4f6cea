"""Upload: a host Scene becomes the device's SceneData struct and the arrays it points to.

Triangles go into one wp.Mesh (opaque surfaces in group 0, medium boundaries in
group 1, cut-out surfaces in group 2), lights become ``device.Light`` records with
a power CDF for light selection, and the camera's medium is found with the BVH
(``medium_at``). Per-corner normals, uvs and colours become flat arrays of three
entries per triangle, images one texel atlas (``TextureAtlas``), and a dome light
its ``DomeData`` with the sampling distribution of its map.
"""

import numpy as np
import warp as wp

from . import device as dev
from . import texture as tex
from .dome import DomeData
from .grid import upload_grids
from .images import read_rgba, wrap_code
from .scene import DiskLight, DistantLight, Mesh, PointLight, RectLight, Scene, SphereLight

CHANNELS = {"rgb": -1, "r": 0, "g": 1, "b": 2, "a": 3}

SIGMA_T_MODES = ("mean", "max", "min", "luminance")
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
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


def _v3(a):
    return wp.vec3(*[float(x) for x in np.asarray(a, dtype=np.float64).reshape(3)])


def _luminance(rgb):
    return float(LUMINANCE @ np.asarray(rgb, dtype=np.float64))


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
    wp.launch(_crossings_kernel, dim=len(boundaries), inputs=[bvh.id, _v3(point), _v3(PARITY_DIRECTION), crossings], device=device)
    for mesh, count in zip(boundaries, crossings.numpy()):
        if count % 2 == 1:
            return mesh.interior_medium
    return scene.global_medium


class TextureAtlas:
    """Images appended to one RGBA float array, with a TextureRecord each (an image read once per colour space)."""

    def __init__(self):
        self.records, self.chunks, self.size, self.images = [], [], 0, {}

    def image(self, path, color_space):
        key = (path, color_space)
        if key not in self.images:
            read = read_rgba(path, color_space)
            if read is not None:
                rgba, wraps = read
                self.chunks.append(rgba.reshape(-1, 4))
                read = (self.size, rgba.shape[1], rgba.shape[0], wraps)
                self.size += rgba.shape[0] * rgba.shape[1]
            self.images[key] = read
        return self.images[key]

    def add(self, path, color_space="auto", wrap_s="repeat", wrap_t="clamp", channel="rgb", scale=None, bias=None, st_transform=None):
        """The record index of an image as a texture, or None when it cannot be read."""
        image = self.image(path, color_space)
        if image is None:
            return None
        offset, width, height, wraps = image
        r = tex.TextureRecord()
        r.offset, r.width, r.height = int(offset), int(width), int(height)
        r.wrap_s, r.wrap_t = wrap_code(wrap_s, wraps, 0), wrap_code(wrap_t, wraps, 1)
        r.channel = CHANNELS.get(channel, 0)
        r.scale = wp.vec4(*[float(x) for x in (np.ones(4) if scale is None else np.broadcast_to(scale, 4))])
        r.bias = wp.vec4(*[float(x) for x in (np.zeros(4) if bias is None else np.broadcast_to(bias, 4))])
        m = np.eye(3) if st_transform is None else np.asarray(st_transform, dtype=np.float64)
        r.st_row0, r.st_row1, r.st_row2 = _v3(m[0]), _v3(m[1]), _v3(m[2])
        self.records.append(r)
        return len(self.records) - 1

    def add_texture(self, texture, scalar=False):
        ch = texture.channels if texture.channels in CHANNELS else "rgb"
        if scalar and ch == "rgb":
            ch = "r"
        return self.add(texture.file, texture.source_color_space, texture.wrap_s, texture.wrap_t, ch, texture.scale, texture.bias, texture.st_transform)

    def texels(self):
        if not self.chunks:
            return np.zeros((1, 4), dtype=np.float32)
        return np.concatenate(self.chunks).astype(np.float32)


def surface_shading(mesh, atlas):
    """A mesh's SurfaceShading record: where diffuseColor, emissiveColor and opacity come from."""
    sh = tex.SurfaceShading()
    sh.diffuse_source = sh.emission_source = sh.opacity_source = tex.SOURCE_CONSTANT
    sh.diffuse_texture = sh.emission_texture = sh.opacity_texture = -1
    sh.opacity = float(mesh.opacity)
    sh.opacity_threshold = 0.0
    if mesh.interior_medium is not None:
        return sh
    textures = mesh.textures or {}
    if "diffuseColor" in textures:
        k = atlas.add_texture(textures["diffuseColor"])
        if k is not None:
            sh.diffuse_source, sh.diffuse_texture = tex.SOURCE_TEXTURE, k
    if sh.diffuse_source == tex.SOURCE_CONSTANT and mesh.colors is not None and np.ptp(mesh.colors[mesh.color_indices], axis=(0, 1)).max() > 0:
        sh.diffuse_source = tex.SOURCE_COLORS
    if "emissiveColor" in textures and mesh.is_emissive:
        k = atlas.add_texture(textures["emissiveColor"])
        if k is not None:
            sh.emission_source, sh.emission_texture = tex.SOURCE_TEXTURE, k
    if mesh.opacity_threshold > 0:
        if "opacity" in textures:
            k = atlas.add_texture(textures["opacity"], scalar=True)
            if k is not None:
                sh.opacity_source, sh.opacity_texture = tex.SOURCE_TEXTURE, k
                sh.opacity_threshold = float(mesh.opacity_threshold)
        if mesh.opacity < mesh.opacity_threshold and sh.opacity_source == tex.SOURCE_CONSTANT:
            sh.opacity_threshold = float(mesh.opacity_threshold)
    sh.shading_normals = int(mesh.normals is not None)
    sh.has_uvs = int(mesh.uvs is not None)
    return sh


def dome_data(scene, atlas, light_index):
    """The first dome light's DomeData and its sampling table (a lat-long map's distribution); absent without one."""
    d = DomeData()
    d.present, d.light_index, d.textured, d.texture, d.width, d.height = 0, -1, 0, 0, 1, 1
    table = np.array([1.0, 0.0, 1.0, 0.0, 1.0], dtype=np.float32)
    d.marginal_offset, d.conditional_offset = 1, 3
    if scene.dome_lights:
        dome = scene.dome_lights[0]
        d.present, d.light_index = 1, int(light_index)
        d.radiance = _v3(dome.radiance)
        m = np.asarray(dome.to_world, dtype=np.float64)[:3, :3]
        u, _, vt = np.linalg.svd(m)
        axes = u @ vt  # the rotation nearest the xform (scale does not orient a dome)
        d.axis_x, d.axis_y, d.axis_z = _v3(axes[0]), _v3(axes[1]), _v3(axes[2])
        k = atlas.add(dome.texture_file, "auto", "repeat", "clamp") if dome.texture_file else None
        if k is not None:
            d.textured, d.texture = 1, k
            func = dome_distribution(atlas, atlas.records[k], dome.radiance)
            d.height, d.width = func.shape
            runs = [func.reshape(-1), _cdf(func.sum(axis=1))] + [_cdf(row) for row in func]
            d.marginal_offset, d.conditional_offset = func.size, func.size + d.height + 1
            table = np.concatenate(runs).astype(np.float32)
    return d, table


def _cdf(weights):
    w = np.maximum(np.asarray(weights, dtype=np.float64), 0.0)
    if not w.sum() > 0:
        w = np.ones(len(w))
    c = np.concatenate([[0.0], np.cumsum(w) / w.sum()])
    c[-1] = 1.0
    return c.astype(np.float32)


def dome_distribution(atlas, record, radiance):
    """(height, width) cell weights of a lat-long map, mean 1: luminance over each 3x3 neighbourhood, times sin(theta)."""
    offset, w, h = record.offset, record.width, record.height
    texels = np.concatenate(atlas.chunks)[offset : offset + w * h].reshape(h, w, 4)
    lum = np.maximum(texels[..., :3].astype(np.float64) @ (LUMINANCE * np.maximum(np.asarray(radiance, dtype=np.float64), 0.0)), 0.0)
    padded = np.pad(lum, ((1, 1), (0, 0)), mode="edge")
    padded = np.concatenate([padded[:, -1:], padded, padded[:, :1]], axis=1)  # longitude wraps around
    spread = sum(padded[1 + i : 1 + i + h, 1 + j : 1 + j + w] for i in (-1, 0, 1) for j in (-1, 0, 1)) / 9.0
    theta = (np.arange(h) + 0.5) / h * np.pi
    func = spread * np.sin(theta)[:, None]
    if not func.sum() > 0:
        func = np.broadcast_to(np.sin(theta)[:, None], (h, w)).copy()
    return func / func.mean()


class DeviceScene:
    """A Scene uploaded to a Warp device: the SceneData struct and the arrays it points to."""

    def __init__(self, scene: Scene, resolution=None, device="cpu", sigma_t_mode="mean"):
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
            sh.albedo = _v3(mesh.albedo)
            sh.emission = _v3(np.zeros(3) if boundary else mesh.emission)
            sh.medium = int(mesh.interior_medium) if boundary else -1
            groups.append(np.full(len(mesh.triangles), 1 if boundary else (2 if sh.opacity_threshold > 0 else 0), dtype=np.int32))
            shading.append(sh)
            n = len(mesh.triangles)
            for name, values, index, width, wanted in (
                ("normal", mesh.normals, mesh.normal_indices, 3, sh.shading_normals),
                ("uv", mesh.uvs, mesh.uv_indices, 2, sh.has_uvs),
                ("color", mesh.colors, mesh.color_indices, 3, sh.diffuse_source == tex.SOURCE_COLORS),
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
        data = dev.SceneData()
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
            mat_shading=wp.array(shading, dtype=tex.SurfaceShading, device=device),
            corners=wp.array(self.corners, dtype=wp.vec3, device=device),
        )

        media = []
        grid_index, self.arrays["grids"], self.arrays["majorants"], self._grid_volumes = upload_grids(scene.media or [], device, scene.global_medium)
        for m, grid in zip(scene.media or [], grid_index):
            md = dev.MediumData()
            md.grid = grid
            md.sigma_t = _v3(m.sigma_t)
            md.sigma_s = _v3(m.sigma_s)
            md.g = float(m.g)
            md.sampler_sigma_t = sampler_sigma_t(m.sigma_t, sigma_t_mode)
            media.append(md)
        if not media:
            media.append(dev.MediumData())
            media[0].grid = -1
        self.arrays["media"] = wp.array(media, dtype=dev.MediumData, device=device)

        lights, power = self._lights(scene, shading)
        self.dome, dome_table = dome_data(scene, atlas, len(lights))
        self.arrays["dome_table"] = wp.array(dome_table, dtype=wp.float32, device=device)
        if scene.dome_lights:
            d = dev.Light()
            d.kind = dev.LIGHT_DOME
            d.cos_half_angle = 1.0
            d.cone_angle = -1.0
            d.radiance = _v3(scene.dome_lights[0].radiance)
            lights.append(d)
            # the flux a dome of its mean radiance sends through the scene's bounding disk
            mean = np.asarray(scene.dome_lights[0].radiance, dtype=np.float64)
            if self.dome.textured:
                record = atlas.records[self.dome.texture]
                mean = mean * atlas.texels()[record.offset : record.offset + record.width * record.height, :3].mean(axis=0)
            power = np.append(power, max(np.pi * _luminance(mean) * np.pi * self.radius**2, 0.0))
            if power.sum() <= 0:
                power = np.ones(len(power))
        self.light_count = len(lights)
        if not lights:
            placeholder = dev.Light()
            placeholder.cone_angle = -1.0
            lights, power = [placeholder], np.ones(1)
        cdf = np.cumsum(power) / np.sum(power)
        cdf[-1] = 1.0
        self.arrays["lights"] = wp.array(lights, dtype=dev.Light, device=device)
        self.arrays["light_cdf"] = wp.array(cdf.astype(np.float32), dtype=wp.float32, device=device)

        self.arrays["textures"] = wp.array(atlas.records or [tex.TextureRecord()], dtype=tex.TextureRecord, device=device)
        self.arrays["texels"] = wp.array(atlas.texels(), dtype=wp.vec4, device=device)
        for name, arr in self.arrays.items():
            setattr(data, name, arr)
        data.dome = self.dome
        data.global_medium = -1 if scene.global_medium is None else int(scene.global_medium)
        cam_medium = medium_at(scene, scene.camera.to_world[3, :3], device=device)
        data.camera_medium = -1 if cam_medium is None else int(cam_medium)
        data.light_count = self.light_count
        data.epsilon = dev.RAY_EPSILON
        data.camera = self._camera(scene.camera)
        data.width = self.width
        data.height = self.height
        self.data = data

    def _camera(self, cam):
        m = np.asarray(cam.to_world, dtype=np.float64)
        c = dev.CameraData()
        c.origin = _v3(m[3, :3])
        c.right, c.up, c.back = _v3(m[0, :3]), _v3(m[1, :3]), _v3(m[2, :3])
        h_ap, v_ap = fit_apertures(float(cam.horizontal_aperture), float(cam.vertical_aperture), self.width / self.height, cam.conform)
        c.focal_length = float(cam.focal_length)
        c.h_aperture, c.v_aperture = h_ap, v_ap
        c.h_offset, c.v_offset = float(cam.horizontal_aperture_offset), float(cam.vertical_aperture_offset)
        c.near = float(cam.near)
        c.far = float(cam.far)
        return c

    def _lights(self, scene, shading):
        """Device lights and their powers (luminance of the emitted flux)."""
        lights, power = [], []
        for light in scene.lights:
            d = dev.Light()
            d.cos_half_angle = 1.0
            if isinstance(light, RectLight):
                d.kind = dev.LIGHT_RECT
                d.position, d.axis_u, d.axis_v = _v3(light.center), _v3(light.axis_u), _v3(light.axis_v)
                d.normal = _v3(np.asarray(light.normal) / np.linalg.norm(light.normal))
                area = 4.0 * float(np.linalg.norm(np.cross(light.axis_u, light.axis_v)))
                d.radiance = _v3(light.radiance)
                flux = np.pi * area * _luminance(light.radiance)
            elif isinstance(light, DiskLight):
                d.kind = dev.LIGHT_DISK
                d.position = _v3(light.center)
                d.normal = _v3(np.asarray(light.normal) / np.linalg.norm(light.normal))
                d.radius = float(light.radius)
                area = np.pi * light.radius**2
                d.radiance = _v3(light.radiance)
                flux = np.pi * area * _luminance(light.radiance)
            elif isinstance(light, SphereLight):
                d.kind = dev.LIGHT_SPHERE
                d.position = _v3(light.center)
                d.radius = float(light.radius)
                area = 4.0 * np.pi * light.radius**2
                d.radiance = _v3(light.radiance)
                flux = np.pi * area * _luminance(light.radiance)
            elif isinstance(light, PointLight):
                d.kind = dev.LIGHT_POINT
                d.position = _v3(light.position)
                area = 0.0
                d.radiance = _v3(light.intensity)
                flux = 4.0 * np.pi * _luminance(light.intensity)
            elif isinstance(light, DistantLight):
                d.kind = dev.LIGHT_DISTANT
                d.normal = _v3(np.asarray(light.direction) / np.linalg.norm(light.direction))
                half = np.radians(light.angle_deg) / 2.0
                d.cos_half_angle = float(np.cos(half)) if half > 0 else 1.0
                solid_angle = 2.0 * np.pi * (1.0 - np.cos(half)) if half > 0 else 1.0
                area = 0.0
                d.radiance = _v3(light.radiance)
                # the flux through the scene's bounding disk
                flux = _luminance(light.radiance) * solid_angle * np.pi * self.radius**2
            else:
                raise ValueError(f"unknown light type {type(light).__name__}")
            d.area = float(area)
            d.cone_angle = -1.0
            spot = getattr(light, "spot", None)
            if spot is not None:
                cutoff = np.radians(float(spot.cone_angle_deg))
                axis = np.asarray(spot.axis, dtype=np.float64)
                d.spot_axis = _v3(axis / np.linalg.norm(axis))
                d.cone_angle = float(cutoff)
                d.cone_start = float(cutoff * (1.0 - np.clip(spot.softness, 0.0, 1.0)))
                # select spots by the flux inside their cones
                if isinstance(light, (RectLight, DiskLight)):
                    flux *= np.sin(min(cutoff, np.pi / 2)) ** 2
                else:
                    flux *= (1.0 - np.cos(min(cutoff, np.pi))) / 2.0
            lights.append(d)
            power.append(flux)
        materials = {id(m): k for k, m in enumerate(m for m in scene.meshes if len(m.triangles))}
        for mesh in scene.meshes:
            if not mesh.is_emissive:
                continue
            v = mesh.vertices[mesh.triangles]
            areas = mesh.triangle_areas()
            textured = id(mesh) in materials and shading[materials[id(mesh)]].emission_source == tex.SOURCE_TEXTURE
            for k in np.nonzero(areas > 0)[0]:
                d = dev.Light()
                d.kind = dev.LIGHT_TRIANGLE
                d.position, d.axis_u, d.axis_v = _v3(v[k, 0]), _v3(v[k, 1] - v[k, 0]), _v3(v[k, 2] - v[k, 0])
                n = np.cross(v[k, 1] - v[k, 0], v[k, 2] - v[k, 0])
                d.normal = _v3(n / np.linalg.norm(n))
                d.radiance = _v3(mesh.emission)
                d.area = float(areas[k])
                d.cos_half_angle = 1.0
                d.cone_angle = -1.0
                # a textured emitter's radiance is looked up at each sample; it is picked by area x its mean
                d.textured_face = int(self.first_triangle[id(mesh)] + k + 1) if textured else 0
                lights.append(d)
                power.append(np.pi * areas[k] * _luminance(mesh.emission))
        power = np.maximum(np.asarray(power, dtype=np.float64), 0.0)
        if len(power) and power.sum() <= 0:
            power = np.ones(len(power))
        return lights, power
