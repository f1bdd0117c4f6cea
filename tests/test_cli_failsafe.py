"""The command fails safe for a new user (issues 16 and 27): every output guarded, signals at any moment, clean messages.

Every test runs the real command in a subprocess. Signals are real (SIGINT,
SIGTERM, SIGKILL), sent at moments the command announces on stderr. The
announcements come from the tests' own entry point, ``tests/cli_hooks.py``
(``WARPMEDIA_TEST_PAUSE_AT`` waits at a moment, ``WARPMEDIA_TEST_HOLD_AT``
stays there whatever comes, ``WARPMEDIA_TEST_MARKERS`` only says so); the
shipped command ignores those variables. Each test checks the exit status,
stderr and the checksums of the files in the output folder.

Nothing here depends on the machine's speed: every wait is for an event (a
line on stderr, the child's exit) with a generous ``WAIT_SECONDS``, there only
so that a hung child fails its test instead of hanging the suite, and a
child still running when its test ends is killed.
"""

import glob
import hashlib
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdLux

from command_runs import WAIT_SECONDS, kill_children, run, start  # noqa: F401 - kill_children: an autouse fixture
from warpmedia.io import read_exr, write_exr

ROOT = os.path.join(os.path.dirname(__file__), "..")
SCENE = os.path.join(ROOT, "scenes", "isotropic_fog.usda")
SMALL = ("--resolution", "16x12", "--spp", "2")
# long enough that a render which is not stopped would make its test time out
ENDLESS = ("--resolution", "32x24", "--spp", "1000000")


def interrupt(child, signum=signal.SIGINT):
    child.signal(signum)
    return child.finish()


def checksums(folder):
    """{name: sha256} of every file in ``folder`` (temporaries included: there must be none)."""
    return {name: hashlib.sha256((folder / name).read_bytes()).hexdigest() for name in sorted(os.listdir(folder))}


def one_error_line(result, *needles):
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warpmedia: error:"), result.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


@pytest.fixture
def existing(tmp_path):
    """An output folder holding an earlier render, out.exr, that a failed or early-interrupted run must not touch."""
    write_exr(tmp_path / "out.exr", np.full((2, 2, 3), 7.0, dtype=np.float32))
    return tmp_path


# ---------------------------------------------------------------------------
# outputs: found unwritable before rendering; nothing changes unless all can be written
# ---------------------------------------------------------------------------


def test_an_output_that_cannot_hold_files_is_found_before_rendering():
    # /proc exists and passes every permission check, yet no file can be created in it
    t0 = time.perf_counter()
    r = run("render", SCENE, "-o", "/proc/x.exr", *ENDLESS)
    elapsed = time.perf_counter() - t0
    one_error_line(r, "/proc/x.exr", "cannot create a file")
    assert elapsed < 30, "the render ran"  # it would run for hours; the bound (2 s) is the report's figure


def test_an_unwritable_preview_leaves_the_existing_exr_untouched(existing):
    before = checksums(existing)
    one_error_line(run("render", SCENE, "-o", existing / "out.exr", "--preview", "/proc/x.png", *ENDLESS), "/proc/x.png")
    assert checksums(existing) == before


def test_both_outputs_are_written_together(tmp_path):
    r = run("render", SCENE, "-o", tmp_path / "a.exr", "--preview", tmp_path / "a.png", *SMALL, "--quiet", "--confine-assets")
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(tmp_path)) == ["a.exr", "a.png"]  # and no temporaries left


# ---------------------------------------------------------------------------
# Ctrl-C at any moment: exit 130, no traceback; nothing written before the first pass, the image after it
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("moment", ["start", "import", "load", "compile"])
def test_ctrl_c_before_the_first_pass_exits_130_silently_and_writes_nothing(existing, moment):
    before = checksums(existing)
    child = start("render", SCENE, "-o", existing / "out.exr", "--preview", existing / "out.png", *ENDLESS, env={"WARPMEDIA_TEST_PAUSE_AT": moment})
    child.wait_for(f"test pause at {moment}")
    status, err = interrupt(child)
    assert status == 130, err
    assert err.strip() == f"warpmedia: test pause at {moment}", err
    assert checksums(existing) == before


