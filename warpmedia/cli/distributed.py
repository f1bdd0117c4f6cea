"""``warpmedia render ... --scheduler ADDRESS``: frames, and tiles of frames, rendered on a Dask cluster.

Dask's distributed scheduler does the scheduling: ``tcp://HOST:8786`` (or
``tls://HOST:8786``, with Dask's TLS settings from its own configuration) is a
running scheduler (its workers need warpmedia installed and the stage and the
output folder at the same paths), ``local:K`` starts a LocalCluster of K worker
processes with one thread each here, its scheduler, workers and dashboard
listening on 127.0.0.1 only. A frame is one task that renders it and
writes its EXR atomically on the worker (``jobs.render_frame_file``); with
``--tiles N`` a frame is N tasks of pixel ranges, merged and written here. A
task whose worker dies is run again on another worker (Dask's worker-loss
handling; exceptions are retried too), and gives the same image, since every
render goes through fixed pass boundaries. Frames whose output is already
finished, from a stage of the same content, are not sent (resume). Progress: frames done and samples/s summed over
the workers, with the link to Dask's dashboard.
"""

import logging
import os
import re
import sys
import time
import uuid

from .common import DEFAULT_SPP, INTERRUPTS, BadInput, check_memory, load_scene, open_scene, positive_int, stage_identity

MISSING = "--scheduler needs Dask's 'distributed' package: pip install 'warpmedia[distributed]'"
# times a task is run again after an exception (worker losses are Dask's allowed-failures, 3 by default)
RETRIES = 2
POLL_SECONDS = 0.1
LOOPBACK = "127.0.0.1"
CONNECT_SECONDS = 10


def add_render_options(r):
    r.add_argument(
        "--scheduler", metavar="ADDRESS",
        help="render on a Dask cluster: tcp://HOST:8786 or tls://HOST:8786 (a running scheduler; TLS certificates from Dask's "
        "configuration, see docs/distributed.md) or local:K (K worker processes here, on 127.0.0.1); needs pip install 'warpmedia[distributed]'",
    )
    r.add_argument("--tiles", type=positive_int, default=1, metavar="N", help="with --scheduler: split each frame into N pixel tiles, each a task (default 1: a task per frame)")


def import_distributed():
    try:
        import distributed
    except ImportError:
        raise BadInput(MISSING) from None
    return distributed


def open_client(address, distributed):
    """(Client, LocalCluster or None) of ``--scheduler ADDRESS``."""
    m = re.fullmatch(r"local:(\d+)", address)
    if m:
        workers = int(m.group(1))
        if workers < 1:
            raise BadInput(f"--scheduler {address}: a local cluster needs at least one worker")
        # every listener on the loopback interface: a local cluster is no service for the network
        cluster = distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host=LOOPBACK, dashboard_address=f"{LOOPBACK}:0", silence_logs=logging.CRITICAL
        )
        return distributed.Client(cluster), cluster
    if address.startswith("local"):
        raise BadInput(f"--scheduler {address}: write local:K with K worker processes, or tcp://HOST:PORT")
    try:
        return distributed.Client(address, timeout=CONNECT_SECONDS), None
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        raise BadInput(f"--scheduler {address}: cannot connect to a Dask scheduler: {' '.join(str(e).split())}") from None


class JobProgress:
    """One line for the whole job on stderr: frames done, samples/s summed over workers, the dashboard."""

    def __init__(self, total, quiet, stream=sys.stderr):
        self.total, self.quiet, self.stream = total, quiet, stream
        self.frames = 0
        self.samples = 0
        self.start = time.perf_counter()
        self.tty = stream.isatty()

    def rate(self):
        elapsed = time.perf_counter() - self.start
        return self.samples / elapsed if elapsed > 0 else 0.0

    def task_done(self, samples, frame_done, workers):
        self.samples += samples
        self.frames += int(frame_done)
        if self.quiet:
            return
        line = f"frames {self.frames}/{self.total}  {self.rate() / 1e6:.2f} M samples/s over {workers} workers"
        if self.tty:
            self.stream.write("\r" + line + "\x1b[K")
        elif frame_done:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self):
        if self.tty and not self.quiet:
            self.stream.write("\n")


