"""Image files read for textures and dome maps: OpenImageIO (the ``textures`` extra), decoded to linear RGBA.

UsdUVTexture's sourceColorSpace decides the decoding: ``sRGB`` decodes the
colour channels with the sRGB curve, ``raw`` keeps them, and ``auto`` decodes
8-bit RGB(A) images and those whose metadata says sRGB (the rule the loader's
texture means use). Alpha is never decoded. One-channel images are grey, two
channels grey and alpha. The file's wrap modes (OpenImageIO's ``wrapmodes``
attribute) come back with the pixels, for ``useMetadata``.

The image libraries under OpenImageIO print their own complaints about a
damaged file (libpng's ``libpng error: IDAT: Read error``) on file descriptor
2, past Python; ``image_library_quiet`` keeps them off the terminal, since the
caller says in one line that the file cannot be read.
"""

import contextlib
import os
import re
import sys
import tempfile

import numpy as np

# what the image libraries print about a damaged file, line by line (anything else captured is passed on)
IMAGE_LIBRARY_NOISE = re.compile(r"^(libpng (error|warning)|Premature end of JPEG|Corrupt JPEG|Invalid JPEG|JPEG datastream|TIFF\w*:|Not a JPEG)")


@contextlib.contextmanager
def image_library_quiet():
    """Capture file descriptor 2 while an image is decoded; pass on what is not the image libraries' noise."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):
        yield
        return
    with tempfile.TemporaryFile(mode="w+b") as capture:
        os.dup2(capture.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            capture.seek(0)
            kept = [line for line in capture.read().decode(errors="replace").splitlines() if line.strip() and not IMAGE_LIBRARY_NOISE.match(line)]
            if kept:
                sys.stderr.write("\n".join(kept) + "\n")
                sys.stderr.flush()


def srgb_to_linear(c):
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def read_rgba(path, color_space="auto"):
    """(height, width, 4) float32 linear RGBA of an image file (rows top to bottom) and its metadata wrap modes;
    None when OpenImageIO is missing or cannot read it."""
    try:
        import OpenImageIO as oiio
    except ImportError:
        return None
    if not path or not os.path.isfile(path):
        return None
    with image_library_quiet():
        buf = oiio.ImageBuf(path)
        spec = buf.spec()
        if buf.has_error:
            buf.geterror()
            return None
        pixels = buf.get_pixels(oiio.FLOAT)
        if pixels is None or buf.has_error:
            buf.geterror()
            return None
    eight_bit = spec.format == oiio.UINT8
    srgb = color_space == "sRGB" or (color_space == "auto" and eight_bit and spec.nchannels in (3, 4))
    srgb = srgb or (color_space == "auto" and "srgb" in str(spec.get_string_attribute("oiio:ColorSpace")).lower())
    a = np.asarray(pixels, dtype=np.float64).reshape(spec.height, spec.width, spec.nchannels)
    rgba = np.ones((spec.height, spec.width, 4))
    if spec.nchannels <= 2:
        rgba[..., :3] = a[..., :1]
        if spec.nchannels == 2:
            rgba[..., 3] = a[..., 1]
    else:
        rgba[..., : min(spec.nchannels, 4)] = a[..., :4]
    if srgb:
        rgba[..., :3] = srgb_to_linear(rgba[..., :3])
    wraps = str(spec.get_string_attribute("wrapmodes") or "").split(",")
    return rgba.astype(np.float32), [w.strip() for w in wraps if w.strip()]