def test_ctrl_c_during_a_real_compile_exits_at_once(existing):
    # an empty Warp kernel cache: the render kernel takes tens of seconds of CPU to compile, and Ctrl-C must not wait for it
    before = checksums(existing)
    cache = existing / ".." / "cold-cache"
    child = start("render", SCENE, "-o", existing / "out.exr", *ENDLESS, "--technique", "uniform", env={"WARP_CACHE_PATH": str(cache)})
    child.wait_for("compiling kernels (first run only)...")  # after a second of the compile's CPU time
    status, err = interrupt(child)
    assert status == 130, err
    # the compile never finished: Warp writes a module's object file when its compile ends
    assert not glob.glob(str(cache / "*" / "wp_render_kernel*" / "*.o")), "it waited for the compile"
    assert "Traceback" not in err and checksums(existing) == before


@pytest.fixture(scope="module")
def slow_stage(tmp_path_factory):
    """A stage of a 640 000-point mesh: USD and the loader take about 2.5 s to read it on a quiet machine.

    Both delays of the test below must land inside that, however fast the loader gets.
    """
    path = str(tmp_path_factory.mktemp("slow") / "slow.usda")
    k = 800
    ys, xs = np.mgrid[0:k, 0:k]
    points = ", ".join(f"({x}, {y}, -10)" for x, y in zip(xs.ravel(), ys.ravel()))
    i = np.arange(k * k).reshape(k, k)
    quads = np.stack([i[:-1, :-1], i[:-1, 1:], i[1:, 1:], i[1:, :-1]], -1).ravel()
    with open(path, "w") as f:
        f.write('#usda 1.0\ndef Camera "Cam"\n{\n}\ndef Mesh "Big"\n{\n')
        f.write(f"    int[] faceVertexCounts = [{', '.join(['4'] * (len(quads) // 4))}]\n")
        f.write(f"    int[] faceVertexIndices = [{', '.join(map(str, quads))}]\n")
        f.write(f"    point3f[] points = [{points}]\n}}\n")
    return path


@pytest.mark.parametrize("delay", [0.2, 1.0])
def test_ctrl_c_while_usd_parses_exits_130_silently(existing, slow_stage, delay):
    # no pause: the signal lands inside USD's own parser (C++) or the loader, whichever runs then
    before = checksums(existing)
    child = start("render", slow_stage, "-o", existing / "out.exr", *ENDLESS, env={"WARPMEDIA_TEST_MARKERS": "1"})
    child.wait_for("test at load")
    time.sleep(delay)
    status, err = interrupt(child)
    assert status == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err and "test at pass" not in err, err
    assert checksums(existing) == before


