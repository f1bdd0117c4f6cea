"""EXR and PNG output. Every file is written to a temporary file beside it, then renamed over it.

A failed or interrupted write therefore never leaves a truncated file, and
never changes an existing one. ``PendingOutputs`` does the same for several
files at once (a render's EXR and preview): all are reserved before the render
and renamed into place only when all are written. A write that fails (a full
disk, a quota, an I/O error) is an ``OutputError`` naming the file and why.

A temporary is ``.NAME.<8 random characters>.tmp`` beside its target, and the process that
made it holds a lock on it (``flock``) until it is renamed or removed. A
killed process (``kill -9``, a lost farm node) leaves its temporaries behind,
unlocked: the next reservation in that folder removes those of ours (an
``.exr`` or ``.png`` target) that no live process holds and that have not
been touched for ``STALE_SECONDS``.
"""

import contextlib
import errno
import os
import re
import stat
import struct
import tempfile
import time
import zlib

import numpy as np

try:
    import fcntl
except ImportError:  # pragma: no cover - not on Windows: temporaries are neither locked nor cleaned up
    fcntl = None

# the temporaries this module makes: mkstemp's ".NAME." + 8 characters + ".tmp", for our kinds of output
TEMPORARY = re.compile(r"\..+\.(?:exr|png)\.[a-z0-9_]{8}\.tmp")
# an unlocked temporary is left alone this long after its last change (the moment between its creation and its lock)
STALE_SECONDS = 2.0
# the errors a write can meet that the user can act on, as the OpenEXR bindings spell them inside their messages
WRITE_ERRORS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EIO)


# the layers of a render's EXR beside its beauty (R, G, B), named as Blender's Cycles names its passes in a
# multilayer EXR, without the view layer's prefix (docs/usd-conventions.md, "Outputs", has the Karma names):
# name -> channels. With half floats, the colour channels (RGB, RGBA) are half and the data channels (normal,
# depth) stay float32, as Blender writes them.
EXR_LAYERS = {
    "alpha": ("A",),
    "albedo": ("Denoising Albedo.R", "Denoising Albedo.G", "Denoising Albedo.B"),
    "normal": ("Normal.X", "Normal.Y", "Normal.Z"),
    "depth": ("Depth.Z",),
    "noisy": ("Noisy Image.R", "Noisy Image.G", "Noisy Image.B"),  # the beauty before denoising
}
HALF_LAYERS = ("alpha", "albedo", "noisy")


class OutputError(OSError):
    """An output path that cannot be written. The message names the path."""


def check_writable(path):
    """Raise OutputError unless ``path`` can be created or replaced."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise OutputError(f"{path}: is a directory")
    if not os.path.isdir(directory):
        if os.path.exists(directory):
            raise OutputError(f"{path}: {directory} is not a directory")
        raise OutputError(f"{path}: directory {directory} does not exist (create it first: mkdir -p {os.path.dirname(path) or '.'})")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise OutputError(f"{path}: directory {directory} is not writable")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise OutputError(f"{path}: file is not writable")


class PendingOutputs:
    """Every output of a render, reserved before it starts and renamed into place only when all are written.

    Creating each output's temporary file in its target directory finds what
    cannot be written (a missing directory, a read-only or pseudo file system)
    before any rendering. ``commit`` renames the temporaries over their targets
    once every one is written; ``discard`` (or any failure) removes them and
    leaves existing files untouched.
    """

    def __init__(self, paths):
        self.targets = [os.fspath(p) for p in paths]
        self.temporaries = {}
        self.locks = {}  # path -> the open, locked descriptor of its temporary
        self.written = set()
        try:
            if len(set(map(os.path.abspath, self.targets))) != len(self.targets):
                raise OutputError(f"{self.targets[0]}: the same file is given for two outputs")
            for path in self.targets:
                self.temporaries[path], self.locks[path] = _reserve(path)
        except BaseException:
            self.discard()
            raise

    def write_exr(self, path, image, attributes=None, half=False, layers=None):
        self._write(path, lambda tmp: _write_exr_file(tmp, image, attributes, half, layers))

    def write_png(self, path, rgb8):
        self._write(path, lambda tmp: _write_png_file(tmp, rgb8))

    def write_with(self, path, write):
        """Write ``path``'s temporary with ``write(temporary_path)``."""
        self._write(path, write)

    def _write(self, path, write):
        path = os.fspath(path)
        tmp = self.temporaries[path]
        try:
            write(tmp)
        except (OSError, RuntimeError) as e:  # the OpenEXR bindings raise RuntimeError for I/O errors
            raise OutputError(f"{path}: cannot write: {_write_error(e, tmp)}") from None
        self.written.add(path)

    def commit(self):
        """Rename every temporary into place; all must have been written."""
        missing = [p for p in self.targets if p not in self.written]
        if missing:
            raise RuntimeError(f"outputs not written: {', '.join(missing)}")
        try:
            for path in self.targets:
                _set_mode(self.temporaries[path], path)
                os.fsync(self.locks[path])  # a full disk that the write did not report (delayed allocation, NFS) shows here
            for path in self.targets:
                os.replace(self.temporaries[path], path)
                del self.temporaries[path]
                os.close(self.locks.pop(path))
        except OSError as e:
            self.discard()
            raise OutputError(f"{path}: cannot write: {e.strerror or e}") from None

    def discard(self):
        """Remove the temporaries that are left (safe to call at any time, from a signal handler too)."""
        for path in list(self.temporaries) + list(self.locks):
            tmp, fd = self.temporaries.pop(path, None), self.locks.pop(path, None)
            with contextlib.suppress(OSError):
                if tmp is not None:
                    os.unlink(tmp)
            with contextlib.suppress(OSError):
                if fd is not None:
                    os.close(fd)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.discard()


