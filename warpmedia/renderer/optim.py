"""A small Adam over named parameters, for fitting a scene to images with ``Renderer.loss_and_gradient``.

Parameters are a dict from USD property path to value (``Renderer.parameters``);
each step takes the gradients by path and returns the new values, projected
into each parameter's valid range (``bounds``: media coefficients and
densities >= 0, |g| <= 0.99, ...). Any optimiser that takes NumPy arrays does
the same job; this one keeps the examples free of other dependencies.
"""

import numpy as np


class Adam:
    """Adam (Kingma and Ba 2015) with per-parameter learning rates and projection onto bounds.

    ``lr`` is a number or a dict path -> number; ``bounds`` a dict path -> (lo, hi) (see
    ``Renderer.parameter_bounds``). ``step(gradients)`` returns the new values by path.
    """

    def __init__(self, values, lr=0.01, betas=(0.9, 0.999), eps=1e-8, bounds=None):
        self.values = {p: np.array(v, dtype=np.float64) for p, v in values.items()}
        self.lr = lr if isinstance(lr, dict) else {p: float(lr) for p in self.values}
        self.beta1, self.beta2 = (float(b) for b in betas)
        self.eps = float(eps)
        self.bounds = dict(bounds or {})
        self.m = {p: np.zeros_like(v) for p, v in self.values.items()}
        self.v = {p: np.zeros_like(v) for p, v in self.values.items()}
        self.t = 0

    def step(self, gradients):
        """One step along ``gradients`` (path -> dL/dvalue); the new values, by path."""
        self.t += 1
        for p, value in self.values.items():
            g = np.asarray(gradients[p], dtype=np.float64)
            self.m[p] = self.beta1 * self.m[p] + (1.0 - self.beta1) * g
            self.v[p] = self.beta2 * self.v[p] + (1.0 - self.beta2) * g * g
            m_hat = self.m[p] / (1.0 - self.beta1**self.t)
            v_hat = self.v[p] / (1.0 - self.beta2**self.t)
            value = value - self.lr[p] * m_hat / (np.sqrt(v_hat) + self.eps)
            lo, hi = self.bounds.get(p, (-np.inf, np.inf))
            self.values[p] = np.clip(value, lo, hi)
        return {p: v.copy() for p, v in self.values.items()}

    def scale_lr(self, factor):
        """Multiply every learning rate by ``factor`` (a schedule's decay)."""
        self.lr = {p: lr * factor for p, lr in self.lr.items()}
