"""Every file a stage reads: its layers and its assets (textures, grids), found without composing the stage.

``stage_files(path)`` walks the layer graph from the root layer: each layer's
sublayers, references and payloads are layers to walk in turn, and its other
asset paths (asset-valued attributes, time samples and variants included) are
files the loader may read. Each path is resolved as USD resolves it
(``Ar.GetResolver()``, anchored to the layer that authored it).

``confined_to``: refuse (SceneError naming the layer and the authored path)
any layer or asset that resolves outside that folder, symbolic links
followed, before any of it is opened. USD itself opens whatever a layer
names (``@/etc/passwd@``); a farm that renders stages it does not trust can
confine them to their own folder.

``stage_hash(path)``: a hash of the content of every file the stage reads
(and of the authored paths that resolve to nothing): two stages with the same
hash render the same image. The benchmark's reference cache, ``merge`` and the
``--scheduler`` resume check compare it.
"""

import glob
import hashlib
import os
import re
from dataclasses import dataclass, field

from .loader import SceneError, _import_pxr

UDIM = "<UDIM>"
HASH_CHUNK = 1 << 20


@dataclass
class StageFiles:
    """The files a stage reads, in the order the walk met them (root layer first)."""

    layers: list = field(default_factory=list)  # real paths of layer files
    assets: list = field(default_factory=list)  # real paths of the other files
    missing: list = field(default_factory=list)  # (layer, authored path) that resolve to no file


def _package_file(resolved):
    """The file on disk of a resolved path: a package's own file for 'pkg.usdz[inner.png]'."""
    return resolved.split("[", 1)[0] if resolved.endswith("]") and "[" in resolved else resolved


def _is_layer(path):
    from pxr import Sdf

    ext = os.path.splitext(_package_file(path))[1].lstrip(".")
    return bool(ext) and Sdf.FileFormat.FindByExtension(ext) is not None


def _inside(path, folder):
    real = os.path.realpath(_package_file(path))
    return real == folder or real.startswith(folder.rstrip(os.sep) + os.sep)


def stage_files(path, confined_to=None):
    """The StageFiles of the stage whose root layer is ``path``; SceneError naming the layer at fault."""
    _import_pxr()
    from pxr import Ar, Sdf, Tf, UsdUtils

    root_path = os.fspath(path)
    folder = None if confined_to is None else os.path.realpath(os.fspath(confined_to))
    resolver = Ar.GetResolver()
    files = StageFiles()
    seen = set()
    queue = [(None, os.path.abspath(root_path), True)]  # (authoring layer or None, path, is a layer)

    def check(layer_name, authored, resolved):
        if folder is None or _inside(resolved, folder):
            return
        if layer_name is None:
            raise SceneError(f"{root_path}: the stage is outside {folder}, the folder its assets are confined to")
        real = os.path.realpath(_package_file(resolved))
        raise SceneError(f"{layer_name}: asset path @{authored}@ resolves to {real}, outside {folder}, the folder its assets are confined to")

    while queue:
        layer_name, authored, is_layer = queue.pop(0)
        resolved = str(resolver.Resolve(authored)) if layer_name is None else authored
        if not resolved:
            files.missing.append((layer_name, authored))
            continue
        check(layer_name, authored, resolved)
        if resolved in seen:
            continue
        seen.add(resolved)
        real = os.path.realpath(_package_file(resolved))  # a package's inner files are the package's bytes
        listed = files.layers if is_layer else files.assets
        if real not in files.layers and real not in files.assets:
            listed.append(real)
        if not is_layer:
            continue
        try:
            layer = Sdf.Layer.FindOrOpen(resolved)
        except Tf.ErrorException:
            layer = None
        if layer is None:
            continue  # opening the stage says what is wrong with it
        sublayers, references, payloads = UsdUtils.ExtractExternalReferences(layer.identifier)
        for asset in [*sublayers, *references, *payloads]:
            for target in _expand_udim(resolver, layer, asset):
                if target is None:
                    files.missing.append((layer.identifier, asset))
                    continue
                check(layer.identifier, asset, target)
                queue.append((layer.identifier, target, _is_layer(target)))
    return files


def _expand_udim(resolver, layer, asset):
    """The resolved paths of ``asset`` authored in ``layer`` (every tile of a UDIM set); None for one that resolves to nothing."""
    from pxr import Sdf

    identifier = Sdf.ComputeAssetPathRelativeToLayer(layer, asset)  # into the package, for a layer in a .usdz
    if UDIM not in identifier:
        resolved = str(resolver.Resolve(identifier))
        return [resolved or None]
    pattern = re.escape(identifier).replace(re.escape(UDIM), r"\d{4}")
    tiles = sorted(p for p in glob.glob(identifier.replace(UDIM, "[0-9]" * 4)) if re.fullmatch(pattern, p))
    return tiles or [None]


def check_used_layers(stage, confined_to):
    """After the stage is open: SceneError if it used a layer outside ``confined_to`` (one the walk could not see)."""
    folder = os.path.realpath(os.fspath(confined_to))
    for layer in stage.GetUsedLayers():
        if layer.anonymous or not layer.realPath:
            continue
        if not _inside(layer.realPath, folder):
            raise SceneError(f"{stage.GetRootLayer().identifier}: layer {layer.realPath} is outside {folder} (assets are confined to the stage's folder)")


def stage_hash(path):
    """A sha256 (hex, 32 digits) of the bytes of every file the stage at ``path`` reads, in the walk's order, and its unresolved paths."""
    files = stage_files(path)
    h = hashlib.sha256()
    for kind, paths in (("layer", files.layers), ("asset", files.assets)):
        for p in paths:
            h.update(f"{kind} {_file_digest(p)}\n".encode())
    for _, authored in files.missing:
        h.update(f"missing {authored}\n".encode())
    return h.hexdigest()[:32]


def _file_digest(path):
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            while chunk := f.read(HASH_CHUNK):
                digest.update(chunk)
    except OSError as e:
        return f"unreadable ({e.strerror})"
    return digest.hexdigest()
