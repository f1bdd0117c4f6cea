"""Benchmarks of the backward pass (issue 30): its cost, its variance at equal time, and the fog fit.

Writes ``benchmarks/results/gradients.md`` (with ``--quick`` a small run for CI
that writes nowhere unless ``--out`` says so):

1. cost: seconds per camera sample of a gradient pass against a forward pass, at
   single scattering, on a lamp in fog (``examples/fog.usda``) and a lamp in
   smoke (``scenes/smoke_plume.usda``), one thread, the same kernels warm;
2. variance at equal time: the gradient of a loss (relative L2 at a perturbed
   start against the scene's own image) by the default technique and by
   free-flight distance sampling (what Mitsuba's prbvolpath does), each with the
   spp that fills the same time, over independent seeds: the ratio of their
   variances, per parameter, on the same two scenes;
3. the fog fit of ``examples/fit_fog.py``: its parameters' errors and its loss
   over time (the comparison with Mitsuba 3 is ``benchmarks/gradients_mitsuba.py``).

    python -m benchmarks.gradients [--quick] [--threads 2] [--out FILE]

Timed figures need a quiet machine: the load average is recorded beside them.
"""

import argparse
import os
import sys
import time

import numpy as np

import warpmedia as wm
from warpmedia.renderer.gradient import fresh_image, relative_l2_loss

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, os.path.join(ROOT, "examples"))
RESULTS = os.path.join(ROOT, "benchmarks", "results", "gradients.md")

FOG = os.path.join(ROOT, "examples", "fog.usda")
SMOKE = os.path.join(ROOT, "scenes", "smoke_plume.usda")
FOG_MEDIUM = "/World/Materials/FogMedium/Medium"


def smoke_params(scene):
    medium = next(p.rsplit(".", 1)[0] for p in scene.parameters if p.endswith(".inputs:scattering"))
    density = next(p for p in scene.parameters if p.endswith(".field:density"))
    return [f"{medium}.inputs:scattering", f"{medium}.inputs:absorption", density]


def load(name):
    """(scene, the parameters benchmarked) of a benchmark scene; the smoke's density made trainable at its own resolution."""
    if name == "fog":
        return wm.load_usd(FOG), [f"{FOG_MEDIUM}.inputs:scattering", f"{FOG_MEDIUM}.inputs:absorption", f"{FOG_MEDIUM}.inputs:anisotropy"]
    scene = wm.load_usd(SMOKE)
    params = smoke_params(scene)
    wm.trainable_density(scene, params[2])
    return scene, params


def load_average():
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def cost(name, resolution, spp, rounds, threads):
    """Seconds per camera sample of the forward and of the gradient pass, best of ``rounds``."""
    scene, params = load(name)
    r = wm.Renderer(scene, resolution=resolution, threads=threads)
    d_image = np.ones((r.height, r.width, 3))
    r.render(spp=1)
    r.gradient(d_image, params, spp=1)
    n = r.width * r.height * spp
    forward, backward = [], []
    for _ in range(rounds):
        t = time.perf_counter()
        fresh_image(r, spp, 1)
        forward.append((time.perf_counter() - t) / n)
        t = time.perf_counter()
        r.gradient(d_image, params, spp=spp, seed=2)
        backward.append((time.perf_counter() - t) / n)
    r.close()
    return min(forward), min(backward)


def perturb(r, params, scale):
    """Scale the renderer's coefficients among ``params`` (not the anisotropy) by ``scale``."""
    r.set_parameters({p: np.asarray(v) * scale for p, v in r.parameters(params).items() if not p.endswith("anisotropy")})


def perturbed_loss_gradient(r, params, scale):
    """dL/dI of the relative L2 between the image at parameters scaled by ``scale`` and the scene's own image."""
    target = fresh_image(r, 256, 7)
    perturb(r, params, scale)
    image = fresh_image(r, 256, 8)
    _, d_image = relative_l2_loss(image, target)
    return d_image