def cmd_render_distributed(args, plan):
    from warpmedia.renderer import resolve_technique

    from .jobs import finished
    from .partial import job_of

    distributed = import_distributed()
    if args.time:
        raise BadInput("--scheduler renders to an spp target: give --spp, not --time")
    try:
        resolve_technique(args.technique)
    except ValueError as e:
        raise BadInput(str(e)) from None
    # the stage is checked here, once, so that a bad one is a one-line error and its warnings print once
    stage = INTERRUPTS.run(lambda: open_scene(args.scene, args))
    job = job_of(args, args.spp or DEFAULT_SPP, INTERRUPTS.run(lambda: stage_identity(args)))
    job = type(job)(**{**job.__dict__, "threads": int(args.threads or 1)})
    scene = INTERRUPTS.run(lambda: load_scene(stage, args.camera, time=plan[0][0]))
    width, height = job.resolution or scene.camera.resolution
    check_memory(args.scene, width, height, preview=bool(args.preview))
    # absolute paths: a worker's working directory is its own
    plan = [(f, os.path.abspath(exr), os.path.abspath(png) if png else None) for f, exr, png in plan]
    todo = [(f, exr, png) for f, exr, png in plan if not finished(exr, job, f)]
    if len(todo) < len(plan):
        sys.stderr.write(f"warpmedia: {len(plan) - len(todo)} of {len(plan)} frames already rendered (finished, same settings): skipped\n")
    if not todo:
        return 0
    client, cluster = open_client(args.scheduler, distributed)
    INTERRUPTS.keep = True  # Ctrl-C: cancel what is left; the frames already written stay
    try:
        return run_job(args, job, todo, (int(width), int(height)), client, distributed)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_job(args, job, todo, size, client, distributed):
    from warpmedia.io import OutputError
    from warpmedia.renderer.ranges import image_of, tiles

    from .jobs import StageChanged, assemble, frame_attributes, render_frame_file, render_tile, write_image

    width, height = size
    workers = len(client.scheduler_info(n_workers=-1)["workers"]) if _takes_n_workers(client) else len(client.scheduler_info()["workers"])
    sys.stderr.write(f"warpmedia: {len(todo)} frames on {workers} workers, dashboard {client.dashboard_link}\n")
    token = uuid.uuid4().hex[:8]
    futures = {}
    for frame, exr, png in todo:
        if args.tiles == 1:
            f = client.submit(render_frame_file, job, frame, exr, png, args.half, key=f"warpmedia-frame-{frame}-{token}", retries=RETRIES, pure=False)
            futures[f] = (frame, exr, png)
        else:
            for i, t in enumerate(tiles(width * height, args.tiles)):
                f = client.submit(render_tile, job, frame, (t.start, t.stop), key=f"warpmedia-tile-{frame}-{i}-{token}", retries=RETRIES, pure=False)
                futures[f] = (frame, exr, png)
    progress = JobProgress(len(todo), args.quiet)
    parts = {}
    expected = {frame: sum(1 for v in futures.values() if v[0] == frame) for frame, _, _ in todo}
    pending = set(futures)
    t0 = time.perf_counter()
    try:
        while pending:
            if INTERRUPTS.stop.is_set():
                client.cancel(list(pending))
                progress.close()
                sys.stderr.write(f"warpmedia: interrupted: {progress.frames} of {len(todo)} frames done, the rest cancelled (frames under way may still be written, whole; run the command again to resume)\n")
                return INTERRUPTS.status
            done = [f for f in pending if f.done()]
            if not done:
                time.sleep(POLL_SECONDS)
                continue
            for f in done:
                pending.discard(f)
                frame, exr, png = futures[f]
                try:
                    result = f.result()
                except (OutputError, StageChanged) as e:
                    raise BadInput(str(e)) from None
                if args.tiles == 1:
                    progress.task_done(result["samples"], True, workers)
                    continue
                parts.setdefault(frame, []).append(result)
                complete = len(parts[frame]) == expected[frame]
                if complete:
                    frame_parts = parts.pop(frame)
                    sums, counts = assemble(frame_parts, width, height)
                    seconds = sum(p["seconds"] for p in frame_parts)
                    try:
                        write_image(exr, png, args.half, image_of(sums, counts, width, height), frame_attributes(job, frame, seconds, 0.0))
                    except OutputError as e:
                        raise BadInput(str(e)) from None
                progress.task_done(result["samples"], complete, workers)
    finally:
        progress.close()
    wall = time.perf_counter() - t0
    sys.stderr.write(f"warpmedia: {len(todo)} frames rendered in {wall:.1f} s on {workers} workers ({progress.rate() / 1e6:.2f} M samples/s), {job.spp} spp, {job.technique}\n")
    return 0


def _takes_n_workers(client):
    import inspect

    return "n_workers" in inspect.signature(client.scheduler_info).parameters
