"""Read a USD stage into a :class:`warpmedia.Scene`, as ``shared/design/usd-conventions.md`` describes.

``load_usd(path_or_stage, camera=None, time=None)`` reads UsdGeom cameras and
geometry, UsdPreviewSurface materials, UsdLux lights and homogeneous media in
the MaterialX ``ND_anisotropic_vdf`` convention. Bad input raises
:class:`SceneError`, whose message names the file or the prim path. Whatever
the loader skips or approximates it reports as a :class:`SceneWarning`.
"""

import math
import os
import warnings

import numpy as np

from ..render.scene import Camera, DiskLight, DistantLight, Medium, Mesh, PointLight, RectLight, Scene, SphereLight, Spot

MEDIUM_SHADER_ID = "ND_anisotropic_vdf"
DEFAULT_WIDTH = 640
CONFORM_POLICIES = ("expandAperture", "cropAperture", "adjustApertureWidth", "adjustApertureHeight")


class SceneError(ValueError):
    """Input that cannot be rendered. The message names the file or the prim path."""


class SceneWarning(UserWarning):
    """Something the loader skipped, approximated or could not honour."""


def _warn(message):
    warnings.warn(message, SceneWarning, stacklevel=3)


def _import_pxr():
    try:
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdLux, UsdRender, UsdShade, UsdVol  # noqa: F401
    except ImportError as e:  # pragma: no cover - usd-core is a dependency
        raise SceneError(f"usd-core is not installed: {e}") from None
    return Usd, UsdGeom, UsdLux, UsdShade, UsdRender, UsdVol, Tf


def open_stage(path):
    """Open a USD layer, or raise SceneError naming the file."""
    Usd, *_, Tf = _import_pxr()
    path = os.fspath(path)
    if not os.path.exists(path):
        raise SceneError(f"{path}: no such file")
    if not os.path.isfile(path):
        raise SceneError(f"{path}: not a file")
    try:
        stage = Usd.Stage.Open(path)
    except Tf.ErrorException as e:
        first = str(e).strip().splitlines()
        detail = next((line.strip() for line in first if line.strip()), "unreadable layer")
        raise SceneError(f"{path}: cannot read USD layer: {detail}") from None
    if stage is None:
        raise SceneError(f"{path}: cannot read USD layer")
    return stage


def load_usd(path_or_stage, camera=None, time=None):
    """Build a Scene from a USD stage (a path or a Usd.Stage), seen from ``camera`` (a prim path)."""
    Usd = _import_pxr()[0]
    if isinstance(path_or_stage, Usd.Stage):
        stage = path_or_stage
        where = stage.GetRootLayer().identifier
    else:
        stage = open_stage(path_or_stage)
        where = os.fspath(path_or_stage)
    return _StageReader(stage, where, camera, time).read()