def ratio_interval(ratio, seeds):
    """The 95% interval of a ratio of two sample variances of ``seeds`` values each (F distribution, seeds - 1 and seeds - 1)."""
    from scipy import stats

    n = seeds - 1
    return ratio / stats.f.ppf(0.975, n, n), ratio / stats.f.ppf(0.025, n, n)


def variance_at_equal_time(name, resolution, budget, seeds, threads):
    """Per parameter: the variance of the default technique's gradient over free flight's, at equal time.

    Both techniques differentiate the same loss: one dL/dI, from the default technique's images, at the same
    perturbed parameters, so that the two estimate the same number and only their noise differs.
    """
    out = {}
    stats = {}
    d_image = None
    for technique in ("fitted_product_adaptive", "transmittance"):
        scene, params = load(name)
        r = wm.Renderer(scene, resolution=resolution, threads=threads, technique=technique)
        if d_image is None:
            d_image = perturbed_loss_gradient(r, params, 0.8)
        else:
            perturb(r, params, 0.8)
        r.gradient(d_image, params, spp=1)
        t = time.perf_counter()
        r.gradient(d_image, params, spp=4, seed=3)
        per_spp = (time.perf_counter() - t) / 4
        spp = max(1, int(round(budget / per_spp)))
        t = time.perf_counter()
        grads = [r.gradient(d_image, params, spp=spp, seed=1000 + s) for s in range(seeds)]
        seconds = (time.perf_counter() - t) / seeds
        stats[technique] = (spp, {p: np.array([np.ravel(g[p]) for g in grads]) for p in params}, seconds)
        r.close()
    # the spp came from one short timing; the seconds the seeds took correct the ratio to equal time
    time_ratio = stats["fitted_product_adaptive"][2] / stats["transmittance"][2]
    for p in stats["transmittance"][1]:
        a, b = stats["fitted_product_adaptive"][1][p], stats["transmittance"][1][p]
        # one number per parameter: its components' variances summed (a grid: all its voxels), times the time ratio
        ratio = float(a.var(axis=0, ddof=1).sum() / b.var(axis=0, ddof=1).sum()) * time_ratio
        out[p] = (ratio, float(np.abs(a.mean(axis=0)).sum()), float(np.abs(b.mean(axis=0)).sum()))
    seconds = (stats["fitted_product_adaptive"][2], stats["transmittance"][2])
    return out, stats["fitted_product_adaptive"][0], stats["transmittance"][0], seconds


def fog_fit(quick, threads):
    import fit_fog

    argv = ["--out", os.path.join(ROOT, "out", "fit_fog.png")]
    if quick:
        argv.append("--quick")
    if threads:
        argv += ["--threads", str(threads)]
    history, truth, final = fit_fog.main(argv)
    return history, truth, final


