"""Frames on Dask: LocalCluster(2) against one worker, per-task overhead, and a projection to a farm.

    PYTHONPATH=. python benchmarks/distributed_frames.py     # writes benchmarks/results/distributed.md

(Not ``benchmarks/distributed.py``: benchmarks/conftest.py puts this folder on
sys.path, where that name would hide Dask's ``distributed`` package.)

Renders the 8 frames of scenes/lamp_through_fog.usda (its 128x72 at 64 spp by
default; --resolution, --spp, --rounds) through ``jobs.render_frame_file``, the
task ``warpmedia render --scheduler`` sends, on a LocalCluster of 1 and of 2
worker processes (1 thread each), in interleaved rounds, clusters started and
warmed (stage opened, kernel loaded) before timing. Throughput is frames per
second of wall time from the first submit to the last result. The per-task
overhead is measured two ways: a no-op task's round trip through the scheduler,
and a frame task's seconds outside its passes (scene load, upload, EXR write).
The machine's load (``uptime``) before and after is recorded: on a shared
machine the ratio is noise, and says so.
"""

import argparse
import logging
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
STAGE = os.path.join(ROOT, "scenes", "lamp_through_fog.usda")
FRAMES = list(range(1, 9))
FARM_MACHINES, FARM_FRAMES = 100, 240


def noop(x):
    return x


def uptime():
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def run_round(client, job, folder, tag):
    from warpmedia.cli.jobs import render_frame_file

    t0 = time.perf_counter()
    futures = [client.submit(render_frame_file, job, f, os.path.join(folder, f"{tag}.{f:04d}.exr"), pure=False) for f in FRAMES]
    results = client.gather(futures)
    return time.perf_counter() - t0, results


def pool_round(pool, job, folder, tag):
    """The same 8 frame tasks on a plain process pool: what the machine gives 1 or 2 processes, without Dask."""
    from warpmedia.cli.jobs import render_frame_file

    t0 = time.perf_counter()
    list(pool.map(render_frame_file, [job] * len(FRAMES), FRAMES, [os.path.join(folder, f"{tag}.{f:04d}.exr") for f in FRAMES]))
    return time.perf_counter() - t0


def task_round_trip(client, n=200):
    """Seconds per no-op task, submitted one after the other (the scheduler's latency, not its throughput)."""
    t0 = time.perf_counter()
    for i in range(n):
        client.submit(noop, i, pure=False).result()
    return (time.perf_counter() - t0) / n


