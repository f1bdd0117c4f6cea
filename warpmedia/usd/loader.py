"""Read a USD stage into a :class:`warpmedia.Scene`.

``load_usd(path_or_stage, camera=None, time=None)`` reads UsdGeom cameras and
geometry, UsdPreviewSurface materials, UsdLux lights and homogeneous media in
the MaterialX ``ND_anisotropic_vdf`` convention. Bad input raises
:class:`SceneError`, whose message names the file or the prim path. Whatever
the loader skips or approximates it reports as a :class:`SceneWarning`, once
per kind, with a count and one prim.

Geometry is read once per prototype (native instances, PointInstancer
prototypes, nested instancers) and placed by pxr's own transforms, all
instances at once (one matmul). A mesh becomes one Scene mesh per material
bound to it or to its GeomSubsets. Normals, uvs, per-corner colours, textures,
cut-out opacity and dome lights are read into the Scene in full for the kernels;
what they still cannot shade is rendered by a stand-in constant, with a warning.

A camera that sits in a medium with no authored clippingRange gets a near plane
of 0, not USD's fallback of 1 unit, so that the fog starts at the lens as in a
production renderer; the loader says so once, naming the camera.
"""

import math
import os
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..scene.model import Camera, DiskLight, DistantLight, DomeLight, Medium, Mesh, PointLight, RectLight, Scene, SphereLight, Spot
from ..scene.parameters import LightEmission, light_inputs, medium_inputs
from .geometry import transform_normals, transform_points, winding_number
from .meshes import MeshReading
from .shading import SurfaceShading, asset_file, authored, have_image_library, material_path

MEDIUM_SHADER_ID = "ND_anisotropic_vdf"
DEFAULT_WIDTH = 640
CONFORM_POLICIES = ("expandAperture", "cropAperture", "adjustApertureWidth", "adjustApertureHeight")
# load_usd(camera=AUTO_CAMERA) frames the stage's bounds as usdview's free camera does (a vertical field of view of
# 60 degrees, looking down -Z in Y-up stages, +Y in Z-up ones), with every corner inside the view shrunk by 1.1
AUTO_CAMERA = "auto"
AUTO_FOV_DEG = 60.0
AUTO_FRAME_FIT = 1.1
# USD's fallback apertures (tenths of a scene unit): the auto camera's shape
FALLBACK_APERTURES = (20.955, 15.2908)
# UsdGeom.Camera's focalLength and apertures are in tenths of a scene unit; focusDistance in scene units
APERTURE_UNIT = 0.1
# a moving camera's transform is read from USD at this many times (at least) evenly spaced over the shutter, and
# interpolated between them in the kernel; four per time sample USD interpolates between, at most MAX_CAMERA_KEYS
MIN_CAMERA_KEYS = 33
MAX_CAMERA_KEYS = 257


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
    """Open a USD layer, or raise SceneError naming the file and, for a syntax error, the line and column."""
    Usd, *_, Tf = _import_pxr()
    path = os.fspath(path)
    if not os.path.exists(path):
        raise SceneError(f"{path}: no such file")
    if not os.path.isfile(path):
        raise SceneError(f"{path}: not a file")
    not_usd = _not_usd_reason(path)
    if not_usd:
        raise SceneError(f"{path}: cannot read USD layer: {not_usd}")
    try:
        stage = Usd.Stage.Open(path)
    except Tf.ErrorException as e:
        raise SceneError(f"{path}: cannot read USD layer: {_usd_error_detail(str(e))}") from None
    if stage is None:
        raise SceneError(f"{path}: cannot read USD layer")
    return stage


# the first bytes of each USD format: text (usda), binary crate (usdc), zip package (usdz)
_USD_MAGIC = {b"#usda": "text", b"PXR-USDC": "crate", b"PK\x03\x04": "usdz"}


def _not_usd_reason(path):
    """Why the file is not USD at all, judged from its first bytes (None when it may be)."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".usd", ".usda", ".usdc", ".usdz"):
        return None  # another file format plugin may read it
    with open(path, "rb") as f:
        head = f.read(512)
    if not head:
        return "the file is empty"
    if any(head.startswith(magic) for magic in _USD_MAGIC):
        return None
    try:
        head.decode("utf-8")
    except UnicodeDecodeError:
        return "not a USD file: binary data that is not a USD crate (no 'PXR-USDC' signature)"
    return "not a USD file: text without the '#usda 1.0' header line"


def _usd_error_detail(message):
    """The useful part of a Tf error: 'line L, column C: what' for syntax errors, without pxr's C++ names and files."""
    import re

    quoted = re.findall(r"file \S+ : '(.*?)'(?=\s*(?:\n\s*Error in|$))", message, re.S)
    parts = [q.strip() for q in quoted if q.strip() and not q.startswith("Failed to open layer")] or [q.strip() for q in quoted]
    detail = parts[0] if parts else message.strip().splitlines()[-1].strip()
    detail = re.sub(r"pxrInternal_v[0-9_]+__pxrReserved__::(\w+::)*", "", detail)
    syntax = re.match(r"(.*?):(\d+):(\d+): (.*)", detail, re.S)
    if syntax:
        return f"syntax error at line {syntax.group(2)}, column {syntax.group(3)}: {_parse_error_text(' '.join(syntax.group(4).split()))}"
    return " ".join(detail.split()) or "unreadable layer"


def _parse_error_text(text):
    """pxr's parse error without its grammar's C++ template names ('parse error matching pegtl::until<...> at ...')."""
    import re

    if "pegtl" not in text and "pxrInternal" not in text:
        return text
    m = re.search(r" at '(.*?)' in <(.*?)>\s*$", text)
    at, prim = (m.group(1), m.group(2)) if m else (None, None)
    where = f" in {prim}" if prim else ""
    if at == "":
        return f"unexpected end of file{where} (is the file truncated?)"
    return f"unexpected text {at[:40]!r}{where}" if at else f"text USD cannot parse{where}"


