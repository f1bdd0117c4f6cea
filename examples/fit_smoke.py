"""Recover a 32^3 smoke density from 8 views of it.

The target is OpenVDB's "smoke1" sample averaged to 32^3
(``examples/assets/smoke1_32.nvdb``) lit by a sphere lamp, seen by 8 cameras
around it and rendered at TARGET_SPP samples from seeds the fit never uses. The
fit starts from a trainable grid of constant density over the same box and runs
Adam on all 32768 voxels with the summed gradient of the views' relative L2
losses (``Renderer.loss_and_gradient``, single scattering, free-flight distances:
delta tracking, which finds the sparse smoke where the lamp's product sampling,
aimed at a control extinction, mostly lands in empty voxels). It prints the loss
over time and writes ``out/fit_smoke.png``: a row per view shown, target, start,
result.

Success is measured against the target's own noise: the relative L2 between the
target and a second render of the target density at the same spp (another seed)
is the noise floor; the fit's result, rendered the same way, should come within
2x of it.

    python examples/fit_smoke.py [--iterations N] [--threads K] [--quick]
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))

import warpmedia as wm  # noqa: E402
from common import spp_schedule, write_grid  # noqa: E402
from warpmedia.io.vdb import read_grid  # noqa: E402
from warpmedia.renderer.gradient import fresh_image, relative_l2_loss  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
GRID_FILE = os.path.join(HERE, "assets", "smoke1_32.nvdb")
DENSITY = "smoke.field:density"
VIEWS = 8
RESOLUTION = (64, 64)
TARGET_SPP, TARGET_SEED = 256, 2_000_003
SPP = (4, 64)
ITERATIONS = 300
LR, LR_END = 0.05, 0.1
START_DENSITY = 0.05
TECHNIQUE = "transmittance"


def view_scene(grid, k, resolution):
    """View k of VIEWS around the smoke (a ring, alternately above and level), lit by one sphere lamp."""
    angle = 2.0 * np.pi * k / VIEWS
    height = 1.0 + (0.9 if k % 2 else 0.0)
    eye = [3.2 * np.sin(angle), height, 3.2 * np.cos(angle)]
    cam = wm.Camera.look_at(eye, [0.0, 0.95, 0.0], fov_x_deg=45, resolution=resolution)
    smoke = wm.GridMedium([1.0, 1.0, 1.0], [6.0, 6.0, 6.0], 0.2, name="smoke", density=grid)
    lamp = wm.SphereLight([1.6, 2.6, 1.2], 0.25, [200.0, 200.0, 200.0], name="lamp")
    fill = wm.DistantLight([-0.4, -1.0, -0.3], [0.4, 0.45, 0.5], angle_deg=10.0, name="sky")
    return wm.Scene(camera=cam, meshes=[smoke.boundary(0)], lights=[lamp, fill], media=[smoke])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=ITERATIONS)
    parser.add_argument("--spp", type=int, nargs=2, default=SPP, metavar=("FIRST", "LAST"))
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--quick", action="store_true", help="a few iterations at a small resolution (a smoke test)")
    parser.add_argument("--out", default="out/fit_smoke.png")
    args = parser.parse_args(argv)
    resolution, target_spp = RESOLUTION, TARGET_SPP
    if args.quick:
        args.iterations, resolution, target_spp = 3, (16, 16), 16

    padded = read_grid(GRID_FILE, "density")  # the reader pads the grid's box by one voxel of 0 each side
    truth = wm.DenseGrid(padded.values[1:-1, 1:-1, 1:-1], padded.index_origin + 1, padded.index_to_world, name="density")
    renderers = [wm.Renderer(view_scene(truth, k, resolution), technique=TECHNIQUE, threads=args.threads, seed=100 * k) for k in range(VIEWS)]
    t0 = time.perf_counter()
    targets = [fresh_image(r, target_spp, TARGET_SEED + k) for k, r in enumerate(renderers)]
    floors = [relative_l2_loss(fresh_image(r, target_spp, TARGET_SEED + 100 + k), t)[0] for k, (r, t) in enumerate(zip(renderers, targets))]
    floor = float(np.mean(floors))
    print(f"targets: {VIEWS} views of {resolution[0]}x{resolution[1]}, {target_spp} spp ({time.perf_counter() - t0:.1f} s); noise floor (rel. L2 of two renders): {floor:.5f}")

    start = np.full(truth.values.shape, START_DENSITY)
    for r in renderers:
        wm.trainable_density(r.host_scene, DENSITY, values=start)
        r.reload()
    start_images = [fresh_image(r, target_spp, TARGET_SEED + 200 + k) for k, r in enumerate(renderers[:2])]
    values = {DENSITY: start}
    adam = wm.Adam(values, lr=LR, betas=(0.9, 0.9), bounds={DENSITY: (0.0, np.inf)})
    decay = LR_END ** (1.0 / max(args.iterations - 1, 1))
    print("iteration  seconds   rel. L2")
    clock = time.perf_counter()
    history = []
    for step, spp in enumerate(spp_schedule(*args.spp, args.iterations)):
        total, grad = 0.0, np.zeros(start.shape)
        for r, target in zip(renderers, targets):
            loss, grads = r.loss_and_gradient(target, [DENSITY], spp=spp, loss="relative_l2")
            total += loss / VIEWS
            grad += grads[DENSITY] / VIEWS
        history.append((time.perf_counter() - clock, total))
        if step % 10 == 0 or step == args.iterations - 1:
            print(f"{step:9d} {history[-1][0]:8.1f} {total:9.5f}")
        values = adam.step({DENSITY: grad})
        adam.scale_lr(decay)
        for r in renderers:
            r.set_parameters(values)
    results = [fresh_image(r, target_spp, TARGET_SEED + 300 + k) for k, r in enumerate(renderers)]
    final = float(np.mean([relative_l2_loss(im, t)[0] for im, t in zip(results, targets)]))
    print(f"\nresult: rel. L2 {final:.5f} against the targets, {final / floor:.2f}x their noise floor {floor:.5f}")
    fitted = values[DENSITY]
    print(f"density: rel. L2 of the voxels {np.sum((fitted - truth.values) ** 2) / np.sum(truth.values**2):.4f} (not what the views can pin down)")
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    write_grid(args.out, [[targets[k], start_images[k], results[k]] for k in range(2)], exposure=1.0)
    print(f"wrote {args.out} (two views: target, start, result); {history[-1][0]:.1f} s for {len(history)} iterations")
    for r in renderers:
        r.close()
    return history, floor, final


if __name__ == "__main__":
    main()