@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
def test_a_signal_after_the_first_pass_writes_the_partial_image(existing, signum, status):
    # SIGTERM (a farm's job manager, kill) keeps the passes done as Ctrl-C does; its exit status is 128 + 15
    child = start("render", SCENE, "-o", existing / "out.exr", "--preview", existing / "out.png", *ENDLESS, env={"WARPMEDIA_TEST_PAUSE_AT": "pass"})
    child.wait_for("test pause at pass")
    code, err = interrupt(child, signum)
    assert code == status, err
    assert "Traceback" not in err
    img, header = read_exr(existing / "out.exr")
    assert header["warpmedia:interrupted"] == 1 and header["warpmedia:spp"] == 1  # the first pass is 1 spp
    assert img.shape == (24, 32, 3) and np.all(np.isfinite(img)) and img.max() > 0
    assert (existing / "out.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(os.listdir(existing)) == ["out.exr", "out.png"]
    assert re.search(r"out\.exr: interrupted after 1 spp", err), err


# ---------------------------------------------------------------------------
# USD that cannot be read: one line, the file, what is wrong; line and column for syntax errors
# ---------------------------------------------------------------------------

def head(path, size):
    with open(path, "rb") as f:
        return f.read(size)


SYNTAX_ERROR = '#usda 1.0\n(\n    doc = "x"\n)\n\ndef Xform "A" {\n    double3 xformOp:translate = (0, 0, \n}\n'


@pytest.mark.parametrize(
    "name, content, needles",
    [
        ("notes.usd", b"hello world\nthis is text\n", ("text without the '#usda 1.0' header",)),
        ("noise.usd", bytes(np.random.default_rng(1).integers(0, 256, 2000, dtype=np.uint8)), ("binary data", "not a USD crate")),
        ("typo.usda", SYNTAX_ERROR.encode(), ("syntax error at line 8, column 1",)),
        ("trunc.usda", head(SCENE, 700), ("syntax error at line 24, column 28: unexpected end of file in /World/Materials (is the file truncated?)",)),
    ],
)
def test_unreadable_usd_is_one_clean_line(tmp_path, name, content, needles):
    path = tmp_path / name
    path.write_bytes(content)
    line = one_error_line(run("render", path, "-o", tmp_path / "o.exr"), name, "cannot read USD layer", *needles)
    assert "pxrInternal" not in line and "pegtl" not in line and "/opt/USD" not in line and ".cpp" not in line and "Error in" not in line


# ---------------------------------------------------------------------------
# first run, start-up, library output
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_the_first_render_says_it_compiles_and_keeps_compile_time_apart(tmp_path):
    # an empty Warp kernel cache, as after an install: every kernel of a render compiles (about a minute on
    # one core), so it runs in the slow tier
    env = {"WARP_CACHE_PATH": str(tmp_path / "warp-cache")}
    args = ("render", SCENE, "-o", tmp_path / "o.exr", "--resolution", "8x6", "--spp", "1", "--technique", "uniform", "--quiet")
    cold = run(*args, env=env)
    assert cold.returncode == 0, cold.stderr
    assert cold.stderr.splitlines()[0] == "compiling kernels (first run only)..."
    assert re.search(r"rendered 1 spp in \d+\.\d s .*; kernels compiled in \d+\.\d s$", cold.stderr.strip()), cold.stderr
    _, header = read_exr(tmp_path / "o.exr")
    assert header["warpmedia:compile_seconds"] > 10 * header["warpmedia:render_seconds"]
    warm = run(*args, env=env)
    assert warm.returncode == 0 and "compiling" not in warm.stderr and "kernels loaded in" in warm.stderr, warm.stderr


@pytest.mark.parametrize("args", [("--help",), ("render", "--help"), ("benchmark", "--help")])
def test_help_imports_neither_warp_nor_usd(args):
    r = subprocess.run([sys.executable, "-X", "importtime", "-m", "warpmedia", *args], capture_output=True, text=True, timeout=WAIT_SECONDS)
    assert r.returncode == 0 and "usage: warpmedia" in r.stdout
    imported = {line.split("|")[-1].strip() for line in r.stderr.splitlines() if line.startswith("import time:")}
    assert not {m for m in imported if m.split(".")[0] in ("warp", "pxr", "OpenEXR", "numpy")}, sorted(imported)


def test_python_dash_m_warpmedia_is_the_command():
    r = run("techniques")
    assert r.returncode == 0 and "fitted_product" in r.stdout and "mis:NAME" in r.stdout
    assert run("--version").stdout.startswith("warpmedia ")


LIBRARY_RENDER = f"""
import warpmedia as wm
image = wm.render(wm.load_usd({SCENE!r}), spp=1, resolution=(8, 6))
assert image.shape == (6, 8, 3)
"""


def test_library_use_is_quiet_unless_asked():
    quiet = subprocess.run([sys.executable, "-c", LIBRARY_RENDER], capture_output=True, text=True, timeout=WAIT_SECONDS)
    assert quiet.returncode == 0, quiet.stderr
    assert quiet.stdout == "" and quiet.stderr == "", (quiet.stdout, quiet.stderr)
    verbose = subprocess.run([sys.executable, "-c", LIBRARY_RENDER], capture_output=True, text=True, timeout=WAIT_SECONDS, env={**os.environ, "WARPMEDIA_VERBOSE": "1"})
    assert verbose.returncode == 0 and "Warp " in verbose.stdout and "Module " in verbose.stdout, verbose.stdout


# ---------------------------------------------------------------------------
# compare --heatmap, benchmark, the progress bar, the README's command
# ---------------------------------------------------------------------------


def test_heatmap_is_a_colour_map_with_a_scale(tmp_path):
    plt_image = pytest.importorskip("matplotlib.image")
    ref = np.ones((24, 32, 3), dtype=np.float32)
    img = ref * np.linspace(1.0, 3.0, 32, dtype=np.float32)[None, :, None]  # SMAPE terms 0 to 0.5, left to right
    write_exr(tmp_path / "ref.exr", ref)
    write_exr(tmp_path / "img.exr", img)
    r = run("compare", tmp_path / "ref.exr", tmp_path / "img.exr", "--heatmap", tmp_path / "heat.png")
    assert r.returncode == 0, r.stderr
    png = plt_image.imread(str(tmp_path / "heat.png"))[..., :3]
    h, w, _ = png.shape
    assert h > 24 and w > 32  # a figure, not the bare 32x24 map
    # the colour bar at the right: a ramp of many colours from top to bottom (the bare map had none)
    bar = png[:, 2 * w // 3:].reshape(-1, 3)
    assert len({tuple(c) for c in np.round(bar * 255).astype(int)}) > 100


def test_heatmap_without_matplotlib_names_the_package(tmp_path):
    write_exr(tmp_path / "ref.exr", np.ones((2, 2, 3), dtype=np.float32))
    blocked = "import sys; sys.modules['matplotlib'] = None; from warpmedia.cli.main import main; sys.exit(main(sys.argv[1:]))"
    r = subprocess.run([sys.executable, "-c", blocked, "compare", str(tmp_path / "ref.exr"), str(tmp_path / "ref.exr"), "--heatmap", str(tmp_path / "h.png")], capture_output=True, text=True, timeout=WAIT_SECONDS)
    one_error_line(r, "matplotlib", "warpmedia[plot]")
    assert sorted(os.listdir(tmp_path)) == ["ref.exr"]


def test_benchmark_says_it_renders_a_cached_reference_first_and_shows_its_progress(tmp_path):
    help_text = " ".join(run("benchmark", "--help").stdout.split())
    assert "20 x --time" in help_text and "cached" in help_text
    args = ("benchmark", SCENE, "--time", "0.2", "--reference-time", "0.6", "--techniques", "fitted_product_adaptive", "--resolution", "16x12")
    env = {"WARPMEDIA_CACHE": str(tmp_path)}
    first = run(*args, env=env)
    assert first.returncode == 0, first.stderr
    assert "reference: rendering fitted_product_adaptive for 1 s first" in first.stderr
    assert re.search(r"^reference \[[#-]+\] \d+ spp", first.stderr, re.M), first.stderr
    second = run(*args, env=env)
    assert "(from the cache)" in second.stderr and "reference: rendering" not in second.stderr


def test_the_progress_bar_fits_a_60_column_terminal(tmp_path):
    r = run("render", SCENE, "-o", tmp_path / "o.exr", "--resolution", "32x24", "--spp", "64", env={"COLUMNS": "60"})
    assert r.returncode == 0, r.stderr
    bars = [s for s in re.split(r"[\r\n]", r.stderr) if " spp " in s and "M samples/s" in s and ":" not in s]
    assert bars and all(len(s) < 60 for s in bars), [len(s) for s in bars]


def test_the_readme_render_command_writes_into_an_ignored_folder():
    with open(os.path.join(ROOT, "README.md")) as f:
        command_line = next(line for line in f.read().splitlines() if "warpmedia render scenes/" in line)
    outputs = re.findall(r"(?:-o|--preview) (\S+)", command_line)
    assert len(outputs) == 2 and all(p.startswith("out/") for p in outputs), command_line
    assert "mkdir -p out" in command_line
    for p in outputs:
        ignored = subprocess.run(["git", "check-ignore", "-q", p], cwd=ROOT, capture_output=True).returncode
        if ignored == 128:  # not a git checkout (an unpacked archive): read .gitignore itself
            with open(os.path.join(ROOT, ".gitignore")) as f:
                ignored = 0 if {"/out/", "out/"} & {line.strip() for line in f} else 1
        assert ignored == 0, f"{p} is not ignored"


# ---------------------------------------------------------------------------
# frames (issue 19's flags): --frame F, --frames A:B[:STEP] to OUT.####.exr
# ---------------------------------------------------------------------------


@pytest.fixture
def animated_lamp(tmp_path):
    """The gallery's isotropic fog, its lamp's intensity 20 at time 1, 40 at time 2, 80 at time 3."""
    path = str(tmp_path / "animated.usda")
    stage = Usd.Stage.CreateNew(path)
    stage.GetRootLayer().subLayerPaths.append(os.path.abspath(SCENE))
    intensity = UsdLux.RectLight(stage.GetPrimAtPath("/World/Lamp")).GetIntensityAttr()
    for t, v in ((1, 20.0), (2, 40.0), (3, 80.0)):
        intensity.Set(v, Usd.TimeCode(t))
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(3)
    stage.GetRootLayer().Save()
    assert Sdf.Layer.FindOrOpen(path) is not None
    return path


def test_frames_render_a_sequence_with_the_frame_in_each_header(tmp_path, animated_lamp):
    r = run("render", animated_lamp, "-o", tmp_path / "seq.##.exr", "--frames", "1:3:2", *SMALL, "--quiet")
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(tmp_path)) == ["animated.usda", "seq.01.exr", "seq.03.exr"]
    one, h1 = read_exr(tmp_path / "seq.01.exr")
    three, h3 = read_exr(tmp_path / "seq.03.exr")
    assert h1["warpmedia:frame"] == 1 and h3["warpmedia:frame"] == 3
    # the same samples lit four times as brightly: radiance is linear in the lamp's intensity
    lit = one > 1e-6
    np.testing.assert_allclose(three[lit] / one[lit], 4.0, rtol=1e-4)


def test_frame_renders_at_that_time_code(tmp_path, animated_lamp):
    assert run("render", animated_lamp, "-o", tmp_path / "f1.exr", "--frame", "1", *SMALL, "--quiet").returncode == 0
    r = run("render", animated_lamp, "-o", tmp_path / "f2.exr", "--frame", "2", *SMALL, "--quiet")
    assert r.returncode == 0, r.stderr
    a, _ = read_exr(tmp_path / "f1.exr")
    b, header = read_exr(tmp_path / "f2.exr")
    assert header["warpmedia:frame"] == 2
    lit = a > 1e-6
    np.testing.assert_allclose(b[lit] / a[lit], 2.0, rtol=1e-4)


def test_a_frame_pattern_without_hashes_gets_four_before_the_extension(tmp_path, animated_lamp):
    r = run("render", animated_lamp, "-o", tmp_path / "shot.exr", "--preview", tmp_path / "shot.png", "--frames", "2:2", *SMALL, "--quiet")
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(tmp_path)) == ["animated.usda", "shot.0002.exr", "shot.0002.png"]
    r = run("render", animated_lamp, "-o", tmp_path / "one.###.exr", "--frame", "3", *SMALL, "--quiet")
    assert r.returncode == 0 and (tmp_path / "one.003.exr").exists(), r.stderr


