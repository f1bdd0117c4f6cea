"""warpmedia: product distance sampling for single scattering in participating media."""

__version__ = "0.1.0"

from . import io, sampling  # noqa: E402,F401
from .render import (  # noqa: E402,F401
    Camera,
    DiskLight,
    DistantLight,
    Medium,
    Mesh,
    PointLight,
    RectLight,
    Renderer,
    Scene,
    SphereLight,
    Spot,
    rect_light,
    render,
)
from .usd import SceneError, SceneWarning, load_usd  # noqa: E402,F401
