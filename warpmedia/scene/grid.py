"""Grid media on the host: a density grid over a box of index space, times a medium's coefficients.

A :class:`DenseGrid` is a float32 array over a box of index space and the 4x4
index-to-world matrix (row-vector layout, as USD's; a voxel's value sits at its
integer index point, so trilinear lookups between voxel centres are what
NanoVDB and ``wp.volume_sample_f`` compute). A :class:`GridMedium` is a
:class:`Medium` whose ``sigma_a`` and ``sigma_s`` are the coefficients at
density 1 and whose ``density`` is a DenseGrid; its box is its boundary. The
readers of grid files are in ``warpmedia.io.vdb``; the device's copy (a
``wp.Volume`` and a majorant grid) is built on upload (``device/grids.py``).

Emission: ``temperature`` (kelvin) and ``emission`` (a scalar field) times
``emission_color``, each a DenseGrid in its own index space. The emitted
radiance per unit length (``emission_radiance``, on the density's voxels) is
emission x emission_color plus, where a temperature is given, Cycles'
Principled Volume blackbody at intensity 1: BLACKBODY_SCALE T^4 times the
blackbody's colour of luminance 1 (``blackbody_rgb``). docs/volumes.md says why.
"""

from dataclasses import dataclass

import numpy as np

from .model import Medium, Mesh

# radiance per unit length of a voxel at temperature T: BLACKBODY_SCALE T^4 (Stefan-Boltzmann's sigma / pi, times
# the 1e-6 Cycles' Principled Volume takes for its blackbody intensity of 1)
BLACKBODY_SCALE = 5.670373e-8 * 1e-6 / np.pi
# the blackbody colour table: kelvin from 0 in these steps, up to its end (hotter voxels take its last colour)
BLACKBODY_STEP, BLACKBODY_MAX = 25.0, 40000.0


class GridError(ValueError):
    """A grid file that cannot be used. The message names the file."""


@dataclass
class DenseGrid:
    """Grid values on a box of index space, and where that box lies in the world.

    ``values[a, b, c]`` is the value at index point ``index_origin + (a, b, c)``;
    outside the box the grid is zero. ``index_to_world`` maps a row vector
    ``(i, j, k, 1)`` to world space. A ``trainable`` grid is one whose voxels
    the backward pass differentiates (``warpmedia.renderer.gradient``): made in
    Python, never read from a file (``path`` is then empty).
    """

    values: np.ndarray
    index_origin: np.ndarray
    index_to_world: np.ndarray
    name: str = "density"
    path: str = ""
    trainable: bool = False

    def __post_init__(self):
        self.values = np.ascontiguousarray(self.values, dtype=np.float32)
        self.index_origin = np.asarray(self.index_origin, dtype=np.int64).reshape(3)
        self.index_to_world = np.asarray(self.index_to_world, dtype=np.float64).reshape(4, 4)
        where = self.path or self.name
        if self.values.ndim != 3 or min(self.values.shape) < 1:
            raise GridError(f"{where}: a grid must be a non-empty 3-D array, got shape {self.values.shape}")
        if not np.all(np.isfinite(self.values)):
            raise GridError(f"{where}: grid '{self.name}' has non-finite values")
        if np.any(self.values < 0):
            raise GridError(f"{where}: grid '{self.name}' has negative values (min {float(self.values.min()):g})")
        linear = self.index_to_world[:3, :3]
        if not np.all(np.isfinite(self.index_to_world)) or abs(np.linalg.det(linear)) < 1e-30:
            raise GridError(f"{where}: grid '{self.name}' has a singular or non-finite index-to-world transform")
        if self.trainable and self.path:
            raise GridError(f"{self.path}: grid '{self.name}' was read from a file and cannot be trainable")

    @staticmethod
    def from_voxel_size(values, voxel_size, origin=(0.0, 0.0, 0.0), name="density"):
        """A grid of cubic voxels whose index point (0, 0, 0) lies at world ``origin``."""
        m = np.eye(4)
        m[:3, :3] *= float(voxel_size)
        m[3, :3] = origin
        return DenseGrid(values, (0, 0, 0), m, name=name)

    @property
    def world_to_index(self):
        return np.linalg.inv(self.index_to_world)