def test_frames_guard_every_output_and_ctrl_c_keeps_the_finished_frames(tmp_path, animated_lamp):
    one_error_line(run("render", animated_lamp, "-o", tmp_path / "a.#.##.exr", "--frames", "1:2"), "more than one run of '#'")
    child = start("render", animated_lamp, "-o", tmp_path / "seq.#.exr", "--frames", "1:3", *ENDLESS[:2], "--spp", "2",
                  env={"WARPMEDIA_TEST_PAUSE_AT": "compile:2"})
    # frame 1 compiles, renders and is written; the pause at frame 2's compile is where Ctrl-C comes
    child.wait_for("seq.1.exr: rendered")
    child.wait_for("test pause at compile")
    status, err = interrupt(child)
    assert status == 130, err
    assert sorted(os.listdir(tmp_path)) == ["animated.usda", "seq.1.exr"]


# ---------------------------------------------------------------------------
# issue 27: a second signal, the exit after one, killed runs, frames, the shipped command's hooks, big images, full disks
# ---------------------------------------------------------------------------


def test_a_second_ctrl_c_during_a_pass_exits_at_once(existing):
    # the hold stands for a long pass (63 s at 1000x750 on the report's machine): the first Ctrl-C asks to stop after it
    before = checksums(existing)
    child = start("render", SCENE, "-o", existing / "out.exr", "--preview", existing / "out.png", *ENDLESS, env={"WARPMEDIA_TEST_HOLD_AT": "pass"})
    child.wait_for("test hold at pass")
    child.signal(signal.SIGINT)
    child.wait_for("test saw the stop")  # the first is in: the command waits for the pass to end
    signalled = time.monotonic()
    child.signal(signal.SIGINT)
    status, err = child.finish()
    assert status == 130, err
    assert time.monotonic() - signalled < 60, "it waited for the pass"  # the hold lasts 600 s
    assert "Traceback" not in err and checksums(existing) == before  # the abandoned frame's temporaries are gone