class _StageReader:
    def __init__(self, stage, where, camera_path, time):
        self.Usd, self.UsdGeom, self.UsdLux, self.UsdShade, self.UsdRender, self.UsdVol, _ = _import_pxr()
        self.stage = stage
        self.where = where
        self.camera_path = camera_path
        self.time = self.Usd.TimeCode.Default() if time is None else self.Usd.TimeCode(float(time))
        self.meters_per_unit = float(self.UsdGeom.GetStageMetersPerUnit(stage))
        self.up_axis = str(self.UsdGeom.GetStageUpAxis(stage))
        self.meshes, self.lights, self.media = [], [], []
        self.medium_index = {}  # material path -> index into self.media
        self.global_medium = None
        self.cameras = []

    # -- helpers ----------------------------------------------------------

    def error(self, prim, message):
        path = prim.GetPath() if hasattr(prim, "GetPath") else prim
        return SceneError(f"{self.where}: {path}: {message}")

    def warn(self, prim, message):
        path = prim.GetPath() if hasattr(prim, "GetPath") else prim
        _warn(f"{self.where}: {path}: {message}")

    def world(self, prim):
        m = self.UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(self.time)
        return np.array(m, dtype=np.float64).reshape(4, 4)

    def get(self, attr, default=None):
        if not attr or not attr.IsValid():
            return default
        value = attr.Get(self.time)
        return default if value is None else value

    # -- traversal ----------------------------------------------------------

    def read(self):
        Usd, UsdGeom, UsdLux, UsdVol = self.Usd, self.UsdGeom, self.UsdLux, self.UsdVol
        it = iter(Usd.PrimRange(self.stage.GetPseudoRoot(), Usd.TraverseInstanceProxies()))
        for prim in it:
            if prim.IsPseudoRoot():
                continue
            if prim.IsA(UsdGeom.Imageable):
                img = UsdGeom.Imageable(prim)
                if img.ComputeVisibility(self.time) == UsdGeom.Tokens.invisible:
                    it.PruneChildren()
                    continue
                if img.ComputePurpose() in (UsdGeom.Tokens.guide, UsdGeom.Tokens.proxy):
                    it.PruneChildren()
                    continue
            self.read_prim(prim)
        self.check_media()
        camera = self.choose_camera()
        scene = Scene(camera=camera, meshes=self.meshes, lights=self.lights, media=self.media, global_medium=self.global_medium)
        scene.meters_per_unit = self.meters_per_unit
        scene.up_axis = self.up_axis
        try:
            return scene.validate()
        except ValueError as e:
            raise SceneError(f"{self.where}: {e}") from None

    def read_prim(self, prim):
        UsdGeom, UsdLux, UsdVol, UsdRender = self.UsdGeom, self.UsdLux, self.UsdVol, self.UsdRender
        type_name = str(prim.GetTypeName())
        if prim.IsA(UsdGeom.Camera):
            self.cameras.append(prim)
        elif prim.IsA(UsdLux.RectLight) or prim.IsA(UsdLux.DiskLight) or prim.IsA(UsdLux.SphereLight) or prim.IsA(UsdLux.DistantLight):
            self.read_light(prim)
        elif prim.HasAPI(UsdLux.LightAPI) and not prim.IsA(UsdGeom.Mesh) and prim.IsA(UsdGeom.Imageable):
            self.warn(prim, f"{type_name} lights are not supported: skipped")
        elif prim.IsA(UsdGeom.Mesh):
            self.read_mesh(prim)
        elif prim.IsA(UsdGeom.Cube) or prim.IsA(UsdGeom.Sphere) or prim.IsA(UsdGeom.Plane) or prim.IsA(UsdGeom.Cylinder) or prim.IsA(UsdGeom.Cone):
            self.read_gprim(prim)
        elif prim.IsA(UsdVol.Volume):
            self.read_volume(prim)
        elif prim.IsA(UsdGeom.Gprim):
            self.warn(prim, f"{type_name} geometry is not supported: skipped")

    # -- cameras ----------------------------------------------------------

    def render_settings(self):
        settings = self.UsdRender.Settings.GetStageRenderSettings(self.stage)
        if settings:
            return settings
        for prim in self.stage.Traverse():
            if prim.IsA(self.UsdRender.Settings):
                return self.UsdRender.Settings(prim)
        return None

    def choose_camera(self):
        UsdGeom = self.UsdGeom
        settings = self.render_settings()
        prim = None
        if self.camera_path is not None:
            prim = self.stage.GetPrimAtPath(self.camera_path)
            if not prim or not prim.IsA(UsdGeom.Camera):
                raise SceneError(f"{self.where}: {self.camera_path}: no camera at this prim path")
        elif settings is not None and settings.GetCameraRel().GetTargets():
            target = settings.GetCameraRel().GetTargets()[0]
            prim = self.stage.GetPrimAtPath(target)
            if not prim or not prim.IsA(UsdGeom.Camera):
                raise SceneError(f"{self.where}: {settings.GetPath()}: its camera {target} is not a camera")
        elif self.cameras:
            prim = self.cameras[0]
        else:
            raise SceneError(f"{self.where}: no camera in the stage")
        return self.read_camera(prim, settings)

    def read_camera(self, prim, settings):
        UsdGeom = self.UsdGeom
        cam = UsdGeom.Camera(prim)
        projection = self.get(cam.GetProjectionAttr(), "perspective")
        if projection != UsdGeom.Tokens.perspective:
            raise SceneError(f"{self.where}: {prim.GetPath()}: {projection} projection is not supported (only perspective)")
        focal = float(self.get(cam.GetFocalLengthAttr(), 50.0))
        h_ap = float(self.get(cam.GetHorizontalApertureAttr(), 20.955))
        v_ap = float(self.get(cam.GetVerticalApertureAttr(), 15.2908))
        if not (focal > 0 and h_ap > 0 and v_ap > 0):
            raise SceneError(f"{self.where}: {prim.GetPath()}: focal length and apertures must be positive")
        near, far = self.get(cam.GetClippingRangeAttr(), (1.0, 1.0e6))
        if cam.GetFStopAttr().HasAuthoredValue() and float(self.get(cam.GetFStopAttr(), 0.0)) > 0:
            self.warn(prim, "depth of field (fStop) is not supported: rendered as a pinhole")
        conform = "expandAperture"
        if settings is not None and settings.GetResolutionAttr().HasAuthoredValue():
            w, h = self.get(settings.GetResolutionAttr())
            resolution = (int(w), int(h))
        else:
            resolution = (DEFAULT_WIDTH, max(1, int(round(DEFAULT_WIDTH * v_ap / h_ap))))
        if settings is not None:
            policy = str(self.get(settings.GetAspectRatioConformPolicyAttr(), "expandAperture"))
            if policy in CONFORM_POLICIES:
                conform = policy
            else:
                self.warn(settings.GetPrim(), f"aspectRatioConformPolicy {policy} is not supported: expandAperture used")
            if float(self.get(settings.GetPixelAspectRatioAttr(), 1.0)) != 1.0:
                self.warn(settings.GetPrim(), "non-square pixels are not supported: pixelAspectRatio 1 used")
        if resolution[0] <= 0 or resolution[1] <= 0:
            raise SceneError(f"{self.where}: {settings.GetPath()}: resolution must be positive, got {resolution}")
        return Camera(
            to_world=self.world(prim),
            focal_length=focal,
            horizontal_aperture=h_ap,
            vertical_aperture=v_ap,
            horizontal_aperture_offset=float(self.get(cam.GetHorizontalApertureOffsetAttr(), 0.0)),
            vertical_aperture_offset=float(self.get(cam.GetVerticalApertureOffsetAttr(), 0.0)),
            resolution=resolution,
            near=float(near),
            far=float(far),
            conform=conform,
            name=str(prim.GetPath()),
        )

    # -- lights ----------------------------------------------------------

    def emitted(self, prim, light_api, size_factor):
        """intensity * 2^exposure * color * blackbody / sizeFactor (when normalize is on)."""
        intensity = float(self.get(light_api.GetIntensityAttr(), 1.0))
        exposure = float(self.get(light_api.GetExposureAttr(), 0.0))
        color = np.array(self.get(light_api.GetColorAttr(), (1.0, 1.0, 1.0)), dtype=np.float64)
        value = intensity * 2.0**exposure * color
        if self.get(light_api.GetEnableColorTemperatureAttr(), False):
            kelvin = float(self.get(light_api.GetColorTemperatureAttr(), 6500.0))
            value = value * np.array(self.UsdLux.BlackbodyTemperatureAsRgb(kelvin), dtype=np.float64)
        if self.get(light_api.GetNormalizeAttr(), False):
            if not size_factor > 0:
                raise self.error(prim, "light of zero area")
            value = value / size_factor
        for name in ("diffuse", "specular"):
            attr = prim.GetAttribute(f"inputs:{name}")
            if attr and attr.HasAuthoredValue() and float(attr.Get(self.time)) != 1.0:
                self.warn(prim, f"inputs:{name} is not supported: ignored")
        if np.any(value < 0) or not np.all(np.isfinite(value)):
            raise self.error(prim, f"light emission must be finite and non-negative, got {value.tolist()}")
        return value

    def spot(self, prim, axis):
        UsdLux = self.UsdLux
        if not prim.HasAPI(UsdLux.ShapingAPI):
            return None
        shaping = UsdLux.ShapingAPI(prim)
        angle = float(self.get(shaping.GetShapingConeAngleAttr(), 90.0))
        softness = float(self.get(shaping.GetShapingConeSoftnessAttr(), 0.0))
        if float(self.get(shaping.GetShapingFocusAttr(), 0.0)) > 0:
            self.warn(prim, "inputs:shaping:focus is not supported: ignored")
        ies = shaping.GetShapingIesFileAttr()
        if ies and ies.HasAuthoredValue() and self.get(ies):
            self.warn(prim, "IES profiles are not supported: ignored")
        if angle >= 180.0:
            return None
        return Spot(axis=axis, cone_angle_deg=max(angle, 0.0), softness=float(np.clip(softness, 0.0, 1.0)))

    def read_light(self, prim):
        UsdLux = self.UsdLux
        m = self.world(prim)
        x_axis, y_axis, z_axis, origin = m[0, :3], m[1, :3], m[2, :3], m[3, :3]
        forward = -z_axis / max(np.linalg.norm(z_axis), 1e-300)  # lights emit along their local -Z
        name = str(prim.GetPath())
        if prim.HasAPI(UsdLux.ShadowAPI):
            shadow = UsdLux.ShadowAPI(prim)
            if not self.get(shadow.GetShadowEnableAttr(), True):
                self.warn(prim, "shadow:enable = false is not supported: the light casts shadows")
        if prim.IsA(UsdLux.RectLight):
            light = UsdLux.RectLight(prim)
            w, h = float(self.get(light.GetWidthAttr(), 1.0)), float(self.get(light.GetHeightAttr(), 1.0))
            axis_u, axis_v = x_axis * w / 2.0, y_axis * h / 2.0
            cross = np.cross(axis_u, axis_v)
            area = 4.0 * np.linalg.norm(cross)
            if not area > 0:
                raise self.error(prim, "light of zero area")
            normal = cross / np.linalg.norm(cross)
            if np.dot(normal, forward) < 0:
                normal = -normal
            if light.GetTextureFileAttr().HasAuthoredValue() and self.get(light.GetTextureFileAttr()):
                self.warn(prim, "inputs:texture:file is not supported: the light is uniform")
            radiance = self.emitted(prim, light, area)
            self.lights.append(RectLight(origin, axis_u, axis_v, normal, radiance, name, self.spot(prim, normal)))
        elif prim.IsA(UsdLux.DiskLight):
            light = UsdLux.DiskLight(prim)
            sx, sy = np.linalg.norm(x_axis), np.linalg.norm(y_axis)
            if not math.isclose(sx, sy, rel_tol=1e-4):
                self.warn(prim, "non-uniform scale of a disk light: rendered as a circle of the mean radius")
            radius = float(self.get(light.GetRadiusAttr(), 0.5)) * 0.5 * (sx + sy)
            if not radius > 0:
                raise self.error(prim, "light of zero area")
            radiance = self.emitted(prim, light, math.pi * radius**2)
            self.lights.append(DiskLight(origin, forward, radius, radiance, name, self.spot(prim, forward)))
        elif prim.IsA(UsdLux.SphereLight):
            light = UsdLux.SphereLight(prim)
            scales = [np.linalg.norm(a) for a in (x_axis, y_axis, z_axis)]
            if max(scales) - min(scales) > 1e-4 * max(scales):
                self.warn(prim, "non-uniform scale of a sphere light: rendered as a sphere of the mean radius")
            radius = float(self.get(light.GetRadiusAttr(), 0.5)) * float(np.mean(scales))
            point = bool(self.get(light.GetTreatAsPointAttr(), False))
            if not radius > 0 and not point:
                raise self.error(prim, "light of zero area")
            radiance = self.emitted(prim, light, 4.0 * math.pi * radius**2)
            spot = self.spot(prim, forward)
            if point:
                # the same power: a sphere of radiance L emits pi^2 4 r^2 L, a point of intensity I emits 4 pi I
                self.lights.append(PointLight(origin, math.pi * radius**2 * radiance, name, spot))
            else:
                self.lights.append(SphereLight(origin, radius, radiance, name, spot))
        else:
            light = UsdLux.DistantLight(prim)
            angle = float(np.clip(self.get(light.GetAngleAttr(), 0.53), 0.0, 359.999))
            half = math.radians(angle) / 2.0
            if half == 0:
                size = 1.0
            elif half <= math.pi / 2:
                size = math.sin(half) ** 2 * math.pi
            else:
                size = (2.0 - math.sin(half) ** 2) * math.pi
            radiance = self.emitted(prim, light, size)
            if half > math.pi / 2:
                self.warn(prim, "a distant light wider than a hemisphere is clamped to 180 degrees")
                angle = 180.0
            self.lights.append(DistantLight(forward, radiance, angle, name))
            if prim.HasAPI(UsdLux.ShapingAPI):
                self.warn(prim, "ShapingAPI on a distant light is not supported: ignored")

    # -- geometry and materials ----------------------------------------------------------

    def bound_material(self, prim):
        material, _ = self.UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
        return material if material and material.GetPrim().IsValid() else None

    def surface(self, prim, material):
        """(albedo, emission) from a UsdPreviewSurface, 0.5 grey without a material."""
        grey = np.full(3, 0.5)
        if material is None:
            return grey, np.zeros(3)
        shader = material.ComputeSurfaceSource()[0]
        if not shader or not shader.GetPrim().IsValid():
            return grey, np.zeros(3)
        shader_id = shader.GetIdAttr().Get() if shader.GetIdAttr() else None
        if shader_id != "UsdPreviewSurface":
            self.warn(shader.GetPrim(), f"surface shader {shader_id} is not supported: 0.5 grey used")
            return grey, np.zeros(3)

        def value(name, default):
            inp = shader.GetInput(name)
            if not inp:
                return np.array(default, dtype=np.float64)
            if inp.HasConnectedSource():
                self.warn(shader.GetPrim(), f"inputs:{name} is connected (textures are not supported): its own value is used")
            v = inp.Get(self.time)
            return np.array(default if v is None else v, dtype=np.float64)

        albedo = np.clip(value("diffuseColor", (0.18, 0.18, 0.18)), 0.0, 1.0)
        emission = value("emissiveColor", (0.0, 0.0, 0.0))
        if np.any(emission < 0):
            raise self.error(shader.GetPrim(), "emissiveColor must be non-negative")
        for name, neutral in (("metallic", 0.0), ("opacity", 1.0), ("clearcoat", 0.0)):
            inp = shader.GetInput(name)
            if inp and inp.GetAttr().HasAuthoredValue() and float(inp.Get(self.time)) != neutral:
                self.warn(shader.GetPrim(), f"inputs:{name} is not supported (Lambert surfaces only): ignored")
        return albedo, emission

    def medium(self, material):
        """The index of the material's medium, or None if it has no volume output."""
        path = str(material.GetPath())
        if path in self.medium_index:
            return self.medium_index[path]
        outputs = [o for o in material.GetVolumeOutputs() if o.HasConnectedSource()]
        if not outputs:
            return None
        shaders = []
        for out in outputs:
            src = out.GetConnectedSources()[0][0].source if out.GetConnectedSources()[0] else None
            if src is not None:
                shaders.append(self.UsdShade.Shader(src.GetPrim()))
        ours = [s for s in shaders if s.GetIdAttr() and s.GetIdAttr().Get() == MEDIUM_SHADER_ID]
        if not ours:
            ids = ", ".join(str(s.GetIdAttr().Get()) for s in shaders) or "nothing"
            raise self.error(material.GetPrim(), f"volume shader {ids} is not supported; a medium needs {MEDIUM_SHADER_ID}")
        shader = ours[0]

        def color(name):
            inp = shader.GetInput(name)
            v = inp.Get(self.time) if inp else None
            if inp and inp.HasConnectedSource():
                self.warn(shader.GetPrim(), f"inputs:{name} is connected (fields are not supported): its own value is used")
            return np.broadcast_to(np.array(0.0 if v is None else v, dtype=np.float64), (3,)).copy()

        absorption, scattering = color("absorption"), color("scattering")
        g_input = shader.GetInput("anisotropy")
        g = float(g_input.Get(self.time)) if g_input and g_input.Get(self.time) is not None else 0.0
        if np.any(absorption < 0) or np.any(scattering < 0):
            raise self.error(shader.GetPrim(), f"negative medium coefficients (absorption {absorption.tolist()}, scattering {scattering.tolist()})")
        if not abs(g) < 1.0:
            raise self.error(shader.GetPrim(), f"anisotropy must satisfy |g| < 1, got {g}")
        # coefficients are per metre; positions are in scene units
        medium = Medium(absorption * self.meters_per_unit, scattering * self.meters_per_unit, g, name=path)
        self.media.append(medium)
        self.medium_index[path] = len(self.media) - 1
        return self.medium_index[path]

    def add_geometry(self, prim, vertices, triangles):
        """World-space triangles of a gprim, with the material bound to it."""
        if not len(triangles):
            self.warn(prim, "no triangles: skipped")
            return
        m = self.world(prim)
        world = vertices @ m[:3, :3] + m[3, :3]
        if np.linalg.det(m[:3, :3]) < 0:
            triangles = triangles[:, ::-1]  # a mirroring transform turns the winding over
        material = self.bound_material(prim)
        name = str(prim.GetPath())
        medium = self.medium(material) if material is not None else None
        light_api = self.UsdLux.MeshLightAPI(prim) if prim.HasAPI(self.UsdLux.MeshLightAPI) else None
        if medium is not None:
            if material.ComputeSurfaceSource()[0]:
                self.warn(material.GetPrim(), "a medium material's surface shader is not supported: the boundary is index-matched")
            if light_api is not None:
                self.warn(prim, "MeshLightAPI on a medium boundary is not supported: it does not emit")
            triangles = self.checked_boundary(prim, world, triangles)
            self.meshes.append(Mesh(world, triangles, interior_medium=medium, name=name))
            return
        albedo, emission = self.surface(prim, material)
        if light_api is not None:
            areas = Mesh(world, triangles).triangle_areas()
            lapi = self.UsdLux.LightAPI(prim)
            emission = self.emitted(prim, lapi, float(areas.sum()))
            if material is None:
                albedo = np.zeros(3)
        self.meshes.append(Mesh(world, triangles, albedo=albedo, emission=emission, name=name))

    def checked_boundary(self, prim, vertices, triangles):
        """A medium boundary must be closed with outward normals: warn otherwise, and turn inward ones out."""
        edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        if np.any(counts != 2):
            self.warn(prim, "medium boundary is not a closed mesh: media may leak")
        v = vertices[triangles]
        volume = np.sum(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2]))) / 6.0
        if volume < 0:
            self.warn(prim, "medium boundary normals point inward: turned outward")
            return triangles[:, ::-1]
        return triangles

    def read_mesh(self, prim):
        UsdGeom = self.UsdGeom
        mesh = UsdGeom.Mesh(prim)
        points = self.get(mesh.GetPointsAttr())
        counts = self.get(mesh.GetFaceVertexCountsAttr())
        indices = self.get(mesh.GetFaceVertexIndicesAttr())
        if points is None or counts is None or indices is None:
            self.warn(prim, "mesh without points or faces: skipped")
            return
        points = np.array(points, dtype=np.float64).reshape(-1, 3)
        counts = np.array(counts, dtype=np.int64)
        indices = np.array(indices, dtype=np.int64)
        if counts.sum() != len(indices):
            raise self.error(prim, f"faceVertexCounts sum to {counts.sum()} but there are {len(indices)} faceVertexIndices")
        if len(indices) and (indices.min() < 0 or indices.max() >= len(points)):
            raise self.error(prim, "faceVertexIndices out of range of points")
        scheme = self.get(mesh.GetSubdivisionSchemeAttr(), "catmullClark")
        if mesh.GetSubdivisionSchemeAttr().HasAuthoredValue() and scheme != "none":
            self.warn(prim, f"subdivisionScheme {scheme} is rendered as its control mesh (none)")
        holes = self.get(mesh.GetHoleIndicesAttr())
        if holes is not None and len(holes):
            self.warn(prim, "holeIndices are not supported: holes are filled")
        if np.any(counts < 3):
            self.warn(prim, f"{int(np.sum(counts < 3))} faces with fewer than 3 vertices: skipped")
        triangles = fan_triangulate(counts, indices)
        if self.get(mesh.GetOrientationAttr(), "rightHanded") == UsdGeom.Tokens.leftHanded:
            triangles = triangles[:, ::-1]
        self.add_geometry(prim, points, triangles)

    def read_gprim(self, prim):
        UsdGeom = self.UsdGeom
        if prim.IsA(UsdGeom.Cube):
            v, t = cube_mesh(float(self.get(UsdGeom.Cube(prim).GetSizeAttr(), 2.0)))
        elif prim.IsA(UsdGeom.Sphere):
            v, t = sphere_mesh(float(self.get(UsdGeom.Sphere(prim).GetRadiusAttr(), 1.0)))
        elif prim.IsA(UsdGeom.Plane):
            p = UsdGeom.Plane(prim)
            v, t = plane_mesh(float(self.get(p.GetWidthAttr(), 2.0)), float(self.get(p.GetLengthAttr(), 2.0)), str(self.get(p.GetAxisAttr(), "Z")))
        elif prim.IsA(UsdGeom.Cylinder):
            c = UsdGeom.Cylinder(prim)
            v, t = cylinder_mesh(float(self.get(c.GetRadiusAttr(), 1.0)), float(self.get(c.GetHeightAttr(), 2.0)), str(self.get(c.GetAxisAttr(), "Z")), apex=False)
        else:
            c = UsdGeom.Cone(prim)
            v, t = cylinder_mesh(float(self.get(c.GetRadiusAttr(), 1.0)), float(self.get(c.GetHeightAttr(), 2.0)), str(self.get(c.GetAxisAttr(), "Z")), apex=True)
        if self.UsdGeom.Gprim(prim).GetOrientationAttr().Get(self.time) == UsdGeom.Tokens.leftHanded:
            t = t[:, ::-1]
        self.add_geometry(prim, v, t)

    def read_volume(self, prim):
        vol = self.UsdVol.Volume(prim)
        material = self.bound_material(prim)
        if material is None:
            self.warn(prim, "a Volume without a bound medium material: skipped")
            return
        index = self.medium(material)
        if index is None:
            self.warn(prim, "the bound material has no volume output: skipped")
            return
        if vol.GetFieldPaths():
            from .volume import read_field_volume  # a grid medium (usd/volume.py)

            return read_field_volume(self, prim, self.media[index])
        if self.global_medium is not None and self.global_medium != index:
            self.warn(prim, "a second global medium: skipped (the first one fills the scene)")
            return
        self.global_medium = index

    def check_media(self):
        bounded = {m.interior_medium for m in self.meshes if m.interior_medium is not None}
        if self.global_medium is not None and self.global_medium in bounded:
            self.warn(self.media[self.global_medium].name, "the same medium is both global and bounded")


