"""What the two fitting examples share: the optimisation loop with its log, and the picture of target, start and result."""

import time

import numpy as np

import warpmedia as wm
from warpmedia.io.files import tonemap_srgb, write_png


def spp_schedule(first, last, iterations):
    """Samples per pixel of each step, growing geometrically from ``first`` to ``last``.

    Near the optimum the loss's gradient is mostly noise, and its variance falls as 1/spp^2
    (the image's noise times the gradient's): more samples per step then pay for themselves.
    """
    ratio = (last / first) ** (1.0 / max(iterations - 1, 1))
    return [int(round(first * ratio**k)) for k in range(iterations)]


def fit(renderer, target, params, lr, spp, loss="relative_l2", decay=1.0, betas=(0.9, 0.9), log=print, every=1):
    """Adam on ``params`` toward ``target``: one step of ``renderer.loss_and_gradient`` per entry of ``spp``.

    ``spp``: the samples per pixel of each step (``spp_schedule``). ``decay`` multiplies the learning rates after each step. Adam's second moment forgets
    in about a hundred steps (beta2 = 0.99): the gradients shrink by orders of magnitude as
    the fit closes in, and a longer memory of the first ones would stall it. Returns the history, one
    (seconds since the start, loss, values by path) per step, the values being those the loss was taken at.
    """
    values = renderer.parameters(params)
    adam = wm.Adam(values, lr=lr, betas=betas, bounds=renderer.parameter_bounds(params))
    history = []
    start = time.perf_counter()
    for step, n in enumerate(spp):
        value, grads = renderer.loss_and_gradient(target, params, spp=n, loss=loss)
        history.append((time.perf_counter() - start, value, values))
        if step % every == 0 or step == len(spp) - 1:
            log(step, history[-1])
        values = adam.step(grads)
        renderer.set_parameters(values)
        adam.scale_lr(decay)
    return history


def write_grid(path, rows, exposure=0.0, gap=4):
    """Rows of images (each a list; tone-mapped sRGB), side by side and stacked, with white gaps, as one PNG."""
    strips = []
    for row in rows:
        tiles = [tonemap_srgb(im, exposure) for im in row]
        h = tiles[0].shape[0]
        parts = []
        for k, t in enumerate(tiles):
            if k:
                parts.append(np.full((h, gap, 3), 255, np.uint8))
            parts.append(t)
        strips.append(np.concatenate(parts, axis=1))
    width = max(s.shape[1] for s in strips)
    out = []
    for k, s in enumerate(strips):
        if k:
            out.append(np.full((gap, width, 3), 255, np.uint8))
        out.append(np.pad(s, ((0, 0), (0, width - s.shape[1]), (0, 0)), constant_values=255))
    write_png(path, np.concatenate(out, axis=0))