def main():
    import distributed

    from warpmedia.cli.jobs import Job

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--resolution", default="128x72")
    p.add_argument("--spp", type=int, default=64)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--out", default=os.path.join(HERE, "results", "distributed.md"))
    a = p.parse_args()
    w, h = (int(x) for x in a.resolution.split("x"))
    job = Job(scene=STAGE, spp=a.spp, technique="fitted_product", resolution=(w, h), threads=1)
    load_before = uptime()
    clusters = {}
    t_start = {}
    for k in (1, 2):
        t0 = time.perf_counter()
        cluster = distributed.LocalCluster(n_workers=k, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=logging.ERROR)
        client = distributed.Client(cluster)
        t_start[k] = time.perf_counter() - t0
        clusters[k] = (cluster, client)
    times = {1: [], 2: []}
    control = {1: [], 2: []}
    overheads = []
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    spawn = multiprocessing.get_context("spawn")
    pools = {k: ProcessPoolExecutor(k, mp_context=spawn) for k in (1, 2)}
    with tempfile.TemporaryDirectory() as folder:
        for k in (1, 2):  # warm: every worker opens the stage and loads the kernel once
            run_round(clusters[k][1], job, folder, f"warm{k}")
            pool_round(pools[k], job, folder, f"pwarm{k}")
        for r in range(a.rounds):
            for k in ((1, 2) if r % 2 == 0 else (2, 1)):
                wall, results = run_round(clusters[k][1], job, folder, f"k{k}r{r}")
                times[k].append(wall)
                control[k].append(pool_round(pools[k], job, folder, f"p{k}r{r}"))
                print(f"round {r}: {k} worker(s) {wall:.2f} s on Dask, {control[k][-1]:.2f} s on a process pool", file=sys.stderr)
        for pool in pools.values():
            pool.shutdown()
        round_trip = task_round_trip(clusters[1][1])
        # a frame task's seconds outside its passes: time the task on the worker, against its passes
        from warpmedia.cli.jobs import render_frame_file

        def timed(job, frame, path):
            t0 = time.perf_counter()
            result = render_frame_file(job, frame, path)
            return time.perf_counter() - t0, result["seconds"]

        for f in FRAMES:
            total, passes = clusters[1][1].submit(timed, job, f, os.path.join(folder, f"o.{f:04d}.exr"), pure=False).result()
            overheads.append((total - passes, passes))
    for cluster, client in clusters.values():
        client.close()
        cluster.close()
    load_after = uptime()

    one, two = statistics.median(times[1]), statistics.median(times[2])
    ratio = one / two
    machine_ratio = statistics.median(control[1]) / statistics.median(control[2])
    setup = statistics.median(o for o, _ in overheads)
    frame_seconds = statistics.median(t for _, t in overheads)
    per_task = round_trip + setup
    # projection: machines like this one, one worker process per core, every frame an independent task
    cores = os.cpu_count() or 1
    workers_farm = FARM_MACHINES * cores
    waves = -(-FARM_FRAMES // workers_farm)
    # the fewest tiles a frame that make the tasks a whole number of waves
    tiles_farm = workers_farm // math.gcd(FARM_FRAMES, workers_farm)
    tiled_waves = FARM_FRAMES * tiles_farm // workers_farm
    farm_1080 = frame_seconds * (1920 * 1080) / (w * h)
    lines = [
        "# Frames on Dask: LocalCluster(2) against one worker",
        "",
        "Written by `PYTHONPATH=. python benchmarks/distributed_frames.py` (the command to rerun on a quiet machine).",
        "",
        f"- scene: scenes/lamp_through_fog.usda, {len(FRAMES)} frames, {w}x{h}, {a.spp} spp, fitted_product, 1 thread per worker",
        f"- rounds: {a.rounds}, interleaved (1 then 2 workers, then 2 then 1, ...); medians below",
        f"- load before: `{load_before}`",
        f"- load after: `{load_after}`",
        f"- machine: {os.cpu_count()} cores, shared with other sessions while this ran; a load above {os.cpu_count()} makes the ratio noise",
        "",
        "| workers | wall seconds, 8 frames (each round) | median | frames/s |",
        "| --- | --- | --- | --- |",
        f"| 1 | {', '.join(f'{t:.2f}' for t in times[1])} | {one:.2f} | {len(FRAMES) / one:.2f} |",
        f"| 2 | {', '.join(f'{t:.2f}' for t in times[2])} | {two:.2f} | {len(FRAMES) / two:.2f} |",
        "",
        f"**Throughput ratio, 2 workers / 1: {ratio:.2f}x** (target >= 1.8x).",
        "",
        f"Control, the same tasks on a plain process pool of 1 and 2 processes, no Dask (each round: "
        f"{', '.join(f'{t:.2f}' for t in control[1])} s and {', '.join(f'{t:.2f}' for t in control[2])} s): "
        f"**{machine_ratio:.2f}x**. This is what the machine gave two processes while the benchmark ran; "
        "where it is far below 2 the machine was busy, and both ratios measure the load, not Dask.",
        "",
        "## Per-task overhead",
        "",
        f"- scheduler round trip of a no-op task (200, one after another): {round_trip * 1e3:.1f} ms",
        f"- a frame task's seconds outside its passes (scene load at the frame, upload, kernel lookup, EXR write), median of 8: {setup:.3f} s",
        f"- the passes of one frame: {frame_seconds:.3f} s; overhead per frame task: {per_task:.3f} s ({100 * per_task / (per_task + frame_seconds):.1f}% of a task)",
        f"- starting a LocalCluster: {t_start[1]:.1f} s (1 worker), {t_start[2]:.1f} s (2 workers), once per command",
        "",
        f"## Projection: {FARM_MACHINES} machines x {FARM_FRAMES} frames",
        "",
        "Assumptions: every machine is like this one and runs one worker process per core "
        f"({cores} cores, 1 thread each) at the single worker's speed measured above (a quiet machine; the ratio above "
        "says how far two workers on one machine fall short of that); frames are independent tasks of equal cost; the "
        "stage and outputs are on a shared file system whose writes do not limit; the scheduler hands out tasks far faster "
        f"than they finish ({workers_farm} workers / {frame_seconds + per_task:.2f} s per task is "
        f"{workers_farm / (frame_seconds + per_task):.0f} tasks/s, against the no-op round trip above); workers are started once.",
        "",
        f"- {FARM_FRAMES} frames on {workers_farm} workers, a task a frame: {waves} wave(s), {100 * FARM_FRAMES / (waves * workers_farm):.0f}% of the workers' time used; "
        f"at this benchmark's frames ({w}x{h}, {a.spp} spp): {waves * (frame_seconds + per_task):.2f} s, of which {waves * per_task:.2f} s overhead",
        f"- at 1920x1080 and the same spp (passes scale with pixels: {farm_1080:.0f} s a frame on one core): {waves * (farm_1080 + per_task):.0f} s a task a frame; "
        f"with --tiles {tiles_farm} ({FARM_FRAMES * tiles_farm} tasks, {tiled_waves} full waves): {tiled_waves * (farm_1080 / tiles_farm + per_task):.0f} s, "
        f"overhead {100 * per_task / (farm_1080 / tiles_farm + per_task):.2f}% of a task",
        "- not included: starting the workers, and the stage's first load and kernel load on each (the warm-up above), once per worker",
        "",
    ]
    with open(a.out, "w") as f:
        f.write("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
