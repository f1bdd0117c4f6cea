"""Rendering a scene into an image: the Renderer, its passes over threads, render ranges and technique names.

``Renderer`` uploads a host Scene (``warpmedia.device``), builds the render
kernel of its technique (``warpmedia.kernels``) and runs it in passes
(``schedule.py``) until an spp target or a time budget; ``ranges.py`` renders
any range of pixels and sample indices, for tiles and distributed frames;
``aovs.py`` the first-hit outputs beside the beauty, ``denoiser.py`` Open
Image Denoise, ``gradient.py`` the backward pass (gradients of the image with
respect to the scene's parameters) and ``optim.py`` a small Adam to fit them.
"""

from .aovs import AOV_NAMES
from .denoiser import DenoiserMissing, denoise
from .gradient import LOSSES, l2_loss, relative_l2_loss
from .optim import Adam
from .renderer import RenderWarning, Renderer, render
from .techniques import DEFAULT_TECHNIQUE, PRODUCT, resolve_technique, technique_names

__all__ = [
    "AOV_NAMES", "Adam", "DEFAULT_TECHNIQUE", "DenoiserMissing", "LOSSES", "PRODUCT", "RenderWarning", "Renderer", "denoise", "l2_loss",
    "relative_l2_loss", "render", "resolve_technique", "technique_names",
]
