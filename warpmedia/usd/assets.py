"""Assets through USD's asset resolver (Ar): a readable local file for any asset path.

Textures, dome maps, MaterialX documents and volume files are named by asset
paths that Ar resolves: plain files, files inside a ``.usdz`` package
(``X.usdz[0/tex.png]``), or whatever another resolver serves. ``local_file``
gives a path that image and grid readers can open: the resolved path itself
when it is a file on disk, else the asset's bytes (``ArAsset``, read into
memory) written once to a temporary file with the same extension, kept for the
life of the process. ``read_bytes`` gives the bytes themselves.
"""

import atexit
import hashlib
import os
import shutil
import tempfile

_extracted = {}  # resolved path -> local file
_folder = []  # the temporary folder, made on first use


def resolve(asset_path, anchor=None):
    """The resolved path of an asset path (an Sdf.AssetPath or a string), '' when Ar finds nothing.

    A relative string is anchored to ``anchor``, an Sdf.Layer or a layer's identifier (a
    ``.usdz`` anchors inside the package, as USD anchors a layer's own asset paths).
    """
    from pxr import Ar, Sdf

    resolved = getattr(asset_path, "resolvedPath", None)
    if resolved:
        return str(resolved)
    path = str(getattr(asset_path, "path", asset_path) or "")
    if not path:
        return ""
    if anchor is not None:
        layer = anchor if isinstance(anchor, Sdf.Layer) else Sdf.Layer.FindOrOpen(str(anchor))
        if layer is not None:
            path = layer.ComputeAbsolutePath(path)
    return str(Ar.GetResolver().Resolve(path) or "")


def read_bytes(resolved):
    """The bytes of a resolved asset, or None when Ar cannot open it."""
    from pxr import Ar

    if not resolved:
        return None
    if os.path.isfile(resolved):
        with open(resolved, "rb") as f:
            return f.read()
    asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(str(resolved)))
    if asset is None:
        return None
    return bytes(asset.GetBuffer())


def exists(resolved):
    """Whether Ar can open a resolved asset (a file, a file inside a package, any resolver's asset)."""
    from pxr import Ar

    if not resolved:
        return False
    if os.path.isfile(resolved):
        return True
    return Ar.GetResolver().OpenAsset(Ar.ResolvedPath(str(resolved))) is not None


def local_file(resolved):
    """A local file with the asset's bytes: the resolved path itself when it is a file, else a temporary copy; None when unreadable."""
    if not resolved:
        return None
    if os.path.isfile(resolved):
        return resolved
    if resolved in _extracted:
        return _extracted[resolved]
    data = read_bytes(resolved)
    if data is None:
        _extracted[resolved] = None
        return None
    inner = resolved.rstrip("]").rsplit("[", 1)[-1]
    name = hashlib.sha1(resolved.encode()).hexdigest()[:16] + "_" + os.path.basename(inner.replace("[", "_"))
    path = os.path.join(_temporary_folder(), name)
    with open(path, "wb") as f:
        f.write(data)
    _extracted[resolved] = path
    return path


def _temporary_folder():
    if not _folder:
        _folder.append(tempfile.mkdtemp(prefix="warpmedia-assets-"))
        atexit.register(shutil.rmtree, _folder[0], True)
    return _folder[0]
