"""Images out: OpenEXR and PNG files written atomically, and image comparison metrics."""

from .compare import mse, relmse, smape, error_heatmap
from .files import OutputError, check_writable, read_exr, write_exr, write_png, tonemap_srgb

__all__ = ["OutputError", "check_writable", "error_heatmap", "mse", "read_exr", "relmse", "smape", "tonemap_srgb", "write_exr", "write_png"]
