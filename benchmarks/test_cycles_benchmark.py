"""Cycles against warpmedia (issues 18 and 31): optional, skipped unless a Python with bpy is named.

bpy lives in its own virtual environment, never warpmedia's: point
``WARPMEDIA_CYCLES_PYTHON`` at it (benchmarks/discussion.md). Without it the
module skips at collection and imports nothing of the comparison. Quick mode
renders short references in 6 independent chunks each and checks that the two
renderers agree in the mean, within 5 standard errors: Cycles is an independent
implementation of the same integral. Full mode runs the whole comparison,
writes benchmarks/results/cycles.md, and checks the issue's figure. The grid
stages' tests check the light conversions against closed forms (Cycles alone)
and the two references on the smoke-lamp stage against each other.
"""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest


def _python_with_bpy():
    for exe in (os.environ.get("WARPMEDIA_CYCLES_PYTHON"), sys.executable):
        if exe and os.path.exists(exe) and subprocess.run([exe, "-c", "import bpy"], capture_output=True).returncode == 0:
            return exe
    return None


CYCLES_PYTHON = _python_with_bpy()
if CYCLES_PYTHON is None:
    pytest.skip("no Python with bpy: set WARPMEDIA_CYCLES_PYTHON to run the Cycles comparison", allow_module_level=True)

import cycles_compare  # noqa: E402  (only once bpy is known to be there)


def test_cycles_comparison(full, results_dir, tmp_path):
    out = os.path.join(results_dir, "cycles.md")
    args = ["--cycles-python", CYCLES_PYTHON, "-o", out]
    if not full:
        args += ["--time", "0.5", "--reference-time", "6", "--chunks", "6", "--seeds", "1",
                 "--techniques", "equiangular,fitted_product", "--cycles-methods", "equiangular,mis",
                 "--workdir", str(tmp_path)]
    assert cycles_compare.main(args) == 0
    with open(os.path.splitext(out)[0] + ".json") as f:
        report = json.load(f)
    a = report["agreement"]
    # the means of two independent renderers, each with a standard error from its chunks
    assert abs(a["ratio"]) <= 5 * a["ratio_se"], f"warpmedia/Cycles - 1 = {a['ratio']:+.4%} +- {a['ratio_se']:.4%}"
    # a flipped film, or one shifted by a pixel (2.5% in a quadrant here), agrees in the mean but not region by region
    assert all(abs(q - 1) < 0.01 for q in a["quadrants"]), a["quadrants"]
    if full:
        assert abs(a["ratio"]) < 1e-3, "the references must agree to 0.1% in the mean"
        cycles = [s for s in report["summary"] if s["renderer"] == "Cycles"]
        best = min(s["smape_own"] for s in cycles)
        ours = next(s for s in report["summary"] if s["renderer"] == "warpmedia" and s["technique"] == "fitted_product")
        # the issue's figure: SMAPE <= 0.5x Cycles' best on this stage, on our side
        assert ours["smape_own"] <= 0.5 * best, f"fitted_product SMAPE {ours['smape_own']:.4f} is {ours['smape_own'] / best:.2f}x Cycles' best {best:.4f}"


# ---------------------------------------------------------------------------
# issue 31: the grid stages, and the light conversions they rest on
# ---------------------------------------------------------------------------


def _look_at(eye, target, up):
    """A Blender matrix_world (rows of the column-vector 4x4) at ``eye`` whose local -Z looks at ``target``."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    back = (eye - target) / np.linalg.norm(eye - target)
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, np.cross(back, right), back, eye
    return m


FLOOR_EYE, FLOOR_LENS, FLOOR_PIXELS = (0.0, -4.0, 4.0), 1000.0, 8


def _floor_desc(lamp):
    """An 8x8 image of a white Lambert floor (z = 0) under ``lamp``, through a 1000 mm lens aimed at the origin."""
    return {
        "stage": "<light-unit check>", "meters_per_unit": 1.0, "resolution": [FLOOR_PIXELS, FLOOR_PIXELS],
        "camera": {"matrix": _look_at(FLOOR_EYE, (0, 0, 0), (0, 0, 1)).tolist(), "focal_length": FLOOR_LENS,
                   "horizontal_aperture": 36.0, "vertical_aperture": 36.0, "clip": [0.01, 100.0]},
        "meshes": [{"path": "/Floor", "points": [[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]], "faces": [[0, 1, 2, 3]], "albedo": [1.0, 1.0, 1.0]}],
        "lamp": lamp, "medium": None,
    }


def _floor_points(n=32):
    """Where the camera's rays through the central 2x2 pixels (n x n points in each) meet the floor."""
    m = _look_at(FLOOR_EYE, (0, 0, 0), (0, 0, 1))
    half = 18.0 / FLOOR_LENS
    u = ((np.arange(2 * n) + 0.5) / n - 1.0) / (FLOOR_PIXELS / 2) * half  # the central two pixels, in tan units
    x, y = np.meshgrid(u, u)
    d = x[..., None] * m[:3, 0] + y[..., None] * m[:3, 1] - m[:3, 2]
    t = -FLOOR_EYE[2] / d[..., 2]
    return np.asarray(FLOOR_EYE) + t[..., None] * d


