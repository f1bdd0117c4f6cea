"""UsdPreviewSurface inputs, resolved as UsdShade defines them, into sources the loader evaluates per mesh.

An input's value comes from whatever produces it (``UsdShade.Utils.GetValueProducingAttributes``
follows connections through node graphs): a connected input takes its
source's output, never its own authored value. A source is one of

- ``Value(v)``: a constant;
- ``PrimvarSource(name, fallback)``: a ``UsdPrimvarReader_*`` (displayColor,
  displayOpacity, any primvar), read from the mesh the material is bound to;
- ``TextureSource(texture)``: a ``UsdUVTexture``, with its file, wrap modes,
  scale, bias, fallback, colour space and the st primvar (possibly through a
  ``UsdTransform2d``) kept in a :class:`warpmedia.scene.Texture`.

The kernels look textures up per hit; the loader keeps each texture's mean
colour (read with OpenImageIO, the ``textures`` extra) as the mesh's constant,
which light selection uses. Without OpenImageIO, the texture's authored
fallback stands in, warned. :class:`SurfaceShading`, a mixin of the loader's
stage reader, binds materials (GeomSubsets and binding strength through
``ComputeBoundMaterial``) and sets each Scene mesh's shading records and
constants.
"""

import math
import os
from dataclasses import dataclass

import numpy as np

from ..io.images import image_library_quiet
from ..scene.model import Texture
from . import assets

SURFACE_INPUTS = {"diffuseColor": (0.18, 0.18, 0.18), "emissiveColor": (0.0, 0.0, 0.0), "opacity": 1.0}
# the rest of UsdPreviewSurface's inputs (its spec's defaults), read into the mesh's SurfaceModel
MODEL_INPUTS = {
    "useSpecularWorkflow": 0,
    "specularColor": (0.0, 0.0, 0.0),
    "metallic": 0.0,
    "roughness": 0.5,
    "clearcoat": 0.0,
    "clearcoatRoughness": 0.01,
    "ior": 1.5,
    "normal": (0.0, 0.0, 1.0),
    "occlusion": 1.0,
    "displacement": 0.0,
}
# inputs the kernels look up per hit in a texture; the others' textures stand in by their mean
PER_HIT_TEXTURES = ("diffuseColor", "emissiveColor", "opacity", "metallic", "roughness", "specularColor", "normal")
# inputs that are not colours: an "auto" colour space of their textures is raw (a normal or roughness map is data)
DATA_INPUTS = ("metallic", "roughness", "clearcoat", "clearcoatRoughness", "normal", "ior", "occlusion", "displacement")


@dataclass
class Value:
    value: np.ndarray


@dataclass
class PrimvarSource:
    name: str
    fallback: np.ndarray
    shader: str


@dataclass
class TextureSource:
    texture: Texture
    shader: str
    readable: bool  # the image library read the file; otherwise texture.mean is the stand-in fallback
    fallback_authored: bool
    own_authored: bool = False  # the input has a value of its own (the stand-in when the fallback is not authored)

    @property
    def stand_in(self):
        """What stands in for an unreadable texture, in words."""
        if self.fallback_authored or not self.own_authored:
            return "its fallback" if self.fallback_authored else "the texture's default fallback (0, 0, 0, 1)"
        return "the input's own value"


def _array(v):
    return None if v is None else np.array(v, dtype=np.float64).reshape(-1)


def _input_value(shader, name, time, default=None):
    """An input's value as UsdShade resolves it: through interface connections, never a connected output."""
    inp = shader.GetInput(name)
    if not inp:
        return default
    for attr in _producers(inp):
        if _is_output(attr):
            return default
        v = attr.Get(time)
        return default if v is None else v
    return default


def _producers(inp):
    from pxr import UsdShade

    return UsdShade.Utils.GetValueProducingAttributes(inp)


def _is_output(attr):
    from pxr import UsdShade

    return UsdShade.Utils.GetBaseNameAndType(attr.GetName())[1] == UsdShade.AttributeType.Output


