"""Where a camera sample's time goes: the render kernel's steps timed by elimination.

Each probe kernel runs the first k steps of a camera sample at max_depth 1, in
the render kernel's order and with its functions (``warpmedia.kernels``: the
integrator's steps, the medium walk, the lights, the technique's sampler), and folds every result into the pixel's
sum so that the compiler keeps it. Step k's cost is probe k's time less probe
k - 1's; the last row is the real render kernel less the last probe (what the
probes leave out: the walk's loop, the seen
lights, the bookkeeping of the estimate). The host's per pass overhead is a pass of zero samples. Used by
``test_render_benchmark.py``; ``python benchmarks/sample_profile.py SCENE`` prints one.
"""

import json
import statistics
import sys
import time

import warp as wp

import warpmedia as wm
import warpmedia.sampling as ws
from warpmedia.device.structs import SceneData
from warpmedia.kernels.camera import CameraSample, camera_ray
from warpmedia.kernels.integrator import clip_to_seen_light, lit_interval, shade_camera_hit
from warpmedia.kernels.qmc import PixelSample
from warpmedia.kernels.lights import choose_light, direction_to_light, light_geometry, reads_maps, sample_light, sample_mapped_light, segment_query
from warpmedia.kernels.rng import sample_stream, uniform, uniform3
from warpmedia.kernels.scattering import medium_params, phase_value
from warpmedia.kernels.render_kernel import render_inputs, render_kernel
from warpmedia.kernels.medium import SEGMENT_SURFACE, walk_begin, walk_next_segment, shadow_transmittance, transmittance_over
from warpmedia.renderer.schedule import PassRunner

STEPS = ["sample stream and jitter", "camera ray", "closest hit", "light choice", "light point", "distance sample", "shadow ray", "camera transmittance and phase", "surface shading at the hit"]

_KERNELS = {}


