"""The big tools' materials mapped to the surface model: Omniverse's MDL materials and MaterialX surfaces.

Each is read by its documented parameters into the sources the loader's
UsdPreviewSurface path takes (``shading.py``: diffuseColor, metallic,
roughness, ...; plus ``specularWeight``, ``transmission``,
``transmissionColor``, ``coatIor`` and ``thinWalled``, which
UsdPreviewSurface has not): one model, ``kernels/bsdf.py``.

- OmniPBR, OmniGlass and OmniSurface (``info:mdl:sourceAsset:subIdentifier``),
  their inputs as Omniverse authors them: values, and textures as asset-valued
  inputs with a ``colorSpace``;
- MaterialX ``standard_surface`` and ``open_pbr_surface``: shader prims of id
  ``ND_standard_surface_surfaceshader`` / ``ND_open_pbr_surface_surfaceshader``
  authored in USD (``outputs:mtlx:surface``), their textures ``ND_image_*`` /
  ``ND_tiledimage_*`` nodes; and the same nodes in a ``.mtlx`` document that a
  USD prim references (usd-core has no MaterialX file format plugin, so such a
  reference composes nothing and the binding's target is missing: the loader
  reads the document with the ``materialx`` package, the ``materialx`` extra).

An input that the model has no place for, authored away from its neutral
value, is named once per material kind with a count ("dropped"); an
approximation is warned the same way.
"""

import math
import os

import numpy as np

from ..scene.model import Texture

# MDL material (sub-identifier) -> its mapping below
OMNI_MATERIALS = ("OmniPBR", "OmniPBR_ClearCoat", "OmniGlass", "OmniSurface", "OmniSurfaceBase", "OmniSurfaceLite")
MTLX_SHADERS = {"ND_standard_surface_surfaceshader": "standard_surface", "ND_open_pbr_surface_surfaceshader": "open_pbr_surface"}

# the layered models' parameter names: role -> (name, default)
STANDARD_SURFACE = {
    "base": ("base", 1.0), "base_color": ("base_color", (0.8, 0.8, 0.8)), "metalness": ("metalness", 0.0),
    "specular": ("specular", 1.0), "specular_color": ("specular_color", (1.0, 1.0, 1.0)), "roughness": ("specular_roughness", 0.2),
    "ior": ("specular_IOR", 1.5), "transmission": ("transmission", 0.0), "transmission_color": ("transmission_color", (1.0, 1.0, 1.0)),
    "coat": ("coat", 0.0), "coat_roughness": ("coat_roughness", 0.1), "coat_ior": ("coat_IOR", 1.5),
    "emission": ("emission", 0.0), "emission_color": ("emission_color", (1.0, 1.0, 1.0)),
    "thin_walled": ("thin_walled", False), "opacity": ("opacity", (1.0, 1.0, 1.0)), "normal": ("normal", None),
}
# inputs of the model the surface model has no place for, with their neutral values
STANDARD_SURFACE_NEUTRAL = {
    "diffuse_roughness": 0.0, "specular_anisotropy": 0.0, "specular_rotation": 0.0, "transmission_depth": 0.0,
    "transmission_scatter": (0.0, 0.0, 0.0), "transmission_scatter_anisotropy": 0.0, "transmission_dispersion": 0.0,
    "transmission_extra_roughness": 0.0, "subsurface": 0.0, "sheen": 0.0, "coat_color": (1.0, 1.0, 1.0), "coat_anisotropy": 0.0,
    "coat_rotation": 0.0, "coat_affect_color": 0.0, "coat_affect_roughness": 0.0, "thin_film_thickness": 0.0,
}
STANDARD_SURFACE_IGNORED = ("subsurface_color", "subsurface_radius", "subsurface_scale", "subsurface_anisotropy", "sheen_color", "sheen_roughness",
                            "thin_film_IOR", "coat_normal", "tangent")
