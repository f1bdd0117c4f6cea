"""warpmedia: product distance sampling for single scattering in participating media.

The public names load on first use (module ``__getattr__``), so that
``import warpmedia`` and the command line start without importing Warp or USD.
"""

import importlib

__version__ = "0.1.0"

# public name -> the module that defines it
_EXPORTS = {
    **{name: "warpmedia.scene" for name in (
        "Camera", "DenseGrid", "DiskLight", "DistantLight", "DomeLight", "GridMedium", "Medium", "Mesh", "PointLight", "RectLight",
        "ParameterError", "Scene", "SphereLight", "Spot", "SurfaceModel", "Texture", "rect_light", "trainable_density", "trainable_emission",
    )},
    **{name: "warpmedia.renderer" for name in ("Adam", "RenderWarning", "Renderer", "denoise", "render")},
    **{name: "warpmedia.usd" for name in ("SceneError", "SceneWarning", "load_usd")},
}
_SUBMODULES = ("cli", "device", "io", "kernels", "renderer", "sampling", "scene", "usd")

__all__ = sorted(_EXPORTS) + ["io", "sampling", "scene"]


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f"warpmedia.{name}")
    else:
        raise AttributeError(f"module 'warpmedia' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS) | set(_SUBMODULES))
