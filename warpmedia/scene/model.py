"""The host-side scene: plain NumPy data that the renderer uploads once.

A :class:`Scene` holds a camera, triangle meshes with Lambert or layered materials (some of
them emissive, some of them the boundaries of media), analytic lights and
homogeneous media. Everything is in world space and in scene units. Meshes also
carry shading normals, uvs, colours, textures and cut-out opacity, and a scene
its dome lights, which the renderer uploads as per-corner arrays, a texel atlas
and a dome light.

Conventions, as USD renderers have them:

- Area lights (rect, disk, sphere) emit from one side: rect and disk lights
  toward their ``normal``, sphere lights outward. Camera rays see the emitting
  side, which hides what lies behind it; from behind a light is invisible.
  Lights cast no shadows: shadow rays pass through light geometry.
- Emissive triangles (mesh lights) are ordinary opaque surfaces that also emit
  from their front face (counter-clockwise winding seen from the front).
- A medium boundary is a closed mesh whose front faces point outward. Rays
  cross it without refraction or scattering. Bounded media must not overlap;
  outside every bounded medium is the global medium, if the scene has one.
"""

from dataclasses import dataclass, field

import numpy as np


def _vec3(v, name):
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3-vector, got {v!r}")
    return a


def _unit(v, name):
    a = _vec3(v, name)
    n = np.linalg.norm(a)
    if n == 0:
        raise ValueError(f"{name} must not be zero")
    return a / n


@dataclass
class Camera:
    """A camera in the USD convention: it looks down its local -Z, with +Y up.

    ``to_world`` is the 4x4 local-to-world matrix in USD's row-vector layout
    (translation in the last row). Apertures and focal length share one unit,
    which cancels. ``near``/``far`` clip camera rays, along the optical axis.
    ``conform`` fits the apertures to the image's aspect ratio as
    UsdRender.Settings' aspectRatioConformPolicy does: ``expandAperture``,
    ``cropAperture``, ``adjustApertureWidth`` or ``adjustApertureHeight``.

    Depth of field: a thin lens of radius ``lens_radius`` focused on the plane at
    ``focus_distance`` along the view axis, both in the camera's local units
    (scene units unless ``to_world`` scales); 0 is a pinhole. Motion blur:
    ``motion``, (K, 4, 4) local-to-world matrices at K >= 2 evenly spaced times
    from shutter open to shutter close (None: ``to_world`` for the whole shutter).
    """

    to_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    focal_length: float = 50.0
    horizontal_aperture: float = 36.0
    vertical_aperture: float = 24.0
    horizontal_aperture_offset: float = 0.0
    vertical_aperture_offset: float = 0.0
    resolution: tuple = (320, 240)
    near: float = 0.0
    far: float = np.inf
    conform: str = "expandAperture"
    name: str = "camera"
    lens_radius: float = 0.0
    focus_distance: float = 1.0
    motion: np.ndarray = None

    def __post_init__(self):
        if not (np.isfinite(self.lens_radius) and self.lens_radius >= 0.0):
            raise ValueError(f"{self.name}: lens_radius must be finite and >= 0, got {self.lens_radius}")
        if self.lens_radius > 0.0 and not (np.isfinite(self.focus_distance) and self.focus_distance > 0.0):
            raise ValueError(f"{self.name}: a lens needs a positive focus_distance, got {self.focus_distance}")
        if self.motion is not None:
            self.motion = np.asarray(self.motion, dtype=np.float64)
            if self.motion.ndim != 3 or self.motion.shape[1:] != (4, 4) or len(self.motion) < 2 or not np.all(np.isfinite(self.motion)):
                raise ValueError(f"{self.name}: motion must be finite (K, 4, 4) matrices with K >= 2, got shape {self.motion.shape}")

    @staticmethod
    def look_at(eye, target, up=(0.0, 1.0, 0.0), fov_x_deg=40.0, resolution=(320, 240)):
        """A camera at ``eye`` looking at ``target``, with horizontal field of view ``fov_x_deg``."""
        eye = _vec3(eye, "eye")
        back = _unit(eye - _vec3(target, "target"), "eye - target")
        right = _unit(np.cross(_vec3(up, "up"), back), "up x view direction")
        true_up = np.cross(back, right)
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3], m[3, :3] = right, true_up, back, eye
        w, h = resolution
        h_ap = 2.0 * np.tan(np.radians(fov_x_deg) / 2.0)
        return Camera(to_world=m, focal_length=1.0, horizontal_aperture=h_ap, vertical_aperture=h_ap * h / w, resolution=(w, h))


