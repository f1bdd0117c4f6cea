"""A ``UsdVol.Volume`` with fields: a grid medium, bounded by its grid's box, as other USD renderers read it.

Each ``field:NAME`` relationship names a ``UsdVol.OpenVDBAsset`` (``filePath``: a
.vdb or .nvdb file, time-sampled for a frame sequence; ``fieldName`` and
``fieldIndex``: the grid in it). The medium comes from the Volume's bound
material, by the first volume shader of a convention in :data:`VOLUME_SHADERS`
(MaterialX ``ND_anisotropic_vdf``/``ND_absorption_vdf``, through ``ND_volume``
too; RenderMan's ``PxrVolume``; Arnold's ``standard_volume``). Without one, the
Volume renders with :data:`DEFAULT_MEDIUM`, Hydra Storm's fallback volume
shader (``pxr/imaging/hdSt/shaders/fallbackVolume.glslfx``: extinction = the
density field, albedo 0.18, isotropic), warned once naming the prim.

A shader input connected to a primvar reader (``UsdPrimvarReader_*``,
MaterialX ``ND_geompropvalue_*``, Storm's ``HwFieldReader_*``) takes a constant
primvar of the Volume, or, when the reader names a field, that field: the
density input's field is the grid that multiplies the coefficients. The grid's
own index-to-world transform is composed with the Volume's world transform; its
box is a medium boundary, inside which a global medium adds to the grid (the
kernels sum the two, as other renderers do).

Emission fields (``temperature``; ``heat``, ``flame``, ``fire`` or ``emission``)
are read into the GridMedium's ``temperature`` and ``emission`` grids, on the
density's voxels (resampled where theirs differ, warned). Other fields are
skipped, counted. Every bad grid raises one SceneError line naming the prim,
the file and the grid.
"""

import os
from dataclasses import dataclass, field

import numpy as np

from ..io.vdb import DenseGrid, GridError, read_grid
from ..scene.grid import GridMedium
from ..scene.parameters import EMISSION_KINDS, DensityField, EmissionField, medium_inputs

DENSITY = "density"
TEMPERATURE_FIELDS = ("temperature", "temp")
EMISSION_FIELDS = ("emission", "heat", "flame", "flames", "fire")
# the render contexts whose volume outputs are read, in this order ("" is the universal one)
RENDER_CONTEXTS = ("", "mtlx", "ri", "arnold", "karma")
PRIMVAR_READERS = ("UsdPrimvarReader_", "ND_geompropvalue_", "HwFieldReader_")
READER_NAME_INPUTS = ("varname", "geomprop", "fieldname")


@dataclass
class VolumeMedium:
    """What a volume shader says, per unit of the density field: coefficients per scene unit, g, fields, emission."""

    sigma_a: np.ndarray
    sigma_s: np.ndarray
    g: float
    density_field: str = DENSITY
    emission_color: np.ndarray = field(default_factory=lambda: np.ones(3))
    convention: str = ""
    shader: object = None  # the UsdShade.Shader it was read from (None for the default medium)


# Hydra Storm's fallback volume material (fallbackVolume.glslfx): extinction = density, scattering = 0.18 x density,
# isotropic; no metersPerUnit conversion (the density is per scene unit)
DEFAULT_ALBEDO = 0.18
DEFAULT_MEDIUM = "extinction = the density field per scene unit, albedo 0.18, isotropic (Hydra Storm's fallback volume shader)"