# ---------------------------------------------------------------------------
# tessellation
# ---------------------------------------------------------------------------


def fan_triangulate(counts, indices):
    """Triangles (T, 3) of polygons given by faceVertexCounts / faceVertexIndices, by fans."""
    tris = []
    start = 0
    for n in counts:
        n = int(n)
        if n >= 3:
            face = indices[start : start + n]
            tris.append(np.stack([np.full(n - 2, face[0]), face[1:-1], face[2:]], axis=1))
        start += n
    return np.concatenate(tris).astype(np.int64) if tris else np.zeros((0, 3), dtype=np.int64)


def cube_mesh(size):
    h = size / 2.0
    v = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    t = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, t


def _axis_frame(axis):
    """Rows mapping local (u, v, along) to the gprim's axis convention."""
    if axis == "X":
        return np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=np.float64)
    if axis == "Y":
        return np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], dtype=np.float64)
    return np.eye(3)


def sphere_mesh(radius, rings=32, segments=64):
    theta = np.linspace(0, np.pi, rings + 1)
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    st, ct = np.sin(theta)[1:-1], np.cos(theta)[1:-1]
    ring = np.stack([st[:, None] * np.cos(phi), st[:, None] * np.sin(phi), np.broadcast_to(ct[:, None], (rings - 1, segments))], axis=-1).reshape(-1, 3)
    v = np.concatenate([[[0, 0, 1]], ring, [[0, 0, -1]]]) * radius
    tris = []
    for j in range(segments):
        k = (j + 1) % segments
        tris.append([0, 1 + j, 1 + k])
        last = 1 + (rings - 2) * segments
        tris.append([len(v) - 1, last + k, last + j])
    for r in range(rings - 2):
        a, b = 1 + r * segments, 1 + (r + 1) * segments
        for j in range(segments):
            k = (j + 1) % segments
            tris += [[a + j, b + j, b + k], [a + j, b + k, a + k]]
    return v, np.array(tris)


