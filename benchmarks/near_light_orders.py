"""Camera segments near an area light: the variance of each way to draw (light point, distance), per ray.

``python benchmarks/near_light_orders.py [--quick]`` writes benchmarks/results/near_light_orders.md.

Rays pass a light (a 1 x 0.6 rect, a disk, a sphere) at closest distances from
0.05 to 8 times its extent, in fog of g = 0, 0.5 and 0.9; every estimator runs
the renderer's own functions (``integrator.near_light_scatter`` and the far
path of ``single_scatter``) with the default technique and independent numbers.
For each ray, the relative variance of one sample (variance over the squared
mean, the mean over its samples); per distance, the median over rays. The ways:

- ``area``: the point uniform in area, the distance from the technique (the paper's order, main's renderer);
- ``point first``: the point by solid angle from the segment's reference point, then the technique;
- ``distance first``: the distance from the point-free Cauchy density, then the point by solid angle from it;
- ``MIS c``: one-sample MIS of the two orders, point first with probability c (balance heuristic);
- ``the renderer's rule``: within ``near_reach`` of the light the share ``near_light`` gives the segment
  (NEAR_FIRST_LOW, by distance), beyond it the area way.

Also the time per sample of each way (CPU seconds of a launch, the machine's
load included: relative figures only). This is what chose NEAR_SEGMENT and
NEAR_POINT_FIRST (docs/decisions.md).
"""

import argparse
import os
import statistics
import sys
import time

import numpy as np
import warp as wp

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
RESULTS = os.path.join(HERE, "results", "near_light_orders.md")

import warpmedia as wm  # noqa: E402
from warpmedia.device.structs import SceneData  # noqa: E402
from warpmedia.kernels import integrator, medium  # noqa: E402
from warpmedia.kernels.lights import power_pick_probability, sample_light  # noqa: E402
from warpmedia.kernels.render_kernel import distance_choice  # noqa: E402
from warpmedia.kernels.scattering import medium_params  # noqa: E402
from warpmedia.renderer.techniques import DEFAULT_TECHNIQUE, resolve_technique  # noqa: E402

# (name, share of point first: -1 for the area way, -2 for the renderer's own rule)
WAYS = [("area", -1.0), ("point first", 1.0), ("MIS 0.75", 0.75), ("MIS 0.5", 0.5), ("MIS 0.25", 0.25), ("distance first", 0.0), ("the renderer's rule", -2.0)]
DISTANCES = [0.05, 0.2, 0.5, 1.0, 2.0, 4.0, 8.0]
LIGHTS = ("rect", "disk", "sphere")
_KERNELS = {}


def estimate_kernel(technique):
    if technique in _KERNELS:
        return _KERNELS[technique]
    segment_distance, segment_pdf, _, _ = distance_choice(*resolve_technique(technique))

    @wp.kernel(enable_backward=False, module="unique")
    def estimate(scene: SceneData, o: wp.array(dtype=wp.vec3), d: wp.array(dtype=wp.vec3), samples: int, share: float, seed: int, out: wp.array(dtype=wp.vec2)):
        i = wp.tid()
        walk = medium.walk_begin(o[i], d[i], 0.0, 1.0e30, scene.camera_medium, 0)
        seg, walk = medium.walk_next_segment(scene, walk)
        seg, seen = integrator.clip_to_seen_light(scene, seg, d[i])  # a ray that meets the light ends there
        light = scene.lights[0]
        pick = power_pick_probability(scene, 0)  # one light
        params = medium_params(scene, seg.medium)
        rng = wp.rand_init(seed, i)
        total = float(0.0)
        total2 = float(0.0)
        for k in range(samples):
            u = wp.vec4(wp.randf(rng), wp.randf(rng), wp.randf(rng), wp.randf(rng))
            value = wp.vec3(0.0, 0.0, 0.0)
            use_area = share == -1.0
            if share == -2.0:
                # the renderer's rule: near_light_scatter within its reach of the light, the area way beyond
                rule_near, rule = integrator.near_light(light, o[i], d[i], seg.t0, seg.t1, params.g, integrator.near_reach(light))
                use_area = not rule_near
            if use_area:
                ls = sample_light(light, u[1], u[2])
                ray = wm.sampling.RaySegment(origin=o[i], direction=d[i], tmin=seg.t0, tmax=seg.t1)
                ds = segment_distance(scene, ray, params, ls, seg, u[3], 0)
                if ds.pdf > 0.0:
                    value = integrator.in_scattered(scene, o[i], d[i], seg, ls, pick, ds.t, ds.weight / ls.pdf, wp.vec2(-1.0, -1.0), rng)
            else:
                is_near, near = integrator.near_light(light, o[i], d[i], seg.t0, seg.t1, params.g, 1.0e30)
                if is_near:
                    if share >= 0.0:
                        near.share_point_first = share
                    value = integrator.near_light_scatter(scene, o[i], d[i], seg, light, pick, near, params, u, wp.vec2(-1.0, -1.0), 0, rng, segment_distance, segment_pdf)
            y = value[1]
            total = total + y
            total2 = total2 + y * y
        out[i] = wp.vec2(total / float(samples), total2 / float(samples))

    _KERNELS[technique] = estimate
    return estimate