def test_an_interrupted_command_exits_as_soon_as_its_files_are_written(existing):
    # an atexit handler that sleeps for 120 s stands for whatever interpreter finalisation was waiting on (13 to 30 s)
    child = start("render", SCENE, "-o", existing / "out.exr", *ENDLESS, env={"WARPMEDIA_TEST_PAUSE_AT": "pass", "WARPMEDIA_TEST_SLOW_EXIT": "120"})
    child.wait_for("test pause at pass")
    child.signal(signal.SIGINT)
    child.wait_for("out.exr: interrupted after")
    summary = time.monotonic()
    status, err = child.finish()
    assert status == 130, err
    assert time.monotonic() - summary < 30, "the exit waited for finalisation"
    assert read_exr(existing / "out.exr")[1]["warpmedia:interrupted"] == 1


def test_the_temporaries_of_a_killed_run_are_removed_by_the_next_run(existing):
    child = start("render", SCENE, "-o", existing / "out.exr", "--preview", existing / "out.png", *ENDLESS, env={"WARPMEDIA_TEST_PAUSE_AT": "pass"})
    child.wait_for("test pause at pass")
    child.signal(signal.SIGKILL)  # kill -9: nothing of the command runs
    child.finish()
    left = [n for n in os.listdir(existing) if n.endswith(".tmp")]
    assert len(left) == 2, os.listdir(existing)  # the EXR's and the preview's, reserved before the render
    old = time.time() - 60
    for name in left:
        os.utime(existing / name, (old, old))
    r = run("render", SCENE, "-o", existing / "next.exr", *SMALL, "--quiet")
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(existing)) == ["next.exr", "out.exr"]


