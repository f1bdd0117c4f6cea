"""Images out: OpenEXR and PNG files written atomically, and image comparison metrics."""

from .compare import mse, relmse, smape, error_heatmap
from .files import EXR_LAYERS, OutputError, PendingOutputs, check_writable, read_exr, read_exr_layers, tonemap_srgb, write_exr, write_png

__all__ = ["EXR_LAYERS", "OutputError", "PendingOutputs", "check_writable", "error_heatmap", "mse", "read_exr", "read_exr_layers", "relmse", "smape", "tonemap_srgb", "write_exr", "write_png"]