class _Inputs:
    """A shader's inputs as values, following primvar readers to the Volume's constant primvars or its fields."""

    def __init__(self, reader, prim, shader, fields, density_inputs):
        self.reader, self.prim, self.shader, self.fields = reader, prim, shader, fields
        self.density_inputs = density_inputs  # the inputs a field may drive: it becomes the density
        self.field_of = {}  # input name -> field name, for inputs read from a field

    def get(self, name, default):
        from pxr import UsdShade

        inp = self.shader.GetInput(name)
        if not inp:
            return np.array(default, dtype=np.float64)
        sources = UsdShade.Utils.GetValueProducingAttributes(inp)
        attr = sources[0] if sources else None
        if attr is None:
            return np.array(default, dtype=np.float64)
        if UsdShade.Utils.GetBaseNameAndType(attr.GetName())[1] != UsdShade.AttributeType.Output:
            value = attr.Get(self.reader.time)
            return np.array(default if value is None else value, dtype=np.float64)
        source = UsdShade.Shader(attr.GetPrim())
        source_id = str(source.GetIdAttr().Get() or "")
        if not source_id.startswith(PRIMVAR_READERS):
            self.reader.warn(self.shader.GetPrim(), f"inputs:{name} comes from a {source_id or 'shader'} node, which is not read: its own value is used", "shaders")
            value = inp.Get(self.reader.time)
            return np.array(default if value is None else value, dtype=np.float64)
        varname = next((str(v) for v in (_own(source, n, self.reader.time) for n in READER_NAME_INPUTS) if v), "")
        fallback = _own(source, "fallback", self.reader.time) if source.GetInput("fallback") else _own(source, "default", self.reader.time)
        if varname in self.fields and name in self.density_inputs:
            self.field_of[name] = varname
            return np.array(np.ones_like(np.asarray(default, dtype=np.float64)))
        if varname in self.fields:
            self.reader.warn(self.shader.GetPrim(), f"inputs:{name} reads field '{varname}' per voxel, which the medium cannot vary: the reader's fallback is used", "shaders")
        primvar = self.reader.UsdGeom.PrimvarsAPI(self.prim).FindPrimvarWithInheritance(varname) if varname else None
        if primvar and primvar.HasValue():
            return np.broadcast_to(np.array(primvar.Get(self.reader.time), dtype=np.float64).reshape(-1), np.shape(default)).copy()
        return np.array(default if fallback is None else fallback, dtype=np.float64)


def _own(shader, name, time):
    inp = shader.GetInput(name)
    return inp.Get(time) if inp else None


def _anisotropic_vdf(inputs, per_metre):
    return VolumeMedium(inputs.get("absorption", (0.0, 0.0, 0.0)) * per_metre, inputs.get("scattering", (0.0, 0.0, 0.0)) * per_metre, float(inputs.get("anisotropy", 0.0)), convention="MaterialX ND_anisotropic_vdf")


def _absorption_vdf(inputs, per_metre):
    return VolumeMedium(inputs.get("absorption", (0.0, 0.0, 0.0)) * per_metre, np.zeros(3), 0.0, convention="MaterialX ND_absorption_vdf")


def _pxr_volume(inputs, per_metre):
    """RenderMan's PxrVolume: extinction densityFloat x densityColor, albedo diffuseColor, HG anisotropy; per scene unit."""
    extinction = inputs.get("densityFloat", 1.0) * inputs.get("densityColor", (1.0, 1.0, 1.0))
    albedo = np.clip(inputs.get("diffuseColor", (1.0, 1.0, 1.0)), 0.0, 1.0)
    medium = VolumeMedium(extinction * (1.0 - albedo), extinction * albedo, float(inputs.get("anisotropy", 0.0)), convention="RenderMan PxrVolume")
    named = str(_own(inputs.shader, "densityFloatPrimVar", inputs.reader.time) or "")
    medium.density_field = named or inputs.field_of.get("densityFloat", DENSITY)
    medium.emission_color = inputs.get("emitColor", (0.0, 0.0, 0.0))
    return medium


def _arnold_standard_volume(inputs, per_metre):
    """Arnold's standard_volume: extinction density, albedo scatter x scatter_color, g scatter_anisotropy; per scene unit."""
    density = float(inputs.get("density", 1.0))
    albedo = np.clip(float(inputs.get("scatter", 1.0)) * inputs.get("scatter_color", (0.5, 0.5, 0.5)), 0.0, 1.0)
    medium = VolumeMedium(density * (1.0 - albedo), density * albedo, float(inputs.get("scatter_anisotropy", 0.0)), convention="Arnold standard_volume")
    medium.density_field = str(_own(inputs.shader, "density_channel", inputs.reader.time) or DENSITY)
    medium.emission_color = float(inputs.get("emission", 0.0)) * inputs.get("emission_color", (1.0, 1.0, 1.0))
    inputs.reader.warn(inputs.shader.GetPrim(), "Arnold standard_volume is read as extinction = density, albedo = scatter x scatter_color: transparent and transparent_depth are not modelled", "shaders")
    return medium


