"""Recover a fog's scattering, absorption and anisotropy from one rendered picture.

The target is ``examples/fog.usda`` rendered with its own values (sigma_s 0.3,
sigma_a 0.1, g 0.6 per metre) at TARGET_SPP samples, from a seed the fit never
uses. The fit starts far from them and runs Adam on ``loss_and_gradient``
(relative L2; the image and the gradient of each step take as many samples per
pixel, from 4 to 128 over the fit, from new seeds each step), at single scattering (the paper's setting). It prints the
loss over time and writes ``out/fit_fog.png``: target, start, result.

    python examples/fit_fog.py [--iterations N] [--threads K] [--quick]
"""

import argparse
import os
import sys
import time


sys.path.insert(0, os.path.dirname(__file__))

import warpmedia as wm  # noqa: E402
from common import fit, spp_schedule, write_grid  # noqa: E402
from warpmedia.renderer.gradient import fresh_image  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
STAGE = os.path.join(HERE, "fog.usda")
MEDIUM = "/World/Materials/FogMedium/Medium"
PARAMS = [f"{MEDIUM}.inputs:scattering", f"{MEDIUM}.inputs:absorption", f"{MEDIUM}.inputs:anisotropy"]
START = {PARAMS[0]: 0.1, PARAMS[1]: 0.3, PARAMS[2]: 0.0}
TARGET_SEED, TARGET_SPP = 1_000_003, 1024
# samples per pixel of the image and of the gradient, growing over the fit
SPP = (4, 64)
ITERATIONS = 150
# Adam's steps, in each parameter's units, decaying to LR_END of them over the fit (Adam steps by about its
# learning rate near the optimum, whatever the gradient: the last ones set the precision)
LR = {PARAMS[0]: 0.01, PARAMS[1]: 0.004, PARAMS[2]: 0.02}
LR_END = 0.1


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=ITERATIONS)
    parser.add_argument("--spp", type=int, nargs=2, default=SPP, metavar=("FIRST", "LAST"))
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--resolution", type=int, nargs=2, default=None, metavar=("W", "H"))
    parser.add_argument("--quick", action="store_true", help="a few iterations at a small resolution (a smoke test)")
    parser.add_argument("--out", default="out/fit_fog.png")
    args = parser.parse_args(argv)
    if args.quick:
        args.iterations, args.resolution = 4, args.resolution or (32, 24)
    resolution = tuple(args.resolution) if args.resolution else None

    scene = wm.load_usd(STAGE)
    renderer = wm.Renderer(scene, resolution=resolution, threads=args.threads, seed=0)
    truth = renderer.parameters(PARAMS)
    t0 = time.perf_counter()
    target = fresh_image(renderer, TARGET_SPP if not args.quick else 64, TARGET_SEED)
    print(f"target: {renderer.width}x{renderer.height}, {TARGET_SPP if not args.quick else 64} spp, seed {TARGET_SEED} ({time.perf_counter() - t0:.1f} s)")
    renderer.set_parameters(START)
    start_image = fresh_image(renderer, 64, TARGET_SEED + 1)
    print("iteration  seconds   rel. L2    sigma_s   sigma_a         g")

    def log(step, entry):
        seconds, value, values = entry
        print(f"{step:9d} {seconds:8.1f} {value:9.5f} " + " ".join(f"{float(values[p]):9.5f}" for p in PARAMS))

    decay = LR_END ** (1.0 / max(args.iterations - 1, 1))
    history = fit(renderer, target, PARAMS, LR, spp_schedule(*args.spp, args.iterations), decay=decay, log=log, every=10)
    final = renderer.parameters(PARAMS)
    print("\n            target     fitted    error")
    for p, name in zip(PARAMS, ("sigma_s", "sigma_a", "g")):
        t, f = float(truth[p]), float(final[p])
        print(f"{name:>8}  {t:9.5f}  {f:9.5f}  {100 * (f - t) / t:+6.2f}%")
    result = fresh_image(renderer, TARGET_SPP if not args.quick else 64, TARGET_SEED + 2)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    write_grid(args.out, [[target, start_image, result]])
    print(f"wrote {args.out} (target, start, result); {history[-1][0]:.1f} s for {len(history)} iterations")
    renderer.close()
    return history, truth, final


if __name__ == "__main__":
    main()