OPEN_PBR = {
    "base": ("base_weight", 1.0), "base_color": ("base_color", (0.8, 0.8, 0.8)), "metalness": ("base_metalness", 0.0),
    "specular": ("specular_weight", 1.0), "specular_color": ("specular_color", (1.0, 1.0, 1.0)), "roughness": ("specular_roughness", 0.3),
    "ior": ("specular_ior", 1.5), "transmission": ("transmission_weight", 0.0), "transmission_color": ("transmission_color", (1.0, 1.0, 1.0)),
    "coat": ("coat_weight", 0.0), "coat_roughness": ("coat_roughness", 0.0), "coat_ior": ("coat_ior", 1.6),
    "emission": ("emission_luminance", 0.0), "emission_color": ("emission_color", (1.0, 1.0, 1.0)),
    "thin_walled": ("geometry_thin_walled", False), "opacity": ("geometry_opacity", 1.0), "normal": ("geometry_normal", None),
}
OPEN_PBR_NEUTRAL = {
    "base_diffuse_roughness": 0.0, "specular_roughness_anisotropy": 0.0, "transmission_depth": 0.0, "transmission_scatter": (0.0, 0.0, 0.0),
    "transmission_scatter_anisotropy": 0.0, "transmission_dispersion_scale": 0.0, "subsurface_weight": 0.0, "fuzz_weight": 0.0,
    "coat_color": (1.0, 1.0, 1.0), "coat_roughness_anisotropy": 0.0, "coat_darkening": 1.0, "thin_film_weight": 0.0,
}
OPEN_PBR_IGNORED = ("subsurface_color", "subsurface_radius", "subsurface_radius_scale", "subsurface_scatter_anisotropy", "fuzz_color", "fuzz_roughness",
                    "thin_film_thickness", "thin_film_ior", "transmission_dispersion_abbe_number", "specular_weight_anisotropy",
                    "geometry_coat_normal", "geometry_tangent", "geometry_coat_tangent", "coat_ior_level", "specular_ior_level")
OMNI_SURFACE = {
    "base": ("diffuse_reflection_weight", 0.8), "base_color": ("diffuse_reflection_color", (1.0, 1.0, 1.0)), "metalness": ("metalness", 0.0),
    "specular": ("specular_reflection_weight", 1.0), "specular_color": ("specular_reflection_color", (1.0, 1.0, 1.0)),
    "roughness": ("specular_reflection_roughness", 0.2), "ior": ("specular_reflection_ior", 1.5),
    "transmission": ("specular_transmission_weight", 0.0), "transmission_color": ("specular_transmission_color", (1.0, 1.0, 1.0)),
    "coat": ("coat_weight", 0.0), "coat_roughness": ("coat_roughness", 0.1), "coat_ior": ("coat_ior", 1.5),
    "emission": ("emission_weight", 0.0), "emission_color": ("emission_color", (1.0, 1.0, 1.0)),
    "thin_walled": ("thin_walled", False), "opacity": ("geometry_opacity", 1.0), "normal": ("geometry_normal", None),
}
OMNI_SURFACE_NEUTRAL = {
    "diffuse_reflection_roughness": 0.0, "specular_reflection_anisotropy": 0.0, "specular_transmission_scatter_depth": 0.0,
    "specular_transmission_scatter_color": (0.0, 0.0, 0.0), "subsurface_weight": 0.0, "sheen_weight": 0.0, "coat_color": (1.0, 1.0, 1.0),
    "coat_affect_color": 0.0, "coat_affect_roughness": 0.0, "thin_film_thickness": 0.0, "diffuse_transmission_weight": 0.0,
}
OMNI_SURFACE_IGNORED = ("emission_intensity", "emission_mode", "enable_opacity", "geometry_opacity_threshold", "specular_reflection_ior_preset",
                        "emission_use_temperature", "emission_temperature")
LAYERED = {"standard_surface": (STANDARD_SURFACE, STANDARD_SURFACE_NEUTRAL, STANDARD_SURFACE_IGNORED),
           "open_pbr_surface": (OPEN_PBR, OPEN_PBR_NEUTRAL, OPEN_PBR_IGNORED),
           "OmniSurface": (OMNI_SURFACE, OMNI_SURFACE_NEUTRAL, OMNI_SURFACE_IGNORED)}