# info:id -> (reader(_Inputs, metres per unit) -> VolumeMedium, the inputs a field may drive as the density)
VOLUME_SHADERS = {
    "ND_anisotropic_vdf": (_anisotropic_vdf, ("absorption", "scattering")),
    "ND_absorption_vdf": (_absorption_vdf, ("absorption",)),
    "PxrVolume": (_pxr_volume, ("densityFloat", "densityColor")),
    "arnold:standard_volume": (_arnold_standard_volume, ("density",)),
    "standard_volume": (_arnold_standard_volume, ("density",)),
}
# MaterialX nodes that hold a VDF: follow this input to it
VDF_WRAPPERS = {"ND_volume": "vdf", "ND_volumematerial": "volumeshader"}


def _volume_shaders(reader, material):
    """The shaders connected to a material's volume outputs, universal render context first."""
    found = []
    for context in RENDER_CONTEXTS:
        output = material.GetVolumeOutput(context) if context else material.GetVolumeOutput()
        if not output or not output.HasConnectedSource():
            continue
        shader = output.GetConnectedSources()[0][0].source if output.GetConnectedSources()[0] else None
        if shader is not None:
            found.append(reader.UsdShade.Shader(shader.GetPrim()))
    return found


def _unwrap(reader, shader):
    """Follow MaterialX's volume and volumematerial nodes to the VDF they hold."""
    for _ in range(4):
        shader_id = str(shader.GetIdAttr().Get() or "") if shader.GetIdAttr() else ""
        if shader_id not in VDF_WRAPPERS:
            return shader, shader_id
        inp = shader.GetInput(VDF_WRAPPERS[shader_id])
        sources = inp.GetConnectedSources()[0] if inp and inp.HasConnectedSource() else []
        if not sources:
            return shader, shader_id
        shader = reader.UsdShade.Shader(sources[0].source.GetPrim())
    return shader, shader_id


def volume_medium(reader, prim, fields):
    """The VolumeMedium of a Volume with fields: from its material's volume shader, else the default medium (warned)."""
    material = reader.bound_material(prim)
    ids = []
    for shader in _volume_shaders(reader, material) if material is not None else []:
        shader, shader_id = _unwrap(reader, shader)
        ids.append(shader_id or "an unnamed shader")
        if shader_id not in VOLUME_SHADERS:
            continue
        build, density_inputs = VOLUME_SHADERS[shader_id]
        inputs = _Inputs(reader, prim, shader, fields, density_inputs)
        medium = build(inputs, reader.meters_per_unit)
        if shader_id.startswith("ND_"):
            medium.density_field = next(iter(inputs.field_of.values()), DENSITY)
        medium.shader = shader
        _check(reader, shader.GetPrim(), medium)
        return medium
    why = "no bound material" if material is None else (f"volume shader {', '.join(ids)} is not read" if ids else "its material has no volume shader")
    reader.warn(prim, f"a Volume with {why}: rendered with the default medium: {DEFAULT_MEDIUM}")
    return VolumeMedium(np.full(3, 1.0 - DEFAULT_ALBEDO), np.full(3, DEFAULT_ALBEDO), 0.0, convention="default")


def _check(reader, shader_prim, medium):
    from .shading import authored

    if np.any(medium.sigma_a < 0) or np.any(medium.sigma_s < 0) or not np.all(np.isfinite(medium.sigma_a + medium.sigma_s)):
        raise reader.error(shader_prim, f"negative or non-finite medium coefficients (absorption {authored(medium.sigma_a)}, scattering {authored(medium.sigma_s)})")
    if not abs(medium.g) < 1.0:
        raise reader.error(shader_prim, f"anisotropy must satisfy |g| < 1, got {authored(medium.g)}")


def _file_path(reader, prim, asset):
    """The asset's filePath at the load's time, resolved, or made absolute against the layer that authored it."""
    attr = asset.GetFilePathAttr()
    value = attr.Get(reader.time) if attr else None
    if value is None or not value.path:
        raise reader.error(prim, f"field {asset.GetPath()} has no filePath")
    if value.resolvedPath:
        return value.resolvedPath
    path = value.path
    if not os.path.isabs(path):
        for spec in attr.GetPropertyStack(reader.time):
            layer_path = spec.layer.realPath
            if layer_path:
                return os.path.join(os.path.dirname(layer_path), path)
    return path


