"""Bad input and faults found on a new user's run (issue 27), checked in this process: the loader's errors, the
files a stage reads and their hash, outputs on a full disk and the temporaries of killed runs, the memory check,
and the progress bar in a log. The command-line ends of the same faults are in test_cli_failsafe.py.
"""

import errno
import io
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdVol

from usd_stages import load
from warpmedia.io import OutputError, PendingOutputs
from warpmedia.io import files as outputs_module
from warpmedia.usd import SceneError, open_stage
from warpmedia.usd.dependencies import stage_files, stage_hash

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "scenes"))
import make_gallery as mg  # noqa: E402

ROOT = os.path.join(os.path.dirname(__file__), "..")
FOG = os.path.join(ROOT, "scenes", "isotropic_fog.usda")
PLUME = os.path.join(ROOT, "scenes", "smoke_plume.usda")


def fog_stage(mpu=1.0, absorption=(0.05, 0.05, 0.05), scattering=(0.25, 0.25, 0.25)):
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    UsdGeom.Camera.Define(stage, "/Cam")
    mg.bind(UsdVol.Volume.Define(stage, "/Fog"), mg.medium_material(stage, "/FogMat", absorption, scattering, 0.0))
    return stage


# ---------------------------------------------------------------------------
# items 4, 5: non-finite media, metersPerUnit, camera transforms (each was an internal error, or silently rendered)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "absorption, scattering",
    [((float("nan"), 0.05, 0.05), (0.25, 0.25, 0.25)), ((0.05, 0.05, 0.05), (0.25, float("inf"), 0.25))],
)
def test_non_finite_medium_coefficients_name_the_shader(absorption, scattering):
    with pytest.raises(SceneError, match="/FogMat/Medium: medium coefficients must be finite numbers"):
        load(fog_stage(absorption=absorption, scattering=scattering))


@pytest.mark.parametrize("mpu", [0.0, -1.0, float("nan"), float("inf")])
def test_a_meters_per_unit_that_cannot_convert_a_medium_is_an_error(mpu):
    # 0 turned the medium's coefficients to 0 and removed it without a word; negative and NaN were internal errors
    with pytest.raises(SceneError, match=r"/FogMat/Medium: the stage's metersPerUnit is .*positive finite number"):
        load(fog_stage(mpu=mpu))
    # without a medium there is nothing to convert: the stage renders as other renderers render it
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    UsdGeom.Camera.Define(stage, "/Cam")
    assert load(stage)[0].camera.name == "/Cam"


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_a_non_finite_camera_transform_is_bad_input(bad):
    stage = fog_stage()
    parent = UsdGeom.Xform.Define(stage, "/Rig")
    UsdGeom.Xformable(parent).AddTranslateOp().Set(Gf.Vec3d(0, bad, 6))
    UsdGeom.Camera.Define(stage, "/Rig/Cam")
    with pytest.raises(SceneError, match="/Rig/Cam: the camera's transform is not finite"):
        load(stage, camera="/Rig/Cam")
    assert load(stage, camera="/Cam")[0].camera.name == "/Cam"  # the other camera is fine


# ---------------------------------------------------------------------------
# item 15: truncated files are one clean line
# ---------------------------------------------------------------------------


def test_a_truncated_usda_is_a_clean_syntax_error(tmp_path):
    path = tmp_path / "trunc.usda"
    with open(FOG, "rb") as f:
        path.write_bytes(f.read(700))
    with pytest.raises(SceneError) as err:
        open_stage(path)
    message = str(err.value)
    assert "pegtl" not in message and "pxrInternal" not in message and "<" not in message.replace("</", "")
    assert "syntax error at line 24, column 28: unexpected end of file in /World/Materials (is the file truncated?)" in message