# OmniPBR's and OmniGlass's inputs that are read, and those that change nothing at their neutral values
OMNI_PBR_READ = (
    "diffuse_color_constant", "diffuse_texture", "diffuse_tint", "albedo_brightness", "reflection_roughness_constant",
    "reflection_roughness_texture_influence", "reflectionroughness_texture", "metallic_constant", "metallic_texture_influence", "metallic_texture",
    "specular_level", "enable_ORM_texture", "ORM_texture", "enable_emission", "emissive_color", "emissive_color_texture", "emissive_intensity",
    "enable_opacity", "opacity_constant", "opacity_texture", "enable_opacity_texture", "opacity_threshold", "opacity_mode", "normalmap_texture",
    "texture_translate", "texture_rotate", "texture_scale", "ao_strength", "ao_texture", "ao_to_diffuse",
)
OMNI_PBR_NEUTRAL = {"albedo_desaturation": 0.0, "albedo_add": 0.0, "bump_factor": 1.0, "project_uvw": False, "world_or_object": False,
                    "uv_space_index": 0, "detail_bump_factor": 0.3, "enable_clearcoat": False, "emissive_mask_texture": None, "detail_texture": None,
                    "detail_normalmap_texture": None}
OMNI_GLASS_READ = (
    "glass_color", "glass_color_texture", "frosting_roughness", "roughness_texture_influence", "roughness_texture", "glass_ior", "thin_walled",
    "reflection_color", "reflection_color_texture", "normal_map_texture", "enable_opacity", "cutout_opacity", "cutout_opacity_texture",
    "texture_translate", "texture_rotate", "texture_scale", "depth",
)
OMNI_GLASS_NEUTRAL = {"normal_map_strength": 1.0, "project_uvw": False, "world_or_object": False, "uv_space_index": 0,
                      "geometry_normal_roughness_strength": 1.0, "flip_tangent_u": False, "flip_tangent_v": True}


def value_source(v):
    from .shading import Value

    return Value(np.array(v, dtype=np.float64).reshape(-1))


def scaled(source, factor, warn):
    """A source times a constant (a texture's scale and bias take it); None stays None."""
    from .shading import TextureSource, Value

    factor = np.asarray(factor, dtype=np.float64).reshape(-1)
    if isinstance(source, Value):
        return value_source(source.value * factor if len(factor) == len(source.value) or len(factor) == 1 or len(source.value) == 1 else source.value)
    if isinstance(source, TextureSource):
        t = source.texture
        f4 = np.ones(4)
        f4[:3] = np.broadcast_to(factor, 3) if len(factor) in (1, 3) else 1.0
        t.scale, t.bias = t.scale * f4, t.bias * f4
        if t.mean is not None:
            t.mean = np.asarray(t.mean) * (np.broadcast_to(factor, np.shape(t.mean)) if len(factor) in (1, len(t.mean)) else 1.0)
        return source
    return source


def product(a, b, warn, what):
    """The product of two sources: a texture times a constant exactly, two textures as the first times the second's mean (warned)."""
    from .shading import TextureSource, Value

    if isinstance(b, Value):
        return scaled(a, b.value, warn)
    if isinstance(a, Value):
        return scaled(b, a.value, warn)
    if isinstance(a, TextureSource) and isinstance(b, TextureSource):
        warn(f"{what}: two textures multiplied: the first times the second's mean")
        return scaled(a, b.texture.mean if b.texture.mean is not None else 1.0, warn)
    return a


def lerp_texture(constant, texture, influence):
    """mix(constant, texture, influence) as a texture's scale and bias (OmniPBR's *_texture_influence)."""
    from .shading import TextureSource

    if not isinstance(texture, TextureSource) or influence <= 0:
        return constant
    c = float(np.asarray(constant.value).reshape(-1)[0])
    t = texture.texture
    t.scale, t.bias = t.scale * influence, t.bias * influence + np.full(4, (1.0 - influence) * c)
    if t.mean is not None:
        t.mean = np.asarray(t.mean) * influence + (1.0 - influence) * c
    return texture