def _read_field(reader, prim, field_name, field_path):
    asset_prim = reader.stage.GetPrimAtPath(field_path)
    if not asset_prim or not asset_prim.IsA(reader.UsdVol.OpenVDBAsset):
        kind = asset_prim.GetTypeName() if asset_prim else "nothing"
        raise reader.error(prim, f"field '{field_name}' ({field_path}) is {kind}, not an OpenVDBAsset")
    asset = reader.UsdVol.OpenVDBAsset(asset_prim)
    path = _file_path(reader, prim, asset)
    name = reader.get(asset.GetFieldNameAttr(), "")
    index = int(reader.get(asset.GetFieldIndexAttr(), 0))
    try:
        grid = read_grid(path, str(name), index)
    except GridError as err:
        raise reader.error(prim, f"field '{field_name}': {err}") from None
    world = reader.world(prim)
    return DenseGrid(grid.values, grid.index_origin, grid.index_to_world @ world, name=grid.name, path=grid.path)


def register_parameters(reader, prim, medium, index, emission_names=None):
    """The gradient bindings of a grid medium read from USD: its density and emission fields and an ND_anisotropic_vdf's inputs.

    ``emission_names``: GridMedium field ("emission", "temperature") -> its relationship's name, where the
    Volume has one; a field it lacks is named after its kind (``field:emission``), for trainable_emission.
    """
    path = f"{prim.GetPath()}.field:density"
    reader.parameters[path] = DensityField(path, index)
    for kind in EMISSION_KINDS:
        name = (emission_names or {}).get(kind) or kind
        field_path = f"{prim.GetPath()}.field:{name}"
        reader.parameters[field_path] = EmissionField(field_path, index, kind)
    shader = medium.shader
    if shader is not None and shader.GetIdAttr().Get() == "ND_anisotropic_vdf":
        shapes = {}
        for name in ("absorption", "scattering"):
            inp = shader.GetInput(name)
            value = inp.Get(reader.time) if inp else None
            shapes[name] = (3,) if value is None else np.shape(np.array(value, dtype=np.float64))
        reader.parameters.update(medium_inputs(str(shader.GetPath()), index, reader.meters_per_unit, shapes))


def read_field_volume(reader, prim):
    """Add the grid medium of Volume ``prim`` to the reader's media and meshes (loader.py calls this)."""
    vol = reader.UsdVol.Volume(prim)
    fields = {str(k): v for k, v in vol.GetFieldPaths().items()}
    medium = volume_medium(reader, prim, fields)
    if medium.density_field not in fields:
        raise reader.error(prim, f"a Volume with fields needs a '{medium.density_field}' field for its density (it has: {', '.join(sorted(fields))})")
    temperature_name = next((f for f in TEMPERATURE_FIELDS if f in fields and f != medium.density_field), None)
    emission_name = next((f for f in EMISSION_FIELDS if f in fields and f != medium.density_field), None)
    used = {medium.density_field, temperature_name, emission_name}
    others = sorted(set(fields) - used)
    if others:
        reader.warn(prim, f"{len(others)} field(s) not read, skipped: {', '.join(others)}")
    density = _read_field(reader, prim, medium.density_field, fields[medium.density_field])
    temperature = _read_field(reader, prim, temperature_name, fields[temperature_name]) if temperature_name else None
    emission = _read_field(reader, prim, emission_name, fields[emission_name]) if emission_name else None
    resampled = [n for n, grid in ((temperature_name, temperature), (emission_name, emission))
                 if grid is not None and not np.allclose(grid.index_to_world, density.index_to_world, rtol=0, atol=1e-9)]
    if resampled:
        reader.warn(prim, f"{len(resampled)} emission field(s) with voxels other than the density's, resampled (trilinear) onto the density's voxels: {', '.join(resampled)}", "fields")
    name = str(prim.GetPath())
    grid_medium = GridMedium(
        medium.sigma_a, medium.sigma_s, medium.g, name=name, density=density, temperature=temperature, emission=emission, emission_color=np.maximum(medium.emission_color, 0.0)
    )
    reader.media.append(grid_medium)
    index = len(reader.media) - 1
    register_parameters(reader, prim, medium, index, {"emission": emission_name, "temperature": temperature_name})
    reader.meshes.append(grid_medium.boundary(index))
