"""Differentiable parameters: which host-scene value each USD attribute became, and back.

A scene's parameters are named by USD property paths
(``/World/Looks/Fog/Medium.inputs:scattering``, ``/World/Lamp.inputs:intensity``,
``/World/Smoke.field:density``). The loader records one binding per attribute in
``Scene.parameters`` with its unit conversion (metersPerUnit for medium
coefficients; intensity x 2^exposure x color x blackbody / area for light
emission); a scene built in Python gets bindings named after its objects
(``default_parameters``). Each binding reads its attribute's value from the
scene (``value``), writes one back (``assign``), and turns the backward pass's
gradient with respect to the host values into the gradient with respect to the
attribute, shaped like its value (``gradient``).

The host gradients (``renderer/gradient.py``) are a dict of NumPy arrays:
``sigma_t`` and ``sigma_s`` (media, 3), ``g`` (media), ``radiance`` (lights, 3:
dL/d RectLight.radiance, PointLight.intensity, ...) and ``density`` (medium index
-> the grid's shape).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from .grid import DenseGrid, GridMedium, blackbody_radiance_derivative, on_lattice
from .model import PointLight

LN2 = math.log(2.0)


class ParameterError(ValueError):
    """A parameter that cannot be differentiated or set: the message names it."""


@dataclass
class MediumInput:
    """An ND_anisotropic_vdf input: ``field`` ("sigma_a", "sigma_s" or "g") of ``scene.media[i]`` for each i in ``media``.

    host value = ``scale`` x attribute value, broadcast to RGB for a float attribute (``shape`` ()).
    """

    path: str
    field: str
    media: list
    scale: float = 1.0
    shape: tuple = (3,)

    def value(self, scene):
        host = np.asarray(getattr(scene.media[self.media[0]], self.field), dtype=np.float64) / self.scale
        if self.field == "g" or self.shape == ():
            return np.array(float(np.mean(host)))
        return host.copy()

    def assign(self, scene, value):
        a = np.asarray(value, dtype=np.float64)
        if a.shape != self.shape or not np.all(np.isfinite(a)):
            raise ParameterError(f"{self.path}: needs a finite value of shape {self.shape}, got {value!r}")
        if self.field == "g":
            if not abs(float(a)) < 1.0:
                raise ParameterError(f"{self.path}: anisotropy must satisfy |g| < 1, got {float(a)}")
            for i in self.media:
                scene.media[i].g = float(a)
            return
        if np.any(a < 0):
            raise ParameterError(f"{self.path}: medium coefficients must be >= 0, got {a.tolist()}")
        for i in self.media:
            setattr(scene.media[i], self.field, np.broadcast_to(a * self.scale, (3,)).astype(np.float64).copy())

    def gradient(self, grads):
        if self.field == "g":
            return np.array(sum(grads["g"][i] for i in self.media))
        total = np.zeros(3)
        for i in self.media:
            total += grads["sigma_t"][i]
            if self.field == "sigma_s":
                total += grads["sigma_s"][i]
        total *= self.scale
        return np.array(total.sum()) if self.shape == () else total

    def bounds(self):
        return (-0.99, 0.99) if self.field == "g" else (0.0, np.inf)


@dataclass
class LightEmission:
    """A UsdLux light's emission: radiance = intensity x 2^exposure x color x factor (blackbody, 1 / area, ...)."""

    intensity: float
    exposure: float
    color: np.ndarray
    factor: np.ndarray = field(default_factory=lambda: np.ones(3))

    def __post_init__(self):
        self.color = np.broadcast_to(np.asarray(self.color, dtype=np.float64), (3,)).copy()
        self.factor = np.broadcast_to(np.asarray(self.factor, dtype=np.float64), (3,)).copy()

    def radiance(self):
        return self.intensity * 2.0**self.exposure * self.color * self.factor


# the UsdLux inputs of a light's emission, each the LightEmission field of its name
LIGHT_INPUTS = ("intensity", "exposure", "color")


