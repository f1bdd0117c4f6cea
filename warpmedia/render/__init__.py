"""The volumetric path tracer: scene description, kernels and the multi-threaded host loop."""

from .renderer import DEFAULT_TECHNIQUE, PRODUCT, Renderer, medium_at, render, resolve_technique, technique_names
from .scene import Camera, DiskLight, DistantLight, Medium, Mesh, PointLight, RectLight, Scene, SphereLight, Spot, rect_light

__all__ = [
    "Camera", "DiskLight", "DistantLight", "Medium", "Mesh", "PointLight", "RectLight", "Renderer", "Scene",
    "SphereLight", "Spot", "DEFAULT_TECHNIQUE", "PRODUCT", "medium_at", "rect_light", "render", "resolve_technique", "technique_names",
]