@dataclass(eq=False)
class GridMedium(Medium):
    """A heterogeneous medium: sigma(x) = density(x) * (sigma_a, sigma_s), per scene unit."""

    density: DenseGrid = None
    temperature: DenseGrid = None
    emission: DenseGrid = None
    emission_color: np.ndarray = None

    def __post_init__(self):
        super().__post_init__()
        if not isinstance(self.density, DenseGrid):
            raise ValueError(f"{self.name}: a grid medium needs a density grid")
        for name in ("temperature", "emission"):
            if getattr(self, name) is not None and not isinstance(getattr(self, name), DenseGrid):
                raise ValueError(f"{self.name}: {name} must be a DenseGrid")
        self.emission_color = np.broadcast_to(np.asarray(1.0 if self.emission_color is None else self.emission_color, dtype=np.float64), (3,)).copy()
        if not np.all(np.isfinite(self.emission_color)) or np.any(self.emission_color < 0):
            raise ValueError(f"{self.name}: emission_color must be finite and non-negative")

    @property
    def box_to_world(self):
        """Row-vector 4x4 map from box coordinates q (box = [0, n-1]^3) to world space."""
        shift = np.eye(4)
        shift[3, :3] = self.density.index_origin
        return shift @ self.density.index_to_world

    def world_bounds(self):
        """The world-space corners (8, 3) of the grid's box: the medium is zero outside them."""
        n = np.array(self.density.values.shape, dtype=np.float64) - 1.0
        corners = np.array([[x, y, z, 1.0] for x in (0, n[0]) for y in (0, n[1]) for z in (0, n[2])])
        return (corners @ self.box_to_world)[:, :3]

    def boundary(self, index):
        """The box's closed, outward-facing mesh: the medium boundary of ``scene.media[index]`` (this medium)."""
        triangles = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
        triangles = np.array(triangles)
        if np.linalg.det(self.box_to_world[:3, :3]) < 0:
            triangles = triangles[:, ::-1]  # a mirroring transform turns the winding over
        return Mesh(self.world_bounds(), triangles, interior_medium=index, name=self.name)


def _lobe(wavelength, mean, low, high):
    sigma = np.where(wavelength < mean, low, high)
    return np.exp(-0.5 * ((wavelength - mean) / sigma) ** 2)


def blackbody_rgb(kelvin):
    """The linear Rec.709 colour of a blackbody at ``kelvin`` (array-like), of luminance 1; 0 at 0 K.

    Planck's law against the CIE 1931 observer (Wyman, Sloan and Shirley's 2013 fit of its
    curves), from 380 to 780 nm, XYZ to Rec.709 (D65); channels below 0 are clipped.
    """
    t = np.asarray(kelvin, dtype=np.float64).reshape(-1)
    lam = np.arange(380.0, 781.0, 1.0)  # nm
    x = 1.056 * _lobe(lam, 599.8, 37.9, 31.0) + 0.362 * _lobe(lam, 442.0, 16.0, 26.7) - 0.065 * _lobe(lam, 501.1, 20.4, 26.2)
    y = 0.821 * _lobe(lam, 568.8, 46.9, 40.5) + 0.286 * _lobe(lam, 530.9, 16.3, 31.1)
    z = 1.217 * _lobe(lam, 437.0, 11.8, 36.0) + 0.681 * _lobe(lam, 459.0, 26.0, 13.8)
    c2 = 1.438776877e7  # h c / k, in nm K
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        planck = 1.0 / (lam[None, :] ** 5 * np.expm1(c2 / (lam[None, :] * t[:, None])))
    planck = np.nan_to_num(planck, nan=0.0, posinf=0.0)
    xyz = planck @ np.stack([x, y, z], axis=1)
    to_rgb = np.array([[3.2404542, -1.5371385, -0.4985314], [-0.9692660, 1.8760108, 0.0415560], [0.0556434, -0.2040259, 1.0572252]])
    rgb = np.clip(xyz @ to_rgb.T, 0.0, None)
    lum = rgb @ np.array([0.2126, 0.7152, 0.0722])
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(lum[:, None] > 0, rgb / lum[:, None], 0.0)
    return out.reshape(np.shape(kelvin) + (3,))


