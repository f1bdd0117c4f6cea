"""Where the variance beside a lamp comes from: each decision's share of a pixel's variance, by re-randomizing it alone.

``python benchmarks/lamp_variance.py [--quick]`` writes benchmarks/results/lamp_variance.md.

A pixel's estimate F at N spp is a function of independent random inputs: the
randomization of each decision's numbers (with Sobol' points: its Owen shuffle
and scrambles, ``qmc.PixelSample.alt_mask``; with independent numbers: a fresh
scramble per sample, so that each sample's number is uniform and independent)
and the seed of the PCG stream that the rest draws from. For each input k the
script renders R replicate pairs of seeds A and B, and A with input k taken from
B (``A_B^k``), and estimates per pixel (Saltelli et al. 2010, Jansen 1999):

- the total effect T_k = E[(F(A) - F(A_B^k))^2] / 2 = E[Var(F | every input but k)]:
  the variance that drawing k perfectly would remove, the "variance it adds";
- the first-order effect S_k = E[F(B) (F(A_B^k) - F(A))] = Var(E[F | k]):
  the variance k explains alone;

as shares of the pixel's variance V (over the A and B renders). Both are
unbiased for any estimator whose inputs are independent, which the scrambles'
seeds are (each a full-avalanche hash of its own); T_k sums to more than 1
where decisions interact, S_k to less. Shares are relMSE-weighted, sum over
pixels of T_k / mean^2 over the sum of V / mean^2, on the pixels near a lamp
(the 2% of the largest relative variance in separate pilot renders: they carry
most of the image's relMSE, the figure in the issue) and on the whole image.

The renders run the renderer's own camera_sample with the default technique at
max_depth 1 (a kernel of this script that sets the seeds), so the breakdown is
that of the current code: run it on a base commit's checkout for the before.
"""

import argparse
import os
import sys
import time

import numpy as np
import warp as wp

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
RESULTS = os.path.join(HERE, "results", "lamp_variance.md")

import warpmedia as wm  # noqa: E402
from warpmedia.device.structs import SceneData  # noqa: E402
from warpmedia.kernels import qmc  # noqa: E402
from warpmedia.kernels.integrator import camera_sample  # noqa: E402
from warpmedia.kernels.camera import camera_numbers  # noqa: E402
from warpmedia.kernels.render_kernel import distance_choice  # noqa: E402
from warpmedia.kernels.rng import sample_stream  # noqa: E402
from warpmedia.renderer.techniques import DEFAULT_TECHNIQUE, resolve_technique  # noqa: E402

# the gallery's scenes with area lights, and the fog-lamp stages (fog_lamp_60's rect lamp is turned 60 degrees toward the camera)
STAGES = {
    "fog_lamp_60": os.path.join(HERE, "stages", "fog_lamp_60.usda"),
    "fog_lamp": os.path.join(HERE, "stages", "fog_lamp.usda"),
    "anisotropic_fog": os.path.join(ROOT, "scenes", "anisotropic_fog.usda"),
    "isotropic_fog": os.path.join(ROOT, "scenes", "isotropic_fog.usda"),
    "foggy_room": os.path.join(ROOT, "scenes", "foggy_room.usda"),
    "mesh_light_box": os.path.join(ROOT, "scenes", "mesh_light_box.usda"),
    "lamp_through_fog": os.path.join(ROOT, "scenes", "lamp_through_fog.usda"),
}
# camera segments 0 .. SEGMENTS - 1 are given to the segment inputs (a camera ray crosses few boundaries)
SEGMENTS = 8
STREAM = "the PCG stream"


def bits(decision, coordinates):
    return sum(1 << (2 * decision + c) for c in coordinates)


def segment_bits(offset, coordinates):
    return sum(bits(int(qmc.DECISION_SEGMENT) + int(qmc.DECISIONS_PER_SEGMENT) * c + offset, coordinates) for c in range(SEGMENTS))


def inputs():
    """name -> the alt_mask bits that re-randomize it (the PCG stream is its own input)."""
    return {
        "pixel position": bits(int(qmc.DECISION_CAMERA), (0, 1)),
        "segment: light choice": segment_bits(0, (0,)),
        "segment: distance": segment_bits(0, (1,)),
        "segment: light point": segment_bits(1, (0, 1)),
        "surface: light choice": bits(int(qmc.DECISION_SURFACE_LIGHT), (0,)),
        "surface: light point": bits(int(qmc.DECISION_SURFACE_POINT), (0, 1)),
        STREAM: 0,
    }


_KERNELS = {}