@dataclass
class LightInput:
    """``inputs:intensity``, ``inputs:exposure`` or ``inputs:color`` of ``scene.lights[light]``."""

    path: str
    field: str
    light: int
    emission: LightEmission

    @property
    def shape(self):
        return (3,) if self.field == "color" else ()

    def value(self, scene):
        v = getattr(self.emission, self.field)
        return np.array(v, dtype=np.float64).copy()

    def assign(self, scene, value):
        a = np.asarray(value, dtype=np.float64)
        if a.shape != self.shape or not np.all(np.isfinite(a)):
            raise ParameterError(f"{self.path}: needs a finite value of shape {self.shape}, got {value!r}")
        if self.field != "exposure" and np.any(a < 0):
            raise ParameterError(f"{self.path}: light {self.field} must be >= 0, got {a.tolist()}")
        setattr(self.emission, self.field, a.copy() if self.field == "color" else float(a))
        light = scene.lights[self.light]
        if isinstance(light, PointLight):
            light.intensity = self.emission.radiance()
        else:
            light.radiance = self.emission.radiance()

    def gradient(self, grads):
        g = grads["radiance"][self.light]
        e = self.emission
        if self.field == "intensity":
            return np.array(float(g @ (2.0**e.exposure * e.color * e.factor)))
        if self.field == "exposure":
            return np.array(float(g @ e.radiance()) * LN2)
        return g * e.intensity * 2.0**e.exposure * e.factor

    def bounds(self):
        return (-np.inf, np.inf) if self.field == "exposure" else (0.0, np.inf)


class GridField:
    """A parameter that is a trainable grid's voxels (each >= 0), shaped like the grid; subclasses say which grid."""

    @property
    def shape(self):
        return None  # the grid's own

    def assign(self, scene, value):
        self.check_trainable(scene)
        grid = self.grid(scene)
        a = np.asarray(value, dtype=np.float64)
        if a.shape != grid.values.shape or not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ParameterError(f"{self.path}: needs finite values >= 0 of shape {grid.values.shape}")
        grid.values = a.astype(np.float32)

    def bounds(self):
        return (0.0, np.inf)


@dataclass
class DensityField(GridField):
    """The density grid of ``scene.media[medium]`` (a GridMedium): its voxels, shaped like the grid."""

    path: str
    medium: int

    def grid(self, scene):
        return scene.media[self.medium].density

    def value(self, scene):
        return self.grid(scene).values.astype(np.float64).copy()

    def check_trainable(self, scene):
        grid = self.grid(scene)
        if not grid.trainable:
            where = f" read from {grid.path}" if grid.path else ""
            raise ParameterError(f"{self.path}: the density grid{where} is not trainable: make it so with warpmedia.trainable_density(scene, {self.path!r})")

    def gradient(self, grads):
        return grads["density"][self.medium]


# the emission fields a grid medium can have: GridMedium attribute names
EMISSION_KINDS = ("emission", "temperature")


@dataclass
class EmissionField(GridField):
    """The ``kind`` field ("emission" or "temperature") of ``scene.media[medium]``: its voxels, shaped like the grid.

    The renderer uploads the emitted radiance at the density's voxels, E = emission x emission_color +
    blackbody(T); a trainable field lies on those voxels (``trainable_emission``), so dL/d(its voxel) is
    dL/dE there times dE/d(voxel): emission_color, or the blackbody's derivative at the voxel's T.
    """

    path: str
    medium: int
    kind: str

    def grid(self, scene):
        return getattr(scene.media[self.medium], self.kind)

    def value(self, scene):
        grid = self.grid(scene)
        if grid is None:
            return np.zeros(scene.media[self.medium].density.values.shape)
        return grid.values.astype(np.float64).copy()

    def check_trainable(self, scene):
        grid = self.grid(scene)
        if grid is None or not grid.trainable:
            where = "" if grid is None else (f" read from {grid.path}" if grid.path else "")
            what = f"the medium has no {self.kind} field" if grid is None else f"the {self.kind} field{where} is not trainable"
            raise ParameterError(f"{self.path}: {what}: make it so with warpmedia.trainable_emission(scene, {self.path!r})")
        if not on_density_lattice(grid, scene.media[self.medium].density):
            raise ParameterError(f"{self.path}: the trainable {self.kind} field no longer lies on the density's voxels: call trainable_emission again")

    def gradient(self, grads):
        d_emitted = grads["emitted"][self.medium]
        if self.kind == "emission":
            return d_emitted @ self.colour
        return np.sum(d_emitted * blackbody_radiance_derivative(self.kelvin), axis=-1)

    def bind(self, scene):
        """Record what ``gradient`` needs of the scene's current values (resolve_parameters calls this)."""
        m = scene.media[self.medium]
        self.colour = np.asarray(m.emission_color, dtype=np.float64)
        self.kelvin = self.grid(scene).values.astype(np.float64) if self.kind == "temperature" else None


def on_density_lattice(grid, density):
    """Whether ``grid``'s voxels are ``density``'s: the same shape, origin and index-to-world transform."""
    return (
        grid.values.shape == density.values.shape
        and np.array_equal(grid.index_origin, density.index_origin)
        and np.allclose(grid.index_to_world, density.index_to_world, rtol=0, atol=1e-12)
    )


