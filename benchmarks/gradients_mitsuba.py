"""The fog fit of examples/fit_fog.py in warpmedia and in Mitsuba 3's prbvolpath, on the same target: loss against wall time.

Mitsuba (``pip install mitsuba``; its LLVM variant needs a system libLLVM of
version 16 or later: Debian 12's ``apt-get install libllvm19``, then
``DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1``) is for this comparison only, never a dependency of
warpmedia. The script builds ``examples/fog.usda`` as a Mitsuba scene (the same
camera, floor, disk lamp and fog; the fog a homogeneous medium inside a large
cube that holds the scene), checks that the two renderers agree in the mean on
it (relative L2 of their 1024-spp images against the noise of two warpmedia
renders), then fits sigma_s, sigma_a and g to warpmedia's target image in both,
with the same loss (relative L2), the same Adam, learning rates and spp schedule,
and 2 threads each. Mitsuba samples distances by free flight; its gradients with
respect to (sigma_t, albedo) are turned into ones with respect to (sigma_s,
sigma_a) by the chain rule. Writes benchmarks/results/gradients_mitsuba.md (not in --quick mode).

    python -m benchmarks.gradients_mitsuba [--quick] [--iterations N]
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

import fit_fog  # noqa: E402
from common import spp_schedule  # noqa: E402

RESULTS = os.path.join(ROOT, "benchmarks", "results", "gradients_mitsuba.md")
THREADS = 2


def mitsuba_scene(mi, width, height, sigma_s, sigma_a, g):
    """examples/fog.usda as a Mitsuba scene (see the module's docstring)."""
    T = mi.ScalarTransform4f
    sigma_t = sigma_s + sigma_a
    medium = {"type": "homogeneous", "id": "fog", "albedo": {"type": "rgb", "value": [sigma_s / sigma_t] * 3}, "sigma_t": sigma_t, "phase": {"type": "hg", "g": g}}
    # the camera of fog.usda: at (0, 1.5, 5), looking down its -Z = (0, -0.0995, -0.995), a 36 mm aperture at 35 mm
    fov_x = float(np.degrees(2.0 * np.arctan(18.0 / 35.0)))
    return mi.load_dict(
        {
            "type": "scene",
            "integrator": {"type": "prbvolpath", "max_depth": 2},
            "fog": medium,
            "sensor": {
                "type": "perspective",
                "fov": fov_x,
                "fov_axis": "x",
                "near_clip": 1e-4,
                "to_world": T().look_at(origin=[0, 1.5, 5], target=[0, 1.5 - 0.0995037, 5 - 0.9950372], up=[0, 0.9950372, -0.0995037]),
                "medium": {"type": "ref", "id": "fog"},
                "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"}, "pixel_format": "rgb"},
                "sampler": {"type": "independent", "sample_count": 4},
            },
            "floor": {
                "type": "rectangle",
                "to_world": T().rotate([1, 0, 0], -90).scale(10),
                "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.5, 0.5, 0.5]}},
                "exterior": {"type": "ref", "id": "fog"},
            },
            "lamp": {
                "type": "disk",
                "to_world": T().translate([0, 3, 2]).rotate([1, 0, 0], 90).scale(0.3),
                "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [300.0, 300.0, 300.0]}},
                "exterior": {"type": "ref", "id": "fog"},
            },
            # prbvolpath starts camera rays in vacuum whatever the sensor's medium (volpath does not): the fog's box
            # ends 1 mm in front of the camera, which sees it from its near clip of 0.1 mm on
            "box": {"type": "cube", "to_world": T().translate([0, 0, -12.5005]).scale([30, 30, 17.5]), "bsdf": {"type": "null"}, "interior": {"type": "ref", "id": "fog"}},
        }
    )


