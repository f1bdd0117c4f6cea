"""Density grids in and out: NanoVDB files through Warp, OpenVDB files through our own reader.

A grid is read into a :class:`~warpmedia.scene.DenseGrid` over the index box
of the grid's allocated voxels, padded by one background voxel on each side.

- ``.nvdb``: every segment of the file (a NanoVDB file is a sequence of
  segments, each with its own grids; ``wp.Volume.load_from_nvdb`` reads the
  first one, so each segment is cut out and handed to it alone). Files
  compressed with blosc need the ``blosc`` package (``pip install
  warpmedia[vdb]``); zip and uncompressed files need nothing more.
- ``.vdb``: ``warpmedia.io.openvdb``, a NumPy reader of the OpenVDB format
  (float, double and half grids; zip, blosc or no compression), with no system
  package (docs/decisions.md says why not tinyvdb or nanovdb_convert).
- :func:`write_nvdb` writes a NumPy grid as a zip-compressed ``.nvdb`` through
  ``wp.Volume.load_from_numpy`` and ``save_to_nvdb``, named so that a USD
  field's ``fieldName`` finds it.

A grid is chosen by name and, among grids of that name, by index (USD's
``fieldName`` and ``fieldIndex``); with no name, by its index in the file.
Only fog volumes (densities) are read: a level set is refused, since its
values are signed distances, not densities. Every failure is a
:class:`GridError` whose one-line message names the file and the grid.

The dense box is that of the allocated leaves and of the active box the file
records (so NanoVDB's constant tiles are read too); it is refused beyond
2^28 voxels.
"""

import os
import struct
import tempfile
import zlib

import numpy as np
import warp as wp

from ..scene.grid import DenseGrid, GridError
from . import openvdb

# NanoVDB's GridData: the grid's name is a char[256] at byte 40 and a checksum of all ones means "none"
# (the layout Warp's save_to_nvdb itself reads)
_GRID_NAME_OFFSET = 40
_GRID_NAME_SIZE = 256
_CHECKSUM_OFFSET = 8
_NO_CHECKSUM = np.uint64(0xFFFFFFFFFFFFFFFF)


def _volume_bytes(volume):
    return volume.array().numpy().view(np.uint8)


def _grid_name(volume):
    return volume.get_grid_info().name


def write_nvdb(path, grid):
    """Write ``grid`` (a :class:`DenseGrid`) as a zip-compressed NanoVDB file named ``grid.name``.

    The file is written beside ``path`` and renamed over it, so a failure leaves no partial file.
    """
    path = os.fspath(path)
    m = grid.index_to_world
    if not np.allclose(m[:3, :3], np.diag(np.diag(m[:3, :3]))) or not np.allclose(np.diag(m[:3, :3]), m[0, 0]):
        raise GridError(f"{path}: only cubic, axis-aligned voxels can be written (got {m[:3, :3].tolist()})")
    origin = m[3, :3] + m[0, 0] * grid.index_origin
    volume = wp.Volume.load_from_numpy(grid.values, min_world=tuple(origin), voxel_size=float(m[0, 0]), bg_value=0.0, device="cpu")
    save_named_volume(volume, path, grid.name)


def save_named_volume(volume, path, name):
    """Save a CPU ``wp.Volume`` as a zip-compressed ``.nvdb`` whose grid is called ``name`` (atomically)."""
    raw = _volume_bytes(volume)
    encoded = name.encode()
    if len(encoded) >= _GRID_NAME_SIZE:
        raise GridError(f"{path}: grid name '{name}' is longer than {_GRID_NAME_SIZE - 1} bytes")
    raw[_GRID_NAME_OFFSET : _GRID_NAME_OFFSET + _GRID_NAME_SIZE] = 0
    raw[_GRID_NAME_OFFSET : _GRID_NAME_OFFSET + len(encoded)] = np.frombuffer(encoded, dtype=np.uint8)
    raw[_CHECKSUM_OFFSET : _CHECKSUM_OFFSET + 8] = np.frombuffer(_NO_CHECKSUM.tobytes(), dtype=np.uint8)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=directory)
    os.close(fd)
    try:
        volume.save_to_nvdb(tmp, codec="zip")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private; a grid file is as readable as any other
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


NANOVDB_MAGICS = (0x304244566F6E614E, 0x324244566F6E614E)  # "NanoVDB0", "NanoVDB2"
NANOVDB_FILE_HEADER = 16  # magic u64, version u32, grid count u16, codec u16
NANOVDB_META = 176  # FileMetaData, followed by the grid's name
NANOVDB_CLASSES = {0: "unknown", 1: "level set", 2: "fog volume", 3: "staggered", 4: "point index", 5: "point data", 6: "topology", 7: "voxel volume", 8: "index", 9: "tensor"}
NANOVDB_CODECS = {0: "none", 1: "zip", 2: "blosc"}
LEVEL_SET = "level set"


