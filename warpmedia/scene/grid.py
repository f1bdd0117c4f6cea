"""Grid media on the host: a density grid over a box of index space, times a medium's coefficients.

A :class:`DenseGrid` is a float32 array over a box of index space and the 4x4
index-to-world matrix (row-vector layout, as USD's; a voxel's value sits at its
integer index point, so trilinear lookups between voxel centres are what
NanoVDB and ``wp.volume_sample_f`` compute). A :class:`GridMedium` is a
:class:`Medium` whose ``sigma_a`` and ``sigma_s`` are the coefficients at
density 1 and whose ``density`` is a DenseGrid; its box is its boundary. The
readers of grid files are in ``warpmedia.io.vdb``; the device's copy (a
``wp.Volume`` and a majorant grid) is built on upload (``device/grids.py``).

Emission is held on the host for the renderer to come (the kernels do not read
it yet): ``temperature`` (kelvin, for blackbody emission) and ``emission`` (a
scalar field) times ``emission_color`` (radiance per scene unit per unit of
the field, RGB), each a DenseGrid in its own index space.
"""

from dataclasses import dataclass

import numpy as np

from .model import Medium, Mesh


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