def _reserve(path):
    """(temporary path, its locked descriptor) of ``path``, created in its directory; OutputError saying why not."""
    check_writable(path)
    directory = os.path.dirname(os.path.abspath(path))
    remove_stale_temporaries(directory)
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=directory)
    except OSError as e:
        raise OutputError(f"{path}: cannot create a file in {directory}: {e.strerror or e}") from None
    _try_lock(fd)
    return tmp, fd


def _try_lock(fd):
    """Lock ``fd`` for this process, without waiting; False if it is held elsewhere (or locks are not supported)."""
    if fcntl is None:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    return True


_CLEANED = set()


def remove_stale_temporaries(directory):
    """Remove the temporaries of ours in ``directory`` left by processes that died (once per directory and process).

    Returns how many were removed. A temporary is stale when no process holds its
    lock and it has not changed for STALE_SECONDS; any other is left alone.
    """
    directory = os.path.abspath(directory)
    if fcntl is None or directory in _CLEANED:
        return 0
    _CLEANED.add(directory)
    try:
        names = [n for n in os.listdir(directory) if TEMPORARY.fullmatch(n)]
    except OSError:
        return 0
    removed = 0
    for name in names:
        path = os.path.join(directory, name)
        try:
            fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
        except OSError:
            continue
        try:
            st = os.fstat(fd)
            fresh = time.time() - st.st_mtime < STALE_SECONDS
            if fresh or not stat.S_ISREG(st.st_mode) or not _try_lock(fd):
                continue
            if os.stat(path, follow_symlinks=False).st_ino == st.st_ino:  # still the file that was locked
                os.unlink(path)
                removed += 1
        except OSError:
            pass
        finally:
            os.close(fd)
    return removed


def _write_error(error, tmp):
    """Why a write failed, in a few words: the system's own (No space left on device), without the temporary's name."""
    if isinstance(error, OSError) and error.strerror:
        return error.strerror
    text = str(error)
    for code in WRITE_ERRORS:
        if os.strerror(code) in text:
            return os.strerror(code)
    return " ".join(text.replace(tmp, "the file").split()) or type(error).__name__


def _set_mode(tmp, path):
    # mkstemp makes the file private; give it the mode a plain open() would, or the mode of the file it replaces
    if os.path.exists(path):
        os.chmod(tmp, os.stat(path).st_mode & 0o777)
    else:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)


def write_exr(path, image, attributes=None, half=False, layers=None):
    """Write an (H, W, 3) image as an OpenEXR file (float32, or half with ``half``), with AOV ``layers`` beside it.

    ``attributes`` is a dict of extra header attributes (str, int or float values). ``layers`` maps names of
    ``EXR_LAYERS`` to (H, W) or (H, W, k) images, written under that table's channel names.
    """
    shape = np.shape(image)
    if len(shape) != 3 or shape[2] != 3:
        raise ValueError(f"an EXR image must be (H, W, 3), got {shape}")
    with PendingOutputs([path]) as outputs:
        outputs.write_exr(path, image, attributes, half, layers)
        outputs.commit()