def on_lattice(field, density):
    """``field``'s values at ``density``'s voxels (its index points), 0 outside ``field``'s box.

    Exact (a copy of the overlap) when both share an index-to-world transform, as a simulation's fields do;
    else trilinear between ``field``'s voxels.
    """
    shape = density.values.shape
    if np.allclose(field.index_to_world, density.index_to_world, rtol=0, atol=1e-9):
        out = np.zeros(shape, dtype=np.float32)
        shift = field.index_origin - density.index_origin  # field index 0 sits at this density index
        lo = np.maximum(shift, 0)
        hi = np.minimum(shift + np.array(field.values.shape), np.array(shape))
        if np.all(hi > lo):
            out[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = field.values[
                lo[0] - shift[0] : hi[0] - shift[0], lo[1] - shift[1] : hi[1] - shift[1], lo[2] - shift[2] : hi[2] - shift[2]
            ]
        return out
    index = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), axis=-1).reshape(-1, 3) + density.index_origin
    world = np.c_[index, np.ones(len(index))] @ density.index_to_world
    q = (world @ field.world_to_index)[:, :3] - field.index_origin
    n = np.array(field.values.shape)
    base = np.floor(q).astype(np.int64)
    frac = q - base
    total = np.zeros(len(q))
    for corner in range(8):
        offset = np.array([(corner >> 2) & 1, (corner >> 1) & 1, corner & 1])
        at = base + offset
        weight = np.prod(np.where(offset == 1, frac, 1.0 - frac), axis=1)
        inside = np.all((at >= 0) & (at < n), axis=1)
        atc = np.clip(at, 0, n - 1)
        total += np.where(inside, weight * field.values[atc[:, 0], atc[:, 1], atc[:, 2]], 0.0)
    return total.reshape(shape).astype(np.float32)


_BLACKBODY_TABLE = None


def _blackbody_table():
    global _BLACKBODY_TABLE
    if _BLACKBODY_TABLE is None:
        _BLACKBODY_TABLE = blackbody_rgb(np.arange(0.0, BLACKBODY_MAX + BLACKBODY_STEP, BLACKBODY_STEP))
    return _BLACKBODY_TABLE


def blackbody_radiance(kelvin):
    """The emitted radiance per unit length (..., 3) of voxels at ``kelvin``: BLACKBODY_SCALE T^4 times the
    tabulated colour of luminance 1, linear between the table's entries (what the renderer uploads)."""
    t = np.asarray(kelvin, dtype=np.float64)
    table = _blackbody_table()
    knots = np.arange(0.0, BLACKBODY_MAX + BLACKBODY_STEP, BLACKBODY_STEP)
    colour = np.stack([np.interp(t, knots, table[:, c]) for c in range(3)], axis=-1)
    return (BLACKBODY_SCALE * t**4)[..., None] * colour


def blackbody_radiance_derivative(kelvin):
    """d blackbody_radiance / dT (..., 3): 4 S T^3 c(T) + S T^4 c'(T), c' the slope of the table's piece
    that holds T (the right-hand piece at a knot; 0 beyond the table's end, where the colour is constant)."""
    t = np.asarray(kelvin, dtype=np.float64)
    table = _blackbody_table()
    knots = np.arange(0.0, BLACKBODY_MAX + BLACKBODY_STEP, BLACKBODY_STEP)
    colour = np.stack([np.interp(t, knots, table[:, c]) for c in range(3)], axis=-1)
    piece = np.clip(np.floor(t / BLACKBODY_STEP).astype(np.int64), 0, len(knots) - 2)
    slope = (table[piece + 1] - table[piece]) / BLACKBODY_STEP
    slope = np.where((t >= BLACKBODY_MAX)[..., None], 0.0, slope)
    return (4.0 * BLACKBODY_SCALE * t**3)[..., None] * colour + (BLACKBODY_SCALE * t**4)[..., None] * slope


def emission_trainable(medium):
    """Whether the backward pass differentiates ``medium``'s emission (its emission or temperature field is trainable)."""
    return any(f is not None and f.trainable for f in (getattr(medium, "emission", None), getattr(medium, "temperature", None)))


def emission_radiance(medium):
    """The emitted radiance per unit length at ``medium``'s density voxels, (nx, ny, nz, 3) float32; None without emission.

    A medium whose emission is trainable gets an array even where it is all 0, so that the backward
    pass has a grid to differentiate.
    """
    if medium.emission is None and medium.temperature is None:
        return None
    shape = medium.density.values.shape
    out = np.zeros(shape + (3,), dtype=np.float32)
    if medium.emission is not None and np.any(medium.emission_color > 0):
        out += on_lattice(medium.emission, medium.density)[..., None] * medium.emission_color.astype(np.float32)
    if medium.temperature is not None:
        t = on_lattice(medium.temperature, medium.density).astype(np.float64)
        out += blackbody_radiance(t).astype(np.float32)
    return out if np.any(out > 0) or emission_trainable(medium) else None