def load_usd(path_or_stage, camera=None, time=None):
    """Build a Scene from a USD stage (a path or a Usd.Stage), seen from ``camera`` (a prim path), at ``time``.

    ``time`` is a USD time code. With None, the stage's startTimeCode is used if
    anything in it is animated, else the default time; ``scene.time`` records the
    time code used (None for the default). Warnings are gathered during the
    load and given once per kind at the end, with a count and one prim.
    """
    Usd = _import_pxr()[0]
    if isinstance(path_or_stage, Usd.Stage):
        stage = path_or_stage
        where = stage.GetRootLayer().identifier
    else:
        stage = open_stage(path_or_stage)
        where = os.fspath(path_or_stage)
    log = WarningLog(where)
    scene = _StageReader(stage, where, camera, time, log).read()
    log.flush()
    return scene


class WarningLog:
    """Loader warnings, one per kind: the first prim, and how many prims had the same one."""

    def __init__(self, where):
        self.where = where
        self.kinds = {}  # (message, noun) -> [count, first prim path]

    def add(self, path, message, noun="prims", count=1):
        entry = self.kinds.setdefault((message, noun), [0, None if path is None else str(path)])
        entry[0] += count

    def flush(self):
        for (message, noun), (count, example) in self.kinds.items():
            if example is None:
                text = f"{self.where}: {message}"
            elif count == 1:
                text = f"{self.where}: {example}: {message}"
            else:
                text = f"{self.where}: {count} {noun}: {message} (e.g. {example})"
            _warn(text)
        self.kinds.clear()


@dataclass
class _Draw:
    """Every instance of one geometry under one set of materials: drawn as one Scene.Mesh per material."""

    prim: object
    geometry: object  # a meshes._Geometry
    material: object
    subset_materials: tuple
    inherited_color: tuple
    frames: list = field(default_factory=list)  # (n, 4, 4) local-to-world arrays