def test_frames_reserve_their_outputs_in_turn(tmp_path):
    # 20000 frames used to create 40000 temporaries before the first rendered; now the folder holds frame 1's two
    folder = tmp_path / "fr"
    folder.mkdir()
    child = start("render", SCENE, "--frames", "1:20000", "-o", folder / "f.####.exr", "--preview", folder / "f.####.png", "--spp", "1", "--resolution", "8x8",
                  env={"WARPMEDIA_TEST_PAUSE_AT": "pass"})
    child.wait_for("test pause at pass")
    names = os.listdir(folder)
    assert len(names) == 2 and all(n.startswith((".f.0001.exr.", ".f.0001.png.")) for n in names), names
    status, err = interrupt(child)
    assert status == 130, err
    assert sorted(os.listdir(folder)) == ["f.0001.exr", "f.0001.png"]
    # a folder that cannot hold files is still found before anything renders
    one_error_line(run("render", SCENE, "--frames", "1:20000", "-o", "/proc/f.####.exr", "--spp", "1"), "/proc/f.0001.exr", "cannot create a file")


def test_the_shipped_command_ignores_the_test_variables(tmp_path):
    r = run("render", SCENE, "-o", tmp_path / "o.exr", *SMALL, "--quiet", env={"WARPMEDIA_TEST_PAUSE_AT": "start", "WARPMEDIA_TEST_MARKERS": "1", "WARPMEDIA_TEST_HOLD_AT": "pass"})
    assert r.returncode == 0, r.stderr
    assert "warpmedia: test" not in r.stderr and len(r.stderr.splitlines()) == 1, r.stderr  # the summary alone
    assert os.path.exists(tmp_path / "o.exr")


