"""The warpmedia command end to end, through a subprocess: outputs, help, bad input, Ctrl-C."""

import os
import signal
import subprocess
import sys

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdLux, UsdVol

from command_runs import WAIT_SECONDS, kill_children, start  # noqa: F401 - kill_children: an autouse fixture
from warpmedia.io import read_exr, write_exr

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "scenes"))
import make_gallery as mg  # noqa: E402

GALLERY_SCENE = os.path.join(os.path.dirname(__file__), "..", "scenes", "isotropic_fog.usda")


def run(*args, timeout=WAIT_SECONDS):
    return subprocess.run([sys.executable, "-m", "warpmedia.cli.main", *map(str, args)], capture_output=True, text=True, timeout=timeout)


def assert_bad_input(result, *needles):
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = [line for line in result.stderr.strip().splitlines() if not line.startswith("warpmedia: warning:")]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("warpmedia: error:")
    assert "Traceback" not in result.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_render_writes_exr_with_attributes_and_a_preview(tmp_path):
    out, png = tmp_path / "out.exr", tmp_path / "preview.png"
    r = run("render", GALLERY_SCENE, "-o", out, "--spp", 2, "--resolution", "32x24", "--preview", png, "--seed", 5)
    assert r.returncode == 0, r.stderr
    img, header = read_exr(out)
    assert img.shape == (24, 32, 3) and img.dtype == np.float32 and img.max() > 0
    assert header["warpmedia:technique"] == "fitted_product_adaptive" and header["warpmedia:spp"] == 2
    assert header["warpmedia:seed"] == 5 and header["warpmedia:max_depth"] == 1
    assert header["warpmedia:render_seconds"] > 0 and header["warpmedia:version"]
    # the stage by its name (an absolute path only on request), and the hash of its content
    assert header["warpmedia:scene"] == "isotropic_fog.usda" and len(header["warpmedia:stage_hash"]) == 32
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = r.stderr.strip().splitlines()[-1]
    assert "2 spp" in summary and "samples/s" in summary


# a technique other than the default compiles a second render kernel: that case is slow-tier
@pytest.mark.parametrize("technique", ["fitted_product_adaptive", pytest.param("equiangular", marks=pytest.mark.slow)])
def test_render_half_time_budget_and_technique(tmp_path, technique):
    out = tmp_path / "half.exr"
    r = run("render", GALLERY_SCENE, "-o", out, "--time", 0.5, "--resolution", "16x12", "--half", "--technique", technique, "--max-depth", 2, "--quiet", "--absolute-paths")
    assert r.returncode == 0, r.stderr
    import OpenEXR

    with OpenEXR.File(str(out)) as f:
        assert f.channels()["RGB"].pixels.dtype == np.float16
        assert f.header()["warpmedia:technique"] == technique
        assert f.header()["warpmedia:scene"] == os.path.abspath(GALLERY_SCENE)
        assert f.header()["warpmedia:spp"] >= 1  # however loaded the machine, a time budget renders a pass


def test_techniques_lists_every_name():
    r = run("techniques")
    assert r.returncode == 0
    for name in ("product", "equiangular", "point_normal", "bezier_tr_taylor_phase_normal", "tabulated_product", "fitted_product", "mis:NAME"):
        assert name in r.stdout
    assert "T_T*N" in r.stdout


def test_the_cli_default_technique_is_the_renderers():
    from warpmedia.cli.main import DEFAULT_TECHNIQUE
    from warpmedia.renderer.renderer import DEFAULT_TECHNIQUE as RENDERER_DEFAULT

    assert DEFAULT_TECHNIQUE == RENDERER_DEFAULT == "fitted_product_adaptive"


def test_compare_prints_metrics_and_writes_a_heatmap(tmp_path):
    ref = np.full((4, 5, 3), 1.0, dtype=np.float32)
    img = ref.copy()
    img[0, 0] = 3.0
    write_exr(tmp_path / "ref.exr", ref)
    write_exr(tmp_path / "img.exr", img)
    r = run("compare", tmp_path / "ref.exr", tmp_path / "img.exr", "--heatmap", tmp_path / "heat.png")
    assert r.returncode == 0, r.stderr
    values = dict(line.split() for line in r.stdout.strip().splitlines())
    assert float(values["SMAPE"]) == pytest.approx(0.5 / 20, rel=1e-4)
    assert float(values["MSE"]) == pytest.approx(4.0 / 20, rel=1e-4)
    assert (tmp_path / "heat.png").exists()


@pytest.mark.parametrize("command", [(), ("render",), ("techniques",), ("compare",), ("benchmark",)])
def test_help_reads_like_a_real_tool(command):
    r = run(*command, "--help")
    assert r.returncode == 0
    assert "usage: warpmedia" in r.stdout and len(r.stdout.splitlines()) > 3


# ---------------------------------------------------------------------------
# bad input: one line naming the file or prim, exit 2, no traceback
# ---------------------------------------------------------------------------


def write_stage(tmp_path, build, name="scene.usda"):
    path = str(tmp_path / name)
    stage = Usd.Stage.CreateNew(path)
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    build(stage, cam)
    stage.GetRootLayer().Save()
    return path


def test_missing_file(tmp_path):
    assert_bad_input(run("render", tmp_path / "nope.usda", "-o", tmp_path / "o.exr"), "nope.usda", "no such file")