class _StageReader(MeshReading, SurfaceShading):
    """One load: the traversal, instancing, cameras, lights and media; meshes and surfaces come from the mixins."""

    def __init__(self, stage, where, camera_path, time, log):
        self.Usd, self.UsdGeom, self.UsdLux, self.UsdShade, self.UsdRender, self.UsdVol, _ = _import_pxr()
        from pxr import UsdSkel

        self.UsdSkel = UsdSkel
        self.stage = stage
        self.where = where
        self.log = log
        self.camera_path = camera_path
        self.time, self.time_value = self.choose_time(time)
        self.xforms = self.UsdGeom.XformCache(self.time)
        self.meters_per_unit = float(self.UsdGeom.GetStageMetersPerUnit(stage))
        self.up_axis = str(self.UsdGeom.GetStageUpAxis(stage))
        self.meshes, self.lights, self.media, self.dome_lights = [], [], [], []
        self.medium_index = {}  # material path -> index into self.media
        self.global_medium = None
        self.cameras = []
        self.geometries = {}  # prim path (in its prototype, for instance proxies) -> _Geometry or None
        self.draws = {}  # (geometry, materials, inherited colour) -> _Draw
        self.sources = {}  # material path -> {input: source}
        self.texture_means = {}  # (image file, colour space) -> mean RGBA or None
        self.translucent = []  # meshes whose surfaces refract (shading.py), for check_translucent
        self.mtlx_documents = {}  # .mtlx file -> (MaterialX document or None, why not)
        self.detached_prototypes = set()  # prototypes outside their instancer, drawn only through it
        self.skinned = {}  # mesh path -> world-space points posed by UsdSkel
        self.refined = {}  # (geometry, level) -> refined geometry
        self.camera_prim = None
        # for gradients: USD property path -> the host value it became (scene/parameters.py), and each
        # light prim's emission as authored
        self.parameters = {}
        self.emissions = {}

    # -- helpers ----------------------------------------------------------

    def error(self, prim, message):
        path = prim.GetPath() if hasattr(prim, "GetPath") else prim
        return SceneError(f"{self.where}: {path}: {message}")

    def warn(self, prim, message, noun="prims", count=1):
        path = prim.GetPath() if hasattr(prim, "GetPath") else prim
        self.log.add(path, message, noun, count)

    def world(self, prim):
        return np.array(self.xforms.GetLocalToWorldTransform(prim), dtype=np.float64).reshape(4, 4)

    def get(self, attr, default=None):
        if not attr or not attr.IsValid():
            return default
        legacy = self.legacy_light_attr(attr)
        value = (legacy or attr).Get(self.time)
        return default if value is None else value

    def legacy_light_attr(self, attr):
        """A light's attribute as USD before 21.02 wrote it (``intensity``, not ``inputs:intensity``), where only that is authored."""
        name = attr.GetName()
        if not name.startswith("inputs:") or attr.HasAuthoredValue():
            return None
        prim = attr.GetPrim()
        if not prim.HasAPI(self.UsdLux.LightAPI):
            return None
        old = prim.GetAttribute(name[len("inputs:"):])
        if not old or not old.HasAuthoredValue():
            return None
        self.warn(prim, "light attributes without the inputs: prefix (as USD before 21.02 wrote them) are read as their inputs: ones", "attributes")
        return old

    def choose_time(self, time):
        """(Usd.TimeCode, float or None): ``time``; else startTimeCode if the stage is animated; else the default."""
        Usd = self.Usd
        if time is not None:
            return Usd.TimeCode(float(time)), float(time)
        first = None
        for layer in self.stage.GetUsedLayers():
            samples = layer.ListAllTimeSamples()
            if samples:
                first = min(samples) if first is None else min(first, min(samples))
        if first is None:
            return Usd.TimeCode.Default(), None
        start = float(self.stage.GetStartTimeCode()) if self.stage.HasAuthoredMetadata("startTimeCode") else float(first)
        return Usd.TimeCode(start), start

    # -- traversal ----------------------------------------------------------

    def read(self):
        self.find_detached_prototypes()
        self.walk(self.stage.GetPseudoRoot(), None)
        self.emit_draws()
        self.check_media()
        camera = self.choose_camera()
        self.check_lights()
        for index, light in enumerate(self.lights):
            if light.name in self.emissions:
                self.parameters.update(light_inputs(light.name, index, self.emissions[light.name]))
        self.check_translucent()
        scene = Scene(
            camera=camera,
            meshes=self.meshes,
            lights=self.lights,
            media=self.media,
            global_medium=self.global_medium,
            dome_lights=self.dome_lights,
            time=self.time_value,
            parameters=self.parameters,
        )
        scene.meters_per_unit = self.meters_per_unit
        scene.up_axis = self.up_axis
        try:
            return scene.validate()
        except ValueError as e:
            raise SceneError(f"{self.where}: {e}") from None

    def find_detached_prototypes(self):
        """Prototypes that are not beneath their PointInstancer (drawn only as its instances), and skinned meshes."""
        UsdGeom, UsdSkel = self.UsdGeom, self.UsdSkel
        for prim in self.stage.Traverse():
            if prim.IsA(UsdGeom.PointInstancer):
                for target in UsdGeom.PointInstancer(prim).GetPrototypesRel().GetForwardedTargets():
                    if not target.HasPrefix(prim.GetPath()):
                        self.detached_prototypes.add(target)
            elif prim.IsA(UsdSkel.Root):
                self.pose_skinned_meshes(UsdSkel.Root(prim))

    def pose_skinned_meshes(self, root):
        """World-space points of the meshes a SkelRoot skins, posed at the load's time by UsdSkel (linear blend skinning)."""
        UsdSkel, Usd = self.UsdSkel, self.Usd
        if not hasattr(self, "skel_cache"):
            self.skel_cache = UsdSkel.Cache()
        self.skel_cache.Populate(root, Usd.PrimDefaultPredicate)
        for binding in self.skel_cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
            skeleton = binding.GetSkeleton()
            query = self.skel_cache.GetSkelQuery(skeleton)
            transforms = query.ComputeSkinningTransforms(self.time) if query else None
            if transforms is None:
                self.warn(skeleton.GetPrim(), "a skeleton whose pose cannot be computed: its meshes are in their rest pose")
                continue
            skel_world = self.world(skeleton.GetPrim())
            for target in binding.GetSkinningTargets():
                mesh = target.GetPrim()
                if not mesh.IsA(self.UsdGeom.Mesh):
                    continue
                points = self.UsdGeom.Mesh(mesh).GetPointsAttr().Get(self.time)
                if points is None:
                    continue
                if target.HasBlendShapes():
                    self.warn(mesh, "UsdSkel blend shapes are not applied: the skinned pose has none", "meshes")
                if target.IsRigidlyDeformed():
                    rigid = np.array(target.ComputeSkinnedTransform(transforms, self.time), dtype=np.float64).reshape(4, 4)
                    world = np.array(points, dtype=np.float64) @ rigid[:3, :3] + rigid[3, :3]
                elif target.ComputeSkinnedPoints(transforms, points, self.time):
                    world = np.array(points, dtype=np.float64)  # in skeleton space
                else:
                    self.warn(mesh, "UsdSkel could not skin this mesh: rendered in its rest pose", "meshes")
                    continue
                self.skinned[mesh.GetPath()] = world @ skel_world[:3, :3] + skel_world[3, :3]

    def hidden(self, prim):
        """Invisible, or of guide or proxy purpose: pruned with everything beneath it (both are inherited)."""
        UsdGeom = self.UsdGeom
        if not prim.IsA(UsdGeom.Imageable):
            return False
        img = UsdGeom.Imageable(prim)
        if img.GetVisibilityAttr().Get(self.time) == UsdGeom.Tokens.invisible:
            return True
        return img.GetPurposeAttr().Get() in (UsdGeom.Tokens.guide, UsdGeom.Tokens.proxy)

    def walk(self, root, frames):
        """Read ``root``'s subtree. ``frames`` (N, 4, 4) place root's space in the world N times (None: the stage itself)."""
        Usd, UsdGeom = self.Usd, self.UsdGeom
        it = iter(Usd.PrimRange(root, Usd.TraverseInstanceProxies()))
        for prim in it:
            if prim.IsPseudoRoot():
                continue
            if self.hidden(prim) or (frames is None and prim.GetPath() in self.detached_prototypes):
                it.PruneChildren()
                continue
            if prim.IsA(UsdGeom.PointInstancer):
                it.PruneChildren()
                self.read_instancer(prim, root, frames)
            elif prim.IsA(UsdGeom.Mesh) or any(prim.IsA(t) for t in (UsdGeom.Cube, UsdGeom.Sphere, UsdGeom.Plane, UsdGeom.Cylinder, UsdGeom.Cone)):
                self.read_surface(prim, root, frames)
            elif frames is None:
                self.read_prim(prim)
            elif prim.IsA(UsdGeom.Camera) or prim.HasAPI(self.UsdLux.LightAPI) or prim.IsA(self.UsdVol.Volume):
                self.warn(prim, f"a {prim.GetTypeName()} inside a PointInstancer prototype is not instanced: skipped", "instances", len(frames))
            elif prim.IsA(UsdGeom.Gprim):
                self.warn(prim, f"{prim.GetTypeName()} geometry is not supported: skipped")

    def frames_of(self, prim, root, frames):
        """(N, 4, 4) local-to-world matrices of ``prim``, one per placement of ``root``."""
        if frames is None:
            return self.world(prim)[None]
        relative = np.array(self.xforms.ComputeRelativeTransform(prim, root)[0], dtype=np.float64).reshape(4, 4)
        return np.matmul(relative, frames)

    def read_instancer(self, prim, root, frames):
        """A PointInstancer: each prototype's subtree, placed by pxr's instance transforms (masked by invisible/inactiveIds)."""
        UsdGeom = self.UsdGeom
        instancer = UsdGeom.PointInstancer(prim)
        prototypes = instancer.GetPrototypesRel().GetForwardedTargets()
        proto_indices = self.get(instancer.GetProtoIndicesAttr())
        if not prototypes or proto_indices is None or not len(proto_indices):
            if not prototypes:
                self.warn(prim, "a PointInstancer without prototypes: skipped")
            return
        transforms = instancer.ComputeInstanceTransformsAtTime(self.time, self.time)
        proto_indices = np.array(proto_indices, dtype=np.int64)
        mask = instancer.ComputeMaskAtTime(self.time)
        if mask is not None and len(mask):
            proto_indices = proto_indices[np.array(mask, dtype=bool)]
        if len(transforms) != len(proto_indices) or (len(proto_indices) and (proto_indices.min() < 0 or proto_indices.max() >= len(prototypes))):
            self.warn(prim, "a PointInstancer whose protoIndices, positions or prototypes do not agree: skipped")
            return
        if not len(transforms):
            return
        transforms = np.array(transforms, dtype=np.float64).reshape(-1, 4, 4)
        # per-instance primvars (one value per instance: vertex, varying or uniform on the instancer) would
        # override the prototypes' own; they are not applied
        per_instance = [str(pv.GetPrimvarName()) for pv in UsdGeom.PrimvarsAPI(prim).GetPrimvarsWithAuthoredValues()
                        if pv.GetInterpolation() in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying, UsdGeom.Tokens.uniform)]
        if per_instance:
            self.warn(prim, f"per-instance primvars ({', '.join(sorted(per_instance))}) are not applied: the prototypes' own values are used", "instancers")
        placements = self.frames_of(prim, root, frames)
        for k, path in enumerate(prototypes):
            chosen = transforms[proto_indices == k]
            proto = self.stage.GetPrimAtPath(path)
            if not len(chosen):
                continue
            if not proto or not proto.IsActive():
                self.warn(prim, f"prototype {path} does not exist: its instances are skipped")
                continue
            # every instance of the prototype, in every placement of the instancer
            self.walk(proto, np.matmul(chosen[:, None], placements[None]).reshape(-1, 4, 4))

    def read_prim(self, prim):
        UsdGeom, UsdLux, UsdVol = self.UsdGeom, self.UsdLux, self.UsdVol
        type_name = str(prim.GetTypeName())
        if prim.IsA(UsdGeom.Camera):
            self.cameras.append(prim)
        elif prim.IsA(UsdLux.RectLight) or prim.IsA(UsdLux.DiskLight) or prim.IsA(UsdLux.SphereLight) or prim.IsA(UsdLux.DistantLight):
            self.read_light(prim)
        elif prim.IsA(UsdLux.DomeLight) or type_name == "DomeLight_1":
            self.read_dome(prim)
        elif prim.HasAPI(UsdLux.LightAPI) and prim.IsA(UsdGeom.Imageable):
            self.warn(prim, f"{type_name} lights are not supported: skipped")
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
        if self.camera_path == AUTO_CAMERA:
            return self.auto_camera(settings)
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
            self.warn(None, f"the stage has no camera: it is framed as usdview frames it (--camera {AUTO_CAMERA}, docs/usd-conventions.md)")
            return self.auto_camera(settings)
        return self.read_camera(prim, settings)

    def auto_camera(self, settings):
        """A camera framing the stage's bounds from usdview's default direction: +Z (Y-up stages) or -Y (Z-up).

        usdview's free camera: a vertical field of view of 60 degrees, looking at the bounds' centre. It stands
        where every corner of the bounds lies inside the field of view shrunk by usdview's frame fit of 1.1
        (usdview's own distance, 1.1 x the largest side / 2 / atan(30 deg), can cut off a box's near face).
        The apertures take the image's aspect ratio, so that the vertical field of view stays 60 degrees.
        """
        UsdGeom = self.UsdGeom
        cache = UsdGeom.BBoxCache(self.time, [UsdGeom.Tokens.default_, UsdGeom.Tokens.render], useExtentsHint=True)
        box = cache.ComputeWorldBound(self.stage.GetPseudoRoot())
        if not box.GetRange().IsEmpty():
            corners = np.array([box.GetMatrix().Transform(box.GetRange().GetCorner(i)) for i in range(8)], dtype=np.float64)
        else:
            # nothing boundable (a medium under a dome, say): what the loader read, else a unit box at the origin
            points = [m.vertices for m in self.meshes if len(m.vertices)]
            points += [np.reshape(getattr(light, name), (1, 3)) for light in self.lights for name in ("center", "position") if hasattr(light, name)]
            corners = np.concatenate(points) if points else np.array([[-0.5, -0.5, -0.5], [0.5, 0.5, 0.5]])
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        center = (lo + hi) / 2.0
        m = np.eye(4)
        if self.up_axis == "Z":
            m[0, :3], m[1, :3], m[2, :3] = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0)
        v_ap = FALLBACK_APERTURES[1]
        resolution, conform = self.film(settings, *FALLBACK_APERTURES)
        h_ap = v_ap * resolution[0] / resolution[1]
        tan_v = math.tan(math.radians(AUTO_FOV_DEG / 2.0))
        tan_h = tan_v * h_ap / v_ap
        # each corner, at offsets (a, b) across the view and c toward the camera from the centre, is inside the
        # shrunk field of view from distance D >= c + fit |a| / tan_h and D >= c + fit |b| / tan_v
        offsets = corners - center
        a, b, c = offsets @ m[0, :3], offsets @ m[1, :3], offsets @ m[2, :3]
        distance = float(np.max(c + AUTO_FRAME_FIT * np.maximum(np.abs(a) / tan_h, np.abs(b) / tan_v)))
        if not distance > 0:
            distance = 1.0  # a single point
        m[3, :3] = center + m[2, :3] * distance
        focal = v_ap / 2.0 / tan_v
        return Camera(to_world=m, focal_length=focal, horizontal_aperture=h_ap, vertical_aperture=v_ap, resolution=resolution, near=0.0, far=np.inf, conform=conform, name=AUTO_CAMERA)

    def film(self, settings, h_ap, v_ap):
        """(resolution, aspectRatioConformPolicy) from the render settings, or the default width at the apertures' shape."""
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
        return resolution, conform

    def read_camera(self, prim, settings):
        UsdGeom = self.UsdGeom
        cam = UsdGeom.Camera(prim)
        projection = self.get(cam.GetProjectionAttr(), "perspective")
        if projection != UsdGeom.Tokens.perspective:
            raise SceneError(f"{self.where}: {prim.GetPath()}: {projection} projection is not supported (only perspective)")
        focal = float(self.get(cam.GetFocalLengthAttr(), 50.0))
        h_ap = float(self.get(cam.GetHorizontalApertureAttr(), 20.955))
        v_ap = float(self.get(cam.GetVerticalApertureAttr(), 15.2908))
        if not (0 < focal < math.inf and 0 < h_ap < math.inf and 0 < v_ap < math.inf):
            raise SceneError(f"{self.where}: {prim.GetPath()}: focal length and apertures must be positive finite numbers")
        if not np.all(np.isfinite(self.world(prim))):
            raise SceneError(f"{self.where}: {prim.GetPath()}: the camera's transform is not finite (a NaN or infinite value in it or a parent's xformOps)")
        near, far = self.get(cam.GetClippingRangeAttr(), (1.0, 1.0e6))
        if not cam.GetClippingRangeAttr().HasAuthoredValue() and self.point_in_medium(self.world(prim)[3, :3]):
            # USD's fallback near plane (1 unit) would cut the first unit of the medium off every camera ray
            self.warn(prim, f"the camera sits in a medium and has no authored clippingRange: near plane 0 used, not USD's fallback {authored(near)}, so the medium starts at the lens")
            near = 0.0
        lens_radius, focus_distance = self.read_lens(prim, cam, settings, focal)
        resolution, conform = self.film(settings, h_ap, v_ap)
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
            lens_radius=lens_radius,
            focus_distance=focus_distance,
            motion=self.camera_motion(prim, cam, settings),
        )

    def read_lens(self, prim, cam, settings, focal):
        """(lens radius, focus distance) in scene units: a thin lens of focal length focalLength / 10 at fStop; (0, 1) a pinhole."""
        f_stop = float(self.get(cam.GetFStopAttr(), 0.0))
        if not f_stop > 0 or (settings is not None and self.get(settings.GetDisableDepthOfFieldAttr(), False)):
            return 0.0, 1.0  # fStop 0 is USD's "no depth of field"
        focus = float(self.get(cam.GetFocusDistanceAttr(), 0.0))
        if not (math.isfinite(f_stop) and math.isfinite(focus) and focus > 0):
            self.warn(prim, f"fStop {authored(f_stop)} with focusDistance {authored(focus)} (it must be positive and finite): rendered as a pinhole")
            return 0.0, 1.0
        return APERTURE_UNIT * focal / (2.0 * f_stop), focus

    def camera_motion(self, prim, cam, settings):
        """(K, 4, 4) camera transforms evenly spaced over the shutter interval, or None when the camera does not move in it.

        The shutter (shutter:open, shutter:close) is relative to the frame's time code; a still stage, a closed
        shutter, or render settings' disableMotionBlur or instantaneousShutter mean no motion blur at all.
        """
        if self.time_value is None:
            return None
        if settings is not None and (self.get(settings.GetDisableMotionBlurAttr(), False) or self.get(settings.GetInstantaneousShutterAttr(), False)):
            return None
        shutter_open, shutter_close = float(self.get(cam.GetShutterOpenAttr(), 0.0)), float(self.get(cam.GetShutterCloseAttr(), 0.0))
        if not shutter_close > shutter_open:
            return None
        t0, t1 = self.time_value + shutter_open, self.time_value + shutter_close
        self.warn_unblurred_motion(prim, t0, t1)
        from pxr import Gf

        interval = Gf.Interval(t0, t1)
        samples = set()
        ancestor = prim
        while ancestor and not ancestor.IsPseudoRoot():
            if ancestor.IsA(self.UsdGeom.Xformable):
                samples.update(self.UsdGeom.Xformable(ancestor).GetTimeSamplesInInterval(interval))
            ancestor = ancestor.GetParent()
        count = int(min(MAX_CAMERA_KEYS, max(MIN_CAMERA_KEYS, 4 * (len(samples) + 1) + 1)))
        times = np.linspace(t0, t1, count)
        keys = np.stack([np.array(self.UsdGeom.XformCache(self.Usd.TimeCode(float(t))).GetLocalToWorldTransform(prim), dtype=np.float64).reshape(4, 4) for t in times])
        if np.all(keys == keys[0]):
            return None
        return keys

    def warn_unblurred_motion(self, camera, t0, t1):
        """Warn, with a count, about the prims that move or deform during the shutter: only the camera's motion is blurred."""
        UsdGeom, UsdLux, UsdSkel = self.UsdGeom, self.UsdLux, self.UsdSkel
        at_open, at_close = UsdGeom.XformCache(self.Usd.TimeCode(t0)), UsdGeom.XformCache(self.Usd.TimeCode(t1))
        moving, deforming = [], []
        for prim in self.stage.Traverse():
            if prim.IsA(UsdSkel.Animation):
                if any(attr.GetNumTimeSamples() > 1 and attr.Get(t0) != attr.Get(t1) for attr in prim.GetAttributes()):
                    deforming.append(prim)
                continue
            if prim == camera or not (prim.IsA(UsdGeom.Gprim) or prim.IsA(UsdGeom.PointInstancer) or prim.HasAPI(UsdLux.LightAPI)):
                continue
            if at_open.GetLocalToWorldTransform(prim) != at_close.GetLocalToWorldTransform(prim):
                moving.append(prim)
            elif prim.IsA(UsdGeom.PointBased) or prim.IsA(UsdGeom.PointInstancer):
                names = ("points",) if prim.IsA(UsdGeom.PointBased) else ("positions", "orientations", "scales", "protoIndices")
                attrs = [prim.GetAttribute(n) for n in names]
                if any(a and a.ValueMightBeTimeVarying() and a.Get(t0) != a.Get(t1) for a in attrs):
                    deforming.append(prim)
        for prims, kind in ((moving, "moving"), (deforming, "deforming")):
            if prims:
                message = f"{kind} during the shutter interval, not blurred (only the camera's motion is): rendered as at time code {self.time_value:g}"
                self.warn(prims[0], message, "prims", len(prims))

    # -- lights ----------------------------------------------------------

    def emitted(self, prim, light_api, size_factor):
        """intensity * 2^exposure * color * blackbody / sizeFactor (when normalize is on)."""
        intensity = float(self.get(light_api.GetIntensityAttr(), 1.0))
        exposure = float(self.get(light_api.GetExposureAttr(), 0.0))
        color = np.array(self.get(light_api.GetColorAttr(), (1.0, 1.0, 1.0)), dtype=np.float64)
        value = intensity * 2.0**exposure * color
        factor = np.ones(3)  # what multiplies intensity x 2^exposure x color (for gradients)
        if self.get(light_api.GetEnableColorTemperatureAttr(), False):
            kelvin = float(self.get(light_api.GetColorTemperatureAttr(), 6500.0))
            blackbody = np.array(self.UsdLux.BlackbodyTemperatureAsRgb(kelvin), dtype=np.float64)
            value = value * blackbody
            factor = factor * blackbody
        if self.get(light_api.GetNormalizeAttr(), False):
            if not size_factor > 0:
                raise self.error(prim, "light of zero area")
            value = value / size_factor
            factor = factor / size_factor
        self.emissions[str(prim.GetPath())] = LightEmission(intensity, exposure, color, factor)
        for name in ("diffuse", "specular"):
            attr = prim.GetAttribute(f"inputs:{name}")
            if attr and attr.HasAuthoredValue() and float(attr.Get(self.time)) != 1.0:
                self.warn(prim, f"inputs:{name} is not supported: ignored")
        if np.any(value < 0) or not np.all(np.isfinite(value)):
            raise self.error(prim, f"light emission must be finite and non-negative, got {value.tolist()}")
        return value

    def shapes_light(self, prim):
        """Whether a ShapingAPI changes anything: a cone under 180 degrees, a focus, or an IES profile."""
        if not prim.HasAPI(self.UsdLux.ShapingAPI):
            return False
        shaping = self.UsdLux.ShapingAPI(prim)
        ies = shaping.GetShapingIesFileAttr()
        return (
            float(self.get(shaping.GetShapingConeAngleAttr(), 90.0)) < 180.0
            or float(self.get(shaping.GetShapingFocusAttr(), 0.0)) > 0
            or bool(ies and ies.HasAuthoredValue() and self.get(ies))
        )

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
                self.emissions[name].factor *= math.pi * radius**2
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
            if self.shapes_light(prim):
                self.warn(prim, "a ShapingAPI cone, focus or IES profile on a distant light is not supported: ignored")

    def read_dome(self, prim):
        """A DomeLight: uniform, or a lat-long map (other formats and unreadable maps warn and light uniformly)."""
        light = self.UsdLux.DomeLight(prim)
        texture = self.get(light.GetTextureFileAttr())
        path = asset_file(texture) or None
        radiance = self.emitted(prim, self.UsdLux.LightAPI(prim), 1.0)
        fmt = str(self.get(light.GetTextureFormatAttr(), "automatic"))
        if path and fmt not in ("automatic", "latlong"):
            self.warn(prim, f"dome texture format {fmt} is not supported (latlong only): the dome is uniform", "dome lights")
            path = None
        elif path and not os.path.isfile(path):
            self.warn(prim, f"dome texture {path} not found: the dome is uniform", "dome lights")
            path = None
        elif path and not have_image_library():
            self.warn(prim, "dome textures cannot be read without OpenImageIO (pip install warpmedia[textures]): the dome is uniform", "dome lights")
            path = None
        if self.dome_lights:
            self.warn(prim, "only the first DomeLight is rendered: this one is skipped", "dome lights")
            return
        self.dome_lights.append(DomeLight(radiance, path, fmt, self.world(prim), str(prim.GetPath())))

    def point_in_medium(self, point):
        """Whether ``point`` lies in the global medium or inside a medium boundary (by its winding number)."""
        if self.global_medium is not None:
            return True
        return any(m.interior_medium is not None and winding_number(m.vertices[m.triangles], point) > 0.5 for m in self.meshes)

    def check_lights(self):
        """A stage that nothing lights renders black: say so; and a global fog hides the lights at infinity."""
        infinite = [light for light in self.lights if isinstance(light, DistantLight)] + self.dome_lights
        if infinite and self.global_medium is not None and np.all(self.media[self.global_medium].sigma_t > 0):
            self.warn(
                self.media[self.global_medium].name,
                f"a medium that fills the whole scene attenuates light from infinitely far away to zero: {len(infinite)} distant and dome light(s) light nothing (bound the fog to a mesh to let them in)",
            )
        if self.lights or self.dome_lights or any(m.is_emissive for m in self.meshes):
            return
        self.warn(None, "the stage has no lights (no UsdLux light, no emissive surface): the image will be black")

    # -- geometry ----------------------------------------------------------

    def read_surface(self, prim, root, frames):
        """Queue one placement (or N) of a mesh or gprim; its geometry is read once per prototype prim."""
        key = str(prim.GetPrimInPrototype().GetPath()) if prim.IsInstanceProxy() and prim.GetPath() not in self.skinned else str(prim.GetPath())
        if key not in self.geometries:
            self.geometries[key] = self.read_geometry(prim)
        geometry = self.geometries[key]
        if geometry is None:
            return
        material = self.bound_material(prim)
        subset_materials = tuple(self.bound_material(prim.GetChild(name)) for name, _ in geometry.subsets)
        inherited = None
        if "displayColor" not in geometry.primvars:
            primvar = self.UsdGeom.PrimvarsAPI(prim).FindPrimvarWithInheritance("displayColor")
            value = primvar.Get(self.time) if primvar and primvar.HasValue() else None
            if value is not None and len(value):
                inherited = tuple(float(c) for c in value[0])
        draw_key = (key, material_path(material), tuple(material_path(m) for m in subset_materials), inherited, prim.HasAPI(self.UsdLux.MeshLightAPI))
        draw = self.draws.get(draw_key)
        if draw is None:
            draw = self.draws[draw_key] = _Draw(prim, geometry, material, subset_materials, inherited)
        draw.frames.append(np.eye(4)[None] if prim.GetPath() in self.skinned else self.frames_of(prim, root, frames))

    # -- from draws to Scene meshes ----------------------------------------------------------

    def emit_draws(self):
        level = self.subdivision_level()
        for draw in self.draws.values():
            frames = np.concatenate(draw.frames)
            draw.geometry = self.refine(draw, level)
            mirrored = np.linalg.det(frames[:, :3, :3]) < 0
            for flip in (False, True):
                chosen = frames[mirrored == flip]
                if len(chosen):
                    self.emit(draw, chosen, flip)

    def emit(self, draw, frames, flip):
        """Scene meshes for every instance of a draw: one per bound material, each transformed with one matmul."""
        geometry, prim, n = draw.geometry, draw.prim, len(frames)
        if geometry.subdivision != "none" and geometry.level:
            self.warn(prim, f"subdivision surfaces are refined {geometry.level} levels by Catmull-Clark, not to their limit surface", "meshes", n)
            if self.has_creases(prim):
                self.warn(prim, "subdivision creases and corners are not sharpened", "meshes", n)
        elif geometry.subdivision != "none":
            self.warn(prim, "subdivision surfaces too large to refine are rendered as their control meshes (faceted); smooth vertex normals are kept for shading", "meshes", n)
        if geometry.subdivision == "loop":
            self.warn(prim, "the loop subdivision scheme is refined by Catmull-Clark's rules", "meshes", n)
        if geometry.skinned:
            self.warn(prim, "a mesh with joint influences outside any SkelRoot is not skinned: rendered in its rest pose", "meshes", n)
        if not geometry.subsets:
            self.emit_part(draw, frames, flip, draw.material, np.arange(len(geometry.triangles)), False)
            return
        # each face takes the material of its subset; a face in no subset, or in one bound to nothing, the mesh's
        choices = [m if m is not None else draw.material for m in draw.subset_materials] + [draw.material]
        face_choice = np.full(geometry.n_faces, len(choices) - 1)
        for k, (_, faces) in enumerate(geometry.subsets):
            face_choice[faces] = k
        paths = np.array([material_path(m) or "" for m in choices], dtype=object)[face_choice[geometry.face]]
        parts = {path: np.nonzero(paths == path)[0] for path in dict.fromkeys(paths.tolist())}
        material_of = {material_path(m) or "": m for m in choices}
        for path, triangles in parts.items():
            self.emit_part(draw, frames, flip, material_of[path], triangles, len(parts) > 1)

    def emit_part(self, draw, frames, flip, material, triangles, split):
        geometry, prim = draw.geometry, draw.prim
        used, local_tris = np.unique(geometry.triangles[triangles], return_inverse=True)
        local_tris = local_tris.reshape(-1, 3)
        n = len(frames)
        vertices = transform_points(geometry.points[used], frames).reshape(-1, 3)
        tris = (local_tris[None] + (np.arange(n) * len(used))[:, None, None]).reshape(-1, 3)
        order = slice(None, None, -1) if flip else slice(None)
        name = str(prim.GetPath()) + (f":{material.GetPrim().GetName()}" if split and material is not None else "")
        if n > 1:
            name += f" (x{n} instances)"
        medium = self.medium(material) if material is not None else None
        light_api = self.UsdLux.MeshLightAPI(prim) if prim.HasAPI(self.UsdLux.MeshLightAPI) else None
        if medium is not None:
            if material.ComputeSurfaceSource()[0]:
                self.warn(material.GetPrim(), "a medium material's surface shader is not supported: the boundary is index-matched")
            if light_api is not None:
                self.warn(prim, "MeshLightAPI on a medium boundary is not supported: it does not emit")
            tris = self.checked_boundary(prim, vertices, tris[:, order])
            self.meshes.append(Mesh(vertices, tris, interior_medium=medium, name=name, instances=n))
            return
        mesh = Mesh(vertices, tris[:, order], name=name, subdivision=geometry.subdivision, instances=n)
        if geometry.normals is not None:
            values, indices = geometry.normals
            mesh.normals = transform_normals(values, frames).reshape(-1, 3)
            mesh.normal_indices = (indices[triangles][None] + (np.arange(n) * len(values))[:, None, None]).reshape(-1, 3)[:, order]
        self.shade(mesh, draw, material, triangles)
        uv_sets = list(dict.fromkeys(t.st_primvar for t in mesh.textures.values())) or ["st"]
        if len(uv_sets) > 1:
            self.warn(prim, f"textures read different uv sets ({', '.join(uv_sets)}): the mesh keeps {uv_sets[0]} only", "meshes", n)
        uvs = geometry.primvars.get(uv_sets[0])
        if uvs is not None and uvs[0].shape[1] == 2:
            mesh.uvs = uvs[0]
            mesh.uv_indices = np.tile(uvs[1][triangles], (n, 1))[:, order]
        if mesh.opacities is not None:
            mesh.opacity_indices = np.tile(mesh.opacity_indices, (n, 1))[:, order]
        if mesh.colors is not None:
            mesh.color_indices = np.tile(mesh.color_indices, (n, 1))[:, order]
        if light_api is not None:
            one = Mesh(vertices[: len(used)], local_tris)
            mesh.emission = self.emitted(prim, self.UsdLux.LightAPI(prim), float(one.triangle_areas().sum()))
            if material is None:
                mesh.albedo = np.zeros(3)
        mesh.__post_init__()  # checks the shading records' shapes
        self.meshes.append(mesh)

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

    def medium(self, material):
        """The index of the material's medium, or None if it has no volume output (one medium per material, instances shared)."""
        path = material_path(material)
        if path in self.medium_index:
            return self.medium_index[path]
        shader = self.medium_shader(material)
        if shader is None:
            self.medium_index[path] = None
            return None

        shapes = {}  # input name -> its value's shape: (3,) for a color3f, () for a float

        def color(name):
            inp = shader.GetInput(name)
            v = inp.Get(self.time) if inp else None
            if inp and inp.HasConnectedSource():
                self.warn(shader.GetPrim(), f"inputs:{name} is connected (fields are not supported): its own value is used")
            shapes[name] = (3,) if v is None else np.shape(np.array(v, dtype=np.float64))
            return np.broadcast_to(np.array(0.0 if v is None else v, dtype=np.float64), (3,)).copy()

        absorption, scattering = color("absorption"), color("scattering")
        g_input = shader.GetInput("anisotropy")
        g = float(g_input.Get(self.time)) if g_input and g_input.Get(self.time) is not None else 0.0
        if not (np.all(np.isfinite(absorption)) and np.all(np.isfinite(scattering))):
            raise self.error(shader.GetPrim(), f"medium coefficients must be finite numbers (absorption {authored(absorption)}, scattering {authored(scattering)})")
        if np.any(absorption < 0) or np.any(scattering < 0):
            raise self.error(shader.GetPrim(), f"negative medium coefficients (absorption {authored(absorption)}, scattering {authored(scattering)})")
        if not abs(g) < 1.0:
            raise self.error(shader.GetPrim(), f"anisotropy must satisfy |g| < 1, got {authored(g)}")
        if not (math.isfinite(self.meters_per_unit) and self.meters_per_unit > 0):
            # coefficients per metre cannot become coefficients per unit (0 would remove the medium, silently)
            raise self.error(shader.GetPrim(), f"the stage's metersPerUnit is {self.meters_per_unit:g} (layer {self.stage.GetRootLayer().identifier}): it must be a positive finite number to convert the medium's coefficients per metre")
        # coefficients are per metre; positions are in scene units
        medium = Medium(absorption * self.meters_per_unit, scattering * self.meters_per_unit, g, name=path)
        self.media.append(medium)
        self.medium_index[path] = len(self.media) - 1
        self.parameters.update(medium_inputs(str(shader.GetPath()), len(self.media) - 1, self.meters_per_unit, shapes))
        return self.medium_index[path]

    def medium_shader(self, material):
        """The material's ND_anisotropic_vdf volume shader, or None.

        Any other volume output is not a medium: Omniverse's MDL materials connect
        ``outputs:mdl:volume`` to the same shader as their surface (the MDL material's
        own volume part, read with its surface); another volume shader is warned about.
        """
        shaders = []
        for out in material.GetVolumeOutputs():
            sources = out.GetConnectedSources()[0] if out.HasConnectedSource() else []
            shaders += [self.UsdShade.Shader(source.source.GetPrim()) for source in sources]
        ours = [s for s in shaders if s.GetIdAttr() and s.GetIdAttr().Get() == MEDIUM_SHADER_ID]
        if ours:
            return ours[0]
        surfaces = {str(material.ComputeSurfaceSource(context)[0].GetPath()) for context in ("", "mdl", "mtlx")}
        others = [s for s in shaders if str(s.GetPath()) not in surfaces and not s.GetSourceAsset("mdl")]
        if others:
            ids = ", ".join(sorted({str(s.GetIdAttr().Get() or s.GetPath()) for s in others}))
            self.warn(material.GetPrim(), f"volume shader {ids} is not supported (a medium needs {MEDIUM_SHADER_ID}): the material is a surface only", "materials")
        return None

    def read_volume(self, prim):
        vol = self.UsdVol.Volume(prim)
        if vol.GetFieldPaths():
            from .volume import read_field_volume  # a grid medium, with or without a material we read (usd/volume.py)

            return read_field_volume(self, prim)
        material = self.bound_material(prim)
        if material is None:
            self.warn(prim, "a Volume without fields and without a bound medium material: nothing to render, skipped")
            return
        index = self.medium(material)
        if index is None:
            self.warn(prim, "the bound material has no volume output: skipped")
            return
        if self.global_medium is not None and self.global_medium != index:
            self.warn(prim, "a second global medium: skipped (the first one fills the scene)")
            return
        self.global_medium = index

    def check_media(self):
        bounded = {m.interior_medium for m in self.meshes if m.interior_medium is not None}
        if self.global_medium is not None and self.global_medium in bounded:
            self.warn(self.media[self.global_medium].name, "the same medium is both global and bounded")
