"""Open Image Denoise on the gallery: relMSE of the denoised 16-spp image against a long reference, over the noisy one's.

Each gallery scene renders at 16 spp with the albedo and normal AOVs (three
seeds), is denoised with ``warpmedia.denoise`` (OIDN's RT filter, HDR, guided
by albedo and normal), and both images are compared with a long render of
another seed (the reference). The ratio of the seeds' mean relMSE, denoised
over noisy, is the figure issue 28 asks to be at most 0.3. The reference's own
noise counts against the denoised image (it is ``1 / (reference spp / 16)`` of
the noisy image's error): the ratio errs high, never low. The AOVs' cost is
the AOV kernel's seconds over the beauty's in the same renders, and OIDN's
seconds per image; both are timings (load average at the start). Writes
benchmarks/results/denoise.md.

    python benchmarks/denoise.py [--quick]
"""

import argparse
import os
import time
from dataclasses import dataclass

import numpy as np

import warpmedia as wm
from warpmedia.io.compare import relmse, smape

HERE = os.path.dirname(os.path.abspath(__file__))
SCENES_DIR = os.path.join(HERE, "..", "scenes")
GALLERY = ("isotropic_fog", "anisotropic_fog", "mesh_light_box", "foggy_room", "distant_cloud", "sedan_in_fog", "sedan_under_dome", "smoke_plume", "cloud_sun")
TARGET_RATIO = 0.3
NOISY_SPP = 16


@dataclass
class Mode:
    scenes: tuple
    resolution: tuple  # None: each scene's own
    reference_spp: int
    seeds: tuple


def modes():
    return {
        "quick": Mode(("isotropic_fog", "foggy_room", "sedan_in_fog"), (64, 48), 256, (1,)),
        "full": Mode(GALLERY, None, 1024, (1, 2, 3)),
    }


def measure(name, mode, log):
    scene = wm.load_usd(os.path.join(SCENES_DIR, f"{name}.usda"))
    reference = wm.render(scene, spp=mode.reference_spp, seed=1000, resolution=mode.resolution)
    rows = []
    for seed in mode.seeds:
        renderer = wm.Renderer(scene, seed=seed, resolution=mode.resolution, aovs=("albedo", "normal"))
        renderer.compile()
        noisy = renderer.render(spp=NOISY_SPP)
        guides = renderer.aov_images
        aov_share = renderer.timings["aovs"] / renderer.timings["render"]
        renderer.close()
        t0 = time.perf_counter()
        denoised = wm.denoise(noisy, guides["albedo"], guides["normal"])
        oidn_seconds = time.perf_counter() - t0
        rows.append((relmse(reference, noisy), relmse(reference, denoised), smape(reference, noisy), smape(reference, denoised), aov_share, oidn_seconds))
    noisy_relmse, denoised_relmse, noisy_smape, denoised_smape, aov_share, oidn_seconds = np.mean(rows, axis=0)
    row = {
        "scene": name,
        "size": f"{reference.shape[1]}x{reference.shape[0]}",
        "noisy_relmse": float(noisy_relmse),
        "denoised_relmse": float(denoised_relmse),
        "ratio": float(denoised_relmse / noisy_relmse),
        "noisy_smape": float(noisy_smape),
        "denoised_smape": float(denoised_smape),
        "aov_share": float(aov_share),
        "oidn_seconds": float(oidn_seconds),
    }
    log(f"{name}: relMSE {noisy_relmse:.4g} -> {denoised_relmse:.4g} ({row['ratio']:.3f}x)")
    return row


def run(mode, results_dir, log=print):
    load = os.getloadavg()[0]
    rows = [measure(name, mode, log) for name in mode.scenes]
    lines = [
        "# Open Image Denoise on the gallery",
        "",
        "Written by `python benchmarks/denoise.py`; the method is in its docstring.",
        f"{NOISY_SPP} spp per image, seeds {list(mode.seeds)} (means over them), reference {mode.reference_spp} spp (seed 1000), "
        f"{'each scene at its own resolution' if mode.resolution is None else f'{mode.resolution[0]}x{mode.resolution[1]}'}, max_depth 1, the default technique.",
        f"Denoised: OIDN's RT filter (HDR), guided by the albedo and normal AOVs of the same samples. Issue 28's figure: the ratio at most {TARGET_RATIO}.",
        f"AOV cost: the AOV kernel's seconds over the beauty's; OIDN: seconds per image (timings; load average {load:.1f} at the start).",
        "",
        "| scene | size | relMSE noisy | relMSE denoised | ratio | SMAPE noisy | SMAPE denoised | AOV cost | OIDN s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scene']} | {r['size']} | {r['noisy_relmse']:.4g} | {r['denoised_relmse']:.4g} | {r['ratio']:.3f} | "
            f"{r['noisy_smape']:.4f} | {r['denoised_smape']:.4f} | {r['aov_share']:.2f}x | {r['oidn_seconds']:.2f} |"
        )
    worst = max(rows, key=lambda r: r["ratio"])
    met = all(r["ratio"] <= TARGET_RATIO for r in rows)
    lines += ["", f"Worst ratio: {worst['ratio']:.3f} ({worst['scene']}): the figure is {'met on every scene' if met else 'not met'}."]
    os.makedirs(results_dir, exist_ok=True)
    with open(os.path.join(results_dir, "denoise.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    return {"rows": rows, "met": met}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="three scenes at 64x48, one seed: a check that the script works (writes to /tmp)")
    args = parser.parse_args()
    mode = modes()["quick" if args.quick else "full"]
    results_dir = "/tmp/warpmedia-denoise-quick" if args.quick else os.path.join(HERE, "results")
    summary = run(mode, results_dir)
    print(f"wrote {os.path.join(results_dir, 'denoise.md')}; figure {'met' if summary['met'] else 'NOT met'}")


if __name__ == "__main__":
    main()