def test_corrupt_layer(tmp_path):
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\n( this is not usd {{{\n")
    assert_bad_input(run("render", bad, "-o", tmp_path / "o.exr"), "bad.usda", "cannot read USD layer")


def test_no_camera_is_framed_with_a_note(tmp_path):
    """A stage without a camera renders from the auto camera (as --camera auto), and says so once on stderr."""
    path = str(tmp_path / "nocam.usda")
    stage = Usd.Stage.CreateNew(path)
    UsdGeom.Cube.Define(stage, "/Box")
    stage.GetRootLayer().Save()
    result = run("render", path, "-o", tmp_path / "o.exr", "--spp", "1", "--resolution", "8x6", "--quiet")
    assert result.returncode == 0, result.stderr
    notes = [line for line in result.stderr.splitlines() if "no camera" in line]
    assert len(notes) == 1 and notes[0].startswith("warpmedia: warning:") and "--camera auto" in notes[0]
    assert (tmp_path / "o.exr").is_file()


def test_orthographic_camera(tmp_path):
    path = write_stage(tmp_path, lambda s, c: c.CreateProjectionAttr("orthographic"))
    assert_bad_input(run("render", path, "-o", tmp_path / "o.exr"), "/Cam", "orthographic")


@pytest.mark.parametrize("absorption, g, needle", [((-1.0, 0.0, 0.0), 0.0, "negative medium coefficients"), ((0.1, 0.1, 0.1), 1.0, "anisotropy")])
def test_bad_medium(tmp_path, absorption, g, needle):
    def build(stage, cam):
        vol = UsdVol.Volume.Define(stage, "/Fog")
        mg.bind(vol, mg.medium_material(stage, "/FogMat", absorption, (0.5, 0.5, 0.5), g))

    assert_bad_input(run("render", write_stage(tmp_path, build), "-o", tmp_path / "o.exr"), "/FogMat/Medium", needle)


def test_zero_area_light(tmp_path):
    def build(stage, cam):
        UsdLux.DiskLight.Define(stage, "/Disk").CreateRadiusAttr(0.0)

    assert_bad_input(run("render", write_stage(tmp_path, build), "-o", tmp_path / "o.exr"), "/Disk", "zero area")


def test_unknown_technique_lists_valid_names(tmp_path):
    r = run("render", GALLERY_SCENE, "-o", tmp_path / "o.exr", "--technique", "equi_angular")
    assert_bad_input(r, "equi_angular", "point_normal", "product")


def test_output_that_cannot_be_written(tmp_path):
    assert_bad_input(run("render", GALLERY_SCENE, "-o", tmp_path / "missing_dir" / "o.exr"), "missing_dir", "does not exist")
    afile = tmp_path / "afile"
    afile.write_text("")
    assert_bad_input(run("render", GALLERY_SCENE, "-o", afile / "o.exr"), "afile")
    assert_bad_input(run("render", GALLERY_SCENE, "-o", tmp_path / "o.exr", "--preview", tmp_path / "nowhere" / "p.png"), "nowhere")


def test_output_that_is_a_directory(tmp_path):
    assert_bad_input(run("render", GALLERY_SCENE, "-o", tmp_path), "is a directory")


def test_bad_resolution_and_spp_are_one_line_errors(tmp_path):
    assert_bad_input(run("render", GALLERY_SCENE, "-o", tmp_path / "o.exr", "--resolution", "big"), "resolution")
    assert_bad_input(run("render", GALLERY_SCENE, "-o", tmp_path / "o.exr", "--spp", "0"), "positive")


def test_a_failed_render_never_changes_an_existing_output(tmp_path):
    out = tmp_path / "keep.exr"
    write_exr(out, np.full((2, 2, 3), 7.0, dtype=np.float32))
    before = out.read_bytes()
    assert run("render", GALLERY_SCENE, "-o", out, "--technique", "nope").returncode == 2
    assert run("render", tmp_path / "missing.usda", "-o", out).returncode == 2
    assert out.read_bytes() == before


def test_warnings_go_to_stderr_and_do_not_stop_the_render(tmp_path):
    def build(stage, cam):
        UsdGeom.Xformable(cam.GetPrim()).AddTranslateOp().Set(Gf.Vec3d(0, 0, 5))
        sheet = UsdGeom.Mesh.Define(stage, "/Sheet")
        sheet.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
        sheet.CreateFaceVertexCountsAttr([3])
        sheet.CreateFaceVertexIndicesAttr([0, 1, 2])
        mg.bind(sheet, mg.medium_material(stage, "/Smoke", (0.1, 0.1, 0.1), (0.5, 0.5, 0.5), 0.0))
        UsdLux.SphereLight.Define(stage, "/Bulb")

    r = run("render", write_stage(tmp_path, build), "-o", tmp_path / "o.exr", "--spp", 1, "--resolution", "8x8", "--quiet")
    assert r.returncode == 0, r.stderr
    assert any(line.startswith("warpmedia: warning:") and "/Sheet" in line for line in r.stderr.splitlines())
    assert (tmp_path / "o.exr").exists()


def test_ctrl_c_writes_the_partial_image_and_exits_nonzero(tmp_path):
    out = tmp_path / "partial.exr"
    child = start("render", GALLERY_SCENE, "-o", out, "--spp", "100000", "--max-depth", "3", "--resolution", "64x48")
    child.wait_for(" spp ")  # the progress bar reports the first pass
    child.signal(signal.SIGINT)
    status, err = child.finish()
    assert status == 130, err
    img, header = read_exr(out)
    assert header["warpmedia:interrupted"] == 1
    assert 0 < header["warpmedia:spp"] < 100000
    assert np.all(np.isfinite(img)) and img.max() > 0
    assert "interrupted after" in err