def medium_inputs(shader_path, index, scale, shapes):
    """The bindings of one ND_anisotropic_vdf shader whose medium is ``scene.media[index]``.

    ``scale``: host coefficient per attribute unit (metersPerUnit); ``shapes``: input name -> its value's shape.
    """
    return {
        f"{shader_path}.inputs:absorption": MediumInput(f"{shader_path}.inputs:absorption", "sigma_a", [index], scale, shapes.get("absorption", (3,))),
        f"{shader_path}.inputs:scattering": MediumInput(f"{shader_path}.inputs:scattering", "sigma_s", [index], scale, shapes.get("scattering", (3,))),
        f"{shader_path}.inputs:anisotropy": MediumInput(f"{shader_path}.inputs:anisotropy", "g", [index], 1.0, ()),
    }


def light_inputs(prim_path, index, emission):
    """The bindings of a UsdLux light's intensity, exposure and color (``scene.lights[index]``)."""
    return {f"{prim_path}.inputs:{name}": LightInput(f"{prim_path}.inputs:{name}", name, index, emission) for name in LIGHT_INPUTS}


def add_medium_target(parameters, index, new_index):
    """Let every binding of ``scene.media[index]`` set ``scene.media[new_index]`` too (a grid medium made of its coefficients)."""
    for binding in parameters.values():
        if isinstance(binding, MediumInput) and index in binding.media:
            binding.media.append(new_index)


def default_parameters(scene, taken=()):
    """Bindings named after the scene's objects, for those no binding in ``taken`` covers.

    ``NAME.inputs:absorption`` / ``scattering`` / ``anisotropy`` per medium, ``NAME.field:density``,
    ``NAME.field:emission`` and ``NAME.field:temperature`` per grid medium, ``NAME.inputs:intensity`` / ``exposure`` / ``color`` per light (intensity 1 and color its
    radiance). Names shared by two objects are left out.
    """
    covered_media = {i for b in taken if isinstance(b, MediumInput) for i in b.media}
    covered_media |= {b.medium for b in taken if isinstance(b, GridField)}
    covered_lights = {b.light for b in taken if isinstance(b, LightInput)}
    out = {}
    names = [m.name for m in scene.media] + [light.name for light in scene.lights]
    unique = {n for n in names if names.count(n) == 1}
    for i, m in enumerate(scene.media):
        if i in covered_media or m.name not in unique:
            continue
        out.update(medium_inputs(m.name, i, 1.0, {}))
        if isinstance(m, GridMedium):
            out[f"{m.name}.field:density"] = DensityField(f"{m.name}.field:density", i)
            for kind in EMISSION_KINDS:
                out[f"{m.name}.field:{kind}"] = EmissionField(f"{m.name}.field:{kind}", i, kind)
    for i, light in enumerate(scene.lights):
        if i in covered_lights or light.name not in unique:
            continue
        radiance = light.intensity if isinstance(light, PointLight) else light.radiance
        out.update(light_inputs(light.name, i, LightEmission(1.0, 0.0, np.asarray(radiance, dtype=np.float64))))
    return out


def scene_parameters(scene):
    """Every parameter of a scene: the loader's (``scene.parameters``), then ``default_parameters`` for the rest."""
    recorded = dict(getattr(scene, "parameters", None) or {})
    defaults = default_parameters(scene, recorded.values())
    return {**defaults, **recorded}


def resolve_parameters(scene, paths):
    """The bindings of ``paths`` (a name or a list of names); ParameterError naming the first unknown or untrainable one."""
    if isinstance(paths, str):
        paths = [paths]
    known = scene_parameters(scene)
    bindings = []
    for path in paths:
        if path not in known:
            close = sorted(p for p in known if p.rsplit(".", 1)[-1] == str(path).rsplit(".", 1)[-1])[:3]
            hint = f" (parameters of that kind: {', '.join(close)})" if close else f" ({len(known)} parameters; see Renderer.parameter_names())"
            raise ParameterError(f"{path}: the scene has no such parameter{hint}")
        binding = known[path]
        if isinstance(binding, GridField):
            binding.check_trainable(scene)
        if isinstance(binding, EmissionField):
            binding.bind(scene)
        bindings.append(binding)
    return bindings