@dataclass
class Medium:
    """A homogeneous medium: RGB absorption and scattering coefficients per scene unit, and HG g."""

    sigma_a: np.ndarray
    sigma_s: np.ndarray
    g: float = 0.0
    name: str = "medium"

    def __post_init__(self):
        self.sigma_a = np.broadcast_to(np.asarray(self.sigma_a, dtype=np.float64), (3,)).copy()
        self.sigma_s = np.broadcast_to(np.asarray(self.sigma_s, dtype=np.float64), (3,)).copy()
        if np.any(self.sigma_a < 0) or np.any(self.sigma_s < 0) or not np.all(np.isfinite(self.sigma_a + self.sigma_s)):
            raise ValueError(f"{self.name}: medium coefficients must be finite and >= 0")
        if not abs(self.g) < 1.0:
            raise ValueError(f"{self.name}: anisotropy g must satisfy |g| < 1, got {self.g}")

    @property
    def sigma_t(self):
        return self.sigma_a + self.sigma_s


@dataclass
class SurfaceModel:
    """A surface beyond Lambert: the parameters of the surface model (``kernels/bsdf.py``), named as UsdPreviewSurface names them.

    ``specular`` False keeps the Lambert surface alone (``Mesh.albedo`` / pi), as every
    mesh had before. Otherwise: a GGX specular layer of ``roughness`` over the
    Lambert base, whose Fresnel follows ``workflow``: "metallic" (F0 from ``ior``,
    a metal's from the albedo, mixed by ``metallic``; ``specular_color`` weighs the
    dielectric reflection) or "specular" (F0 = ``specular_color``, F90 white);
    a clear coat (``coat``, ``coat_roughness``, ``coat_ior``); a share
    ``transmission`` of the base that refracts at ``ior``, tinted ``tint``
    (``thin``: straight through, as a thin sheet).
    """

    specular: bool = False
    workflow: str = "metallic"
    metallic: float = 0.0
    roughness: float = 0.5
    specular_color: np.ndarray = field(default_factory=lambda: np.ones(3))
    ior: float = 1.5
    coat: float = 0.0
    coat_roughness: float = 0.01
    coat_ior: float = 1.5
    transmission: float = 0.0
    tint: np.ndarray = field(default_factory=lambda: np.ones(3))
    thin: bool = False

    def __post_init__(self):
        if self.workflow not in ("metallic", "specular"):
            raise ValueError(f"unknown workflow {self.workflow!r} (metallic or specular)")
        self.specular_color = np.broadcast_to(np.asarray(self.specular_color, dtype=np.float64), (3,)).copy()
        self.tint = np.broadcast_to(np.asarray(self.tint, dtype=np.float64), (3,)).copy()