def layered_sources(model, get, warn):
    """Sources of a Standard Surface-like model (standard_surface, open_pbr_surface, OmniSurface) for the surface model."""
    names, neutral, ignored = LAYERED[model]

    def read(role):
        name, default = names[role]
        source = get(name)
        return (value_source(default) if default is not None else None) if source is None else source

    sources = {"model": model}
    sources["diffuseColor"] = product(read("base"), read("base_color"), warn, "base")
    sources["metallic"] = read("metalness")
    sources["roughness"] = read("roughness")
    sources["specularWeight"] = product(read("specular"), read("specular_color"), warn, "specular")
    sources["ior"] = read("ior")
    sources["transmission"] = read("transmission")
    sources["transmissionColor"] = read("transmission_color")
    sources["clearcoat"] = read("coat")
    sources["clearcoatRoughness"] = read("coat_roughness")
    sources["coatIor"] = read("coat_ior")
    emission = product(read("emission"), read("emission_color"), warn, "emission")
    if model == "OmniSurface":
        intensity = get("emission_intensity")
        mode = get("emission_mode")
        factor = float(intensity.value[0]) if intensity is not None and hasattr(intensity, "value") else 1.0
        if mode is None or "lx" in str(getattr(mode, "text", "emission_lx")):
            factor /= math.pi  # lux (radiant exitance) over pi is radiance
        emission = scaled(emission, factor, warn)
    sources["emissiveColor"] = emission
    thin = read("thin_walled")
    sources["thinWalled"] = thin
    opacity = read("opacity")
    if opacity is not None and hasattr(opacity, "value") and np.any(np.asarray(opacity.value) < 1):
        warn("a fractional opacity (presence) is rendered as a thin sheet's transmission: its reflection stays")
        sources["transmission"] = value_source(1.0 - float(np.mean(opacity.value)))
        sources["thinWalled"] = value_source(1.0)
    normal = read("normal")
    if normal is not None:
        sources["normal"] = normal
    return sources


def omni_pbr_sources(get, warn, clearcoat=False):
    """OmniPBR by its documented parameters (OmniPBR.mdl): albedo x tint x brightness, roughness and metallic
    mixed with their textures by their influences (or from an ORM texture's G and B), specular_level 0.5 is F0 0.04,
    emission color x intensity (nits) when enabled, opacity a cut-out over its threshold."""
    def read(name, default):
        source = get(name)
        return value_source(default) if source is None else source

    sources = {"model": "OmniPBR"}
    albedo = get("diffuse_texture") or read("diffuse_color_constant", (0.2, 0.2, 0.2))
    albedo = product(albedo, read("diffuse_tint", (1.0, 1.0, 1.0)), warn, "diffuse_tint")
    sources["diffuseColor"] = scaled(albedo, read("albedo_brightness", 1.0).value, warn)
    orm = get("ORM_texture") if bool(read("enable_ORM_texture", False).value[0]) else None
    roughness_tex = get("reflectionroughness_texture")
    metallic_tex = get("metallic_texture")
    if orm is not None:
        roughness_tex, metallic_tex = channel_of(orm, "g"), channel_of(orm, "b")
    sources["roughness"] = lerp_texture(read("reflection_roughness_constant", 0.5), roughness_tex, float(read("reflection_roughness_texture_influence", 0.0).value[0]))
    sources["metallic"] = lerp_texture(read("metallic_constant", 0.0), metallic_tex, float(read("metallic_texture_influence", 0.0).value[0]))
    sources["specularWeight"] = value_source(float(read("specular_level", 0.5).value[0]) / 0.5)
    if bool(read("enable_emission", False).value[0]):
        color = get("emissive_color_texture") or read("emissive_color", (1.0, 0.1, 0.1))
        sources["emissiveColor"] = scaled(color, read("emissive_intensity", 40.0).value, warn)
    if bool(read("enable_opacity", False).value[0]):
        opacity = get("opacity_texture") if bool(read("enable_opacity_texture", False).value[0]) else None
        sources["opacity"] = channel_of(opacity, "r") if opacity is not None else read("opacity_constant", 1.0)
        threshold = float(read("opacity_threshold", 0.0).value[0])
        sources["opacityThreshold"] = threshold
        if threshold <= 0:
            warn("OmniPBR's fractional opacity (a presence) is rendered as a thin sheet's transmission: its reflection stays")
            sources["thinWalled"] = value_source(1.0)
    normal = get("normalmap_texture")
    if normal is not None:
        sources["normal"] = normal_map(normal)
    return sources


