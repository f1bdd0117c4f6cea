"""The volumetric path tracer: scene description, upload, kernels, and the pass loop.

Names load on first use, so that ``warpmedia.render.scene`` (NumPy only) imports without Warp.
"""

import importlib

_EXPORTS = {
    **{name: "warpmedia.render.scene" for name in (
        "Camera", "DiskLight", "DistantLight", "DomeLight", "Medium", "Mesh", "PointLight", "RectLight", "Scene", "SphereLight", "Spot",
        "Texture", "rect_light",
    )},
    **{name: "warpmedia.render.techniques" for name in ("DEFAULT_TECHNIQUE", "PRODUCT", "resolve_technique", "technique_names")},
    "medium_at": "warpmedia.render.upload",
    "Renderer": "warpmedia.render.renderer",
    "render": "warpmedia.render.renderer",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'warpmedia.render' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
