"""Rendering a scene into an image: the Renderer, its passes over threads, render ranges and technique names.

``Renderer`` uploads a host Scene (``warpmedia.device``), builds the render
kernel of its technique (``warpmedia.kernels``) and runs it in passes
(``schedule.py``) until an spp target or a time budget; ``ranges.py`` renders
any range of pixels and sample indices, for tiles and distributed frames;
``aovs.py`` the first-hit outputs beside the beauty, ``denoiser.py`` Open
Image Denoise.
"""

from .aovs import AOV_NAMES
from .denoiser import DenoiserMissing, denoise
from .renderer import RenderWarning, Renderer, render
from .techniques import DEFAULT_TECHNIQUE, PRODUCT, resolve_technique, technique_names

__all__ = ["AOV_NAMES", "DEFAULT_TECHNIQUE", "DenoiserMissing", "PRODUCT", "RenderWarning", "Renderer", "denoise", "render", "resolve_technique", "technique_names"]
