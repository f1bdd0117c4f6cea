"""A reader of OpenVDB ``.vdb`` files in NumPy: scalar grids into a dense box, no OpenVDB library needed.

Written from the file format as OpenVDB's own sources define it (``io/Archive``,
``io/GridDescriptor``, ``io/Compression``, the root, internal and leaf nodes'
``readTopology``/``readBuffers``, ``math/Maps``): file versions 222 to 225
(OpenVDB 3.0, 2014, onwards; every Houdini, Blender and EmberGen file of the
last decade). It reads

- grids of ``float``, ``double`` and ``half`` values, including floats saved as
  half (the ``_HalfFloat`` type suffix), on the standard 5-4-3 tree;
- uncompressed, zip (``zlib``) and blosc (the ``blosc`` package, the ``vdb``
  extra) value buffers, with or without active-mask compression;
- every grid of a file (their descriptors give each grid's offset, so other grids
  are skipped unread), instanced grids (a tree shared with another grid), and the
  linear transforms (scale, translation, affine, unitary); frustum maps are refused;
- each grid's metadata, the grid class (``fog volume``, ``level set``) included.

Values are assembled into one dense array over the box of the tree's leaves and
of its non-background tiles. Every failure is a :class:`GridError` naming the
file (and the grid, once one is chosen); a truncated or corrupt file is one of
them, never an internal error.
"""

import os
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np

from ..scene.grid import GridError

MAGIC = 0x56444220  # " BDV"
MIN_VERSION = 222  # OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION: per-grid compression, node masks
MAX_VERSION = 225  # OPENVDB_FILE_VERSION_HALF_GRID
COMPRESS_ZIP, COMPRESS_ACTIVE_MASK, COMPRESS_BLOSC = 0x1, 0x2, 0x4
HALF_SUFFIX = "_HalfFloat"
UNIQUE_NAME_SEPARATOR = "\x1e"  # a grid's unique name is name + SEP + n when names repeat

# value types of the 5-4-3 trees read here: numpy dtype of a value
VALUE_TYPES = {"float": np.dtype("<f4"), "double": np.dtype("<f8"), "half": np.dtype("<f2")}
# the metadata-byte cases of io::readCompressedValues
NO_MASK_OR_INACTIVE_VALS, NO_MASK_AND_MINUS_BG, NO_MASK_AND_ONE_INACTIVE_VAL = 0, 1, 2
MASK_AND_NO_INACTIVE_VALS, MASK_AND_ONE_INACTIVE_VAL, MASK_AND_TWO_INACTIVE_VALS, NO_MASK_AND_ALL_VALS = 3, 4, 5, 6
# log2 of each level's child count per axis, leaf first: 8^3 voxels, 16^3 leaves, 32^3 internal nodes
LEAF_LOG2, LOWER_LOG2, UPPER_LOG2 = 3, 4, 5
MAX_DENSE_VOXELS = 2**28  # a dense box larger than this (1 GiB of float32) is refused


class _Truncated(Exception):
    pass