def omni_glass_sources(get, warn):
    """OmniGlass by its documented parameters (OmniGlass.mdl): a dielectric that refracts at glass_ior, its
    reflection tinted reflection_color and rough by frosting_roughness, its transmission tinted glass_color."""
    def read(name, default):
        source = get(name)
        return value_source(default) if source is None else source

    sources = {"model": "OmniGlass", "diffuseColor": value_source((1.0, 1.0, 1.0)), "metallic": value_source(0.0), "transmission": value_source(1.0)}
    sources["roughness"] = lerp_texture(read("frosting_roughness", 0.0), get("roughness_texture"), float(read("roughness_texture_influence", 1.0).value[0]))
    if not isinstance(sources["roughness"], type(value_source(0))) or float(np.asarray(sources["roughness"].value)[0]) > 0:
        warn("frosted (rough) glass: its reflection is rough, its transmission smooth")
    sources["ior"] = read("glass_ior", 1.491)
    sources["coatIor"] = sources["ior"]
    sources["transmissionColor"] = get("glass_color_texture") or read("glass_color", (1.0, 1.0, 1.0))
    color = sources["transmissionColor"]
    if not hasattr(color, "value") or np.any(np.asarray(color.value) != 1.0):
        warn("glass_color tints the surface's transmission (OmniGlass absorbs it over depth inside the glass)")
    sources["specularWeight"] = get("reflection_color_texture") or read("reflection_color", (1.0, 1.0, 1.0))
    sources["thinWalled"] = read("thin_walled", False)
    if bool(read("enable_opacity", False).value[0]):
        sources["opacity"] = get("cutout_opacity_texture") or read("cutout_opacity", 1.0)
        sources["opacityThreshold"] = 0.5
        warn("OmniGlass's cutout opacity is a cut-out at 0.5")
    normal = get("normal_map_texture")
    if normal is not None:
        sources["normal"] = normal_map(normal)
    return sources


def channel_of(source, channel):
    from .shading import TextureSource, pick_channels

    if isinstance(source, TextureSource):
        source.texture.channels = channel
        if source.texture.mean is not None and len(np.atleast_1d(source.texture.mean)) >= 3:
            rgba = np.ones(4)
            rgba[:3] = np.asarray(source.texture.mean)[:3]
            source.texture.mean = pick_channels(rgba, channel)
    return source


def normal_map(source):
    """A texture of a tangent-space normal map stored in [0, 1]: scale 2 and bias -1 bring it to [-1, 1]."""
    from .shading import TextureSource

    if isinstance(source, TextureSource):
        t = source.texture
        t.scale, t.bias = t.scale * np.array([2.0, 2.0, 2.0, 1.0]), t.bias * np.array([2.0, 2.0, 2.0, 1.0]) + np.array([-1.0, -1.0, -1.0, 0.0])
        if t.source_color_space == "auto":
            t.source_color_space = "raw"
    return source


def mdl_name(shader):
    """The MDL material's name of an Omniverse shader (its sourceAsset's sub-identifier, else the .mdl file's stem)."""
    sub = shader.GetSourceAssetSubIdentifier("mdl")
    if sub:
        return str(sub)
    asset = shader.GetSourceAsset("mdl")
    return os.path.splitext(os.path.basename(asset.path))[0] if asset and asset.path else ""


class UsdInputs:
    """A USD shader's inputs as sources: values, connections the loader resolves (UsdUVTexture, primvar readers,
    MaterialX image nodes) and MDL's asset-valued texture inputs. ``used`` gathers what was read."""

    def __init__(self, reader, shader):
        self.reader, self.shader, self.used = reader, shader, set()

    def __call__(self, name):
        from .shading import resolve_input

        inp = self.shader.GetInput(name)
        self.used.add(name)
        if not inp:
            return None
        if inp.HasConnectedSource():
            source_prim = inp.GetConnectedSources()[0][0].source.GetPrim() if inp.GetConnectedSources()[0] else None
            shader_id = str(self.reader.UsdShade.Shader(source_prim).GetIdAttr().Get() or "") if source_prim else ""
            if shader_id.startswith(("ND_image_", "ND_tiledimage_")):
                return mtlx_usd_image(self.reader, self.reader.UsdShade.Shader(source_prim), name)
            if shader_id.startswith("ND_normalmap"):
                upstream = UsdInputs(self.reader, self.reader.UsdShade.Shader(source_prim))("in")
                return normal_map(upstream) if upstream is not None else None
            source, problem = resolve_input(self.shader, name, 0.0, self.reader.time, self.reader.texture_means)
            if problem:
                self.reader.warn(self.shader.GetPrim(), f"inputs:{name}: {problem}")
                return None
            return source
        value = inp.Get(self.reader.time)
        if value is None:
            return None
        if hasattr(value, "path"):  # an MDL texture: an asset-valued input with a colorSpace
            if not value.path:
                return None
            space = str(inp.GetAttr().GetColorSpace() or "auto") if hasattr(inp.GetAttr(), "GetColorSpace") else "auto"
            return asset_texture(self.reader, self.shader, name, value, space, "rgb")
        if isinstance(value, str):
            return Text(value)
        return value_source(value)