def resolve_input(shader, name, default, time, texture_means):
    """The source of ``shader``'s input ``name``: Value, PrimvarSource or TextureSource; or (None, why)."""
    from pxr import UsdShade

    inp = shader.GetInput(name)
    if not inp:
        return Value(np.array(default, dtype=np.float64).reshape(-1)), None
    attrs = _producers(inp)
    if not attrs:
        return Value(np.array(default, dtype=np.float64).reshape(-1)), None
    attr = attrs[0]
    if not _is_output(attr):
        v = attr.Get(time)
        return Value(np.array(default if v is None else v, dtype=np.float64).reshape(-1)), None
    source = UsdShade.Shader(attr.GetPrim())
    output = UsdShade.Utils.GetBaseNameAndType(attr.GetName())[0]
    shader_id = str(source.GetIdAttr().Get()) if source.GetIdAttr() else ""
    own = inp.Get(time)
    if shader_id.startswith("UsdPrimvarReader_"):
        varname = _input_value(source, "varname", time, "")
        fallback = _array(_input_value(source, "fallback", time, None))
        if fallback is None:
            fallback = np.array(default, dtype=np.float64).reshape(-1)
        return PrimvarSource(str(varname), fallback, str(source.GetPath())), None
    if shader_id == "UsdUVTexture":
        return texture_source(source, output, own, time, texture_means, raw=name in DATA_INPUTS), None
    stand_in = "its own value is used" if own is not None else f"the default {authored(default)} is used"
    return Value(np.array(default if own is None else own, dtype=np.float64).reshape(-1)), f"{shader_id or 'an unknown shader'} sources are not supported: {stand_in}"


def texture_source(source, output, own, time, texture_means, raw=False):
    """A TextureSource for a UsdUVTexture's ``output``, with its stand-in mean (``raw``: an "auto" colour space reads raw)."""
    asset = _input_value(source, "file", time, None)
    path = asset_file(asset)
    fallback_input = source.GetInput("fallback")
    fallback_authored = bool(fallback_input) and any(a.HasAuthoredValue() for a in _producers(fallback_input) if not _is_output(a))
    texture = Texture(
        file=path,
        channels=output,
        wrap_s=str(_input_value(source, "wrapS", time, "useMetadata")),
        wrap_t=str(_input_value(source, "wrapT", time, "useMetadata")),
        scale=np.array(_input_value(source, "scale", time, (1, 1, 1, 1)), dtype=np.float64),
        bias=np.array(_input_value(source, "bias", time, (0, 0, 0, 0)), dtype=np.float64),
        fallback=np.array(_input_value(source, "fallback", time, (0, 0, 0, 1)), dtype=np.float64),
        source_color_space=str(_input_value(source, "sourceColorSpace", time, _input_value(source, "isSRGB", time, "auto"))),
        name=str(source.GetPath()),
    )
    if raw and texture.source_color_space == "auto":
        texture.source_color_space = "raw"
    texture.st_primvar, texture.st_transform = st_source(source, time)
    key = (path, texture.source_color_space)
    texels = texture_means.get(key) if path else None
    if path and key not in texture_means:
        texels = texture_means[key] = image_mean(path, texture.source_color_space)
    if texels is not None:
        texture.mean = pick_channels(texels * texture.scale + texture.bias, output)
        return TextureSource(texture, str(source.GetPath()), True, fallback_authored, own is not None)
    if fallback_authored or own is None:
        texture.mean = pick_channels(texture.fallback, output)
    else:
        texture.mean = np.array(own, dtype=np.float64).reshape(-1)
    return TextureSource(texture, str(source.GetPath()), False, fallback_authored, own is not None)


def asset_file(asset):
    """A readable local file for an authored asset path (through Ar: inside a .usdz too), else the path as authored ('' for none)."""
    if asset is None or not getattr(asset, "path", ""):
        return ""
    return assets.local_file(assets.resolve(asset)) or asset.path


def pick_channels(rgba, output):
    rgba = np.asarray(rgba, dtype=np.float64)
    index = {"r": [0], "g": [1], "b": [2], "a": [3], "rgb": [0, 1, 2]}.get(output, [0, 1, 2])
    return rgba[index]


def st_source(texture, time):
    """(primvar name, 3x3 row-vector matrix) of a texture's st input: a primvar reader, maybe through a UsdTransform2d."""
    from pxr import UsdShade

    matrix = np.eye(3)
    inp = texture.GetInput("st")
    for _ in range(8):  # a chain of UsdTransform2d nodes, each applied after the one before
        attrs = _producers(inp) if inp else []
        if not attrs or not _is_output(attrs[0]):
            return "st", matrix
        node = UsdShade.Shader(attrs[0].GetPrim())
        node_id = str(node.GetIdAttr().Get())
        if node_id.startswith("UsdPrimvarReader_"):
            return str(_input_value(node, "varname", time, "st")), matrix
        if node_id != "UsdTransform2d":
            return "st", matrix
        matrix = transform2d(node, time) @ matrix  # the upstream transform is applied first
        inp = node.GetInput("in")
    return "st", matrix