class _NanoGrid:
    """One grid of a .nvdb file, as its segment's metadata describes it."""

    def __init__(self, name, grid_class, index_bbox, codec, segment, position):
        self.name, self.grid_class, self.index_bbox, self.codec = name, grid_class, index_bbox, codec
        self.segment, self.position = segment, position


def nanovdb_grids(path, data):
    """[_NanoGrid] of every grid of every segment, checked against the file's length (a truncated file is a GridError)."""
    if not data:
        raise GridError(f"{path}: the file is empty")
    grids, pos = [], 0
    while pos < len(data):
        if len(data) - pos < NANOVDB_FILE_HEADER:
            raise GridError(f"{path}: truncated NanoVDB file (a segment header at byte {pos} is cut off)")
        magic, version, count, codec = struct.unpack_from("<QIHH", data, pos)
        if magic not in NANOVDB_MAGICS:
            what = "not a NanoVDB file (no NanoVDB signature)" if pos == 0 else f"not a readable NanoVDB file (no segment signature at byte {pos})"
            raise GridError(f"{path}: {what}")
        if version >> 21 != 32:
            raise GridError(f"{path}: NanoVDB version {version >> 21}.{(version >> 10) & 0x7FF} is not supported (32.x is)")
        if codec not in NANOVDB_CODECS:
            raise GridError(f"{path}: not a readable NanoVDB file (unknown codec {codec})")
        start, meta, sizes, names = pos, pos + NANOVDB_FILE_HEADER, [], []
        for _ in range(count):
            if meta + NANOVDB_META > len(data):
                raise GridError(f"{path}: truncated NanoVDB file (grid metadata at byte {meta} is cut off)")
            file_size = struct.unpack_from("<Q", data, meta + 8)[0]
            grid_class = struct.unpack_from("<I", data, meta + 36)[0]
            name_size = struct.unpack_from("<I", data, meta + 136)[0]
            index_bbox = np.array(struct.unpack_from("<6i", data, meta + 88), dtype=np.int64).reshape(2, 3)
            raw_name = data[meta + NANOVDB_META : meta + NANOVDB_META + name_size]
            names.append((raw_name.split(b"\0")[0].decode("utf-8", "replace"), NANOVDB_CLASSES.get(grid_class, "unknown"), index_bbox))
            sizes.append(file_size)
            meta += NANOVDB_META + name_size
        end = meta
        for file_size in sizes:
            if codec:  # each grid is one chunk: its u64 size, then the bytes (NanoVDB counts the size in fileSize, Warp does not)
                if end + 8 > len(data):
                    raise GridError(f"{path}: truncated NanoVDB file ({end + 8} bytes expected, {len(data)} found)")
                file_size = 8 + struct.unpack_from("<Q", data, end)[0]
            end += file_size
        if end > len(data):
            raise GridError(f"{path}: truncated NanoVDB file ({end} bytes expected, {len(data)} found)")
        segment = data[start:end]
        grids += [_NanoGrid(name, grid_class, bbox, NANOVDB_CODECS[codec], segment, k) for k, (name, grid_class, bbox) in enumerate(names)]
        pos = end
    return grids


def _load_nanovdb(path, grid):
    """The CPU wp.Volume of one grid: its segment alone through Warp, then its position in the segment."""
    if grid.codec == "blosc":
        try:
            import blosc  # noqa: F401
        except ImportError:
            raise GridError(f"{path}: blosc-compressed NanoVDB needs the blosc package: pip install 'warpmedia[vdb]'") from None
    try:
        volume = wp.Volume.load_from_nvdb(grid.segment, device="cpu")
        for _ in range(grid.position):
            volume = volume.load_next_grid() if volume is not None else None
    except RuntimeError as err:
        if "blosc" in str(err):
            raise GridError(f"{path}: blosc-compressed NanoVDB needs the blosc package: pip install 'warpmedia[vdb]'") from None
        raise GridError(f"{path}: grid '{grid.name}': not a readable NanoVDB grid ({err})") from None
    except (zlib.error, struct.error, ValueError) as err:
        raise GridError(f"{path}: grid '{grid.name}': truncated or corrupt NanoVDB data ({err})") from None
    if volume is None:
        raise GridError(f"{path}: grid '{grid.name}': truncated NanoVDB data")
    return volume


def _extension(path):
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".vdb", ".nvdb"):
        raise GridError(f"{path}: not a grid file (expected .vdb or .nvdb)")
    return ext


def grid_names(path):
    """[(name, class)] of every grid in a .vdb or .nvdb file, in file order."""
    path = os.fspath(path)
    ext = _extension(path)
    data = openvdb.read_bytes(path)
    if ext == ".vdb":
        return [(h.name, h.grid_class) for h in openvdb.read_headers(path, data)]
    return [(g.name, g.grid_class) for g in nanovdb_grids(path, data)]


