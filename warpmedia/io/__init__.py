"""Images out: OpenEXR and PNG files written atomically, and image comparison metrics."""

from .compare import mse, relmse, smape, error_heatmap
from .files import OutputError, PendingOutputs, check_writable, read_exr, tonemap_srgb, write_exr, write_png

__all__ = ["OutputError", "PendingOutputs", "check_writable", "error_heatmap", "mse", "read_exr", "relmse", "smape", "tonemap_srgb", "write_exr", "write_png"]