def transform2d(node, time):
    """UsdTransform2d's matrix: scale, then rotate (degrees, counter-clockwise), then translate."""
    sx, sy = _input_value(node, "scale", time, (1.0, 1.0))
    angle = math.radians(float(_input_value(node, "rotation", time, 0.0)))
    tx, ty = _input_value(node, "translation", time, (0.0, 0.0))
    c, s = math.cos(angle), math.sin(angle)
    scale = np.diag([sx, sy, 1.0])
    rotate = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    translate = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [tx, ty, 1.0]])
    return scale @ rotate @ translate


def srgb_to_linear(c):
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def image_mean(path, color_space):
    """The mean RGBA of an image file, decoded to linear values as UsdUVTexture's sourceColorSpace says.

    None when OpenImageIO is missing or cannot read the file (the loader warns in one line; the image
    libraries' own lines about a damaged file are kept off the terminal).
    """
    with image_library_quiet():
        return _image_mean(path, color_space)


def _image_mean(path, color_space):
    try:
        import OpenImageIO as oiio
    except ImportError:
        return None
    if not os.path.isfile(path):
        return None
    buf = oiio.ImageBuf(path)
    spec = buf.spec()
    if buf.has_error:
        buf.geterror()  # read, so that OpenImageIO does not print it again
        return None
    eight_bit = spec.format == oiio.UINT8
    srgb = color_space == "sRGB" or (color_space == "auto" and eight_bit and spec.nchannels in (3, 4))
    srgb = srgb or (color_space == "auto" and "srgb" in str(spec.get_string_attribute("oiio:ColorSpace")).lower())
    colour_channels = 3 if spec.nchannels >= 3 else 1
    if not srgb:
        stats = oiio.ImageBufAlgo.computePixelStats(buf)
        if buf.has_error:
            buf.geterror()
            return None
        means = list(stats.avg)
    else:
        pixels = buf.get_pixels(oiio.UINT8 if eight_bit else oiio.FLOAT)
        if pixels is None or buf.has_error:
            buf.geterror()
            return None
        channels = np.ascontiguousarray(np.asarray(pixels).reshape(-1, spec.nchannels).T)
        if eight_bit:
            # a 256-entry table decodes 8-bit texels exactly, without a float copy of the image
            table = np.arange(256, dtype=np.float64) / 255.0
            decoded = srgb_to_linear(table)
            means = [float(np.bincount(channels[c], minlength=256) @ (decoded if c < colour_channels else table)) / channels.shape[1] for c in range(spec.nchannels)]
        else:
            means = [float((srgb_to_linear(channels[c]) if c < colour_channels else channels[c]).mean()) for c in range(spec.nchannels)]
    if spec.nchannels == 1:
        return np.array([means[0]] * 3 + [1.0])
    if spec.nchannels == 2:
        return np.array([means[0]] * 3 + [means[1]])
    rgba = means[:4] + [1.0] * (4 - min(len(means), 4))
    return np.array(rgba[:4])


def have_image_library():
    try:
        import OpenImageIO  # noqa: F401
    except ImportError:
        return False
    return True


def authored(values):
    """Float32 values as authored: the shortest repr that reads back the same float32 (0.05, not 0.0500000007)."""
    values = np.atleast_1d(np.asarray(values, dtype=np.float32))
    text = [np.format_float_positional(v, unique=True, trim="-") for v in values]
    return text[0] if len(text) == 1 else "(" + ", ".join(text) + ")"


def material_path(material):
    """A material's path; inside a native instance, its path in the prototype (so instances share it)."""
    if material is None:
        return None
    prim = material.GetPrim()
    return str(prim.GetPrimInPrototype().GetPath() if prim.IsInstanceProxy() else prim.GetPath())


