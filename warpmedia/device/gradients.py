"""The device's gradient accumulators: one ``GradientData`` per launch that runs beside others.

The backward pass (``kernels/gradient.py``) adds dL/dparameter into these
arrays. A CPU ``wp.atomic_add`` is a plain add, so launches that run at the
same time from different threads each get their own set (``gradient_data``),
summed on the host afterwards. The arrays hold the gradient with respect to the
device's own values, in scene units; ``renderer/gradient.py`` maps them to the
USD attributes they came from.

Trainable density grids: a grid medium whose ``DenseGrid`` has ``trainable``
set gets its voxels a run of ``d_density`` (``grid_voxels`` is its first
voxel, -1 for a grid that is not trainable) and a density floor
(``trainable_floor``): the least rate of tentative collisions that its
tracking keeps everywhere in its box, so that voxels of density 0 still get a
gradient.

Trainable emission: a grid medium whose emission or temperature field is
trainable gets a run of ``d_emitted``, dL/d(the emitted radiance at each of its
density's voxels) (``emission_voxels`` its first, -1 otherwise); the host maps
it to the field (scene/parameters.py, ``EmissionField``).
"""

import numpy as np
import warp as wp

from ..scene.grid import GridMedium, emission_trainable

wp.set_module_options({"enable_backward": False})

# a trainable grid's tracking keeps tentative collisions at least this share of its densest voxel's rate,
# or of the rate that gives an optical depth of 1 across its box, whichever is larger
TRAINABLE_FLOOR_SHARE = 0.05


@wp.struct
class GradientData:
    """dL/d(device value), added to by one launch; the grid fields say which voxels are trainable."""

    d_sigma_t: wp.array(dtype=wp.vec3)  # per medium: through its extinction (homogeneous, or a grid's at density 1)
    d_sigma_s: wp.array(dtype=wp.vec3)  # per medium: through sigma_s as a factor (not through sigma_t)
    d_g: wp.array(dtype=wp.float32)  # per medium: the HG anisotropy
    d_radiance: wp.array(dtype=wp.vec3)  # per device light: its Light.radiance
    d_density: wp.array(dtype=wp.float32)  # every trainable grid's voxels, each a run of grid_shape's size
    grid_voxels: wp.array(dtype=wp.int32)  # per grid (SceneData.grids): its first voxel in d_density, or -1
    grid_shape: wp.array(dtype=wp.vec3i)  # per grid: its voxel array's shape
    grid_floor: wp.array(dtype=wp.float32)  # per grid: the density floor of its tentative collisions (0 if not trainable)
    d_emitted: wp.array(dtype=wp.vec3)  # every trainable emission's voxels (the density's), each a run of grid_shape's size
    emission_voxels: wp.array(dtype=wp.int32)  # per grid: its first voxel in d_emitted, or -1


def grid_media(media):
    """The indices into ``media`` of the grid media, in the order of ``SceneData.grids`` (device/grids.py)."""
    return [i for i, m in enumerate(media) if isinstance(m, GridMedium)]


def trainable_floor(medium):
    """The density floor of a trainable grid's tentative collisions (``TRAINABLE_FLOOR_SHARE``)."""
    values = medium.density.values
    diagonal = float(np.linalg.norm(medium.world_bounds().max(axis=0) - medium.world_bounds().min(axis=0)))
    st_max = float(np.max(medium.sigma_t))
    unit_depth = 1.0 / (st_max * diagonal) if st_max > 0 and diagonal > 0 else 1.0
    return TRAINABLE_FLOOR_SHARE * max(float(values.max()), unit_depth)


class GradientLayout:
    """Where each trainable grid's voxels lie in ``d_density``, for a scene's media and lights."""

    def __init__(self, media, light_count):
        self.media_count = max(len(media), 1)
        self.light_count = max(int(light_count), 1)
        self.grid_media = grid_media(media)
        self.voxel_offset = {}  # medium index -> first voxel
        self.emitted_offset = {}  # medium index -> first voxel of d_emitted
        offsets, shapes, floors, emitted = [], [], [], []
        total = 0
        emitted_total = 0
        for i in self.grid_media:
            m = media[i]
            shape = m.density.values.shape
            if emission_trainable(m):
                self.emitted_offset[i] = emitted_total
                emitted.append(emitted_total)
                emitted_total += int(np.prod(shape))
            else:
                emitted.append(-1)
            if getattr(m.density, "trainable", False):
                self.voxel_offset[i] = total
                offsets.append(total)
                floors.append(trainable_floor(m))
                total += int(np.prod(shape))
            else:
                offsets.append(-1)
                floors.append(0.0)
            shapes.append(shape)
        self.voxel_count = total
        self.emitted_count = emitted_total
        self.emitted_offsets = np.array(emitted or [-1], dtype=np.int32)
        self.offsets = np.array(offsets or [-1], dtype=np.int32)
        self.shapes = np.array(shapes or [(1, 1, 1)], dtype=np.int32)
        self.floors = np.array(floors or [0.0], dtype=np.float32)


def gradient_data(layout, device="cpu"):
    """A zeroed ``GradientData`` for ``layout`` (one per launch that runs beside others)."""
    g = GradientData()
    g.d_sigma_t = wp.zeros(layout.media_count, dtype=wp.vec3, device=device)
    g.d_sigma_s = wp.zeros(layout.media_count, dtype=wp.vec3, device=device)
    g.d_g = wp.zeros(layout.media_count, dtype=wp.float32, device=device)
    g.d_radiance = wp.zeros(layout.light_count, dtype=wp.vec3, device=device)
    g.d_density = wp.zeros(max(layout.voxel_count, 1), dtype=wp.float32, device=device)
    g.grid_voxels = wp.array(layout.offsets, dtype=wp.int32, device=device)
    g.grid_shape = wp.array(layout.shapes, dtype=wp.vec3i, device=device)
    g.grid_floor = wp.array(layout.floors, dtype=wp.float32, device=device)
    g.d_emitted = wp.zeros(max(layout.emitted_count, 1), dtype=wp.vec3, device=device)
    g.emission_voxels = wp.array(layout.emitted_offsets, dtype=wp.int32, device=device)
    return g


def zero_gradient_data(g):
    for array in (g.d_sigma_t, g.d_sigma_s, g.d_g, g.d_radiance, g.d_density, g.d_emitted):
        array.zero_()


def gradient_sums(datas):
    """The float64 sums over launches of each accumulator: a dict of NumPy arrays."""
    names = ("d_sigma_t", "d_sigma_s", "d_g", "d_radiance", "d_density", "d_emitted")
    sums = {}
    for name in names:
        total = None
        for g in datas:
            a = getattr(g, name).numpy().astype(np.float64)
            total = a if total is None else total + a
        sums[name] = total
    return sums