def test_an_image_too_large_is_refused_before_allocating(tmp_path):
    one_error_line(run("render", SCENE, "-o", tmp_path / "o.exr", "--resolution", "100000x100000", "--spp", "1"), "100000x100000", "32-bit integers")
    from warpmedia.cli.common import RENDER_BYTES_PER_PIXEL, available_memory, size_text

    width = height = 46000  # 2.1e9 pixels, within 32-bit indices
    needed = width * height * RENDER_BYTES_PER_PIXEL
    if available_memory() is None or available_memory() > needed:
        pytest.skip(f"this machine has more than {size_text(needed)} of memory available")
    line = one_error_line(run("render", SCENE, "-o", tmp_path / "o.exr", "--resolution", f"{width}x{height}", "--spp", "1"), f"{width}x{height}", "needs about")
    assert size_text(needed) in line
    assert os.listdir(tmp_path) == []


def test_a_full_disk_is_one_line_and_leaves_nothing(tmp_path):
    mount = tmp_path / "full"
    mount.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)], capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root); test_bad_input.py simulates the full disk")
    try:
        one_error_line(run("render", SCENE, "-o", mount / "x.exr", "--spp", "1", "--quiet"), "x.exr: cannot write: No space left on device")
        assert os.listdir(mount) == []
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)


def test_confined_assets_refuse_a_stage_that_reaches_outside(tmp_path):
    spy = tmp_path / "spy.usda"
    spy.write_text('#usda 1.0\ndef "Spy" (references = @/etc/passwd@) {}\n')
    one_error_line(run("render", spy, "-o", tmp_path / "o.exr", "--confine-assets"), "spy.usda", "@/etc/passwd@", f"outside {tmp_path}")
    fog = tmp_path / "fog.usda"
    fog.write_text(f'#usda 1.0\n(\n    subLayers = [@{os.path.abspath(SCENE)}@]\n)\n')
    one_error_line(run("render", fog, "-o", tmp_path / "o.exr", "--confine-assets"), "fog.usda", "isotropic_fog.usda", f"outside {tmp_path}")
    one_error_line(run("render", fog, "-o", tmp_path / "o.exr", "--asset-root", os.path.join(ROOT, "scenes")), "fog.usda: the stage is outside")
    assert sorted(os.listdir(tmp_path)) == ["fog.usda", "spy.usda"]