def light_of(kind):
    center = [0.0, 0.0, 0.0]
    if kind == "rect":
        return wm.rect_light(center, 1.0, 0.6, [0.0, -1.0, 0.0], radiance=[1.0, 1.0, 1.0]), np.hypot(0.5, 0.3)
    if kind == "disk":
        return wm.DiskLight(center, [0.0, -1.0, 0.0], 0.5, [1.0, 1.0, 1.0]), 0.5
    return wm.SphereLight(center, 0.3, [1.0, 1.0, 1.0]), 0.3


def rays(kind, extent, q, n, rng):
    """n rays passing at q extents from the light's centre, below it (on the emitting side of the planar ones), in random directions."""
    origins, dirs = [], []
    while len(origins) < n:
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        off = rng.normal(size=3)
        off -= off.dot(d) * d
        off /= np.linalg.norm(off)
        closest = off * q * extent
        if kind != "sphere" and closest[1] > -0.02 * extent:
            continue  # the planar lights emit downward: keep rays that pass below them
        origins.append(closest - d * 6.0)
        dirs.append(d)
    return np.array(origins), np.array(dirs)


def scene_of(kind, g, sigma_t=0.3):
    light, extent = light_of(kind)
    cam = wm.Camera.look_at([0.0, -3.0, 5.0], [0.0, 0.0, 0.0], fov_x_deg=40, resolution=(8, 8))
    return wm.Scene(camera=cam, lights=[light], media=[wm.Medium(0.1 * sigma_t, 0.9 * sigma_t, g)], global_medium=0), extent


def run(quick, log=print):
    n_rays, samples = (24, 1024) if quick else (200, 8192)
    kernel = estimate_kernel(DEFAULT_TECHNIQUE)
    rng = np.random.default_rng(7)
    table = {}
    costs = {name: [] for name, _ in WAYS}
    gs = (0.0, 0.9) if quick else (0.0, 0.5, 0.9)
    lights = ("rect", "sphere") if quick else LIGHTS
    for kind in lights:
        for g in gs:
            scene, extent = scene_of(kind, g)
            r = wm.Renderer(scene, threads=1)
            for q in DISTANCES:
                o, d = rays(kind, extent, q, n_rays, rng)
                oa, da = wp.array(o, dtype=wp.vec3), wp.array(d, dtype=wp.vec3)
                means = {}
                for name, share in WAYS:
                    out = wp.zeros(n_rays, dtype=wp.vec2)
                    t0 = time.thread_time()
                    wp.launch(kernel, n_rays, inputs=[r.scene.data, oa, da, samples, share, 11, out])
                    costs[name].append((time.thread_time() - t0) / (n_rays * samples))
                    m = out.numpy().astype(np.float64)
                    means[name] = m
                ref = means["area"][:, 0]
                for name, _ in WAYS:
                    m = means[name]
                    var = np.maximum(m[:, 1] - m[:, 0] ** 2, 0.0)
                    keep = ref > 0
                    table[(kind, g, q, name)] = float(np.median(var[keep] / m[keep, 0] ** 2)) if np.any(keep) else float("nan")
                    # the ways agree on the mean: a check of the estimators, in standard errors of the area way's
                    se = np.sqrt(np.maximum(means["area"][:, 1] - ref**2, 0) / samples + var / samples)
                    worst = np.max(np.abs(m[:, 0] - ref) / np.maximum(se, 1e-30))
                    table[(kind, g, q, name, "z")] = float(worst)
            r.close()
            log(f"{kind} g={g} done")
    lines = [
        "# Camera segments near an area light: per-ray variance of the ways to draw (light point, distance)",
        "",
        f"Written by `python benchmarks/near_light_orders.py{' --quick' if quick else ''}` (method in its docstring): {n_rays} rays per row,",
        f"{samples} samples per ray, independent numbers, technique `{DEFAULT_TECHNIQUE}`, fog sigma_t 0.3 (albedo 0.9). Median over the rays of",
        "the relative variance of one sample (lower is better); the distance is the rays' closest approach to the light's centre in",
        "units of its extent (rect: half-diagonal, disk and sphere: radius). In brackets, the largest disagreement of the way's mean",
        "with the area way's over the rays, in standard errors (a check that every way estimates the same thing).",
        "",
    ]
    for kind in lights:
        for g in gs:
            lines += [f"## {kind}, g = {g}", "", "| distance | " + " | ".join(name for name, _ in WAYS) + " |", "|---" * (len(WAYS) + 1) + "|"]
            for q in DISTANCES:
                cells = [f"{table[(kind, g, q, name)]:.3g} ({table[(kind, g, q, name, 'z')]:.1f})" for name, _ in WAYS]
                lines.append(f"| {q:g} | " + " | ".join(cells) + " |")
            lines.append("")
    lines += ["## Time per sample (relative to `area`; the machine's load included)", "", "| " + " | ".join(name for name, _ in WAYS) + " |", "|---" * len(WAYS) + "|"]
    base = statistics.median(costs["area"])
    lines.append("| " + " | ".join(f"{statistics.median(costs[name]) / base:.2f}x" for name, _ in WAYS) + " |")
    load = os.getloadavg()
    lines += ["", f"Load average at the end: {load[0]:.1f}, {load[1]:.1f}, {load[2]:.1f}."]
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rays, lights and media (a check that the script works)")
    parser.add_argument("--out", default=RESULTS)
    args = parser.parse_args()
    text = run(args.quick)
    print(text)
    with open(args.out, "w") as f:
        f.write(text)


if __name__ == "__main__":
    main()