class Text:
    """A token- or string-valued input (an enum)."""

    def __init__(self, text):
        self.text = text


def asset_texture(reader, shader, name, asset, color_space, channels):
    """A TextureSource for a file named by an asset-valued input (MDL), read through the resolver, in the st set."""
    from .shading import TextureSource, asset_file, image_mean, pick_channels

    path = asset_file(asset)
    space = {"sRGB": "sRGB", "raw": "raw"}.get(color_space, "auto")
    texture = Texture(file=path, channels=channels, wrap_s="repeat", wrap_t="repeat", source_color_space=space, name=f"{shader.GetPath()}.inputs:{name}")
    key = (path, space)
    if key not in reader.texture_means:
        reader.texture_means[key] = image_mean(path, space) if path and os.path.isfile(path) else None
    texels = reader.texture_means[key]
    if texels is not None:
        texture.mean = pick_channels(texels, channels)
    else:
        texture.mean = np.array([0.0, 0.0, 0.0]) if channels == "rgb" else np.array([0.0])
    return TextureSource(texture, str(shader.GetPath()), texels is not None, False, False)


def mtlx_usd_image(reader, node, name):
    """A MaterialX image / tiledimage node authored in USD as a texture (file, default, address modes, uvtiling)."""
    get = UsdInputs(reader, node)
    asset = node.GetInput("file").Get(reader.time) if node.GetInput("file") else None
    if asset is None or not asset.path:
        return None
    space = str(node.GetInput("file").GetAttr().GetColorSpace() or "auto")
    source = asset_texture(reader, node, name, asset, space, "rgb" if "color" in str(node.GetIdAttr().Get()) or "vector3" in str(node.GetIdAttr().Get()) else "r")
    image_options(source.texture, get)
    return source


# MaterialX's address modes as UsdUVTexture's wrap modes
ADDRESS_MODES = {"periodic": "repeat", "clamp": "clamp", "mirror": "mirror", "constant": "black"}


def image_options(texture, get):
    """A MaterialX image node's uaddressmode, vaddressmode and uvtiling (its inputs read by ``get``) set on a Texture."""
    for attr, axis in (("uaddressmode", "wrap_s"), ("vaddressmode", "wrap_t")):
        mode = get(attr)
        if isinstance(mode, Text):
            setattr(texture, axis, ADDRESS_MODES.get(mode.text, "repeat"))
    tiling = get("uvtiling")
    if tiling is not None and hasattr(tiling, "value"):
        texture.st_transform = np.diag([float(tiling.value[0]), float(tiling.value[1]), 1.0])


def omni_sources(reader, shader, name):
    """The surface model's sources of an Omniverse MDL material, or None for an MDL material not read here."""
    get = UsdInputs(reader, shader)
    where = shader.GetPrim()

    def warn(message):
        reader.warn(where, f"{name}: {message}", "materials")

    if name in ("OmniPBR", "OmniPBR_ClearCoat"):
        sources = omni_pbr_sources(get, warn)
        read, neutral = OMNI_PBR_READ, OMNI_PBR_NEUTRAL
    elif name == "OmniGlass":
        sources = omni_glass_sources(get, warn)
        read, neutral = OMNI_GLASS_READ, OMNI_GLASS_NEUTRAL
    elif name in ("OmniSurface", "OmniSurfaceBase", "OmniSurfaceLite"):
        sources = layered_sources("OmniSurface", get, warn)
        names, neutral, ignored = LAYERED["OmniSurface"]
        read = tuple(n for n, _ in names.values()) + ignored
    else:
        return None
    transform = uv_transform(get)
    if transform is not None:
        for source in sources.values():
            if hasattr(source, "texture"):
                source.texture.st_transform = transform @ source.texture.st_transform
    dropped(reader, where, name, shader_inputs(shader), read, neutral, get)
    return sources


def uv_transform(get):
    """OmniPBR's texture_scale, texture_rotate (degrees) and texture_translate as a UsdTransform2d matrix, or None."""
    from .shading import Value

    scale, rotate, translate = get("texture_scale"), get("texture_rotate"), get("texture_translate")
    if not any(isinstance(s, Value) for s in (scale, rotate, translate)):
        return None
    sx, sy = scale.value[:2] if isinstance(scale, Value) else (1.0, 1.0)
    angle = math.radians(float(rotate.value[0])) if isinstance(rotate, Value) else 0.0
    tx, ty = translate.value[:2] if isinstance(translate, Value) else (0.0, 0.0)
    c, s = math.cos(angle), math.sin(angle)
    return np.diag([sx, sy, 1.0]) @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [tx, ty, 1.0]])