def test_a_truncated_png_texture_prints_nothing_of_libpng(tmp_path, capfd):
    oiio = pytest.importorskip("OpenImageIO")
    texels = np.random.default_rng(0).integers(0, 256, (64, 64, 3)).astype(np.uint8)
    buf = oiio.ImageBuf(oiio.ImageSpec(64, 64, 3, oiio.UINT8))
    buf.set_pixels(oiio.ROI(0, 64, 0, 64), texels)
    assert buf.write(str(tmp_path / "full.png"))
    data = (tmp_path / "full.png").read_bytes()
    (tmp_path / "tex.png").write_bytes(data[: len(data) // 2])
    stage = fog_stage()
    card = UsdGeom.Cube.Define(stage, "/Card")
    mat = UsdShade.Material.Define(stage, "/Looks/Tex")
    surface = UsdShade.Shader.Define(stage, "/Looks/Tex/Surface")
    surface.CreateIdAttr("UsdPreviewSurface")
    tex = UsdShade.Shader.Define(stage, "/Looks/Tex/Image")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(str(tmp_path / "tex.png"))
    tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(tex.ConnectableAPI(), "rgb")
    mat.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(card.GetPrim()).Bind(mat)
    capfd.readouterr()
    _, warns = load(stage)
    from warpmedia.io.images import read_rgba

    assert read_rgba(str(tmp_path / "tex.png")) is None
    out, err = capfd.readouterr()
    assert "libpng" not in err and "IDAT" not in err, err
    assert [w for w in warns if "tex.png cannot be read" in w], warns


# ---------------------------------------------------------------------------
# items 1, 11: every file a stage reads, and the hash of their content
# ---------------------------------------------------------------------------


@pytest.fixture
def plume_copy(tmp_path):
    """scenes/smoke_plume.usda and its grid copied to a folder of their own."""
    shutil.copy(PLUME, tmp_path / "plume.usda")
    shutil.copy(os.path.join(ROOT, "scenes", "smoke_plume_density.nvdb"), tmp_path / "smoke_plume_density.nvdb")
    return tmp_path / "plume.usda"


def test_the_stage_hash_covers_its_assets_and_not_its_place(plume_copy, tmp_path):
    files = stage_files(plume_copy)
    assert files.layers == [os.path.realpath(plume_copy)]
    assert files.assets == [os.path.realpath(tmp_path / "smoke_plume_density.nvdb")] and not files.missing
    before = stage_hash(plume_copy)
    # the same content elsewhere hashes the same
    moved = tmp_path / "moved"
    moved.mkdir()
    for name in ("plume.usda", "smoke_plume_density.nvdb"):
        shutil.copy(tmp_path / name, moved / name)
    assert stage_hash(moved / "plume.usda") == before
    # another grid under the same name: another hash (the root layer's bytes are unchanged)
    shutil.copy(os.path.join(ROOT, "scenes", "cloud_sun_density.nvdb"), tmp_path / "smoke_plume_density.nvdb")
    assert stage_hash(plume_copy) != before


def test_the_walk_follows_sublayers_references_udims_and_reports_missing_paths(tmp_path):
    (tmp_path / "sub").mkdir()
    for tile in ("1001", "1002"):
        (tmp_path / "sub" / f"t.{tile}.png").write_bytes(tile.encode())
    (tmp_path / "sub" / "geo.usda").write_text('#usda 1.0\ndef "G" {\n asset tex = @./t.<UDIM>.png@\n asset gone = @./nothere.png@\n}\n')
    (tmp_path / "root.usda").write_text('#usda 1.0\n(\n subLayers = [@./sub/geo.usda@]\n)\ndef "A" (references = @./sub/geo.usda@</G>) {}\n')
    files = stage_files(tmp_path / "root.usda")
    assert files.layers == [os.path.realpath(tmp_path / "root.usda"), os.path.realpath(tmp_path / "sub" / "geo.usda")]
    assert files.assets == [os.path.realpath(tmp_path / "sub" / f"t.{t}.png") for t in ("1001", "1002")]
    assert [authored for _, authored in files.missing] == ["./nothere.png"]
    before = stage_hash(tmp_path / "root.usda")
    (tmp_path / "sub" / "t.1002.png").write_bytes(b"another tile")
    assert stage_hash(tmp_path / "root.usda") != before
    (tmp_path / "sub" / "nothere.png").write_bytes(b"")
    assert stage_hash(tmp_path / "root.usda") != before


def test_a_package_is_one_file_its_assets_inside_it(plume_copy, tmp_path):
    from pxr import UsdUtils

    package = tmp_path / "plume.usdz"
    assert UsdUtils.CreateNewUsdzPackage(str(plume_copy), str(package))
    files = stage_files(package, confined_to=tmp_path)
    assert files.layers == [os.path.realpath(package)] and files.assets == [] and files.missing == []  # the grid resolves inside it


def test_the_reference_cache_key_changes_with_an_asset_and_the_versions(plume_copy, tmp_path, monkeypatch):
    import warpmedia
    from warpmedia.cli.benchmark import scene_key

    settings = ((32, 24), 1, None, 10.0)
    key = scene_key(str(plume_copy), *settings)
    assert scene_key(str(plume_copy), *settings) == key
    shutil.copy(os.path.join(ROOT, "scenes", "cloud_sun_density.nvdb"), tmp_path / "smoke_plume_density.nvdb")
    changed = scene_key(str(plume_copy), *settings)
    assert changed != key  # the key hashed only the root layer's bytes: the stale reference was reused
    monkeypatch.setattr(warpmedia, "__version__", "99.0")
    assert scene_key(str(plume_copy), *settings) != changed


# ---------------------------------------------------------------------------
# confining assets to the stage's folder
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "content",
    [
        '#usda 1.0\ndef "A" (references = @/etc/passwd@) {}\n',
        '#usda 1.0\ndef "A" {\n asset tex = @../outside/tex.png@\n}\n',
        '#usda 1.0\n(\n subLayers = [@../outside/layer.usda@]\n)\n',
        '#usda 1.0\ndef "A" {\n asset tex = @./link.png@\n}\n',
    ],
    ids=["absolute reference", "relative asset", "sublayer", "symbolic link"],
)
def test_confined_assets_refuse_what_resolves_outside_before_opening_it(tmp_path, content):
    stage_dir, outside = tmp_path / "stage", tmp_path / "outside"
    stage_dir.mkdir()
    outside.mkdir()
    (outside / "tex.png").write_bytes(b"secret")
    (outside / "layer.usda").write_text("#usda 1.0\n")
    os.symlink(outside / "tex.png", stage_dir / "link.png")
    (stage_dir / "root.usda").write_text(content)
    with pytest.raises(SceneError, match=r"root\.usda: asset path @.*@ resolves to .*outside .*stage"):
        stage_files(stage_dir / "root.usda", confined_to=stage_dir)
    stage_files(stage_dir / "root.usda")  # unconfined, the same stage is USD's business
    assert Sdf.Layer.Find(str(outside / "layer.usda")) is None  # the refused layer was never opened


def test_confined_assets_accept_what_stays_inside(plume_copy, tmp_path):
    files = stage_files(plume_copy, confined_to=tmp_path)
    assert len(files.layers) == 1 and len(files.assets) == 1


# ---------------------------------------------------------------------------
# item 2: a full disk during the write; item 7: the temporaries of killed runs
# ---------------------------------------------------------------------------


def test_a_full_disk_during_the_exr_write_is_one_clear_error_and_leaves_nothing(tmp_path, monkeypatch):
    import OpenEXR

    (tmp_path / "out.exr").write_bytes(b"the earlier render")

    def full_disk(self, path):
        with open(path, "wb") as f:
            f.write(b"half an EXR")
        raise RuntimeError(f'Failed to write pixel data to image file "{path}". No space left on device.')

    monkeypatch.setattr(OpenEXR.File, "write", full_disk)
    outputs = PendingOutputs([tmp_path / "out.exr", tmp_path / "out.png"])
    with pytest.raises(OutputError) as err:
        outputs.write_exr(tmp_path / "out.exr", np.ones((2, 2, 3), dtype=np.float32))
    outputs.discard()
    assert str(err.value) == f"{tmp_path / 'out.exr'}: cannot write: No space left on device"
    assert sorted(os.listdir(tmp_path)) == ["out.exr"] and (tmp_path / "out.exr").read_bytes() == b"the earlier render"


@pytest.fixture
def small_tmpfs(tmp_path):
    """A 64 KiB tmpfs (root only; skipped elsewhere), unmounted afterwards."""
    mount = tmp_path / "full"
    mount.mkdir()
    if shutil.which("mount") is None or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)], capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    yield mount
    subprocess.run(["umount", str(mount)], capture_output=True)


