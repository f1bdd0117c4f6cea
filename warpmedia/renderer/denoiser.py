"""Denoising with Intel Open Image Denoise (the ``pyoidn`` package: ``pip install "warpmedia[denoise]"``).

``denoise(beauty, albedo, normal)`` runs OIDN's ``RT`` filter on a linear HDR
image, guided by the albedo and normal AOVs (``renderer/aovs.py``) when given.
The AOVs are first-hit means over the same samples as the beauty, so they are
as noisy as their own sampling: OIDN prefilters them (``clean_aux`` off).
Benchmarks and equal-time comparisons never denoise: they measure the
estimator, not a filter.
"""

import numpy as np

INSTALL_HINT = "pip install 'warpmedia[denoise]' (Intel Open Image Denoise, pyoidn)"


class DenoiserMissing(ImportError):
    """pyoidn is not installed: the message says how to install it, in one line."""


def require_denoiser():
    """The pyoidn module; DenoiserMissing (one line, with the install command) without it."""
    try:
        import pyoidn
    except ImportError as e:
        raise DenoiserMissing(f"denoising needs Intel Open Image Denoise, which is not installed ({e}): {INSTALL_HINT}") from None
    return pyoidn


def denoise(beauty, albedo=None, normal=None):
    """The OIDN-denoised float32 (H, W, 3) of a linear HDR ``beauty``, guided by ``albedo`` and ``normal`` (H, W, 3) if given.

    A normal guide needs an albedo guide (OIDN's rule). Non-finite and negative values are cleared first (OIDN
    wants HDR colours >= 0); the input arrays are not changed.
    """
    pyoidn = require_denoiser()
    beauty = np.ascontiguousarray(np.nan_to_num(np.asarray(beauty, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0).clip(min=0.0))
    if normal is not None and albedo is None:
        raise ValueError("a normal guide needs an albedo guide too (Open Image Denoise's rule)")
    guides = []
    for guide, low in ((albedo, 0.0), (normal, -1.0)):
        if guide is None:
            guides.append(None)
            continue
        guide = np.asarray(guide, dtype=np.float32)
        if guide.shape != beauty.shape:
            raise ValueError(f"a guide of shape {guide.shape} for an image of shape {beauty.shape}")
        guides.append(np.ascontiguousarray(np.nan_to_num(guide).clip(low, 1.0)))
    return pyoidn.denoise(beauty, guides[0], guides[1], hdr=True)