def report(results, quick, threads):
    lines = ["# Gradients (issue 30)", ""]
    lines.append(f"Written by `python -m benchmarks.gradients{' --quick' if quick else ''}` on {threads} thread(s) of the 2-core machine.")
    lines.append("Timed figures are only as good as the load they were taken at (the 1-minute load average is beside each).")
    lines.append("")
    lines.append("## 1. The cost of a gradient pass")
    lines.append("")
    lines.append("Seconds per camera sample at single scattering (max_depth 1), best of the rounds, one thread:")
    lines.append("")
    lines.append("| scene | forward | gradient | gradient / forward | load |")
    lines.append("|---|---|---|---|---|")
    for name, (f, b, load) in results["cost"].items():
        lines.append(f"| {name} | {f * 1e6:.2f} us | {b * 1e6:.2f} us | {b / f:.2f}x | {load:.1f} |")
    lines.append("")
    lines.append("The target is at most 3x. The gradient pass runs each sample twice (a primal run for its radiance, then the adjoint run).")
    lines.append("")
    lines.append("## 2. Variance at equal time: the default technique against free flight")
    lines.append("")
    lines.append("The gradient of the relative L2 between the scene at 0.8x its coefficients and its own image, over independent seeds,")
    lines.append("each technique with the spp that one short timing says takes 1 s. Ratio: the default's variance times its seconds per gradient over free flight's")
    lines.append("(a grid: variances summed over its voxels), the seconds measured over all the seeds: the variance ratio at equal time.")
    lines.append("")
    lines.append(f"Both differentiate the same dL/dI (from the default technique's images). {results['seeds']} seeds each; the interval is")
    lines.append("the 95% one of a ratio of two sample variances (F distribution; for a grid's sum over voxels only a guide).")
    lines.append("")
    lines.append("| scene | parameter | spp default / free flight | seconds per gradient, default / free flight | mean gradient (absolute; a grid: summed), default / free flight | variance x time ratio | 95% interval | load |")
    lines.append("|---|---|---|---|---|---|---|---|")
    for name, (ratios, spp_a, spp_b, (sec_a, sec_b), load) in results["variance"].items():
        for p, (ratio, mean_a, mean_b) in ratios.items():
            lo, hi = ratio_interval(ratio, results["seeds"])
            lines.append(f"| {name} | `{p}` | {spp_a} / {spp_b} | {sec_a:.3f} / {sec_b:.3f} | {mean_a:.4g} / {mean_b:.4g} | {ratio:.3f} | {lo:.3f} to {hi:.3f} | {load:.1f} |")
    lines.append("")
    lines.append("The target is at most 0.3x on the lamp in fog.")
    lines.append("")
    history, truth, final, load = results["fit"]
    lines.append("## 3. The fog fit (`examples/fit_fog.py`)")
    lines.append("")
    lines.append(f"{len(history)} iterations, {history[-1][0]:.1f} s, load {load:.1f}:")
    lines.append("")
    lines.append("| parameter | target | fitted | error |")
    lines.append("|---|---|---|---|")
    for p in truth:
        t, f = float(truth[p]), float(final[p])
        lines.append(f"| `{p}` | {t:.5f} | {f:.5f} | {100 * (f - t) / t:+.2f}% |")
    lines.append("")
    lines.append("Loss (relative L2) over time:")
    lines.append("")
    lines.append("| iteration | seconds | loss |")
    lines.append("|---|---|---|")
    step = max(1, len(history) // 15)
    for k in list(range(0, len(history), step)) + [len(history) - 1]:
        lines.append(f"| {k} | {history[k][0]:.1f} | {history[k][1]:.6f} |")
    lines.append("")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    quick = args.quick
    results = {"cost": {}, "variance": {}, "seeds": 3 if quick else 32}
    for name in ("fog", "smoke"):
        f, b = cost(name, (32, 24) if quick else (160, 120), 2 if quick else 16, 1 if quick else 3, 1)
        results["cost"][name] = (f, b, load_average())
        print(f"cost {name}: forward {f * 1e6:.2f} us, gradient {b * 1e6:.2f} us per sample ({b / f:.2f}x)")
    for name in ("fog", "smoke"):
        ratios, spp_a, spp_b, seconds = variance_at_equal_time(name, (24, 18) if quick else (80, 60), 0.05 if quick else 1.0, results["seeds"], args.threads)
        results["variance"][name] = (ratios, spp_a, spp_b, seconds, load_average())
        for p, (ratio, _, _) in ratios.items():
            print(f"variance {name} {p}: default / free flight {ratio:.3f} (spp {spp_a} / {spp_b})")
    history, truth, final = fog_fit(quick, args.threads)
    results["fit"] = (history, truth, final, load_average())
    text = report(results, quick, args.threads)
    out = args.out or (None if quick else RESULTS)
    if out:
        with open(out, "w") as f:
            f.write(text)
        print(f"wrote {out}")
    return results


if __name__ == "__main__":
    main()