def probe_kernel(technique, steps):
    """A kernel that runs the first ``steps`` steps of a camera sample (1..len(STEPS))."""
    key = (technique, steps)
    if key in _KERNELS:
        return _KERNELS[key]
    sample, _ = ws.technique_functions(technique)

    @wp.kernel(enable_backward=False, module="unique")
    def probe(scene: SceneData, seed: int, sample_count: int, out: wp.array(dtype=wp.vec3)):
        pixel = wp.tid()
        px = float(pixel % scene.width)
        py = float(pixel // scene.width)
        total = wp.vec3(0.0, 0.0, 0.0)
        for s in range(sample_count):
            rng = sample_stream(seed, pixel, s)
            jx = uniform(rng)
            jy = uniform(rng)
            total = total + wp.vec3(jx, jy, 0.0)
            if wp.static(steps >= 2):
                cs = CameraSample()
                cs.film = wp.vec2(px + jx, py + jy)
                o, d, t_near, t_far = camera_ray(scene, cs)
                total = total + d * t_near
                if wp.static(steps >= 3):
                    walk = walk_begin(o + d * t_near, d, t_near, t_far, scene.camera_medium, 0)
                    seg, walk = walk_next_segment(scene, walk)
                    seg, seen = clip_to_seen_light(scene, seg, d)
                    total = total + wp.vec3(seg.t1, float(seen), 0.0)
                    if wp.static(steps >= 9) and seg.kind == SEGMENT_SURFACE:
                        u_hit = uniform3(rng)
                        total = shade_camera_hit(scene, seg, d, wp.vec3(1.0, 1.0, 1.0), total, u_hit, PixelSample(), 0, rng)
                    if wp.static(steps >= 4) and seg.medium >= 0:
                        u_pick = uniform(rng)
                        u1 = uniform(rng)
                        u2 = uniform(rng)
                        u_dist = uniform(rng)
                        q = segment_query(scene, o, d, seg.t0, seg.t1, seg.medium)
                        index, pick = choose_light(scene, q, u_pick)
                        total = total + wp.vec3(pick, 0.0, 0.0)
                        if wp.static(steps >= 5):
                            light = scene.lights[index]
                            ls = sample_light(light, u1, u2)
                            if reads_maps(light):
                                ls = sample_mapped_light(scene, light, u1, u2)
                            total = total + ls.position
                            if wp.static(steps >= 6):
                                lit = lit_interval(o, d, light, ls, seg.t0, seg.t1)
                                ray = ws.RaySegment(origin=o, direction=d, tmin=lit[0], tmax=lit[1])
                                params = medium_params(scene, seg.medium)
                                ds = sample(ray, ws.LightPoint(position=ls.position, normal=ls.normal), params, u_dist)
                                total = total + wp.vec3(ds.t, ds.pdf, 0.0)
                                if wp.static(steps >= 7) and ds.pdf > 0.0:
                                    x = o + d * ds.t
                                    to_light, dist = direction_to_light(ls, x)
                                    geometry = light_geometry(ls, to_light, dist)
                                    if geometry > 0.0:
                                        tr_light = shadow_transmittance(scene, x, seg.medium, to_light, dist, rng)
                                        total = total + tr_light * geometry
                                        if wp.static(steps >= 8):
                                            tr_cam = transmittance_over(scene, seg.medium, o, d, seg.t0, ds.t, ds.t - seg.t0, rng)
                                            phase = phase_value(scene, seg.medium, to_light, -d)
                                            total = total + tr_cam * phase
        out[pixel] = total

    _KERNELS[key] = probe
    return probe


def time_launch(kernel, inputs, n, device="cpu"):
    """CPU seconds of one launch: a CPU launch runs on the calling thread, so other load on the machine is left out."""
    t0 = time.thread_time()
    wp.launch(kernel, dim=n, inputs=inputs, device=device)
    wp.synchronize_device(device)
    return time.thread_time() - t0


def profile(scene_path, technique="fitted_product", resolution=(160, 120), spp=8, rounds=7):
    """Per-step nanoseconds per camera sample (median of ``rounds`` interleaved rounds) and the per-pass host overhead."""
    scene = wm.load_usd(scene_path)
    # independent numbers, as the probes draw them
    r = wm.Renderer(scene, technique=technique, threads=1, resolution=resolution, sampler="independent")
    data = r.scene.data
    n = r.width * r.height
    out = wp.zeros(n, dtype=wp.vec3)
    kernels = [probe_kernel(technique, k) for k in range(1, len(STEPS) + 1)]
    full = render_kernel(r.iso, r.aniso, r.mis)
    launches = [(k, [data, 1, spp, out]) for k in kernels] + [(full, render_inputs(data, 1, 0, n, 1, 0, spp, 1, "independent", out, wp.zeros(n, dtype=float)))]
    for k, inputs in launches:  # compile and warm
        time_launch(k, inputs, n)
    times = [[] for _ in launches]
    for _ in range(rounds):
        for i, (k, inputs) in enumerate(launches):
            times[i].append(time_launch(k, inputs, n) / (n * spp) * 1e9)
    medians = [statistics.median(t) for t in times]
    rows = []
    previous = 0.0
    for name, m in zip(STEPS + ["the rest of the render kernel"], medians):
        rows.append({"step": name, "ns": m - previous})
        previous = m
    host = {}
    for threads in (1, 2):
        for size in ((160, 120), (24, 16)):
            pixels = size[0] * size[1]
            runner = PassRunner(pixels, threads)
            runner.run(full, r.scene, 1, 0, 0, 1, "independent")
            samples = []
            for _ in range(rounds * 3):
                t0 = time.perf_counter()
                runner.run(full, r.scene, 1, 0, 0, 1, "independent")
                samples.append(time.perf_counter() - t0)
            runner.close()
            host[f"{size[0]}x{size[1]}, {threads} thread{'s' if threads > 1 else ''}"] = statistics.median(samples) * 1e6
    return {"rows": rows, "total_ns": medians[-1], "host_pass_us": host}


if __name__ == "__main__":
    print(json.dumps(profile(sys.argv[1], *(sys.argv[2:3] or ["fitted_product"])), indent=1))