class MitsubaFog:
    """The fog scene in Mitsuba, its parameters set and differentiated as (sigma_s, sigma_a, g)."""

    def __init__(self, width, height, values):
        import drjit as dr
        import mitsuba as mi

        mi.set_variant("llvm_ad_rgb")
        dr.set_thread_count(THREADS)
        self.mi, self.dr = mi, dr
        self.scene = mitsuba_scene(mi, width, height, *values)
        self.params = mi.traverse(self.scene)
        self.keys = ("fog.sigma_t.value.value", "fog.albedo.value.value", "fog.phase_function.g")
        self.set(values)

    def set(self, values):
        s, a, g = (float(v) for v in values)
        p = self.params
        p["fog.sigma_t.value.value"] = s + a
        p["fog.albedo.value.value"] = self.mi.Color3f(s / (s + a))
        p["fog.phase_function.g"] = g
        p.update()

    def image(self, spp, seed):
        return np.array(self.mi.render(self.scene, spp=spp, seed=seed), dtype=np.float64)

    def loss_and_gradient(self, target, values, spp, seed):
        """(relative L2, dL/d(sigma_s, sigma_a, g)): the image and its adjoint from decorrelated seeds."""
        dr, mi = self.dr, self.mi
        self.set(values)
        p = self.params
        for k in self.keys:
            dr.enable_grad(p[k])
        p.update()
        image = mi.render(self.scene, p, spp=spp, seed=seed, seed_grad=seed + 1)
        t = mi.TensorXf(np.asarray(target, dtype=np.float32))
        loss = dr.sum(dr.square(image - t)) / float(np.sum(np.asarray(target, dtype=np.float64) ** 2))
        dr.backward(loss)
        d_st, d_albedo, d_g = (float(np.array(dr.grad(p[k])).sum()) for k in self.keys)
        s, a, _ = (float(v) for v in values)
        st = s + a
        # sigma_t = s + a and albedo = s / (s + a)
        return float(np.array(loss).ravel()[0]), np.array([d_st + d_albedo * a / st**2, d_st - d_albedo * s / st**2, d_g])


