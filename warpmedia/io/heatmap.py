"""The error heat map of ``warpmedia compare --heatmap``: the per-pixel SMAPE term in a colour map, with its scale.

It needs matplotlib (the ``plot`` extra: ``pip install 'warpmedia[plot]'``);
importing this module without it raises ImportError with that one line.
"""

import numpy as np

from .compare import smape_terms

try:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
except ImportError:
    raise ImportError("compare --heatmap needs the matplotlib package: pip install 'warpmedia[plot]'") from None

COLOUR_MAP = "inferno"
DPI = 100


def save_heatmap(path, reference, image, title=""):
    """Write a PNG of the per-pixel SMAPE term |Y_ref - Y| / (Y_ref + Y), from 0 to 1, with a colour bar."""
    terms = smape_terms(reference, image)
    h, w = terms.shape
    # the map at one pixel per image pixel (at least 320 wide), plus room for the colour bar and title
    scale = max(1.0, 320.0 / w)
    fig = Figure(figsize=(w * scale / DPI + 1.4, h * scale / DPI + 0.7), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.05, 0.98 * (w * scale / DPI) / (w * scale / DPI + 1.4), 0.85))
    shown = ax.imshow(terms, cmap=COLOUR_MAP, vmin=0.0, vmax=1.0, interpolation="nearest")
    ax.set_axis_off()
    if title:
        ax.set_title(f"{title}: SMAPE {float(np.mean(terms)):.4f}", fontsize=8)
    bar = fig.colorbar(shown, ax=ax, fraction=0.08, pad=0.03)
    bar.set_label("|Y_ref - Y| / (Y_ref + Y)", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    fig.savefig(path, format="png", dpi=DPI)
