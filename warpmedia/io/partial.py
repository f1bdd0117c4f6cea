"""Partial renders on disk: an EXR holding per-pixel float64 sums and sample counts, and their merge.

As Cycles' and Karma's resumable renders, a partial result keeps what a merge
needs rather than an average: ``sum.R.hi``/``sum.R.lo`` (and G, B) are the two
32-bit halves of each pixel's float64 sum, stored as UINT channels so that a
merge reads back exactly the bits that were rendered; ``count`` is the samples
per pixel; ``RGB`` is the average so far (0 where no samples), for viewers.
The file covers the whole image; pixels outside the part's range have count 0.
The header names what the part belongs to (the hash of the stage's content and
assets, frame, size, technique, sampler, seed, depth, camera) and which pixels
and samples it holds, each as FIRST:STOP (``warpmedia:pixels`` of the row-major
image, ``warpmedia:samples`` indices). Parts are of one stage when their
``warpmedia:stage_hash`` agree, wherever the stage was and whatever its name.
"""

import numpy as np

from .files import OutputError

PARTIAL_ATTRIBUTE = "warpmedia:partial"
CHANNELS = "RGB"
STAGE_HASH = "warpmedia:stage_hash"
# header attributes two parts of one image must agree on
IDENTITY = (STAGE_HASH, "warpmedia:frame", "warpmedia:technique", "warpmedia:sampler", "warpmedia:seed", "warpmedia:max_depth", "warpmedia:camera", "warpmedia:sigma_t_mode", "warpmedia:clamp")


def _channels(sums, counts, width, height):
    bits = np.ascontiguousarray(sums, dtype=np.float64).view(np.uint64).reshape(height, width, 3)
    image = (sums / np.maximum(counts, 1)[:, None]).reshape(height, width, 3).astype(np.float32)
    channels = {"RGB": image, "count": counts.reshape(height, width).astype(np.uint32)}
    for i, c in enumerate(CHANNELS):
        channels[f"sum.{c}.hi"] = (bits[..., i] >> np.uint64(32)).astype(np.uint32)
        channels[f"sum.{c}.lo"] = (bits[..., i] & np.uint64(0xFFFFFFFF)).astype(np.uint32)
    return channels


def write_partial_file(tmp, sums, counts, width, height, attributes):
    """Write full-size ``sums`` (n, 3) float64 and ``counts`` (n,) to the file ``tmp``, with header ``attributes``."""
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, PARTIAL_ATTRIBUTE: 1}
    for key, value in attributes.items():
        header[key] = value if isinstance(value, (int, float, str)) else str(value)
    with OpenEXR.File(header, _channels(sums, counts, width, height)) as f:
        f.write(tmp)


def read_partial(path):
    """(sums float64 (n, 3), counts int64 (n,), width, height, header) of a partial render; OutputError naming the file otherwise."""
    import OpenEXR

    from .files import read_exr

    read_exr(path)  # a missing or unreadable file: its one-line error
    try:
        with OpenEXR.File(str(path)) as f:
            header = dict(f.header())
            channels = {name: np.asarray(ch.pixels) for name, ch in f.channels().items()}
    except Exception as e:  # the OpenEXR bindings raise plain exceptions for unreadable files
        raise OutputError(f"{path}: cannot read OpenEXR file: {e}") from None
    names = ["count"] + [f"sum.{c}.{h}" for c in CHANNELS for h in ("hi", "lo")]
    if not header.get(PARTIAL_ATTRIBUTE) or any(n not in channels for n in names):
        raise OutputError(f"{path}: not a partial render (no sum and count channels; write one with warpmedia render --samples)")
    height, width = channels["count"].shape
    bits = np.stack([(channels[f"sum.{c}.hi"].astype(np.uint64) << np.uint64(32)) | channels[f"sum.{c}.lo"].astype(np.uint64) for c in CHANNELS], axis=-1)
    sums = bits.reshape(-1, 3).view(np.float64).copy()
    return sums, channels["count"].reshape(-1).astype(np.int64), width, height, header


def parse_range(text):
    """'A:B' -> (A, B)."""
    a, b = str(text).split(":")
    return int(a), int(b)


def merge_partials(paths):
    """(sums, counts, width, height, header of the first part) of parts that belong together; OutputError naming the odd one out.

    Parts must agree on IDENTITY and size, and no two may hold the same samples
    of the same pixels (that would count them twice). Sums add in the order of
    ``paths``.
    """
    if not paths:
        raise OutputError("merge: no parts given")
    first = read_partial(paths[0])
    sums, counts, width, height, header = first[0].copy(), first[1].copy(), first[2], first[3], first[4]
    if not header.get(STAGE_HASH):
        raise OutputError(f"{paths[0]}: its header has no stage hash (written by an older warpmedia): render it again")
    held = [(paths[0], parse_range(header["warpmedia:pixels"]), parse_range(header["warpmedia:samples"]))]
    for path in paths[1:]:
        s, c, w, h, hd = read_partial(path)
        if (w, h) != (width, height):
            raise OutputError(f"{path}: size {w}x{h} differs from {paths[0]}'s {width}x{height}")
        for key in IDENTITY:
            if hd.get(key) != header.get(key):
                if key == STAGE_HASH:
                    raise OutputError(f"{path}: rendered from another version of the stage or its assets than {paths[0]} (stage hash {hd.get(key)} against {header.get(key)})")
                raise OutputError(f"{path}: {key.split(':')[1]} {hd.get(key)!r} differs from {paths[0]}'s {header.get(key)!r}")
        pixels, samples = parse_range(hd["warpmedia:pixels"]), parse_range(hd["warpmedia:samples"])
        for other, p, q in held:
            if pixels[0] < p[1] and p[0] < pixels[1] and samples[0] < q[1] and q[0] < samples[1]:
                raise OutputError(f"{path}: holds samples that {other} holds too (pixels {pixels[0]}:{pixels[1]}, samples {samples[0]}:{samples[1]})")
        held.append((path, pixels, samples))
        sums += s
        counts += c
    return sums, counts, width, height, header