def mitsuba_fit(fog, target, start, lr, lr_end, schedule, log):
    values = np.array(start, dtype=np.float64)
    lrs = np.array(lr, dtype=np.float64)
    adam = wm.Adam({"x": values}, lr={"x": lrs}, betas=(0.9, 0.9), bounds={"x": (np.array([0.0, 0.0, -0.99]), np.array([np.inf, np.inf, 0.99]))})
    decay = lr_end ** (1.0 / max(len(schedule) - 1, 1))
    history = []
    clock = time.perf_counter()
    for step, spp in enumerate(schedule):
        loss, grad = fog.loss_and_gradient(target, values, spp, seed=2 * step)
        history.append((time.perf_counter() - clock, loss, values.copy()))
        if step % 10 == 0:
            log(step, history[-1])
        values = adam.step({"x": grad})["x"]
        adam.scale_lr(decay)
    return history


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--iterations", type=int, default=fit_fog.ITERATIONS)
    parser.add_argument("--resolution", type=int, nargs=2, default=(160, 120))
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    width, height = (24, 18) if args.quick else tuple(args.resolution)
    iterations = 4 if args.quick else args.iterations
    target_spp = 64 if args.quick else fit_fog.TARGET_SPP

    renderer = wm.Renderer(wm.load_usd(fit_fog.STAGE), resolution=(width, height), threads=THREADS)
    truth = renderer.parameters(fit_fog.PARAMS)
    target = fresh_image(renderer, target_spp, fit_fog.TARGET_SEED)
    values = [float(truth[p]) for p in fit_fog.PARAMS]
    fog = MitsubaFog(width, height, values)

    # 1. the two renderers agree in the mean: Mitsuba's image against the target is no further off than
    # the two renderers' own noise says (each measured by two renders of different seeds)
    ours = fresh_image(renderer, target_spp, fit_fog.TARGET_SEED + 5)
    theirs, theirs_again = fog.image(target_spp, 11), fog.image(target_spp, 12)
    noise = relative_l2_loss(ours, target)[0] / 2 + relative_l2_loss(theirs, theirs_again)[0] / 2
    mismatch = relative_l2_loss(theirs, target)[0]
    ratio = theirs.mean() / target.mean()
    print(f"agreement: Mitsuba's image vs the target rel. L2 {mismatch:.5f}, the two renderers' noise {noise:.5f}; means' ratio {ratio:.4f}")
    if mismatch > 2.0 * noise + 1e-3 or abs(ratio - 1.0) > 0.02:
        # a fit to a target the other renderer does not render is no comparison of fits
        print("the two renderers disagree on this scene: no fit is compared")
        return None, None, (mismatch, noise)

    # 2. the same fit in both
    start = [fit_fog.START[p] for p in fit_fog.PARAMS]
    lr = [fit_fog.LR[p] for p in fit_fog.PARAMS]
    schedule = spp_schedule(*fit_fog.SPP, iterations)

    def log(name):
        return lambda step, entry: print(f"{name} {step:5d} {entry[0]:8.1f} s  loss {entry[1]:.6f}  " + " ".join(f"{float(v):.5f}" for v in (entry[2].values() if isinstance(entry[2], dict) else entry[2])))

    renderer.set_parameters(fit_fog.START)
    from common import fit

    ours_history = fit(renderer, target, fit_fog.PARAMS, fit_fog.LR, schedule, decay=fit_fog.LR_END ** (1.0 / max(iterations - 1, 1)), log=log("warpmedia"), every=10)
    theirs_history = mitsuba_fit(fog, target, start, lr, fit_fog.LR_END, schedule, log("mitsuba"))
    final_theirs = theirs_history[-1][1]
    reach = next((h[0] for h in ours_history if h[1] <= final_theirs), None)
    print(f"Mitsuba's final loss {final_theirs:.6f} after {theirs_history[-1][0]:.1f} s; warpmedia reaches it after {reach} s")
    out = args.out or (None if args.quick else RESULTS)
    if out:
        load = os.getloadavg()[0]
        lines = ["# The fog fit: warpmedia against Mitsuba 3's prbvolpath", "", f"Written by `python -m benchmarks.gradients_mitsuba`, {width}x{height}, {iterations} iterations, {THREADS} threads each, 1-minute load {load:.1f} at the end.", ""]
        lines += [f"Agreement on the target scene: Mitsuba's image against warpmedia's target, relative L2 {mismatch:.5f} (the two renderers' noise {noise:.5f}), means' ratio {ratio:.4f}.", ""]
        lines += [f"Mitsuba's final loss {final_theirs:.6f} after {theirs_history[-1][0]:.1f} s; warpmedia reaches it after {'never' if reach is None else f'{reach:.1f} s'} ({'-' if reach is None else f'{reach / theirs_history[-1][0]:.2f}x'} Mitsuba's time).", ""]
        lines += ["| iteration | warpmedia s | warpmedia loss | Mitsuba s | Mitsuba loss |", "|---|---|---|---|---|"]
        step = max(1, iterations // 15)
        for k in list(range(0, iterations, step)) + [iterations - 1]:
            lines.append(f"| {k} | {ours_history[k][0]:.1f} | {ours_history[k][1]:.6f} | {theirs_history[k][0]:.1f} | {theirs_history[k][1]:.6f} |")
        lines += ["", "| parameter | target | warpmedia | Mitsuba |", "|---|---|---|---|"]
        for i, p in enumerate(fit_fog.PARAMS):
            lines.append(f"| `{p}` | {values[i]:.5f} | {float(renderer.parameters([p])[p]):.5f} | {float(theirs_history[-1][2][i]):.5f} |")
        with open(out, "w") as f:
            f.write("\n".join(lines) + "\n")
        print(f"wrote {out}")
    return ours_history, theirs_history, (mismatch, noise)


if __name__ == "__main__":
    main()
