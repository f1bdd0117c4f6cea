"""USD stages in: UsdGeom, UsdShade, UsdLux and the ND_anisotropic_vdf medium convention."""

from .loader import SceneError, SceneWarning, load_usd, open_stage

__all__ = ["SceneError", "SceneWarning", "load_usd", "open_stage"]