@dataclass
class Mesh:
    """A triangle mesh: vertices (V, 3), triangles (T, 3) counter-clockwise from the front.

    ``albedo`` is its Lambert reflectance; ``emission`` its radiance toward the
    front (a mesh light when non-zero). With ``interior_medium`` set to an index
    into ``Scene.media``, the mesh is instead the transparent boundary of that
    medium.

    The optional fields below describe the surface's shading. Each per-corner attribute is indexed as
    USD's indexed primvars are: ``values[indices[t, k]]`` is its value at corner
    ``k`` of triangle ``t``, which covers every interpolation (constant, uniform,
    vertex, varying, faceVarying). ``albedo`` and ``emission`` are then the
    means of those values: what light selection and the host see.

    - ``normals`` (K, 3) world-space unit shading normals, ``normal_indices`` (T, 3);
    - ``uvs`` (K, 2) texture coordinates (the primvar the textures read, ``st``
      by default), ``uv_indices`` (T, 3);
    - ``colors`` (K, 3) displayColor, ``color_indices`` (T, 3);
    - ``opacities`` (K, 1) displayOpacity, ``opacity_indices`` (T, 3);
    - ``textures``: shader input name ("diffuseColor", "emissiveColor",
      "opacity") -> :class:`Texture`;
    - ``opacity`` and ``opacity_threshold`` (UsdPreviewSurface): a cut-out where
      opacity < threshold (the "opacity" texture, else the constant);
    - ``surface``: the :class:`SurfaceModel` beyond Lambert (None: Lambert alone); its
      textures are ``textures`` "metallic", "roughness", "specularColor", "normal"
      (a tangent-space normal map, after its scale and bias) and "opacity" (with
      ``opacity_threshold`` 0: the transmission is 1 - its value);
    - ``subdivision``: the mesh's subdivisionScheme ("none" when it is flat);
    - ``instances``: how many instances of one prototype this mesh holds.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    albedo: tuple = (0.5, 0.5, 0.5)
    emission: tuple = (0.0, 0.0, 0.0)
    interior_medium: int = None
    name: str = "mesh"
    normals: np.ndarray = None
    normal_indices: np.ndarray = None
    uvs: np.ndarray = None
    uv_indices: np.ndarray = None
    colors: np.ndarray = None
    color_indices: np.ndarray = None
    opacities: np.ndarray = None
    opacity_indices: np.ndarray = None
    textures: dict = field(default_factory=dict)
    opacity: float = 1.0
    opacity_threshold: float = 0.0
    surface: SurfaceModel = None
    subdivision: str = "none"
    instances: int = 1

    def __post_init__(self):
        self.vertices = np.asarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.triangles = np.asarray(self.triangles, dtype=np.int64).reshape(-1, 3)
        if len(self.triangles) and (self.triangles.min() < 0 or self.triangles.max() >= len(self.vertices)):
            raise ValueError(f"{self.name}: triangle indices out of range")
        self.albedo = np.broadcast_to(np.asarray(self.albedo, dtype=np.float64), (3,)).copy()
        self.emission = np.broadcast_to(np.asarray(self.emission, dtype=np.float64), (3,)).copy()
        per_corner = (("normals", "normal_indices", 3), ("uvs", "uv_indices", 2), ("colors", "color_indices", 3), ("opacities", "opacity_indices", 1))
        for values, indices, width in per_corner:
            v, i = getattr(self, values), getattr(self, indices)
            if v is None:
                continue
            v = np.asarray(v, dtype=np.float64).reshape(-1, width)
            i = np.asarray(i, dtype=np.int64).reshape(-1, 3)
            if len(i) != len(self.triangles) or (len(i) and (i.min() < 0 or i.max() >= len(v))):
                raise ValueError(f"{self.name}: {indices} must give one index into {values} per triangle corner")
            setattr(self, values, v)
            setattr(self, indices, i)

    @property
    def is_emissive(self):
        return bool(np.any(self.emission > 0)) and self.interior_medium is None

    def triangle_areas(self):
        v = self.vertices[self.triangles]
        return 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)


@dataclass
class Spot:
    """A spot cone (UsdLux ShapingAPI): no emission more than ``cone_angle_deg`` off ``axis``.

    ``softness`` in [0, 1] fades the emission out smoothly over that fraction of the cone.
    """

    axis: np.ndarray
    cone_angle_deg: float
    softness: float = 0.0


@dataclass
class RectLight:
    """A one-sided rectangle of radiance ``radiance``: center + x axis_u + y axis_v, |x|, |y| <= 1.

    ``axis_u`` and ``axis_v`` are half-extents. It emits toward ``normal``.
    """

    center: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    normal: np.ndarray
    radiance: np.ndarray
    name: str = "rect light"
    spot: Spot = None


@dataclass
class DiskLight:
    center: np.ndarray
    normal: np.ndarray
    radius: float
    radiance: np.ndarray
    name: str = "disk light"
    spot: Spot = None


@dataclass
class SphereLight:
    """A sphere that emits ``radiance`` outward from its surface."""

    center: np.ndarray
    radius: float
    radiance: np.ndarray
    name: str = "sphere light"
    spot: Spot = None


@dataclass
class PointLight:
    """An isotropic point emitter of radiant intensity ``intensity`` (W/sr, per channel)."""

    position: np.ndarray
    intensity: np.ndarray
    name: str = "point light"
    spot: Spot = None


@dataclass
class DistantLight:
    """Light from infinitely far away: radiance ``radiance`` within a cone of ``angle_deg`` (full angle).

    ``direction`` is where the light travels. An angle of 0 is a delta light of
    irradiance ``radiance`` (then read as W/m^2).
    """

    direction: np.ndarray
    radiance: np.ndarray
    angle_deg: float = 0.53
    name: str = "distant light"


LIGHT_TYPES = (RectLight, DiskLight, SphereLight, PointLight, DistantLight)


@dataclass
class Texture:
    """A UsdUVTexture feeding one shader input, as authored; the kernels look it up per hit.

    ``file`` is the resolved path; ``channels`` the output read ("rgb", "r", "a", ...).
    ``scale``/``bias``/``fallback`` are RGBA. ``st_transform`` is the 3x3 matrix of
    a UsdTransform2d applied to (s, t, 1) as a row vector (identity without one).
    ``mean`` is the texture's mean value after colour-space decoding, scale and
    bias (None when no image library could read it): what light selection uses.
    """

    file: str
    channels: str = "rgb"
    wrap_s: str = "useMetadata"
    wrap_t: str = "useMetadata"
    scale: np.ndarray = field(default_factory=lambda: np.ones(4))
    bias: np.ndarray = field(default_factory=lambda: np.zeros(4))
    fallback: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    source_color_space: str = "auto"
    st_primvar: str = "st"
    st_transform: np.ndarray = field(default_factory=lambda: np.eye(3))
    mean: np.ndarray = None
    name: str = "texture"


@dataclass
class DomeLight:
    """A UsdLux DomeLight: radiance ``radiance`` from every direction, times ``texture_file`` if set.

    ``to_world`` orients the map (USD row-vector layout); ``texture_format`` is
    UsdLux's inputs:texture:format ("automatic", "latlong"). Kept in
    ``Scene.dome_lights``, apart from ``Scene.lights``; the renderer lights with the first.
    """

    radiance: np.ndarray
    texture_file: str = None
    texture_format: str = "automatic"
    to_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    name: str = "dome light"


def rect_light(center, width, height, normal, radiance, up=None, name="rect light", spot=None):
    """A rect light of the given size, emitting toward ``normal``; ``up`` orients its height."""
    n = _unit(normal, f"{name}: normal")
    if up is None:
        up = np.array([0.0, 1.0, 0.0]) if abs(n[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = _unit(np.cross(_vec3(up, "up"), n), f"{name}: up x normal")
    v = np.cross(n, u)
    return RectLight(_vec3(center, "center"), u * width / 2, v * height / 2, n, np.asarray(radiance, dtype=np.float64), name, spot)


@dataclass
class Scene:
    """Everything the renderer needs, built from NumPy arrays."""

    camera: Camera
    meshes: list = field(default_factory=list)
    lights: list = field(default_factory=list)
    media: list = field(default_factory=list)
    global_medium: int = None
    dome_lights: list = field(default_factory=list)
    time: float = None  # the USD time code the scene was read at (None: the default time)
    # USD property path -> which host value it became (scene/parameters.py); the loader fills it
    parameters: dict = field(default_factory=dict)

    def validate(self):
        for light in self.lights:
            if not isinstance(light, LIGHT_TYPES):
                raise ValueError(f"unknown light type {type(light).__name__}")
            if isinstance(light, RectLight) and np.linalg.norm(np.cross(light.axis_u, light.axis_v)) <= 0:
                raise ValueError(f"{light.name}: light of zero area")
            if isinstance(light, (DiskLight, SphereLight)) and not light.radius > 0:
                raise ValueError(f"{light.name}: light of zero area")
        for mesh in self.meshes:
            if mesh.interior_medium is not None and not 0 <= mesh.interior_medium < len(self.media):
                raise ValueError(f"{mesh.name}: interior medium {mesh.interior_medium} does not exist")
        if self.global_medium is not None and not 0 <= self.global_medium < len(self.media):
            raise ValueError(f"global medium {self.global_medium} does not exist")
        w, h = self.camera.resolution
        if int(w) <= 0 or int(h) <= 0:
            raise ValueError(f"resolution must be positive, got {self.camera.resolution}")
        return self

    def bounds(self):
        """(lo, hi) of the scene's geometry, lights and camera."""
        pts = [self.camera.to_world[3, :3][None, :]]
        for m in self.meshes:
            if len(m.vertices):
                pts.append(m.vertices)
        for light in self.lights:
            for attr in ("center", "position"):
                if hasattr(light, attr):
                    r = getattr(light, "radius", 0.0)
                    c = np.asarray(getattr(light, attr), dtype=np.float64)
                    extent = r + np.linalg.norm(getattr(light, "axis_u", 0.0)) + np.linalg.norm(getattr(light, "axis_v", 0.0))
                    pts.append(c[None, :] + extent)
                    pts.append(c[None, :] - extent)
        allp = np.concatenate(pts)
        return allp.min(axis=0), allp.max(axis=0)