def _refuse_level_set(path, name, grid_class):
    if grid_class == LEVEL_SET:
        raise GridError(
            f"{path}: grid '{name}' is a level set (signed distances to a surface), not a density: "
            "convert it to a fog volume first (OpenVDB's tools::sdfToFogVolume, Houdini's VDB Convert SDF to Fog)"
        )


def load_volume(path, field, index=0):
    """The CPU ``wp.Volume`` of the ``index``-th grid named ``field`` in a ``.nvdb`` file (any name when ``field`` is empty)."""
    path = os.fspath(path)
    if _extension(path) != ".nvdb":
        raise GridError(f"{path}: only .nvdb files load as a wp.Volume")
    grids = nanovdb_grids(path, openvdb.read_bytes(path))
    return _load_nanovdb(path, openvdb.select(path, grids, field, index))


@wp.kernel(enable_backward=False)
def _lookup_box(volume: wp.uint64, origin: wp.vec3i, ny: int, nz: int, out: wp.array(dtype=wp.float32)):
    n = wp.tid()
    i = origin[0] + n // (ny * nz)
    j = origin[1] + (n // nz) % ny
    k = origin[2] + n % nz
    out[n] = wp.volume_lookup_f(volume, i, j, k)


@wp.kernel(enable_backward=False)
def _lookup_box_double(volume: wp.uint64, origin: wp.vec3i, ny: int, nz: int, out: wp.array(dtype=wp.float32)):
    n = wp.tid()
    i = origin[0] + n // (ny * nz)
    j = origin[1] + (n // nz) % ny
    k = origin[2] + n % nz
    out[n] = wp.float32(wp.volume_lookup(volume, i, j, k, dtype=wp.float64))


def read_grid(path, field, index=0):
    """Grid ``field`` of a ``.nvdb``/``.vdb`` file as a :class:`DenseGrid` (float, double or half values >= 0).

    ``index`` picks among grids of that name (USD's ``fieldIndex``); an empty
    ``field`` picks the ``index``-th grid of the file.
    """
    path = os.fspath(path)
    if _extension(path) == ".vdb":
        return _read_vdb(path, field, index)
    grids = nanovdb_grids(path, openvdb.read_bytes(path))
    grid = openvdb.select(path, grids, field, index)
    _refuse_level_set(path, grid.name, grid.grid_class)
    volume = _load_nanovdb(path, grid)
    info = volume.get_grid_info()
    kernel = {"float": _lookup_box, "double": _lookup_box_double}.get(info.type_str)
    if kernel is None:
        raise GridError(f"{path}: grid '{grid.name}' holds {info.type_str} values, not float")
    voxels = volume.get_voxels().numpy()
    boxes = [voxels.astype(np.int64)]
    if np.all(grid.index_bbox[0] <= grid.index_bbox[1]) and np.any(grid.index_bbox != 0):
        boxes.append(grid.index_bbox)  # the active box NanoVDB records (tiles included); Warp's writer leaves it 0
    corners = np.concatenate(boxes)
    if len(voxels) == 0 or len(corners) == 0:
        raise GridError(f"{path}: grid '{grid.name}' is empty (no voxels)")
    lo = corners.min(axis=0) - 1  # one background voxel on each side
    hi = corners.max(axis=0) + 1
    shape = tuple(int(s) for s in hi - lo + 1)
    if np.prod(shape, dtype=np.float64) > openvdb.MAX_DENSE_VOXELS:
        raise GridError(f"{path}: grid '{grid.name}' spans {shape[0]}x{shape[1]}x{shape[2]} voxels, more than the {openvdb.MAX_DENSE_VOXELS} a dense grid may hold")
    values = wp.empty(int(np.prod(shape)), dtype=wp.float32, device="cpu")
    wp.launch(kernel, dim=values.shape[0], inputs=[volume.id, wp.vec3i(*lo.tolist()), shape[1], shape[2], values], device="cpu")
    m = np.eye(4)
    m[:3, :3] = np.array(info.transform_matrix, dtype=np.float64).reshape(3, 3).T  # NanoVDB's column-vector map
    m[3, :3] = np.array(info.translation, dtype=np.float64)
    return DenseGrid(values.numpy().reshape(shape), lo, m, name=grid.name, path=path)


def _read_vdb(path, field, index):
    data = openvdb.read_bytes(path)
    headers = openvdb.read_headers(path, data)
    header = openvdb.select(path, headers, field, index)
    _refuse_level_set(path, header.name, header.grid_class)
    grid = openvdb.read_vdb(path, header, data=data)
    return DenseGrid(grid.values, grid.index_origin, grid.index_to_world, name=header.name, path=path)