def shader_inputs(shader):
    return [inp.GetBaseName() for inp in shader.GetInputs() if inp.GetAttr().HasAuthoredValue() or inp.HasConnectedSource()]


def dropped(reader, where, model, authored, read, neutral, get):
    """Warn once (per material kind, with a count) of the authored inputs the mapping has no place for."""
    from .shading import Value

    names = []
    for name in authored:
        if name in read:
            continue
        if name in neutral:
            source = get(name)
            n = neutral[name]
            if source is None or (isinstance(source, Value) and n is not None and np.allclose(source.value, np.asarray(n, dtype=np.float64).reshape(-1))):
                continue
        names.append(name)
    if names:
        reader.warn(where, f"{model} inputs not rendered: {', '.join(sorted(names))}", "materials")


def mtlx_usd_sources(reader, shader, model):
    """The sources of a MaterialX standard_surface / open_pbr_surface shader authored in USD."""
    get = UsdInputs(reader, shader)
    where = shader.GetPrim()

    def warn(message):
        reader.warn(where, f"{model}: {message}", "materials")

    sources = layered_sources(model, get, warn)
    names, neutral, ignored = LAYERED[model]
    dropped(reader, where, model, shader_inputs(shader), tuple(n for n, _ in names.values()) + ignored, neutral, get)
    return sources


# -- MaterialX documents (.mtlx) ----------------------------------------------------------


class MtlxMaterial:
    """A material of a .mtlx document that a USD prim references: what the loader needs of a UsdShade.Material."""

    def __init__(self, path, document, name):
        self.path, self.document, self.name = path, document, name

    def GetPrim(self):
        return _MtlxPrim(self.path)

    def GetVolumeOutputs(self):
        return []

    def ComputeSurfaceSource(self, context=""):
        return (_NoShader(), "", None)


class _MtlxPrim:
    def __init__(self, path):
        self.path = path

    def GetPath(self):
        return self.path

    def GetName(self):
        return str(self.path).rsplit("/", 1)[-1]

    def IsInstanceProxy(self):
        return False


class _NoShader:
    def __bool__(self):
        return False

    def GetPath(self):
        return ""


def referenced_mtlx(stage, target):
    """[(document file, material name)] for a binding target under a prim that references .mtlx documents (empty: none).

    usdMtlx composes a document's materials at /MaterialX/Materials/<name>: a reference to
    that path (or to /MaterialX) names the materials under the referencing prim; each
    referenced document is a candidate, in the order the references are listed.
    """
    from . import assets

    found = []
    path = target
    while not path.IsAbsoluteRootPath() and not found:
        prim = stage.GetPrimAtPath(path)
        if prim:
            for spec in prim.GetPrimStack():
                refs = spec.referenceList
                for ref in list(refs.prependedItems) + list(refs.explicitItems) + list(refs.appendedItems) + list(refs.addedItems):
                    if not ref.assetPath.lower().endswith(".mtlx"):
                        continue
                    name = str(target.MakeRelativePath(path)).split("/")[-1]
                    local = assets.local_file(assets.resolve(ref.assetPath, anchor=spec.layer))
                    found.append((local or ref.assetPath, name))
        path = path.GetParentPath()
    return found


def read_mtlx_document(path):
    """A MaterialX document read with its standard libraries' definitions, or (None, why)."""
    try:
        import MaterialX as mx
    except ImportError:
        return None, "MaterialX documents need the materialx package (pip install warpmedia[materialx])"
    if not os.path.isfile(path):
        return None, f"{path} not found"
    doc = mx.createDocument()
    try:
        mx.readFromXmlFile(doc, path)
    except Exception as e:  # MaterialX raises its own ExceptionParseError, and others for bad XML
        return None, f"{path} does not parse: {' '.join(str(e).split())}"
    return doc, None