def plane_mesh(width, length, axis):
    u, w = width / 2.0, length / 2.0
    v = np.array([[-u, -w, 0], [u, -w, 0], [u, w, 0], [-u, w, 0]]) @ _axis_frame(axis)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def cylinder_mesh(radius, height, axis, apex, segments=64):
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    h = height / 2.0
    circle = np.stack([radius * np.cos(phi), radius * np.sin(phi)], axis=1)
    bottom = np.concatenate([circle, np.full((segments, 1), -h)], axis=1)
    if apex:
        v = np.concatenate([bottom, [[0, 0, h]], [[0, 0, -h]]])
        top_i, bot_c = segments, segments + 1
        tris = [[j, (j + 1) % segments, top_i] for j in range(segments)]
    else:
        top = np.concatenate([circle, np.full((segments, 1), h)], axis=1)
        v = np.concatenate([bottom, top, [[0, 0, h]], [[0, 0, -h]]])
        top_c, bot_c = 2 * segments, 2 * segments + 1
        tris = []
        for j in range(segments):
            k = (j + 1) % segments
            tris += [[j, k, segments + k], [j, segments + k, segments + j], [segments + j, segments + k, top_c]]
    tris += [[(j + 1) % segments, j, bot_c] for j in range(segments)]
    return v @ _axis_frame(axis), np.array(tris)