def resample_grid(values, shape):
    """Trilinear samples of a 3-D array at ``shape`` index points spanning the same box (ends on ends)."""
    values = np.asarray(values, dtype=np.float64)
    axes = []
    for n_old, n_new in zip(values.shape, shape):
        q = np.linspace(0.0, n_old - 1.0, n_new) if n_new > 1 else np.array([(n_old - 1.0) / 2.0])
        i0 = np.clip(np.floor(q).astype(int), 0, max(n_old - 2, 0))
        t = q - i0
        i1 = np.minimum(i0 + 1, n_old - 1)
        axes.append((i0, i1, t))
    out = 0.0
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                ia, ib, ic = axes[0][a], axes[1][b], axes[2][c]
                w = (axes[0][2] if a else 1 - axes[0][2])[:, None, None] * (axes[1][2] if b else 1 - axes[1][2])[None, :, None] * (axes[2][2] if c else 1 - axes[2][2])[None, None, :]
                out = out + w * values[np.ix_(ia, ib, ic)]
    return out


def binding_of(scene, path, kind, what):
    """The binding of ``path`` if it is a ``kind``; else ParameterError: the scene has no ``what`` of that name."""
    binding = scene_parameters(scene).get(path)
    if not isinstance(binding, kind):
        raise ParameterError(f"{path}: the scene has no {what} of that name")
    return binding


def trainable_on_density(values, density, name):
    """A trainable grid of ``values`` on ``density``'s voxels (where the backward pass differentiates emission)."""
    return DenseGrid(np.asarray(values, dtype=np.float32), density.index_origin, density.index_to_world, name=name, trainable=True)


def trainable_density(scene, path, resolution=None, values=None):
    """Replace the density grid named ``path`` by a trainable dense grid over the same box, and return it.

    ``values`` (a 3-D array of densities >= 0) are its voxels; else the old grid resampled
    (trilinear) to ``resolution`` (an int or three) voxels per axis, or kept at its own.
    The grid's box keeps its corners, so the medium's boundary does not move.
    """
    binding = binding_of(scene, path, DensityField, "density grid")
    medium = scene.media[binding.medium]
    old = medium.density
    if values is not None:
        new_values = np.asarray(values, dtype=np.float64)
        if new_values.ndim != 3:
            raise ParameterError(f"{path}: a trainable density needs a 3-D array, got shape {new_values.shape}")
    else:
        shape = old.values.shape if resolution is None else tuple(np.broadcast_to(np.asarray(resolution, dtype=int), (3,)))
        new_values = resample_grid(old.values, shape)
    if min(new_values.shape) < 2:
        raise ParameterError(f"{path}: a trainable density needs at least 2 voxels per axis, got shape {new_values.shape}")
    # box coordinates of the new voxels in the old box: q_old = q_new * (n_old - 1) / (n_new - 1)
    spacing = (np.array(old.values.shape, dtype=np.float64) - 1.0) / (np.array(new_values.shape, dtype=np.float64) - 1.0)
    to_old = np.diag(np.append(spacing, 1.0))
    grid = DenseGrid(new_values.astype(np.float32), (0, 0, 0), to_old @ medium.box_to_world, name=old.name, trainable=True)
    medium.density = grid
    for kind in EMISSION_KINDS:
        field_grid = getattr(medium, kind)
        if field_grid is not None and field_grid.trainable and not on_density_lattice(field_grid, grid):
            # a trainable emission field stays on the density's voxels, where the backward pass differentiates it
            setattr(medium, kind, trainable_on_density(on_lattice(field_grid, grid), grid, field_grid.name))
    return grid


def trainable_emission(scene, path, values=None):
    """Make the emission or temperature field named ``path`` trainable, on the density's voxels, and return it.

    ``values`` (the density grid's shape, >= 0) are its voxels; else the field as it is, resampled
    (trilinear) onto the density's voxels, or zeros where the medium has none. A new emission field
    of a medium whose emission_color is 0 gets emission_color 1, or it could never emit.
    """
    binding = binding_of(scene, path, EmissionField, "emission or temperature field")
    medium = scene.media[binding.medium]
    density = medium.density
    old = getattr(medium, binding.kind)
    if values is not None:
        new_values = np.asarray(values, dtype=np.float64)
        if new_values.shape != density.values.shape:
            raise ParameterError(f"{path}: a trainable {binding.kind} field needs the density's shape {density.values.shape}, got {new_values.shape}")
    elif old is not None:
        new_values = on_lattice(old, density)
    else:
        new_values = np.zeros(density.values.shape)
    if binding.kind == "emission" and old is None and not np.any(medium.emission_color > 0):
        medium.emission_color = np.ones(3)
    grid = trainable_on_density(new_values, density, binding.kind)
    setattr(medium, binding.kind, grid)
    return grid