def test_a_real_full_disk_is_one_clear_error(small_tmpfs):
    outputs = PendingOutputs([small_tmpfs / "x.exr"])
    noise = np.random.default_rng(0).random((256, 256, 3)).astype(np.float32)  # 768 KiB that ZIP cannot shrink to 64
    with pytest.raises(OutputError, match=r"x\.exr: cannot write: No space left on device$"):
        outputs.write_exr(small_tmpfs / "x.exr", noise)
    outputs.discard()
    assert os.listdir(small_tmpfs) == []


def test_stale_temporaries_are_removed_and_live_ones_kept(tmp_path, monkeypatch):
    monkeypatch.setattr(outputs_module, "_CLEANED", set())
    stale = tmp_path / ".shot.exr.abcd1234.tmp"  # a killed run's (kill -9: nothing removed it)
    stale.write_bytes(b"")
    old = time.time() - 60
    os.utime(stale, (old, old))
    fresh = tmp_path / ".shot.png.wxyz5678.tmp"  # just made by a process that has not locked it yet
    fresh.write_bytes(b"")
    soon = time.time() + 3600  # "just" however long the other process below takes to start on a loaded machine
    os.utime(fresh, (soon, soon))
    foreign = tmp_path / ".notes.txt.abcd1234.tmp"  # not one of ours
    foreign.write_bytes(b"")
    os.utime(foreign, (old, old))
    live = PendingOutputs([tmp_path / "other.exr"])  # a live render's reservation, locked by this process
    live_tmp = live.temporaries[str(tmp_path / "other.exr")]
    os.utime(live_tmp, (old, old))
    # another process reserves in the folder: only the stale one goes
    code = f"from warpmedia.io import PendingOutputs; PendingOutputs([{str(tmp_path / 'new.exr')!r}]).discard()"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120, env={**os.environ, "PYTHONPATH": ROOT})
    assert sorted(os.listdir(tmp_path)) == sorted([fresh.name, foreign.name, os.path.basename(live_tmp)])
    live.discard()