class SurfaceShading:
    """The loader's stage reader's materials: bindings, surface sources per material, and a Scene mesh's shading."""


    def check_translucent(self):
        """Refracting surfaces in a medium: the path keeps the medium it was in (a glass in fog has fog inside)."""
        if self.translucent and (self.media or self.global_medium is not None):
            self.warn(self.translucent[0], "a refracting surface in a scene with media: a path through it stays in the medium it came from (no medium of its own inside)", "meshes", len(self.translucent))

    def bound_material(self, prim):
        if not prim:
            return None
        material, relationship = self.UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial(self.UsdShade.Tokens.full)
        if material and material.GetPrim().IsValid():
            return material
        if relationship and relationship.GetTargets():
            target = relationship.GetTargets()[0]
            mtlx = self.mtlx_material(prim, target)
            if mtlx is not None:
                return mtlx if mtlx else None
            # e.g. a material in a layer that could not be opened
            self.warn(prim, "the bound material does not exist (is its layer unreadable?): shaded as if unbound", "prims")
        return None

    def mtlx_material(self, prim, target):
        """The MaterialX material a missing binding target names through a .mtlx reference (materials.py); False when
        that document cannot be read (warned, naming the prim and the file); None when no .mtlx is referenced."""
        from .materials import MtlxMaterial, read_mtlx_document, referenced_mtlx

        candidates = referenced_mtlx(self.stage, target)
        if not candidates:
            return None
        problems = []
        for path, name in candidates:
            if path not in self.mtlx_documents:
                self.mtlx_documents[path] = read_mtlx_document(path)
            document, why = self.mtlx_documents[path]
            if document is None:
                problems.append(why)
            elif any(m.getName() == name for m in document.getMaterialNodes()):
                return MtlxMaterial(target, document, name)
        why = "; ".join(problems) if problems else f"no material {candidates[0][1]} in {', '.join(p for p, _ in candidates)}"
        self.warn(prim, f"the bound material {target} is not in its MaterialX documents ({why}): shaded as if unbound", "prims")
        return False

    def surface_sources(self, material):
        """{input: source} of a material's UsdPreviewSurface (cached per material); None for an unbound mesh."""
        if material is None:
            return None
        path = material_path(material)
        if path in self.sources:
            return self.sources[path]
        sources = self.material_sources(material)
        self.sources[path] = sources
        return sources

    def material_sources(self, material):
        """A material's sources, from the first render context whose shader is read: MaterialX (mtlx), MDL (Omniverse),
        then the universal one (UsdPreviewSurface, or MaterialX nodes authored there); 0.5 grey (warned) otherwise."""
        from . import materials

        if isinstance(material, materials.MtlxMaterial):
            return materials.mtlx_document_sources(self, material) or {"diffuseColor": Value(np.full(3, 0.5))}
        shaders = {context: material.ComputeSurfaceSource(context)[0] for context in ("mtlx", "mdl", "")}
        unknown = []
        for context, shader in shaders.items():
            if not (shader and shader.GetPrim().IsValid()):
                continue
            shader_id = str(shader.GetIdAttr().Get() or "") if shader.GetIdAttr() else ""
            if shader_id in materials.MTLX_SHADERS:
                return materials.mtlx_usd_sources(self, shader, materials.MTLX_SHADERS[shader_id])
            if shader_id == "UsdPreviewSurface":
                return self.preview_surface_sources(shader)
            name = materials.mdl_name(shader) if not shader_id else ""
            if name:
                sources = materials.omni_sources(self, shader, name)
                if sources is not None:
                    return sources
                asset = shader.GetSourceAsset("mdl")
                unknown.append((shader, f"MDL material {name} ({asset.path if asset else '?'})"))
            else:
                unknown.append((shader, f"surface shader {shader_id or 'without an id'}"))
        if unknown:
            shader, what = unknown[0]
            self.warn(shader.GetPrim(), f"{what} is not supported: 0.5 grey used", "materials")
        else:
            self.warn(material.GetPrim(), "a material without a surface shader: 0.5 grey used", "materials")
        return {"diffuseColor": Value(np.full(3, 0.5))}

    def preview_surface_sources(self, shader):
        """{input: source} of a UsdPreviewSurface: every input of its spec; what is not rendered is warned once."""
        sources = {}
        for name, default in {**SURFACE_INPUTS, **MODEL_INPUTS}.items():
            source, problem = resolve_input(shader, name, default, self.time, self.texture_means)
            if problem:
                self.warn(shader.GetPrim(), f"inputs:{name}: {problem}")
            sources[name] = source
        threshold = shader.GetInput("opacityThreshold")
        sources["opacityThreshold"] = float(threshold.Get(self.time) or 0.0) if threshold else 0.0
        for name, neutral, what in (("occlusion", 1.0, "inputs:occlusion is ignored: a path tracer finds occlusion itself"), ("displacement", 0.0, "inputs:displacement is not rendered: the surface is not displaced")):
            source = sources.pop(name)
            if not isinstance(source, Value) or np.any(source.value != neutral):
                self.warn(shader.GetPrim(), what, "materials")
        known = {*SURFACE_INPUTS, *MODEL_INPUTS, "opacityThreshold", "opacityMode"}
        others = sorted(i.GetBaseName() for i in shader.GetInputs() if i.GetBaseName() not in known and (i.GetAttr().HasAuthoredValue() or i.HasConnectedSource()))
        if others:
            self.warn(shader.GetPrim(), f"UsdPreviewSurface inputs not in its spec, not rendered: {', '.join(others)}", "materials")
        mode = shader.GetInput("opacityMode")
        if mode and str(mode.Get(self.time)) == "presence":
            self.warn(shader.GetPrim(), "opacityMode presence is rendered as transparency (refraction at ior where opacity < 1)", "materials")
        sources["model"] = "UsdPreviewSurface"
        return sources

    def evaluate(self, prim, name, source, draw, triangles, mesh, notes):
        """The stand-in constant of a surface input on these triangles; records what the kernels will need.

        ``notes`` gathers this mesh's approximations, warned once per mesh.
        """
        geometry = draw.geometry
        if isinstance(source, Value):
            return source.value
        if isinstance(source, TextureSource):
            mesh.textures[name] = source.texture
            if source.readable:
                return source.texture.mean  # looked up per hit by the kernels, in the uv set the texture reads
            if not source.texture.file:
                self.warn(source.shader, "a UsdUVTexture without a file: its fallback is used")
            else:
                stand_in = source.stand_in
                if not os.path.isfile(source.texture.file):
                    self.warn(source.shader, f"texture file {source.texture.file} not found: {stand_in} is used", "textures")
                elif not have_image_library():
                    self.warn(source.shader, "textures cannot be read without OpenImageIO (pip install warpmedia[textures]): their fallbacks (or their inputs' own values) are used", "textures")
                else:
                    self.warn(source.shader, f"texture file {source.texture.file} cannot be read: {stand_in} is used", "textures")
            return source.texture.mean
        if isinstance(source, PrimvarSource):
            read = geometry.primvars.get(source.name)
            if read is None and source.name == "displayColor" and draw.inherited_color is not None:
                return np.array(draw.inherited_color)
            if read is None:
                return source.fallback
            values, indices, interpolation = read
            if source.name == "displayColor" and values.shape[1] == 3:
                mesh.colors, mesh.color_indices = values, indices[triangles]
            elif source.name == "displayOpacity" and values.shape[1] == 1:
                mesh.opacities, mesh.opacity_indices = values, indices[triangles]
            if interpolation == "constant":
                return values[0]
            if mesh.colors is not None and name == "diffuseColor" and source.name == "displayColor":
                return values[indices[triangles]].reshape(-1, values.shape[1]).mean(axis=0)  # shaded per corner
            word = {"uniform": "per-face", "vertex": "per-vertex", "varying": "per-vertex", "faceVarying": "per-corner"}[interpolation]
            notes.add(f"{word} {source.name} averaged per mesh until textured shading lands")
            return values[indices[triangles]].reshape(-1, values.shape[1]).mean(axis=0)
        return None

    def shade(self, mesh, draw, material, triangles):
        """Set a Scene.Mesh's albedo, emission, opacity and shading records from its material (or displayColor)."""
        prim = draw.prim
        sources = self.surface_sources(material)
        if sources is None:  # an unbound mesh shows its displayColor
            sources = {"diffuseColor": PrimvarSource("displayColor", np.full(3, 0.5), ""), "opacity": PrimvarSource("displayOpacity", np.ones(1), "")}
        notes = set()
        albedo = self.evaluate(prim, "diffuseColor", sources.get("diffuseColor", Value(np.full(3, 0.5))), draw, triangles, mesh, notes)
        emission = self.evaluate(prim, "emissiveColor", sources.get("emissiveColor", Value(np.zeros(3))), draw, triangles, mesh, notes)
        opacity = self.evaluate(prim, "opacity", sources.get("opacity", Value(np.ones(1))), draw, triangles, mesh, notes)
        for note in sorted(notes):
            self.warn(prim, note, "meshes", mesh.instances)
        mesh.albedo = np.clip(np.broadcast_to(np.asarray(albedo, dtype=np.float64), (3,)), 0.0, 1.0)
        mesh.emission = np.broadcast_to(np.asarray(emission, dtype=np.float64), (3,)).copy()
        if np.any(mesh.emission < 0):
            raise self.error(prim if material is None else material.GetPrim(), f"emissiveColor must be non-negative, got {authored(mesh.emission)}")
        mesh.opacity = float(np.asarray(opacity, dtype=np.float64).reshape(-1)[0])
        mesh.opacity_threshold = float(sources.get("opacityThreshold", 0.0))
        varying_opacity = "opacity" in mesh.textures or isinstance(sources.get("opacity"), PrimvarSource) and draw.geometry.primvars.get("displayOpacity") is not None
        where = prim if material is None else material.GetPrim()
        if mesh.opacity_threshold > 0 and varying_opacity and "opacity" not in mesh.textures:
            self.warn(where, "opacity cut-outs from a primvar (displayOpacity) are not supported: its mean opacity is used", "meshes", mesh.instances)
        if "model" in sources:
            model_notes = set()
            mesh.surface = self.surface_model(prim, where, sources, draw, triangles, mesh, model_notes)
            for note in sorted(model_notes - notes):
                self.warn(prim, note, "meshes", mesh.instances)
        elif mesh.opacity_threshold <= 0 and (mesh.opacity < 1 or varying_opacity):
            self.warn(where, "partial opacity without a surface model (displayColor alone) is not rendered: opaque", "meshes", mesh.instances)

    def surface_model(self, prim, where, sources, draw, triangles, mesh, notes):
        """The SurfaceModel of a mesh from its material's sources (UsdPreviewSurface's names; MDL and MaterialX mapped to them)."""
        from ..scene.model import SurfaceModel

        def value(name, default):
            source = sources.get(name, Value(np.array(default, dtype=np.float64).reshape(-1)))
            v = self.evaluate(prim, name, source, draw, triangles, mesh, notes)
            if name in mesh.textures and name not in PER_HIT_TEXTURES:
                del mesh.textures[name]
                self.warn(where, f"a texture on inputs:{name} is not looked up per hit: its mean is used", "materials", mesh.instances)
            return np.asarray(v, dtype=np.float64).reshape(-1)

        specular_workflow = int(value("useSpecularWorkflow", 0)[0]) != 0
        ior = float(value("ior", 1.5)[0])
        model = SurfaceModel(
            specular=True,
            workflow="specular" if specular_workflow else "metallic",
            metallic=float(value("metallic", 0.0)[0]),
            roughness=float(np.clip(value("roughness", 0.5)[0], 0.0, 1.0)),
            specular_color=np.broadcast_to(value("specularColor", (0.0, 0.0, 0.0)) if specular_workflow else value("specularWeight", (1.0, 1.0, 1.0)), (3,)),
            ior=ior,
            coat=float(np.clip(value("clearcoat", 0.0)[0], 0.0, 1.0)),
            coat_roughness=float(np.clip(value("clearcoatRoughness", 0.01)[0], 0.0, 1.0)),
            coat_ior=float(value("coatIor", ior)[0]),
            tint=np.broadcast_to(value("transmissionColor", (1.0, 1.0, 1.0)), (3,)),
        )
        if model.ior <= 0:
            model.ior = 1.0 + 1e-4  # ior 0 is the spec's way to make F0 = F90; (1 - 1)/(1 + 1) = 0 is the nearest the model has
        value("normal", (0.0, 0.0, 1.0))  # a normal map is looked up per hit (mesh.textures["normal"])
        if "transmission" in sources:
            model.transmission = float(np.clip(value("transmission", 0.0)[0], 0.0, 1.0))
        elif mesh.opacity_threshold <= 0:
            model.transmission = float(np.clip(1.0 - mesh.opacity, 0.0, 1.0))
            if "opacity" in mesh.textures:
                model.transmission = float(np.clip(1.0 - mesh.opacity, 0.0, 1.0))  # the texture's mean stands in for light selection
        double_sided = self.UsdGeom.Gprim(prim).GetDoubleSidedAttr().Get() if prim.IsA(self.UsdGeom.Gprim) else False
        thin = sources.get("thinWalled")
        model.thin = bool(thin.value[0]) if isinstance(thin, Value) else bool(double_sided)
        if model.transmission > 0 or "opacity" in mesh.textures and mesh.opacity_threshold <= 0:
            self.translucent.append(str(prim.GetPath()))
        return model
