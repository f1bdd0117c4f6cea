"""Upload: a host Scene becomes the device's SceneData struct and the arrays it points to.

Triangles go into one wp.Mesh (opaque surfaces in group 0, medium boundaries in
group 1), lights become ``device.Light`` records with a power CDF for light
selection, and the camera's medium is found with the BVH (``medium_at``).
"""

import numpy as np
import warp as wp

from . import device as dev
from .grid import upload_grids
from .scene import DiskLight, DistantLight, PointLight, RectLight, Scene, SphereLight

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


class DeviceScene:
    """A Scene uploaded to a Warp device: the SceneData struct and the arrays it points to."""

    def __init__(self, scene: Scene, resolution=None, device="cpu", sigma_t_mode="mean"):
        scene.validate()
        self.device = device
        width, height = resolution if resolution is not None else scene.camera.resolution
        self.width, self.height = int(width), int(height)
        lo, hi = scene.bounds()
        self.radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 1e-6)

        # triangles: one wp.Mesh, opaque surfaces in group 0 and medium boundaries in group 1
        points, indices, materials, groups = [], [], [], []
        albedo, emission, mat_medium = [], [], []
        offset = 0
        for k, mesh in enumerate(scene.meshes):
            if not len(mesh.triangles):
                continue
            points.append(mesh.vertices)
            indices.append(mesh.triangles + offset)
            offset += len(mesh.vertices)
            materials.append(np.full(len(mesh.triangles), len(albedo), dtype=np.int32))
            boundary = mesh.interior_medium is not None
            groups.append(np.full(len(mesh.triangles), 1 if boundary else 0, dtype=np.int32))
            albedo.append(mesh.albedo)
            emission.append(np.zeros(3) if boundary else mesh.emission)
            mat_medium.append(mesh.interior_medium if boundary else -1)
        data = dev.SceneData()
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
            data.has_opaque = int(np.any(grp == 0))
            data.has_boundaries = int(np.any(grp == 1))
            roots = wp.zeros(2, dtype=wp.int32, device=device)
            wp.launch(_group_roots_kernel, dim=1, inputs=[self.mesh.id, roots], device=device)
            data.opaque_root, data.boundary_root = (int(r) for r in roots.numpy())
            tri_material = np.concatenate(materials)
        else:
            self.mesh = None
            data.mesh = wp.uint64(0)
            data.has_triangles = data.has_opaque = data.has_boundaries = 0
            data.opaque_root = data.boundary_root = -1
            tri_material = np.zeros(1, dtype=np.int32)
            albedo, emission, mat_medium = [np.zeros(3)], [np.zeros(3)], [-1]
        self.arrays = dict(
            tri_material=wp.array(tri_material, dtype=wp.int32, device=device),
            mat_albedo=wp.array(np.array(albedo, dtype=np.float32), dtype=wp.vec3, device=device),
            mat_emission=wp.array(np.array(emission, dtype=np.float32), dtype=wp.vec3, device=device),
            mat_medium=wp.array(np.array(mat_medium, dtype=np.int32), dtype=wp.int32, device=device),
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

        lights, power = self._lights(scene)
        self.light_count = len(lights)
        if not lights:
            placeholder = dev.Light()
            placeholder.cone_angle = -1.0
            lights, power = [placeholder], np.ones(1)
        cdf = np.cumsum(power) / np.sum(power)
        cdf[-1] = 1.0
        self.arrays["lights"] = wp.array(lights, dtype=dev.Light, device=device)
        self.arrays["light_cdf"] = wp.array(cdf.astype(np.float32), dtype=wp.float32, device=device)

        for name, arr in self.arrays.items():
            setattr(data, name, arr)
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

    def _lights(self, scene):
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
        for mesh in scene.meshes:
            if not mesh.is_emissive:
                continue
            v = mesh.vertices[mesh.triangles]
            areas = mesh.triangle_areas()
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
                lights.append(d)
                power.append(np.pi * areas[k] * _luminance(mesh.emission))
        power = np.maximum(np.asarray(power, dtype=np.float64), 0.0)
        if len(power) and power.sum() <= 0:
            power = np.ones(len(power))
        return lights, power