def breakdown_kernel(technique):
    if technique in _KERNELS:
        return _KERNELS[technique]
    choice = distance_choice(*resolve_technique(technique))
    segment_distance, segment_pdf, tracks_distance, samples_distant_product = choice

    @wp.kernel(enable_backward=False, module="unique")
    def render(scene: SceneData, seed: int, alt_seed: int, mask: int, stream_seed: int, independent: int, spp: int, out: wp.array(dtype=wp.vec3)):
        pixel = wp.tid()
        px = float(pixel % scene.width)
        py = float(pixel // scene.width)
        total = wp.vec3(0.0, 0.0, 0.0)
        for s in range(spp):
            qs = qmc.pixel_sample(seed, pixel, s)
            qs.alt_seed = qmc.pixel_sample(alt_seed, pixel, s).seed
            qs.alt_mask = wp.uint32(mask)
            if independent != 0:
                # a scramble of its own for every sample: each decision's number is uniform, independent of the others'
                qs.seed = qmc.mix_u32(qs.seed ^ qmc.mix_u32(wp.uint32(s) + wp.uint32(0x9E3779B9)))
                qs.alt_seed = qmc.mix_u32(qs.alt_seed ^ qmc.mix_u32(wp.uint32(s) + wp.uint32(0x9E3779B9)))
            rng = sample_stream(stream_seed, pixel, s)
            cs = camera_numbers(scene, px, py, qs, 1, rng)
            value = camera_sample(scene, cs, 1, qs, 1, rng, segment_distance, segment_pdf, tracks_distance, samples_distant_product)
            total = total + value
        out[pixel] = total / float(spp)

    _KERNELS[technique] = render
    return render


class Stage:
    def __init__(self, path, resolution, technique):
        self.renderer = wm.Renderer(wm.load_usd(path), technique=technique, threads=1, resolution=resolution)
        self.kernel = breakdown_kernel(technique)
        self.n = resolution[0] * resolution[1]
        self.shape = (resolution[1], resolution[0])
        self.out = wp.zeros(self.n, dtype=wp.vec3)

    def render(self, seed, alt_seed, mask, stream_seed, independent, spp):
        wp.launch(self.kernel, self.n, inputs=[self.renderer.scene.data, seed, alt_seed, mask, stream_seed, independent, spp, self.out])
        return wm.constants.luminance(self.out.numpy().astype(np.float64)).reshape(self.shape)


def breakdown(stage, spp, replicates, independent, pilot=8, share=0.02):
    """{input: (total share, first-order share)} near the lamp and over the image, and the pixels' relMSE-weighted variance."""
    names = inputs()
    pilots = np.array([stage.render(9000 + k, 0, 0, 9000 + k, independent, spp) for k in range(pilot)])
    mean_p = pilots.mean(axis=0)
    rel_p = np.where(mean_p > 0, pilots.var(axis=0, ddof=1) / np.maximum(mean_p, 1e-30) ** 2, 0.0)
    near = rel_p >= np.quantile(rel_p, 1.0 - share)
    fa, fb, fab = [], [], {k: [] for k in names}
    for r in range(replicates):
        a, b = 2 * r + 1, 2 * r + 2
        fa.append(stage.render(a, 0, 0, a, independent, spp))
        fb.append(stage.render(b, 0, 0, b, independent, spp))
        for name, mask in names.items():
            if name == STREAM:
                fab[name].append(stage.render(a, b, 0, b, independent, spp))
            else:
                fab[name].append(stage.render(a, b, mask, a, independent, spp))
    fa, fb = np.array(fa), np.array(fb)
    mean = 0.5 * (fa.mean(axis=0) + fb.mean(axis=0))
    var = 0.5 * (fa.var(axis=0, ddof=1) + fb.var(axis=0, ddof=1))
    weight = np.where(mean > 0, 1.0 / np.maximum(mean, 1e-30) ** 2, 0.0)
    result = {}
    for region, where in (("near", near), ("image", np.ones_like(near))):
        v = np.sum(var * weight * where)
        rows = {}
        for name in names:
            f = np.array(fab[name])
            total = np.mean((fa - f) ** 2, axis=0) / 2
            first = np.mean(fb * (f - fa), axis=0)
            rows[name] = (np.sum(total * weight * where) / v, np.sum(first * weight * where) / v)
        result[region] = (rows, v / max(np.sum(where & (mean > 0)), 1))
    return result


def run(quick, log=print):
    resolution, spp_list, replicates = ((48, 32), (16,), 12) if quick else ((96, 64), (1, 16, 64), 48)
    stages = ["fog_lamp_60", "anisotropic_fog"] if quick else list(STAGES)
    lines = [
        "# Where the variance beside a lamp comes from",
        "",
        f"Written by `python benchmarks/lamp_variance.py{' --quick' if quick else ''}` on {time.strftime('%Y-%m-%d')} (method in its docstring):",
        f"{resolution[0]}x{resolution[1]}, max_depth 1, technique `{DEFAULT_TECHNIQUE}`, {replicates} replicate pairs per input; luminance.",
        "Each cell: the input's total effect (the share of the pixels' variance it adds: what drawing it perfectly would remove)",
        "and, in brackets, its first-order effect (the share it explains alone), relMSE-weighted over the pixels near the lamp",
        "(the 2% of largest relative variance in pilot renders) and over the image. Rows that are 0 draw no number there.",
        "",
    ]
    for name in stages:
        stage = Stage(STAGES[name], resolution, DEFAULT_TECHNIQUE)
        lines += [f"## {name}", ""]
        header = "| input |"
        rule = "|---|"
        columns = []
        for spp in spp_list:
            for independent in (0, 1):
                sampler = "independent" if independent else "Sobol'"
                t0 = time.time()
                columns.append((f"{sampler}, {spp} spp", breakdown(stage, spp, replicates, independent)))
                log(f"{name}: {sampler} at {spp} spp in {time.time() - t0:.0f} s")
        for label, _ in columns:
            header += f" {label}: near | image |"
            rule += "---|---|"
        lines += [header, rule]
        for inp in inputs():
            row = f"| {inp} |"
            for _, res in columns:
                for region in ("near", "image"):
                    total, first = res[region][0][inp]
                    row += f" {total:.3f} ({first:.3f}) |"
            lines.append(row)
        row = "| relative variance per pixel (mean) |"
        for _, res in columns:
            for region in ("near", "image"):
                row += f" {res[region][1]:.3g} |"
        lines += [row, ""]
        stage.renderer.close()
    load = os.getloadavg()
    lines.append(f"Load average at the end: {load[0]:.1f}, {load[1]:.1f}, {load[2]:.1f} (no timings here).")
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two stages, small images, few replicates (a check that the script works)")
    parser.add_argument("--out", default=RESULTS)
    args = parser.parse_args()
    text = run(args.quick)
    print(text)
    with open(args.out, "w") as f:
        f.write(text)


if __name__ == "__main__":
    main()
