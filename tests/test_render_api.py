"""The render API: options, time budgets, progress, Ctrl-C."""

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import warp as wp

import warpmedia as wm
from warpmedia.kernels.rgb import all_finite
from render_scenes import quad_mesh


def small_scene(resolution=(16, 12)):
    cam = wm.Camera.look_at([0, 1, 4], [0, 0.5, 0], fov_x_deg=45, resolution=resolution)
    floor = quad_mesh([0, 0, 0], [3, 0, 0], [0, 0, -3], albedo=(0.7, 0.7, 0.7))
    light = wm.rect_light([0, 2, 0], 1.0, 1.0, [0, -1, 0], radiance=[5, 5, 5])
    return wm.Scene(camera=cam, meshes=[floor], lights=[light], media=[wm.Medium(0.05, 0.2, 0.3)], global_medium=0)


def test_render_returns_linear_float32_of_the_requested_resolution(device):
    img = wm.render(small_scene(), spp=2, resolution=(20, 10), device=device)
    assert img.shape == (10, 20, 3) and img.dtype == np.float32
    assert np.all(np.isfinite(img)) and img.max() > 0


def test_renderer_exposes_spp_and_timings(device):
    r = wm.Renderer(small_scene(), technique="fitted_product_adaptive", device=device)
    r.render(spp=3)
    r.render(spp=2)
    assert r.spp == 5
    assert r.timings["render"] > 0 and r.samples_per_second > 0
    assert r.image.shape == (12, 16, 3)


def test_unknown_technique_lists_valid_names():
    with pytest.raises(ValueError) as err:
        wm.Renderer(small_scene(), technique="equi_angular")
    msg = str(err.value)
    assert "product" in msg and "point_normal" in msg and "mis:" in msg


def test_time_budget_stops_at_the_pass_that_crosses_it(device):
    r = wm.Renderer(small_scene((64, 48)), device=device)
    r.compile()
    t0 = time.perf_counter()
    r.render(spp=None, time_budget=0.5)
    elapsed = time.perf_counter() - t0
    assert r.spp > 0
    # the budget counts from the call (passes and the time between them), so it did not stop early;
    # timings["render"] sums the passes only, and may fall a hair short of the budget
    assert elapsed >= 0.5
    assert 0.0 < r.timings["render"] <= elapsed
    # passes are at most a few tenths of a second: it stopped soon after the budget
    assert elapsed < 0.5 + 3.0


def test_progress_callback_sees_every_pass(device):
    calls = []
    wm.render(small_scene(), spp=8, progress=lambda done, target, elapsed, sps, budget: calls.append((done, target)), device=device)
    assert calls and calls[-1] == (8, 8)
    assert [c[0] for c in calls] == sorted(c[0] for c in calls)


CTRL_C_SCRIPT = """
import json, os, signal, sys, threading, time
# as a shell starts a program: SIGINT unblocked and Python's own handler, whatever the test process left
signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT])
signal.signal(signal.SIGINT, signal.default_int_handler)
import numpy as np
sys.path.insert(0, sys.argv[1])
import warpmedia as wm
from test_render_api import small_scene
r = wm.Renderer(small_scene((96, 72)), max_depth=4, device=sys.argv[2])
r.render(spp=1)  # every module a pass needs is built: a SIGINT during Warp's compile is Warp's to handle
threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT)).start()
img = r.render(spp=None, time_budget=60.0)
print(json.dumps({"interrupted": r.interrupted, "spp": r.spp, "seconds": r.timings["render"],
                  "finite": bool(np.all(np.isfinite(img))), "max": float(img.max())}))
"""


def test_ctrl_c_keeps_the_passes_done(device):
    """A Ctrl-C during a render ends it after the pass under way and keeps the passes done.

    In a fresh interpreter, with SIGINT unblocked and Python's handler in place as a
    shell would start it: in full-suite runs something leaves the test process with
    SIGINT unanswered, and a child inherits a blocked mask (docs/decisions.md).
    """
    here = os.path.dirname(os.path.abspath(__file__))
    out = subprocess.run([sys.executable, "-c", CTRL_C_SCRIPT, here, device], capture_output=True, text=True, timeout=300)
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    assert out.returncode == 0 and lines, out.stderr[-2000:]
    result = json.loads(lines[-1])
    assert result["interrupted"], result
    assert result["spp"] > 1 and result["seconds"] < 30.0, result
    assert result["finite"] and result["max"] > 0, result


@pytest.mark.slow  # two techniques: a second render kernel, which the default tier does not compile
def test_equal_time_comparison_takes_turns_until_each_has_its_budget(monkeypatch):
    from warpmedia.cli.benchmark import equal_time

    turns = []
    render = wm.Renderer.render

    def logged(self, *args, **kwargs):
        turns.append(self.technique)
        return render(self, *args, **kwargs)

    monkeypatch.setattr(wm.Renderer, "render", logged)
    scene = small_scene((32, 24))
    reference = wm.render(scene, spp=4, technique="equiangular", seed=99)
    rows = equal_time(scene, ["equiangular", "fitted_product_adaptive"], 0.6, reference, slice_seconds=0.15)
    # the reference's own call, then the two techniques in alternation, a slice each (at least 0.6 / 0.15
    # turns each), until one has had its budget and the other may take a last turn alone
    turns = turns[1:]
    both = min(turns.count("equiangular"), turns.count("fitted_product_adaptive"))
    assert both >= 4
    assert turns[: 2 * both] == ["equiangular", "fitted_product_adaptive"] * both
    for row in rows:
        assert row["seconds"] >= 0.6 and row["spp"] > 0
        assert row["seconds"] < 0.6 + 3.0  # a pass or so past the budget, as a single render
        assert 0.0 < row["smape"] < 1.0


@wp.kernel(enable_backward=False, module="unique")
def all_finite_kernel(values: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.int32)):
    i = wp.tid()
    out[i] = wp.where(all_finite(values[i]), 1, 0)


def test_the_kernel_drops_exactly_the_samples_numpy_calls_non_finite(device):
    big = np.float32(3.4028235e38)
    rows = [(1, 2, 3), (0, -0.0, 1e-45), (big, -big, 0), (np.inf, 0, 0), (0, -np.inf, 0), (0, 0, np.nan), (np.nan, np.inf, 1)]
    values = np.array(rows, dtype=np.float32)
    out = wp.zeros(len(rows), dtype=wp.int32, device=device)
    wp.launch(all_finite_kernel, dim=len(rows), inputs=[wp.array(values, dtype=wp.vec3, device=device), out], device=device)
    np.testing.assert_array_equal(out.numpy(), np.all(np.isfinite(values), axis=1).astype(np.int32))
