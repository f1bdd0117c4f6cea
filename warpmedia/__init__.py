"""warpmedia: product distance sampling for single scattering in participating media.

The public names load on first use (module ``__getattr__``), so that
``import warpmedia`` and the command line start without importing Warp or USD.
"""

import importlib
import sys
import types

__version__ = "0.1.0"

# public name -> the module that defines it
_EXPORTS = {
    **{name: "warpmedia.render" for name in (
        "Camera", "DiskLight", "DistantLight", "DomeLight", "Medium", "Mesh", "PointLight", "RectLight", "Renderer", "Scene",
        "SphereLight", "Spot", "Texture", "rect_light", "render",
    )},
    **{name: "warpmedia.usd" for name in ("SceneError", "SceneWarning", "load_usd")},
}
_SUBMODULES = ("io", "render", "sampling", "usd", "cli")

__all__ = sorted(_EXPORTS) + ["io", "sampling"]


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


class _Package(types.ModuleType):
    """Keeps ``warpmedia.render`` the function: importing the subpackage must not rebind the name."""

    def __setattr__(self, name, value):
        if name == "render" and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