class _Stream:
    """Little-endian reads from a bytes object, with the offset kept; reading past the end raises _Truncated."""

    def __init__(self, data, pos=0):
        self.data, self.pos = data, pos

    def take(self, n):
        if n < 0 or self.pos + n > len(self.data):
            raise _Truncated(f"the file ends at byte {len(self.data)}, {self.pos + n - len(self.data)} bytes too early")
        out = self.data[self.pos : self.pos + n]
        self.pos += n
        return out

    def unpack(self, fmt):
        size = struct.calcsize(fmt)
        values = struct.unpack_from("<" + fmt, self.take(size))
        return values[0] if len(values) == 1 else values

    def string(self):
        return self.take(self.unpack("I")).decode("utf-8", "replace")

    def array(self, dtype, count):
        return np.frombuffer(self.take(dtype.itemsize * count), dtype=dtype, count=count)

    def mask(self, log2):
        """A node mask of (2^log2)^3 bits: u64 words, bit n of word n // 64 least significant first."""
        n = 1 << (3 * log2)
        return np.unpackbits(np.frombuffer(self.take(n // 8), dtype=np.uint8), bitorder="little").astype(bool)


@dataclass
class GridHeader:
    """What the file says about one grid before its tree is read."""

    name: str
    unique_name: str
    type_name: str  # e.g. Tree_float_5_4_3 (without the _HalfFloat suffix)
    half: bool  # floats saved as half
    instance_parent: str
    grid_pos: int
    block_pos: int
    end_pos: int
    index: int
    metadata: dict = field(default_factory=dict)

    @property
    def value_type(self):
        """'float', 'double', 'half', ... or the whole type name when it is not a scalar 5-4-3 tree."""
        parts = self.type_name.split("_")
        if len(parts) == 5 and parts[0] == "Tree" and parts[2:] == ["5", "4", "3"]:
            return parts[1]
        return self.type_name

    @property
    def grid_class(self):
        return str(self.metadata.get("class", "unknown"))


@dataclass
class VdbGrid:
    """One grid read: values[a, b, c] at index point index_origin + (a, b, c); row-vector index_to_world."""

    header: GridHeader
    values: np.ndarray
    index_origin: np.ndarray
    index_to_world: np.ndarray
    background: float
    compression: int


def read_headers(path, data=None):
    """The GridHeaders of every grid in a .vdb file, in file order (metadata included)."""
    path = os.fspath(path)
    if data is None:
        data = read_bytes(path)
    try:
        return _headers(path, data)
    except GridError:
        raise
    except _Truncated as err:
        raise GridError(f"{path}: truncated OpenVDB file ({err})") from None
    except (struct.error, UnicodeDecodeError, ValueError) as err:
        raise GridError(f"{path}: not a readable OpenVDB file ({err})") from None


def read_vdb(path, header=None, name=None, index=0, data=None):
    """Read one scalar grid of a .vdb file: the header given, or the ``index``-th grid named ``name`` (any name if None).

    ``data``: the file's bytes, when the caller has read them already.
    """
    path = os.fspath(path)
    if data is None:
        data = read_bytes(path)
    headers = read_headers(path, data)
    if header is None:
        header = select(path, headers, name, index)
    grid_name = f"grid '{header.name}'"
    tree_header = header
    if header.instance_parent:
        parents = [h for h in headers if h.unique_name == header.instance_parent]
        if not parents:
            raise GridError(f"{path}: {grid_name} is an instance of '{header.instance_parent}', which the file does not hold")
        tree_header = parents[0]
    value_type = header.value_type
    if value_type not in VALUE_TYPES:
        raise GridError(f"{path}: {grid_name} holds {_type_words(header)} values, not float")
    try:
        s = _Stream(data, header.grid_pos)
        compression = s.unpack("I")
        _metadata(s)  # already in the header
        index_to_world = _transform(s, path, grid_name)
        if tree_header is not header:
            s = _Stream(data, tree_header.grid_pos)
            compression = s.unpack("I")
            _metadata(s)
            _transform(s, path, grid_name)
        if compression & COMPRESS_BLOSC:
            _blosc_module(path, grid_name)
        values, origin, background = _tree(s, VALUE_TYPES[value_type], tree_header.half, compression, path, grid_name)
    except GridError:
        raise
    except _Truncated as err:
        raise GridError(f"{path}: {grid_name}: truncated OpenVDB file ({err})") from None
    except (struct.error, zlib.error, ValueError, IndexError) as err:
        raise GridError(f"{path}: {grid_name}: not a readable OpenVDB grid ({err})") from None
    return VdbGrid(header, values, origin, index_to_world, background, compression)


def select(path, headers, name, index):
    """The ``index``-th grid named ``name`` (of all grids when ``name`` is empty), or a GridError listing the file's grids."""
    index = int(index or 0)
    chosen = [h for h in headers if not name or h.name == name]
    if 0 <= index < len(chosen):
        return chosen[index]
    listing = ", ".join(f"'{h.name}'" for h in headers) or "no grids"
    if not chosen:
        raise GridError(f"{path}: no grid named '{name}' (the file has: {listing})")
    what = f"grids named '{name}'" if name else "grids"
    raise GridError(f"{path}: no grid at index {index}: the file has {len(chosen)} {what} ({listing})")


def read_bytes(path):
    """A grid file's bytes, or a GridError naming it."""
    if not os.path.isfile(path):
        raise GridError(f"{path}: grid file not found")
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError as err:
        raise GridError(f"{path}: {err.strerror or err}") from None


def _type_words(header):
    value = header.value_type
    return {"vec3s": "vec3 float", "vec3d": "vec3 double", "vec3i": "vec3 int32", "ptdataidx32": "point data"}.get(value, value)


def _headers(path, data):
    if len(data) == 0:
        raise GridError(f"{path}: the file is empty")
    s = _Stream(data)
    magic = s.unpack("q") if len(data) >= 8 else None
    if magic != MAGIC:
        raise GridError(f"{path}: not an OpenVDB file (no VDB signature)")
    version, _major, _minor = s.unpack("III")
    if version < MIN_VERSION:
        raise GridError(f"{path}: OpenVDB file version {version} predates version {MIN_VERSION} (OpenVDB 3.0), the oldest read here")
    if version > MAX_VERSION:
        raise GridError(f"{path}: OpenVDB file version {version} is newer than {MAX_VERSION}, the newest read here")
    has_offsets = s.unpack("B")
    s.take(36)  # the uuid, as text
    if not has_offsets:
        raise GridError(f"{path}: an OpenVDB stream without grid offsets is not supported (re-save it as a file)")
    _metadata(s)  # the file's metadata
    count = s.unpack("i")
    headers = []
    for i in range(count):
        unique = s.string()
        type_name = s.string()
        half = type_name.endswith(HALF_SUFFIX)
        if half:
            type_name = type_name[: -len(HALF_SUFFIX)]
        parent = s.string()
        grid_pos, block_pos, end_pos = s.unpack("qqq")
        if not (0 < grid_pos <= end_pos):
            raise ValueError(f"grid {i} has offsets {grid_pos}..{end_pos}")
        header = GridHeader(unique.split(UNIQUE_NAME_SEPARATOR)[0], unique, type_name, half, parent, grid_pos, block_pos, end_pos, i)
        if end_pos > len(data):
            raise _Truncated(f"grid '{header.name}' ends at byte {end_pos}, the file at {len(data)}")
        g = _Stream(data, grid_pos)
        g.unpack("I")  # compression
        header.metadata = _metadata(g)
        headers.append(header)
        s.pos = end_pos  # the next descriptor follows the grid
    return headers


_META_SCALARS = {"bool": "?", "int32": "i", "int64": "q", "float": "f", "double": "d"}
_META_VECTORS = {"vec3i": "3i", "vec3s": "3f", "vec3d": "3d", "vec2i": "2i", "vec2s": "2f", "vec2d": "2d"}


def _metadata(s):
    """A MetaMap: {name: value} of the types a renderer may need (strings, numbers, small vectors); others as bytes."""
    out = {}
    for _ in range(s.unpack("I")):
        name, type_name = s.string(), s.string()
        raw = s.take(s.unpack("I"))
        if type_name == "string":
            out[name] = raw.decode("utf-8", "replace")
        elif type_name in _META_SCALARS and len(raw) == struct.calcsize(_META_SCALARS[type_name]):
            out[name] = struct.unpack("<" + _META_SCALARS[type_name], raw)[0]
        elif type_name in _META_VECTORS and len(raw) == struct.calcsize(_META_VECTORS[type_name]):
            out[name] = struct.unpack("<" + _META_VECTORS[type_name], raw)
        else:
            out[name] = raw
    return out


def _transform(s, path, grid_name):
    """The grid's index-to-world map as a row-vector 4x4 matrix (OpenVDB's Mat4d is row-vector too)."""
    kind = s.string()
    m = np.eye(4)
    if kind in ("ScaleMap", "UniformScaleMap"):
        m[:3, :3] = np.diag(s.unpack("3d"))
        s.take(4 * 24)  # voxel size, inverse scale, inverse scale squared, inverse twice scale
    elif kind in ("ScaleTranslateMap", "UniformScaleTranslateMap"):
        m[3, :3] = s.unpack("3d")
        m[:3, :3] = np.diag(s.unpack("3d"))
        s.take(4 * 24)
    elif kind == "TranslationMap":
        m[3, :3] = s.unpack("3d")
    elif kind in ("AffineMap", "UnitaryMap"):
        m = np.array(s.unpack("16d"), dtype=np.float64).reshape(4, 4)
    else:
        raise GridError(f"{path}: {grid_name} has a {kind} transform: only linear transforms are read (not frustum maps)")
    return m


def _blosc_module(path, grid_name):
    try:
        import blosc
    except ImportError:
        raise GridError(f"{path}: {grid_name} is blosc-compressed: reading it needs the blosc package: pip install 'warpmedia[vdb]'") from None
    return blosc


def _data(s, dtype, count, compression):
    """io::readData: ``count`` values, uncompressed or in one zip or blosc chunk (size < 0: stored uncompressed)."""
    nbytes = dtype.itemsize * count
    if count == 0 and dtype == np.dtype("<f2"):
        return np.empty(0, dtype=dtype)  # io::HalfReader reads nothing for no values
    if compression & (COMPRESS_BLOSC | COMPRESS_ZIP):
        size = s.unpack("q")
        if size <= 0:
            if -size != nbytes:
                raise ValueError(f"an uncompressed chunk of {-size} bytes where {nbytes} were expected")
            raw = s.take(nbytes)
        elif compression & COMPRESS_BLOSC:
            import blosc

            raw = blosc.decompress(bytes(s.take(size)))
        else:
            raw = zlib.decompress(s.take(size))
        if len(raw) != nbytes:
            raise ValueError(f"a chunk decompressed to {len(raw)} bytes where {nbytes} were expected")
        return np.frombuffer(raw, dtype=dtype, count=count)
    return s.array(dtype, count)


def _compressed_values(s, value_dtype, stored_dtype, mask, compression, background):
    """io::readCompressedValues: a node's values, with its inactive ones rebuilt from the metadata byte."""
    size = len(mask)
    meta = s.unpack("b")
    inactive0 = background if meta == NO_MASK_OR_INACTIVE_VALS else -background
    inactive1 = background
    if meta in (NO_MASK_AND_ONE_INACTIVE_VAL, MASK_AND_ONE_INACTIVE_VAL, MASK_AND_TWO_INACTIVE_VALS):
        inactive0 = s.array(value_dtype, 1)[0]
        if meta == MASK_AND_TWO_INACTIVE_VALS:
            inactive1 = s.array(value_dtype, 1)[0]
    selection = None
    if meta in (MASK_AND_NO_INACTIVE_VALS, MASK_AND_ONE_INACTIVE_VAL, MASK_AND_TWO_INACTIVE_VALS):
        selection = s.mask({512: LEAF_LOG2, 4096: LOWER_LOG2, 32768: UPPER_LOG2}[size])
    if compression & COMPRESS_ACTIVE_MASK and meta != NO_MASK_AND_ALL_VALS:
        active = _data(s, stored_dtype, int(mask.sum()), compression)
        out = np.where(selection, inactive1, inactive0).astype(np.float64) if selection is not None else np.full(size, inactive0, dtype=np.float64)
        out[mask] = active
        return out
    return _data(s, stored_dtype, size, compression).astype(np.float64)


def _child_offsets(log2, child_dim):
    """Index-space offset of each child of a node with (2^log2)^3 children of width child_dim (z fastest)."""
    n = np.arange(1 << (3 * log2))
    dim = 1 << log2
    return np.stack([n >> (2 * log2), (n >> log2) & (dim - 1), n & (dim - 1)], axis=1) * child_dim


_UPPER_OFFSETS = _child_offsets(UPPER_LOG2, 1 << (LOWER_LOG2 + LEAF_LOG2))
_LOWER_OFFSETS = _child_offsets(LOWER_LOG2, 1 << LEAF_LOG2)
UPPER_DIM = 1 << (UPPER_LOG2 + LOWER_LOG2 + LEAF_LOG2)  # 4096 voxels per internal node of the upper level


def _tree(s, value_dtype, half, compression, path, grid_name):
    """Read a 5-4-3 tree's topology and buffers into (dense values, index origin of the box, background)."""
    stored_dtype = np.dtype("<f2") if half else value_dtype
    s.unpack("i")  # buffer count, always 1
    background = float(s.array(value_dtype, 1)[0])
    num_tiles, num_children = s.unpack("II")
    tiles = []  # (origin (3,), width, value)
    for _ in range(num_tiles):
        origin = np.array(s.unpack("3i"), dtype=np.int64)
        value = float(s.array(value_dtype, 1)[0])
        active = s.unpack("?")
        if active or value != background:
            tiles.append((origin, UPPER_DIM, value))
    leaves = []  # (origin, value mask) in the order their buffers follow
    uppers = []
    for _ in range(num_children):
        origin = np.array(s.unpack("3i"), dtype=np.int64)
        uppers.append(origin)
        _internal_topology(s, origin, UPPER_LOG2, value_dtype, stored_dtype, compression, background, tiles, leaves)
    # the buffers: one per leaf, in the order the topology listed them
    values = np.empty((len(leaves), 512), dtype=np.float32)
    for i, (_, mask) in enumerate(leaves):
        s.take(64)  # the leaf's value mask again
        values[i] = _compressed_values(s, value_dtype, stored_dtype, mask, compression, background)
    return _assemble(values, np.array([o for o, _ in leaves], dtype=np.int64).reshape(-1, 3), tiles, background, path, grid_name) + (background,)


def _internal_topology(s, origin, log2, value_dtype, stored_dtype, compression, background, tiles, leaves):
    child_mask = s.mask(log2)
    value_mask = s.mask(log2)
    node_values = _compressed_values(s, value_dtype, stored_dtype, value_mask, compression, background)
    offsets = _UPPER_OFFSETS if log2 == UPPER_LOG2 else _LOWER_OFFSETS
    width = 1 << (LOWER_LOG2 + LEAF_LOG2) if log2 == UPPER_LOG2 else 1 << LEAF_LOG2
    # tiles: values not under a child that are active or differ from the background
    is_tile = ~child_mask & (value_mask | (node_values != background))
    for n in np.nonzero(is_tile)[0]:
        tiles.append((origin + offsets[n], width, float(node_values[n])))
    for n in np.nonzero(child_mask)[0]:
        child = origin + offsets[n]
        if log2 == UPPER_LOG2:
            _internal_topology(s, child, LOWER_LOG2, value_dtype, stored_dtype, compression, background, tiles, leaves)
        else:
            leaves.append((child, s.mask(LEAF_LOG2)))


def _assemble(leaf_values, leaf_origins, tiles, background, path, grid_name):
    """One dense float32 array over the box of every leaf and tile, padded by one background voxel on each side."""
    boxes = [leaf_origins, leaf_origins + 8]
    if tiles:
        t_origin = np.array([t[0] for t in tiles], dtype=np.int64)
        t_width = np.array([t[1] for t in tiles], dtype=np.int64)[:, None]
        boxes += [t_origin, t_origin + t_width]
    corners = np.concatenate(boxes)
    if len(corners) == 0:
        raise GridError(f"{path}: {grid_name} is empty (no voxels)")
    if background != 0.0:
        raise GridError(f"{path}: {grid_name} has background value {background:g}: a density grid must be 0 outside its voxels")
    lo = corners.min(axis=0) - 1
    hi = corners.max(axis=0)  # exclusive, plus the padding voxel
    shape = tuple(int(x) for x in hi - lo + 1)
    if np.prod(shape, dtype=np.float64) > MAX_DENSE_VOXELS:
        raise GridError(f"{path}: {grid_name} spans {shape[0]}x{shape[1]}x{shape[2]} voxels, more than the {MAX_DENSE_VOXELS} a dense grid may hold")
    dense = np.zeros(shape, dtype=np.float32)
    for origin, width, value in tiles:
        a = origin - lo
        dense[a[0] : a[0] + width, a[1] : a[1] + width, a[2] : a[2] + width] = value
    for (a, b, c), values in zip((leaf_origins - lo).tolist(), leaf_values.reshape(-1, 8, 8, 8)):
        dense[a : a + 8, b : b + 8, c : c + 8] = values  # a leaf's values are x-major, z fastest, as NumPy's C order
    return dense, lo
