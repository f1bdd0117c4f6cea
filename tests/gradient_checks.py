"""The gradient tests' check: the backward pass against central finite differences of the forward renderer.

For a fixed dL/dI ``w`` the loss is the linear functional L = sum(w * I). For
each seed, the backward pass gives dL/dparameter, dotted with a direction u in
the parameter's space; the forward renderer, with that seed for both sides,
gives (L(v + h u) - L(v - h u)) / 2h. Both are unbiased estimates of the same
directional derivative (the finite difference up to its O(h^2) error), so their
means over the seeds must agree within a few standard errors of the difference.
"""

import numpy as np

import warpmedia as wm


def loss(image, w):
    return float(np.sum(np.asarray(image, dtype=np.float64) * w))


def finite_difference(make_scene, path, direction, h, w, seed, spp, **renderer_kwargs):
    """(L(v + h u) - L(v - h u)) / 2h with the forward renderer, seed ``seed`` on both sides."""
    out = []
    for sign in (1.0, -1.0):
        r = wm.Renderer(make_scene(), seed=seed, **renderer_kwargs)
        v = np.asarray(r.parameters([path])[path], dtype=np.float64)
        r.set_parameters({path: v + sign * h * direction})
        out.append(loss(r.render(spp=spp), w))
        r.close()
    return (out[0] - out[1]) / (2.0 * h)


def one_sided_difference(make_scene, path, base, direction, h, w, seed, spp, **renderer_kwargs):
    """(L(v + h u) - L(v)) / h with the forward renderer, seed ``seed`` on both sides: where v may only grow (a density or emission of 0)."""
    out = []
    for step in (h, 0.0):
        r = wm.Renderer(make_scene(), seed=seed, **renderer_kwargs)
        r.set_parameters({path: np.asarray(base, dtype=np.float64) + step * direction})
        out.append(loss(r.render(spp=spp), w))
        r.close()
    return (out[0] - out[1]) / h


def gradient_samples(make_scene, paths, w, seeds, spp, **renderer_kwargs):
    """The backward pass's gradients of ``paths``, one dict per seed."""
    r = wm.Renderer(make_scene(), **renderer_kwargs)
    out = [r.gradient(w, paths, spp=spp, seed=10_000 + s) for s in seeds]
    r.close()
    return out


def check_directional(make_scene, directions, w, seeds, spp_gradient, spp_fd, h, sigmas=4.0, min_snr=4.0, **renderer_kwargs):
    """Assert that each path's gradient, dotted with its direction, matches the finite differences.

    ``directions``: path -> u (the parameter's shape). ``min_snr``: the check must have the
    power to fail: the derivative must stand ``min_snr`` standard errors clear of 0.
    Returns {path: (gradient mean, finite-difference mean, standard error of their difference)}.
    """
    paths = list(directions)
    grads = gradient_samples(make_scene, paths, w, seeds, spp_gradient, **renderer_kwargs)
    report = {}
    for path, u in directions.items():
        u = np.asarray(u, dtype=np.float64)
        g = np.array([float(np.sum(np.asarray(x[path]) * u)) for x in grads])
        f = np.array([finite_difference(make_scene, path, u, h, w, s, spp_fd, **renderer_kwargs) for s in seeds])
        k = len(seeds)
        se = np.sqrt(g.var(ddof=1) / k + f.var(ddof=1) / k)
        report[path] = (g.mean(), f.mean(), se)
        assert abs(g.mean() - f.mean()) <= sigmas * se, f"{path}: gradient {g.mean():.6g} vs finite differences {f.mean():.6g} (se {se:.3g})"
        assert abs(g.mean()) >= min_snr * np.sqrt(g.var(ddof=1) / k), f"{path}: the gradient {g.mean():.3g} is within noise of 0: the check has no power"
    return report
