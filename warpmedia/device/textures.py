"""Textures uploaded: every image a scene uses in one texel atlas, and each material's SurfaceShading record.

Images are read once per colour space (``warpmedia.io.images``), decoded to
linear RGBA float32 and appended to one array; each use of an image gets a
``TextureRecord`` with its wrap modes, channel, scale, bias and st transform.
"""

import numpy as np
import warp as wp

from ..io.images import read_rgba
from .structs import (
    CHANNEL_RGB,
    SOURCE_COLORS,
    SOURCE_CONSTANT,
    SOURCE_TEXTURE,
    WRAP_BLACK,
    WRAP_CLAMP,
    WRAP_MIRROR,
    WRAP_REPEAT,
    WORKFLOW_METALLIC,
    WORKFLOW_SPECULAR,
    SurfaceShading,
    TextureRecord,
    to_vec3,
)

# UsdUVTexture's wrapS / wrapT, and the names OpenImageIO's wrapmodes attribute uses
WRAP_MODES = {"repeat": WRAP_REPEAT, "periodic": WRAP_REPEAT, "clamp": WRAP_CLAMP, "mirror": WRAP_MIRROR, "black": WRAP_BLACK}
# which output of a UsdUVTexture an input reads
CHANNELS = {"rgb": CHANNEL_RGB, "r": 0, "g": 1, "b": 2, "a": 3}


def wrap_code(authored, metadata, axis):
    """The WRAP_* code of an authored wrap mode (useMetadata: the file's, else black, as the UsdPreviewSurface spec says)."""
    if authored in WRAP_MODES:
        return WRAP_MODES[authored]
    if metadata:
        return WRAP_MODES.get(metadata[min(axis, len(metadata) - 1)], WRAP_BLACK)
    return WRAP_BLACK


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
        r = TextureRecord()
        r.offset, r.width, r.height = int(offset), int(width), int(height)
        r.wrap_s, r.wrap_t = wrap_code(wrap_s, wraps, 0), wrap_code(wrap_t, wraps, 1)
        r.channel = CHANNELS.get(channel, 0)
        r.scale = wp.vec4(*[float(x) for x in (np.ones(4) if scale is None else np.broadcast_to(scale, 4))])
        r.bias = wp.vec4(*[float(x) for x in (np.zeros(4) if bias is None else np.broadcast_to(bias, 4))])
        m = np.eye(3) if st_transform is None else np.asarray(st_transform, dtype=np.float64)
        r.st_row0, r.st_row1, r.st_row2 = to_vec3(m[0]), to_vec3(m[1]), to_vec3(m[2])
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
    sh = SurfaceShading()
    sh.diffuse_source = sh.emission_source = sh.opacity_source = SOURCE_CONSTANT
    sh.diffuse_texture = sh.emission_texture = sh.opacity_texture = -1
    sh.opacity = float(mesh.opacity)
    sh.opacity_threshold = 0.0
    if mesh.interior_medium is not None:
        return sh
    textures = mesh.textures or {}
    if "diffuseColor" in textures:
        k = atlas.add_texture(textures["diffuseColor"])
        if k is not None:
            sh.diffuse_source, sh.diffuse_texture = SOURCE_TEXTURE, k
    if sh.diffuse_source == SOURCE_CONSTANT and mesh.colors is not None and np.ptp(mesh.colors[mesh.color_indices], axis=(0, 1)).max() > 0:
        sh.diffuse_source = SOURCE_COLORS
    if "emissiveColor" in textures and mesh.is_emissive:
        k = atlas.add_texture(textures["emissiveColor"])
        if k is not None:
            sh.emission_source, sh.emission_texture = SOURCE_TEXTURE, k
    if mesh.opacity_threshold > 0:
        if "opacity" in textures:
            k = atlas.add_texture(textures["opacity"], scalar=True)
            if k is not None:
                sh.opacity_source, sh.opacity_texture = SOURCE_TEXTURE, k
                sh.opacity_threshold = float(mesh.opacity_threshold)
        if mesh.opacity < mesh.opacity_threshold and sh.opacity_source == SOURCE_CONSTANT:
            sh.opacity_threshold = float(mesh.opacity_threshold)
    sh.shading_normals = int(mesh.normals is not None)
    sh.has_uvs = int(mesh.uvs is not None)
    surface_model(sh, mesh, atlas)
    return sh


def surface_model(sh, mesh, atlas):
    """The record's surface model (kernels/bsdf.py) from ``mesh.surface``; Lambert alone (specular 0) without one."""
    sh.metallic_texture = sh.roughness_texture = sh.specular_texture = sh.transmission_texture = sh.normal_texture = -1
    sh.tint = wp.vec3(1.0, 1.0, 1.0)
    sh.specular_color = wp.vec3(1.0, 1.0, 1.0)
    m = mesh.surface
    sh.specular = int(m is not None and m.specular and mesh.interior_medium is None)
    if not sh.specular:
        return
    sh.workflow = WORKFLOW_SPECULAR if m.workflow == "specular" else WORKFLOW_METALLIC
    sh.metallic, sh.roughness = float(m.metallic), float(m.roughness)
    sh.specular_color, sh.tint = to_vec3(m.specular_color), to_vec3(m.tint)
    sh.ior, sh.coat, sh.coat_roughness, sh.coat_ior = float(m.ior), float(m.coat), float(m.coat_roughness), float(m.coat_ior)
    sh.transmission, sh.thin = float(m.transmission), int(m.thin)
    textures = mesh.textures or {}
    for name, field, scalar in (("metallic", "metallic_texture", True), ("roughness", "roughness_texture", True), ("specularColor", "specular_texture", False), ("normal", "normal_texture", False)):
        if name in textures:
            k = atlas.add_texture(textures[name], scalar=scalar)
            if k is not None:
                setattr(sh, field, k)
    if "opacity" in textures and mesh.opacity_threshold <= 0:
        k = atlas.add_texture(textures["opacity"], scalar=True)
        if k is not None:
            sh.transmission_texture = k


