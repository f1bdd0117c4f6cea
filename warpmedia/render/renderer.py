"""The host side of rendering: upload a Scene, run passes on every core, accumulate, report.

Work is split into chunks of pixels that Python threads pull from a queue; each
thread launches the render kernel on its chunk (a Warp CPU launch runs on one
thread and releases the GIL). A sample's random numbers depend only on (seed,
pixel, sample index), and each pass sums a pixel's samples in order, so the
image is bit-identical for every thread count.
"""

import os
import signal
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

import warpmedia.sampling as ws

from . import device as dev
from .grid import upload_grids
from .kernels import render_kernel
from .scene import DiskLight, DistantLight, PointLight, RectLight, Scene, SphereLight

PRODUCT = "product"
# beyond the paper: at equal time it beats the paper's best at g = 0.9 and ties it elsewhere (benchmarks/results/REPORT.md)
DEFAULT_TECHNIQUE = "fitted_product"
ISOTROPIC_PRODUCT = "taylor_tr_normal"
ANISOTROPIC_PRODUCT = "bezier_tr_taylor_phase_normal"
SIGMA_T_MODES = ("mean", "max", "min", "luminance")
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def technique_names():
    """Every name ``render`` accepts for ``technique``."""
    return (PRODUCT,) + ws.TECHNIQUES + tuple(f"mis:{t}" for t in (PRODUCT,) + ws.TECHNIQUES)


def resolve_technique(name):
    """(isotropic technique, anisotropic technique, mis) for a technique name; ValueError if unknown."""
    mis = name.startswith("mis:")
    base = name[4:] if mis else name
    if base == PRODUCT:
        return ISOTROPIC_PRODUCT, ANISOTROPIC_PRODUCT, mis
    if base in ws.TECHNIQUES:
        return base, base, mis
    raise ValueError(f"unknown technique {name!r}; valid techniques: {', '.join((PRODUCT,) + ws.TECHNIQUES)}, or mis:NAME for any of them")


def sampler_sigma_t(sigma_t, mode):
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


def _ray_hits_triangles(origin, direction, tris):
    """Möller-Trumbore for one ray against (T, 3, 3) triangles: the distances of the forward hits."""
    v0, v1, v2 = tris[:, 0], tris[:, 1], tris[:, 2]
    e1, e2 = v1 - v0, v2 - v0
    p = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-14
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin - v0
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ direction) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return t[hit]


def medium_at(scene: Scene, point):
    """The medium containing ``point``: the first bounded medium whose closed boundary encloses it, else global."""
    direction = np.array([0.5773502691896258, 0.5773502691896257, 0.5773502691896259]) + np.array([1e-3, -2e-3, 3e-3])
    direction /= np.linalg.norm(direction)
    for mesh in scene.meshes:
        if mesh.interior_medium is None or not len(mesh.triangles):
            continue
        crossings = len(_ray_hits_triangles(np.asarray(point, dtype=np.float64), direction, mesh.vertices[mesh.triangles]))
        if crossings % 2 == 1:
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
        cam_medium = medium_at(scene, scene.camera.to_world[3, :3])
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


@wp.kernel(enable_backward=False)
def _group_roots_kernel(mesh: wp.uint64, roots: wp.array(dtype=wp.int32)):
    roots[0] = wp.mesh_get_group_root(mesh, 0)
    roots[1] = wp.mesh_get_group_root(mesh, 1)


class ProgressBar:
    """A one-line progress bar on stderr: spp, samples per second and ETA."""

    def __init__(self, stream=sys.stderr):
        self.stream = stream
        self.last = 0.0

    def __call__(self, spp_done, spp_target, elapsed, samples_per_second, budget=None):
        now = time.monotonic()
        final = spp_target is not None and spp_done >= spp_target
        if now - self.last < 0.2 and not final:
            return
        self.last = now
        if spp_target:
            frac = min(spp_done / spp_target, 1.0)
        elif budget:
            frac = min(elapsed / budget, 1.0)
        else:
            frac = 0.0
        eta = elapsed / frac - elapsed if frac > 0 else float("nan")
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        target = f"/{spp_target}" if spp_target else ""
        self.stream.write(f"\r[{bar}] {spp_done}{target} spp  {samples_per_second / 1e6:6.2f} M samples/s  ETA {eta:5.1f} s ")
        self.stream.flush()

    def close(self):
        self.stream.write("\n")
        self.stream.flush()


