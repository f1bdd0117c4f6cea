"""The host layers apart: the camera's medium by BVH, outputs reserved together, pass sizes, the bar, stopping."""

import io
import os
import threading

import numpy as np
import pytest

import warpmedia as wm
from render_scenes import box_mesh, icosphere, quad_mesh
from warpmedia.cli.progress import ProgressBar
from warpmedia.io import OutputError, PendingOutputs, files, write_exr
from warpmedia.renderer.schedule import MAX_PASS_SPP, PassSizer
from warpmedia.device.upload import medium_at

try:
    from conftest import DEVICE_PARAMS  # the suite's devices: "cpu", and "cuda:N" where Warp finds one
except ImportError:  # a conftest without the device list
    DEVICE_PARAMS = ["cpu"]

on_every_device = pytest.mark.parametrize("device", DEVICE_PARAMS)


def convex_contains(mesh, points):
    """Inside a closed convex mesh with outward faces: behind every face's plane (no ray casting)."""
    v = mesh.vertices[mesh.triangles]
    normals = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    return np.all(np.einsum("fk,pfk->pf", normals, points[:, None, :] - v[None, :, 0]) < 0, axis=1)


def moved(mesh, offset):
    mesh.vertices = mesh.vertices + np.asarray(offset, dtype=float)
    return mesh


@on_every_device
def test_the_camera_medium_is_the_enclosing_boundary_as_half_spaces_say(device):
    shapes = [
        box_mesh([-2, -1, -1], [0, 1, 1], interior_medium=1),
        box_mesh([0.5, -1, -1], [2.5, 1, 1], interior_medium=2),
        moved(icosphere(0.8, 2, interior_medium=3), [0, 2.5, 0]),
    ]
    wall = quad_mesh([0, 0, -3], [5, 0, 0], [0, 5, 0], albedo=(0.5, 0.5, 0.5))  # opaque: never a medium's boundary
    media = [wm.Medium(0.1, 0.1, 0.0) for _ in range(4)]
    scene = wm.Scene(camera=wm.Camera.look_at([0, 0, 5], [0, 0, 0]), meshes=[wall] + shapes, media=media, global_medium=0)
    points = np.random.default_rng(3).uniform([-3, -2, -2], [3, 4, 2], size=(600, 3))
    inside = np.stack([convex_contains(m, points) for m in shapes], axis=1)
    # keep points clear of every boundary (a point on a face is inside or outside by rounding)
    clear = np.all([np.abs(np.einsum("fk,pfk->pf", *_planes(m, points))).min(axis=1) > 1e-3 for m in shapes], axis=0)
    assert clear.sum() > 500 and inside[clear].any(axis=0).all()
    for p, flags in zip(points[clear], inside[clear]):
        expected = shapes[int(np.argmax(flags))].interior_medium if flags.any() else 0
        assert medium_at(scene, p, device=device) == expected, (p, flags)


def _planes(mesh, points):
    v = mesh.vertices[mesh.triangles]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, points[:, None, :] - v[None, :, 0]


@on_every_device
def test_without_boundaries_the_camera_is_in_the_global_medium(device):
    scene = wm.Scene(camera=wm.Camera.look_at([0, 0, 5], [0, 0, 0]), meshes=[box_mesh([-1, -1, -1], [1, 1, 1])], media=[wm.Medium(0.1, 0.1, 0.0)], global_medium=0)
    assert medium_at(scene, [0, 0, 0], device=device) == 0


# ---------------------------------------------------------------------------
# outputs
# ---------------------------------------------------------------------------


def test_a_write_that_fails_after_another_succeeded_changes_nothing(tmp_path, monkeypatch):
    exr, png = tmp_path / "a.exr", tmp_path / "a.png"
    write_exr(exr, np.full((2, 2, 3), 7.0, dtype=np.float32))
    before = exr.read_bytes()

    def disk_full(tmp, rgb8):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files, "_write_png_file", disk_full)
    outputs = PendingOutputs([exr, png])
    assert len(os.listdir(tmp_path)) == 3  # a.exr and the two temporaries, before anything is written
    outputs.write_exr(exr, np.zeros((4, 4, 3), dtype=np.float32))
    with pytest.raises(OutputError, match="a.png: cannot write: No space left on device"):
        outputs.write_png(png, np.zeros((4, 4, 3), dtype=np.uint8))
    with pytest.raises(RuntimeError, match="not written"):
        outputs.commit()
    outputs.discard()
    assert os.listdir(tmp_path) == ["a.exr"] and exr.read_bytes() == before


def test_outputs_are_reserved_together_or_not_at_all(tmp_path):
    with pytest.raises(OutputError, match="does not exist"):
        PendingOutputs([tmp_path / "ok.exr", tmp_path / "missing" / "p.png"])
    with pytest.raises(OutputError, match="same file"):
        PendingOutputs([tmp_path / "x.exr", tmp_path / "x.exr"])
    assert os.listdir(tmp_path) == []


# ---------------------------------------------------------------------------
# pass sizes, the progress bar, stopping
# ---------------------------------------------------------------------------


def test_passes_double_while_short_and_stop_at_the_target():
    sizer = PassSizer(target_spp=100)
    done, counts = 0, []
    while (count := sizer.next_count(done)) > 0:
        counts.append(count)
        done += count
        sizer.done_pass(count, 0.01)
    assert counts == [1, 2, 4, 8, 16, 32, 37] and MAX_PASS_SPP == 256
    slow = PassSizer(target_spp=10)
    slow.done_pass(1, 1.0)
    assert slow.next_count(1) == 1  # a pass of a second does not grow


@pytest.mark.parametrize("columns", [20, 40, 60, 200])
def test_the_bar_never_reaches_the_terminal_edge(monkeypatch, columns):
    monkeypatch.setenv("COLUMNS", str(columns))
    stream = io.StringIO()
    stream.isatty = lambda: True  # a terminal: the bar is redrawn in place (a log gets plain lines)
    bar = ProgressBar(stream, label="frame 12")
    for done in (1, 33, 64):
        bar.last = 0.0
        bar(done, 64, 1.5, 1.23e6)
    lines = stream.getvalue().split("\r")[1:]
    assert len(lines) == 3 and all(0 < len(line) < columns for line in lines), lines
    assert all("spp" in line for line in lines)


@on_every_device
def test_stop_ends_the_render_between_passes(device):
    cam = wm.Camera.look_at([0, 1, 4], [0, 0.5, 0], fov_x_deg=45, resolution=(16, 12))
    light = wm.rect_light([0, 2, 0], 1.0, 1.0, [0, -1, 0], radiance=[5, 5, 5])
    scene = wm.Scene(camera=cam, meshes=[], lights=[light], media=[wm.Medium(0.05, 0.2, 0.0)], global_medium=0)
    stop = threading.Event()
    r = wm.Renderer(scene, device=device)
    img = r.render(spp=1000, progress=lambda *state: stop.set(), stop=stop)
    assert r.interrupted and r.spp == 1 and img.max() > 0
    with pytest.raises(TypeError, match="callable"):
        r.render(spp=1, progress=True)