class MtlxInputs:
    """A MaterialX shader node's inputs as sources: values and image / tiledimage / normalmap nodes (files relative to the document)."""

    def __init__(self, reader, node, folder, where):
        self.reader, self.node, self.folder, self.where = reader, node, folder, where

    def __call__(self, name):
        inp = self.node.getInput(name)
        if inp is None:
            return None
        upstream = mtlx_upstream(inp)
        if upstream is not None:
            return self.node_source(upstream, name)
        if inp.getInterfaceName():
            return None
        value = inp.getValue()
        if value is None:
            return None
        if isinstance(value, str):
            return Text(value)
        if isinstance(value, bool):
            return value_source(float(value))
        try:
            return value_source(list(value.asTuple()) if hasattr(value, "asTuple") else value)
        except (TypeError, ValueError):
            return None

    def node_source(self, node, name):
        category = node.getCategory()
        if category in ("image", "tiledimage"):
            file_input = node.getInput("file")
            if file_input is None:
                return None
            path = file_input.getResolvedValueString()
            local = path if os.path.isabs(path) else os.path.join(self.folder, path)
            space = file_input.getColorSpace() or node.getActiveColorSpace() or "auto"
            space = "raw" if space == "raw" else ("sRGB" if "srgb" in space.lower() else "auto")
            texture = _file_texture(self.reader, local, space, "rgb" if node.getType() in ("color3", "color4", "vector3") else "r", f"{self.where}:{node.getName()}")
            image_options(texture.texture, MtlxInputs(self.reader, node, self.folder, self.where))
            return texture
        if category == "normalmap":
            inp = node.getInput("in")
            upstream = mtlx_upstream(inp) if inp is not None else None
            return normal_map(self.node_source(upstream, name)) if upstream is not None else None
        self.reader.warn(self.where, f"inputs:{name}: MaterialX {category} nodes are not supported: the default is used", "materials")
        return None


def mtlx_upstream(inp):
    """The node an input reads: directly, or through a nodegraph's output."""
    node = inp.getConnectedNode()
    if node is not None:
        return node
    graph_name, output_name = inp.getNodeGraphString(), inp.getOutputString()
    if graph_name:
        graph = inp.getDocument().getNodeGraph(graph_name)
        output = graph.getOutput(output_name) if graph is not None and output_name else None
        if graph is not None and output is None and graph.getOutputs():
            output = graph.getOutputs()[0]
        if output is not None:
            return output.getConnectedNode()
    return None


def _file_texture(reader, path, space, channels, name):
    from .shading import TextureSource, image_mean, pick_channels

    texture = Texture(file=path, channels=channels, wrap_s="repeat", wrap_t="repeat", source_color_space=space, name=name)
    key = (path, space)
    if key not in reader.texture_means:
        reader.texture_means[key] = image_mean(path, space) if os.path.isfile(path) else None
    texels = reader.texture_means[key]
    texture.mean = pick_channels(texels, channels) if texels is not None else (np.zeros(3) if channels == "rgb" else np.zeros(1))
    if texels is None:
        reader.warn(name.split(":")[0], f"texture file {path} not found or unreadable: black is used", "textures")
    return TextureSource(texture, name, texels is not None, False, False)


def mtlx_document_sources(reader, material):
    """The sources of a .mtlx document's material (its surfaceshader's standard_surface or open_pbr_surface), or None (warned)."""
    where = str(material.path)
    doc = material.document
    found = [m for m in doc.getMaterialNodes() if m.getName() == material.name]
    if not found:
        reader.warn(where, f"{material.name} is not a material of {doc.getSourceUri() or 'the MaterialX document'}: 0.5 grey used", "materials")
        return None
    shader_input = found[0].getInput("surfaceshader")
    node = shader_input.getConnectedNode() if shader_input is not None else None
    model = node.getCategory() if node is not None else None
    if model not in LAYERED or model == "OmniSurface":
        reader.warn(where, f"MaterialX surface {model} is not supported (standard_surface and open_pbr_surface are): 0.5 grey used", "materials")
        return None
    folder = os.path.dirname(doc.getSourceUri() or "")
    get = MtlxInputs(reader, node, folder, where)

    def warn(message):
        reader.warn(where, f"{model}: {message}", "materials")

    sources = layered_sources(model, get, warn)
    names, neutral, ignored = LAYERED[model]
    authored = [inp.getName() for inp in node.getInputs()]
    dropped(reader, where, model, authored, tuple(n for n, _ in names.values()) + ignored, neutral, get)
    return sources
