"""Render ranges and their merges: pixel tiles bit-identical, sample ranges within the stated rounding.

The rounding bounds are derived, not fitted: the render kernel sums a pass's
samples in float32 and the renderer adds passes in float64; radiance is
non-negative, so a sum's relative error is at most (terms - 1) x the unit
roundoff (2^-24 in float32, 2^-53 in float64), to first order.
"""

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from warpmedia.io import read_exr
from warpmedia.io.partial import read_partial
from warpmedia.renderer import Renderer
from warpmedia.kernels.render_kernel import render_kernel
from warpmedia.renderer.ranges import image_of, pass_boundaries, tiles
from warpmedia.renderer.schedule import MAX_PASS_SPP, PassRunner, PassSizer
from warpmedia.usd import load_usd

STAGE = os.path.join(os.path.dirname(__file__), "..", "scenes", "lamp_through_fog.usda")
W, H = 24, 14
SPP = 20


def run(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "warpmedia.cli.main", *map(str, args)], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def renderer():
    r = Renderer(load_usd(STAGE, time=3), resolution=(W, H), threads=2)
    r.compile()
    return r


def test_pass_boundaries_are_the_sizers_schedule_when_passes_are_short():
    sizer, done, sizes = PassSizer(target_spp=400), 0, []
    while (count := sizer.next_count(done)) > 0:
        sizes.append(count)
        done += count
        sizer.done_pass(count, 0.0)
    assert [n for _, n in pass_boundaries(0, 400)] == sizes
    # a range starting inside a pass cuts it there and goes on on the same boundaries
    assert pass_boundaries(5, 12) == [(5, 2), (7, 8), (15, 2)]
    assert pass_boundaries(200, 100) == [(200, 55), (255, 45)] and MAX_PASS_SPP == 256


def test_pixel_tiles_merge_bit_identically_to_one_render(renderer):
    full = Renderer(load_usd(STAGE, time=3), resolution=(W, H), threads=2).render(spp=SPP)
    parts = [renderer.render_range(pixels=t, samples=(0, SPP)) for t in tiles(W * H, 5)]
    sums = np.concatenate([s for s, _ in parts])
    counts = np.concatenate([c for _, c in parts])
    assert np.all(counts == SPP)
    assert np.array_equal(image_of(sums, counts, W, H), full)
    # uneven tiles cutting rows, one pixel, the whole image
    odd = [slice(0, 1), slice(1, 37), slice(37, W * H)]
    sums = np.concatenate([renderer.render_range(pixels=t, samples=(0, SPP))[0] for t in odd])
    assert np.array_equal(image_of(sums, counts, W, H), full) and full.max() > 0


def test_sample_ranges_merge_within_the_stated_rounding(renderer):
    full, _ = renderer.render_range(samples=(0, SPP))
    n_passes = len(pass_boundaries(0, SPP))
    # split on a pass boundary (7): the same float32 pass sums, grouped otherwise in float64
    a, ca = renderer.render_range(samples=(0, 7))
    b, cb = renderer.render_range(samples=(7, SPP - 7))
    assert np.all(ca + cb == SPP)
    assert np.all(np.abs((a + b) - full) <= n_passes * 2.0**-53 * full)
    # split inside a pass (5 cuts the pass 3..6): that pass's float32 sum is rounded differently
    a, _ = renderer.render_range(samples=(0, 5))
    b, _ = renderer.render_range(samples=(5, SPP - 5))
    widest = max(n for _, n in pass_boundaries(0, SPP))
    bound = (widest + 2) * 2.0**-24 * full
    assert np.all(np.abs((a + b) - full) <= bound)
    assert np.any(a + b != full), "a pass cut in two should round differently somewhere"


def test_one_launch_accumulation_matches_the_threaded_chunks(renderer, device):
    """The CUDA path (one launch a pass, sums on the device), run on every device; on the CPU it must give the same bits."""
    kernel = render_kernel(renderer.iso, renderer.aniso, renderer.mis)
    first, n = 17, W * H - 40

    def sums(dev, one_launch):
        r = renderer if dev == "cpu" else Renderer(load_usd(STAGE, time=3), resolution=(W, H), device=dev)
        out = np.zeros((n, 3))
        runner = PassRunner(n, 2, dev, first_pixel=first, one_launch=one_launch)
        for start, count in pass_boundaries(0, SPP):
            runner.accumulate(kernel, r.scene, r.seed, start, count, r.max_depth, out, r.sampler)
        assert not runner.finish(out).any()
        runner.close()
        return out

    threaded = sums("cpu", False)
    assert np.array_equal(sums(device, True), threaded)