class Renderer:
    """Renders a Scene in passes; exposes the accumulated image, the spp reached and the timings.

    ``technique`` is ``"fitted_product"`` by default (beyond the paper: the lowest
    variance per unit time in our benchmarks), ``"product"`` (the paper's choice:
    T_T*N in isotropic media, B_T(T_rho*N) in anisotropic ones), any name of
    ``warpmedia.sampling.TECHNIQUES``, or ``"mis:NAME"`` for one-sample MIS
    between ``transmittance`` and NAME.
    ``sigma_t_mode`` is how the distance samplers' scalar extinction comes
    from a medium's RGB one: the channels' ``mean`` (as the paper's code), or
    ``max``, ``min``, ``luminance``. The estimator always uses the RGB
    transmittance, so every mode is unbiased.
    """

    def __init__(self, scene, technique=DEFAULT_TECHNIQUE, max_depth=1, seed=0, threads=None, resolution=None, device="cpu", sigma_t_mode="mean"):
        if int(max_depth) < 1:
            raise ValueError(f"max_depth must be >= 1, got {max_depth}")
        self.technique = technique
        self.iso, self.aniso, self.mis = resolve_technique(technique)
        self.max_depth = int(max_depth)
        self.seed = int(seed)
        self.threads = int(threads) if threads else (os.cpu_count() or 1)
        if self.threads < 1:
            raise ValueError("threads must be >= 1")
        self.device = device
        t0 = time.perf_counter()
        if sigma_t_mode not in SIGMA_T_MODES:
            raise ValueError(f"unknown sigma_t mode {sigma_t_mode!r}; valid modes: {', '.join(SIGMA_T_MODES)}")
        self.scene = DeviceScene(scene, resolution=resolution, device=device, sigma_t_mode=sigma_t_mode)
        self.width, self.height = self.scene.width, self.scene.height
        self.timings = {"upload": time.perf_counter() - t0, "compile": 0.0, "render": 0.0}
        self.accum = np.zeros((self.height * self.width, 3), dtype=np.float64)
        self.spp = 0
        self.interrupted = False
        self.nonfinite_samples = 0
        self._kernel = None

    @property
    def image(self):
        """The image so far: float32 (H, W, 3), linear radiance (zeros before the first pass)."""
        img = self.accum / max(self.spp, 1)
        return img.reshape(self.height, self.width, 3).astype(np.float32)

    @property
    def samples_per_second(self):
        return self.spp * self.width * self.height / self.timings["render"] if self.timings["render"] > 0 else 0.0

    def compile(self):
        """Build and load the render kernel (cached by Warp on disk after the first time)."""
        if self._kernel is None:
            t0 = time.perf_counter()
            kernel = render_kernel(self.iso, self.aniso, self.mis)
            # one real launch, of no samples, loads the module exactly as the passes will use it
            scratch = wp.zeros(self.width * self.height, dtype=wp.vec3, device=self.device)
            flag = wp.zeros(1, dtype=wp.int32, device=self.device)
            wp.launch(kernel, dim=1, inputs=[self.scene.data, self.seed, 0, 0, 0, self.max_depth, scratch, flag], device=self.device)
            self._kernel = kernel
            self.timings["compile"] += time.perf_counter() - t0
        return self._kernel

    def _run_pass(self, pool, sample_start, count):
        kernel = self.compile()
        n_pixels = self.width * self.height
        out = wp.zeros(n_pixels, dtype=wp.vec3, device=self.device)
        nonfinite = wp.zeros(1, dtype=wp.int32, device=self.device)
        chunk = max(1, -(-n_pixels // (self.threads * 8)))
        starts = list(range(0, n_pixels, chunk))

        def work(first):
            dim = min(chunk, n_pixels - first)
            wp.launch(
                kernel,
                dim=dim,
                inputs=[self.scene.data, self.seed, first, sample_start, count, self.max_depth, out, nonfinite],
                device=self.device,
            )

        if pool is None:
            for first in starts:
                work(first)
        else:
            for f in [pool.submit(work, first) for first in starts]:
                f.result()
        wp.synchronize_device(self.device)
        return out.numpy().astype(np.float64), int(nonfinite.numpy()[0])

    def render(self, spp=64, time_budget=None, progress=None):
        """Render ``spp`` more samples per pixel, or passes until ``time_budget`` seconds (with spp=None).

        Ctrl-C stops after the current pass: the image keeps what was accumulated
        and ``interrupted`` is set (a second Ctrl-C raises KeyboardInterrupt at
        once). Returns the image.
        """
        if spp is None and time_budget is None:
            raise ValueError("give spp, or time_budget with spp=None")
        if spp is not None and int(spp) < 1:
            raise ValueError(f"spp must be >= 1, got {spp}")
        bar = ProgressBar() if progress is True else progress
        self.compile()
        self.interrupted = False
        first_spp = self.spp
        target = None if spp is None else self.spp + int(spp)
        pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        start = time.perf_counter()
        pass_spp = 1
        restore = self._catch_ctrl_c()
        try:
            seconds_per_spp = None
            while not self.interrupted:
                count = pass_spp if target is None else min(pass_spp, target - self.spp)
                if time_budget is not None and seconds_per_spp:
                    # end close to the budget: the last pass is no longer than what is left of it
                    left = time_budget - (time.perf_counter() - start)
                    count = max(1, min(count, int(left / seconds_per_spp) + 1))
                if count <= 0:
                    break
                t_pass = time.perf_counter()
                values, bad = self._run_pass(pool, self.spp, count)
                self.accum += values
                self.nonfinite_samples += bad
                self.spp += count
                elapsed = time.perf_counter() - start
                self.timings["render"] += time.perf_counter() - t_pass
                seconds_per_spp = (time.perf_counter() - t_pass) / count
                if bar:
                    bar(self.spp - first_spp, None if spp is None else int(spp), elapsed, self.samples_per_second, time_budget)
                if time_budget is not None and elapsed >= time_budget:
                    break
                # passes grow toward a quarter of a second each, the same way for every thread count
                if time.perf_counter() - t_pass < 0.25:
                    pass_spp = min(pass_spp * 2, 64)
        finally:
            restore()
            if pool is not None:
                pool.shutdown(wait=True)
            if isinstance(bar, ProgressBar):
                bar.close()
        return self.image

    def _catch_ctrl_c(self):
        """Make SIGINT set ``interrupted`` instead of raising, while a render runs; returns the undo."""
        if threading.current_thread() is not threading.main_thread():
            return lambda: None
        previous = signal.getsignal(signal.SIGINT)

        def on_interrupt(signum, frame):
            self.interrupted = True
            signal.signal(signal.SIGINT, previous)  # a second Ctrl-C is not caught

        signal.signal(signal.SIGINT, on_interrupt)
        return lambda: signal.signal(signal.SIGINT, previous)


def render(scene, spp=64, technique=DEFAULT_TECHNIQUE, max_depth=1, seed=0, threads=None, resolution=None, time_budget=None, progress=None, device="cpu", sigma_t_mode="mean"):
    """Render ``scene`` and return a float32 (H, W, 3) array of linear radiance. See :class:`Renderer`."""
    renderer = Renderer(scene, technique=technique, max_depth=max_depth, seed=seed, threads=threads, resolution=resolution, device=device, sigma_t_mode=sigma_t_mode)
    return renderer.render(spp=spp, time_budget=time_budget, progress=progress)