# ---------------------------------------------------------------------------
# item 6: a render too large for memory is refused before anything is allocated
# ---------------------------------------------------------------------------


def test_the_memory_check_refuses_before_allocating(monkeypatch):
    from warpmedia.cli import common

    monkeypatch.setattr(common, "available_memory", lambda: 8 * 2**30)
    common.check_memory("s.usda", 4000, 3000)  # 1.1 GiB
    with pytest.raises(common.BadInput, match=r"s\.usda: a 20000x20000 render needs about 35\.8 GiB of memory; 8\.0 GiB is available"):
        common.check_memory("s.usda", 20000, 20000)
    with pytest.raises(common.BadInput, match=r"a 8000x8000 render needs about 12\.9 GiB"):
        common.check_memory("s.usda", 8000, 8000, preview=True)  # 5.7 GiB without the preview
    with pytest.raises(common.BadInput, match="32-bit integers"):
        common.check_memory("s.usda", 100000, 100000)
    with pytest.raises(common.BadInput, match=r"8 renders of 4000x3000 need about 8\.6 GiB"):
        common.check_memory("s.usda", 4000, 3000, renders=8)  # a benchmark's reference and seven techniques


# ---------------------------------------------------------------------------
# item 14: the progress bar in a log file
# ---------------------------------------------------------------------------


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_the_progress_bar_writes_plain_lines_where_stderr_is_not_a_terminal(monkeypatch):
    from warpmedia.cli import progress

    clock = iter(np.arange(0.0, 100.0, 0.5))
    monkeypatch.setattr(progress.time, "monotonic", lambda: next(clock))
    log = io.StringIO()
    bar = progress.ProgressBar(stream=log)
    for spp in range(1, 61):  # 30 s of passes, every half second
        bar(spp, 100, spp * 0.5, 1e6)
    bar.close()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and log.getvalue().endswith("\n")
    # the first pass, one line every LOG_SECONDS (10 s: every 20th pass), and the last state at close
    assert [line.split()[1] for line in lines] == ["1/100", "21/100", "41/100", "60/100"], lines
    term = Terminal()
    bar = progress.ProgressBar(stream=term)
    for spp in range(1, 5):
        bar(spp, 100, spp * 0.5, 1e6)
    bar.close()
    assert term.getvalue().count("\r") == 4 and term.getvalue().endswith("\n")


def test_an_interrupted_write_leaves_no_temporary(tmp_path):
    # the temporaries are created and locked at reservation, and a failure removes them
    outputs = PendingOutputs([tmp_path / "a.exr"])
    [tmp] = outputs.temporaries.values()
    assert os.path.exists(tmp)
    with pytest.raises(OutputError, match="cannot write"):
        outputs.write_with(tmp_path / "a.exr", lambda path: (_ for _ in ()).throw(OSError(errno.EIO, os.strerror(errno.EIO))))
    outputs.discard()
    assert os.listdir(tmp_path) == []