def test_partial_renders_merge_to_the_full_render_and_keep_their_bits(tmp_path):
    full = tmp_path / "full.exr"
    r = run("render", STAGE, "--frame", 3, "--resolution", f"{W}x{H}", "--spp", SPP, "-o", full, "--quiet")
    assert r.returncode == 0, r.stderr
    n = W * H
    parts = []
    for i, (pixels, samples) in enumerate([((0, 100), (0, SPP)), ((100, n), (0, 7)), ((100, n), (7, SPP))]):
        part = tmp_path / f"part{i}.exr"
        r = run("render", STAGE, "--frame", 3, "--resolution", f"{W}x{H}", "--samples", f"{samples[0]}:{samples[1]}", "--pixels", f"{pixels[0]}:{pixels[1]}", "-o", part, "--quiet")
        assert r.returncode == 0, r.stderr
        parts.append(part)
    sums, counts, w, h, header = read_partial(parts[0])
    assert (w, h) == (W, H) and header["warpmedia:samples"] == f"0:{SPP}" and np.all(counts[:100] == SPP) and np.all(counts[100:] == 0)
    out = tmp_path / "merged.exr"
    r = run("merge", *parts, "-o", out)
    assert r.returncode == 0, r.stderr
    merged, mh = read_exr(out)
    reference, _ = read_exr(full)
    # the tile of pixels 0..99 is bit-identical; the rest was split on a pass boundary: float64 rounding, then float32
    assert np.array_equal(merged.reshape(-1, 3)[:100], reference.reshape(-1, 3)[:100])
    assert np.allclose(merged, reference, rtol=2.0**-23, atol=0)
    assert mh["warpmedia:spp"] == SPP and mh["warpmedia:merged_parts"] == 3


def assert_bad_input(result, *needles):
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warpmedia: error:") and "Traceback" not in result.stderr, result.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


@pytest.mark.slow  # seven renders in processes of their own, one of them with a second render kernel
def test_merge_refuses_parts_that_do_not_belong_together(tmp_path):
    def part(name, *extra, samples="0:4", pixels=None, resolution=f"{W}x{H}"):
        path = tmp_path / name
        args = ["render", STAGE, "--frame", 3, "--resolution", resolution, "--samples", samples, "-o", path, "--quiet", *extra]
        if pixels:
            args += ["--pixels", pixels]
        r = run(*args)
        assert r.returncode == 0, r.stderr
        return path

    a = part("a.exr")
    assert_bad_input(run("merge", a, part("seed.exr", "--seed", 3, samples="4:8"), "-o", tmp_path / "m.exr"), "seed.exr", "seed")
    assert_bad_input(run("merge", a, part("size.exr", resolution="12x7", samples="4:8"), "-o", tmp_path / "m.exr"), "size.exr", "12x7")
    assert_bad_input(run("merge", a, part("tech.exr", "--technique", "equiangular", samples="4:8"), "-o", tmp_path / "m.exr"), "tech.exr", "technique")
    assert_bad_input(run("merge", a, part("overlap.exr", samples="2:6"), "-o", tmp_path / "m.exr"), "overlap.exr", "holds samples")
    assert_bad_input(run("merge", part("tile.exr", pixels="0:50"), "-o", tmp_path / "m.exr"), "without samples")
    assert_bad_input(run("merge", a, STAGE, "-o", tmp_path / "m.exr"), "lamp_through_fog.usda")
    assert not (tmp_path / "m.exr").exists()


def test_merge_refuses_parts_of_two_versions_of_a_stage_at_one_path(tmp_path):
    stage = tmp_path / "lamp.usda"
    shutil.copy(STAGE, stage)

    def part(name, samples):
        r = run("render", stage, "--frame", 3, "--resolution", "8x6", "--samples", samples, "-o", tmp_path / name, "--quiet")
        assert r.returncode == 0, r.stderr
        return tmp_path / name

    a = part("a.exr", "0:4")
    text = stage.read_text()
    stage.write_text(text.replace("float inputs:intensity = 200", "float inputs:intensity = 400"))  # the lamp's intensity, doubled
    assert stage.read_text() != text
    b = part("b.exr", "4:8")
    assert_bad_input(run("merge", a, b, "-o", tmp_path / "m.exr"), "b.exr", "another version of the stage")
    assert not (tmp_path / "m.exr").exists()