def _cycles_floor(desc, tmp_path):
    (img,), _, _ = cycles_compare.cycles_render(CYCLES_PYTHON, desc, 2, "TABULATED_SOBOL",
                                               [{"method": "MULTIPLE_IMPORTANCE", "seed": 3, "samples": 1024, "out": str(tmp_path / "floor.exr")}], str(tmp_path))
    c = FLOOR_PIXELS // 2
    return float(img[c - 1:c + 1, c - 1:c + 1, 0].mean())


def test_sphere_light_units(tmp_path):
    """A UsdLux sphere of radiance L as Cycles lights a floor point: L (r / D)^2 cos(theta), the sphere's projected
    solid angle, averaged over the pixels' footprint. Soft falloff (a disk facing the point) reads 11% low here, a
    normalized energy 4 pi r^2 = 0.5 times, energy without the pi 1/pi times."""
    centre, r, L = np.array([0.5, 0.0, 0.3]), 0.2, 2.0
    matrix = [[1, 0, 0, centre[0]], [0, 1, 0, centre[1]], [0, 0, 1, centre[2]], [0, 0, 0, 1]]
    lamp = {"kind": "sphere", "radius": r, "radiance": [L, L, L], "matrix": matrix, "path": "/Lamp"}
    to_lamp = centre - _floor_points()
    dist = np.linalg.norm(to_lamp, axis=-1)
    expected = float((L * (r / dist) ** 2 * to_lamp[..., 2] / dist).mean())  # radiance = albedo / pi x irradiance
    got = _cycles_floor(_floor_desc(lamp), tmp_path)
    assert abs(got / expected - 1) < 0.01, f"Cycles {got:.5f}, closed form {expected:.5f}"


def test_distant_light_units(tmp_path):
    """A UsdLux distant light of radiance L and angle a as Cycles lights a floor: L pi sin^2(a / 2) cos(theta) / pi, a
    uniform cone's projected solid angle (exact while it is above the horizon)."""
    L, angle = 2.0, 10.0
    d = np.array([0.3, 0.0, -1.0]) / np.linalg.norm([0.3, 0.0, -1.0])  # the direction the light travels
    m = _look_at((0, 0, 0), d, (0, 1, 0))  # a sun shines along its local -Z
    lamp = {"kind": "distant", "angle": angle, "radiance": [L, L, L], "matrix": m.tolist(), "path": "/Sun"}
    expected = L * math.sin(math.radians(angle / 2)) ** 2 * -d[2]
    got = _cycles_floor(_floor_desc(lamp), tmp_path)
    assert abs(got / expected - 1) < 0.01, f"Cycles {got:.5f}, closed form {expected:.5f}"


def test_grid_references_agree(tmp_path):
    """The smoke lamp stage at 48x32: warpmedia's and Cycles' references (6 chunks of 256 spp each, fixed seeds, so
    the outcome is reproducible) agree in the mean, each channel and each quadrant within 4 standard errors.
    A sphere light's units, the grid's placement or its density scale off would show by tens of them."""
    out = tmp_path / "cycles_grids.md"
    args = ["--cycles-python", CYCLES_PYTHON, "--stage", os.path.join(cycles_compare.HERE, "stages", "vdb_smoke_lamp.usda"),
            "--resolution", "48x32", "--reference-spp", "256", "--chunks", "6", "--time", "0.5", "--seeds", "1",
            "--techniques", "fitted_product_adaptive", "--cycles-methods", "mis", "--guiding", "off",
            "--workdir", str(tmp_path), "-o", str(out)]
    assert cycles_compare.main(args) == 0
    with open(tmp_path / "cycles_grids.json") as f:
        a = json.load(f)["stages"][0]["agreement"]
    assert a["max_sigmas"] <= 4.0, (a["ratio"], a["ratio_se"], a["channels"], a["quadrants"], a["quadrant_se"])
    assert a["ratio_se"] < 0.02, "the references are too noisy for the check to mean anything"
