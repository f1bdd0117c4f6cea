"""The host-side scene: plain NumPy data that the USD loader builds and the renderer uploads once.

``model.py`` holds the camera, meshes, lights and homogeneous media; ``grid.py``
the density grids and grid media; ``parameters.py`` which host value each USD
attribute became, for gradients. Nothing here imports Warp.
"""

from .grid import DenseGrid, GridError, GridMedium
from .model import (
    LIGHT_TYPES,
    Camera,
    DiskLight,
    DistantLight,
    DomeLight,
    Medium,
    Mesh,
    PointLight,
    RectLight,
    Scene,
    SphereLight,
    Spot,
    SurfaceModel,
    Texture,
    rect_light,
)
from .parameters import ParameterError, scene_parameters, trainable_density, trainable_emission

__all__ = [
    "Camera", "DenseGrid", "DiskLight", "DistantLight", "DomeLight", "GridError", "GridMedium", "LIGHT_TYPES", "Medium", "Mesh",
    "ParameterError", "PointLight", "RectLight", "Scene", "SphereLight", "Spot", "SurfaceModel", "Texture", "rect_light", "scene_parameters",
    "trainable_density", "trainable_emission",
]