def exr_channels(image, layers=None, half=False):
    """The OpenEXR channel dict of a beauty image and its layers (see ``EXR_LAYERS``)."""
    colour = np.float16 if half else np.float32
    channels = {"RGB": np.ascontiguousarray(np.asarray(image, dtype=colour))}
    for name, layer in (layers or {}).items():
        if name not in EXR_LAYERS:
            raise ValueError(f"unknown EXR layer {name!r}; known: {', '.join(EXR_LAYERS)}")
        names = EXR_LAYERS[name]
        a = np.asarray(layer, dtype=colour if name in HALF_LAYERS else np.float32)
        a = a.reshape(a.shape[0], a.shape[1], -1)
        if a.shape[:2] != np.shape(image)[:2] or a.shape[2] != len(names):
            raise ValueError(f"layer {name} must be {np.shape(image)[0]}x{np.shape(image)[1]} with {len(names)} channels, got {a.shape}")
        for k, channel in enumerate(names):
            channels[channel] = np.ascontiguousarray(a[..., k])
    return channels


def _write_exr_file(tmp, image, attributes, half, layers=None):
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    for key, value in (attributes or {}).items():
        header[key] = value if isinstance(value, (int, float, str)) else str(value)
    with OpenEXR.File(header, exr_channels(image, layers, half)) as f:
        f.write(tmp)


def _read_channels(path):
    import OpenEXR

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise OutputError(f"{path}: no such file")
    try:
        with OpenEXR.File(path, separate_channels=True) as f:
            return dict(f.header()), {name: np.asarray(c.pixels, dtype=np.float32) for name, c in f.channels().items()}
    except Exception as e:  # the OpenEXR bindings raise plain exceptions for unreadable files
        raise OutputError(f"{path}: cannot read OpenEXR file: {e}") from None


def read_exr(path):
    """(image float32 (H, W, 3), header dict) of an OpenEXR file's R, G and B channels (its beauty)."""
    header, channels = _read_channels(path)
    if not all(c in channels for c in "RGB"):
        raise OutputError(f"{os.fspath(path)}: not an RGB image")
    return np.stack([channels[c] for c in "RGB"], axis=-1), header


def read_exr_layers(path):
    """{layer name: float32 image} of the ``EXR_LAYERS`` an OpenEXR file has ((H, W) for one channel, else (H, W, k))."""
    _, channels = _read_channels(path)
    layers = {}
    for name, names in EXR_LAYERS.items():
        if all(c in channels for c in names):
            stacked = np.stack([channels[c] for c in names], axis=-1)
            layers[name] = stacked[..., 0] if len(names) == 1 else stacked
    return layers


def tonemap_srgb(image, exposure=0.0):
    """Linear radiance to 8-bit sRGB: 1 - exp(-x 2^exposure) per channel, then the sRGB curve."""
    x = np.asarray(image, dtype=np.float64) * 2.0**exposure
    y = 1.0 - np.exp(-np.maximum(np.nan_to_num(x, nan=0.0, posinf=1e3), 0.0))
    srgb = np.where(y <= 0.0031308, 12.92 * y, 1.055 * np.power(y, 1 / 2.4) - 0.055)
    return np.clip(np.round(srgb * 255.0), 0, 255).astype(np.uint8)


def _png_bytes(rgb8):
    h, w, _ = rgb8.shape
    raw = b"".join(b"\x00" + rgb8[j].tobytes() for j in range(h))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)) + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")


def write_png(path, rgb8):
    """Write an (H, W, 3) uint8 image as a PNG file."""
    shape = np.shape(rgb8)
    if len(shape) != 3 or shape[2] != 3:
        raise ValueError(f"a PNG image must be (H, W, 3), got {shape}")
    with PendingOutputs([path]) as outputs:
        outputs.write_png(path, rgb8)
        outputs.commit()


def _write_png_file(tmp, rgb8):
    data = _png_bytes(np.ascontiguousarray(np.asarray(rgb8, dtype=np.uint8)))
    with open(tmp, "wb") as f:
        f.write(data)
