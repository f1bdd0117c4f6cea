"""The Sobol' sampler (kernels/qmc.py): its points, and renders that use them.

- the unscrambled points against Sobol's own construction (direction numbers from
  the recurrence of the polynomial x + 1), computed here in NumPy;
- stratification: every elementary interval of 2^m points holds exactly one
  point, before and after the Owen scramble and the shuffle, for every prefix of
  2^m and every aligned block of 2^m later on (and random points do not);
- uniformity: one sample's point over many pixels is uniform (chi-square), and
  two decisions of one pixel are independent of each other (chi-square on their
  joint cells; the same check on unshuffled decisions fails);
- determinism: the same (seed, pixel, index, decision) gives the same point, and
  images are bit-identical at 1 and 2 threads;
- the samplers' statistical tests (distance samplers, light points, HG) fed
  with Sobol' points instead of NumPy's;
- unbiased images: the mean over seeds of Sobol' renders against quadrature
  and against independent-sampler renders, per pixel at 6 standard errors and
  over the image at 4.
"""

import inspect

import numpy as np
import pytest
import warp as wp
from scipy import stats

import warpmedia as wm
import warpmedia.sampling as ws
from reference import is_lit
from samplerstats import chi_square_pvalue, estimate, float32_bias_bound, reference
from test_distance_samplers import ONE_PER_KIND
from test_light_choice import _stage as light_choice_stage
from test_render_correctness import mixed_scene, open_medium_reference, open_medium_scene
from warpmedia.kernels.qmc import SAMPLERS, continuous_mixture_u, sobol_points


def sobol_by_direction_numbers(indices):
    """The first two Sobol' dimensions, from direction numbers m_k = 2 m_{k-1} xor m_{k-1} (polynomial x + 1), m_1 = 1."""
    m = [1]
    for _ in range(31):
        m.append((2 * m[-1]) ^ m[-1])
    v = [mk << (32 - k) for k, mk in enumerate(m, start=1)]  # v_k = m_k / 2^k as a 32-bit fraction
    x = np.zeros(len(indices), dtype=np.uint64)
    y = np.zeros(len(indices), dtype=np.uint64)
    for c in range(32):
        bit = (indices >> np.uint64(c)) & np.uint64(1)
        x |= bit << np.uint64(31 - c)  # van der Corput: the radical inverse
        y ^= bit * np.uint64(v[c])
    return np.stack([x, y], axis=1)


def truncated(fraction_bits):
    """The float32 the points carry: the top 24 bits of the 32-bit fraction."""
    return (fraction_bits >> np.uint64(8)).astype(np.float64) / 2.0**24


def test_plain_points_are_sobols_first_two_dimensions():
    first = np.arange(4096, dtype=np.uint64)
    np.testing.assert_array_equal(sobol_points(4096, mode="plain"), truncated(sobol_by_direction_numbers(first)))
    late = 2**31 - 1000
    np.testing.assert_array_equal(sobol_points(1000, first=late, mode="plain"), truncated(sobol_by_direction_numbers(np.arange(late, late + 1000, dtype=np.uint64))))
    assert sobol_points(4, mode="plain").tolist() == [[0.0, 0.0], [0.5, 0.5], [0.25, 0.75], [0.75, 0.25]]


def is_net(points, m):
    """Whether 2^m points in [0, 1)^2 put exactly one point in every elementary interval of area 2^-m."""
    for a in range(m + 1):
        b = m - a
        ix = np.floor(points[:, 0] * 2**a).astype(np.int64)
        iy = np.floor(points[:, 1] * 2**b).astype(np.int64)
        if not np.all(np.bincount(ix * 2**b + iy, minlength=2**m) == 1):
            return False
    return True


@pytest.mark.parametrize("mode", ["plain", "scrambled", "randomized"])
def test_every_elementary_interval_holds_one_point(mode):
    for m in (1, 4, 7, 10):
        for seed, pixel, decision in ((0, 0, 0), (3, 1234, 5), (77, 99, 2)):
            assert is_net(sobol_points(2**m, seed=seed, pixel=pixel, decision=decision, mode=mode), m), (mode, m, seed, pixel)
    # an aligned block later in the sequence is a net too (what a progressive render's later passes add)
    assert is_net(sobol_points(256, seed=1, pixel=7, decision=4, first=3 * 256, mode=mode), 8)
    # and 1D decisions: one point in each of 2^m intervals
    if mode == "randomized":
        x = sobol_points(1024, seed=2, pixel=5, decision=6, dims=1)[:, 0]
        assert np.all(np.bincount(np.floor(x * 1024).astype(np.int64), minlength=1024) == 1)


def test_random_points_fail_the_net_check():
    """The check has power: independent uniform points are not nets."""
    rng = np.random.default_rng(4)
    assert not is_net(rng.random((256, 2)), 8)
    assert not is_net(sobol_points(256, first=3, mode="randomized"), 8)  # a block that is not aligned


def chi_square_uniform(points, cells):
    counts = np.histogramdd(points, bins=[cells] * points.shape[1], range=[(0, 1)] * points.shape[1])[0].ravel()
    expected = len(points) / counts.size
    return float(stats.chi2.sf(np.sum((counts - expected) ** 2 / expected), counts.size - 1))


def test_one_sample_over_many_pixels_is_uniform():
    """The scramble makes each point uniform: sample 5 of 40000 pixels (each its own scramble) fills [0, 1)^2 evenly."""
    pts = np.array([sobol_points(1, seed=9, pixel=p, decision=3, first=5)[0] for p in range(0, 40000, 40)])
    assert chi_square_uniform(pts, 8) >= 1e-4
    many = np.concatenate([sobol_points(1, seed=9, pixel=p, decision=1, first=0, dims=1) for p in range(2000)])
    assert stats.kstest(many[:, 0], "uniform").pvalue >= 1e-4


def chi_square_statistic(points, cells):
    counts = np.histogramdd(points, bins=[cells] * 2, range=[(0, 1)] * 2)[0].ravel()
    expected = len(points) / counts.size
    return float(np.sum((counts - expected) ** 2 / expected))


def test_decisions_are_decorrelated():
    """Two decisions of a pixel: jointly uniform at any one index (over pixels), and not coupled along the sequence.

    Along one pixel's sequence the padded decisions are not independent (the nested shuffle keeps
    aligned pairs, quadruples... together), so their joint chi-square is not chi-square distributed:
    its spread is about twice that of independent points. The check is against coupling: it stays
    below twice the statistic's mean for independent points, where unshuffled decisions give 30 times it.
    """
    pairs = np.array([np.concatenate([sobol_points(1, seed=4, pixel=p, decision=3, first=9, dims=1)[0], sobol_points(1, seed=4, pixel=p, decision=6, first=9, dims=1)[0]]) for p in range(0, 20000, 5)])
    assert chi_square_uniform(pairs, 8) >= 1e-4
    n, cells = 4096, 16
    for pixel in (11, 12, 13):
        a = sobol_points(n, seed=2, pixel=pixel, decision=3, dims=1)[:, 0]
        b = sobol_points(n, seed=2, pixel=pixel, decision=5, dims=1)[:, 0]
        c = sobol_points(n, seed=2, pixel=pixel, decision=4)
        for pair in (np.stack([a, b], 1), np.stack([a, c[:, 0]], 1), np.stack([b, c[:, 1]], 1)):
            assert chi_square_statistic(pair, cells) < 2 * (cells * cells - 1)
    # without the shuffle two decisions are the same points under two scrambles: coupled, and the check sees it
    x = sobol_points(n, seed=2, pixel=11, decision=3, mode="scrambled")[:, 0]
    y = sobol_points(n, seed=2, pixel=11, decision=5, mode="scrambled")[:, 0]
    assert chi_square_statistic(np.stack([x, y], 1), cells) > 30 * (cells * cells - 1)


def test_points_are_a_function_of_seed_pixel_index_and_decision():
    a = sobol_points(64, seed=5, pixel=321, decision=4, first=100)
    np.testing.assert_array_equal(a, sobol_points(64, seed=5, pixel=321, decision=4, first=100))
    np.testing.assert_array_equal(a[10:], sobol_points(54, seed=5, pixel=321, decision=4, first=110))
    for other in (dict(seed=6, pixel=321, decision=4), dict(seed=5, pixel=322, decision=4), dict(seed=5, pixel=321, decision=5)):
        assert not np.any(np.all(a == sobol_points(64, first=100, **other), axis=1))
    assert np.all((a >= 0.0) & (a < 1.0))


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="valid modes"):
        sobol_points(4, mode="halton")
    with pytest.raises(ValueError, match="valid samplers: sobol, independent"):
        wm.Renderer(open_medium_scene(0.0)[0], sampler="halton")
    assert SAMPLERS == ("sobol", "independent")


# ---------------------------------------------------------------------------
# the samplers' statistical tests, fed with Sobol' points
# ---------------------------------------------------------------------------

QMC_N = 50_000


def distance_numbers(n, pixel):
    """A distance decision's numbers over n samples of one pixel, as the renderer draws them."""
    return sobol_points(n, seed=1, pixel=pixel, decision=5, dims=1)[:, 0]


@pytest.mark.parametrize("technique", ws.TECHNIQUES)
def test_distance_samplers_follow_their_pdf_and_stay_unbiased_with_sobol_points(technique, device):
    checked = 0
    for i, cfg in enumerate(ONE_PER_KIND):
        u = distance_numbers(QMC_N, pixel=i)
        if is_lit(cfg):
            pvalue, dof = chi_square_pvalue(technique, cfg, QMC_N, seed=None, device=device, u=u)
            assert pvalue >= 1e-4, f"{technique} on {cfg.label}: chi-square p = {pvalue:.2e} ({dof} bins)"
            checked += dof > 4
        ref = reference(cfg)
        w, _, _ = estimate(technique, cfg, QMC_N, seed=None, device=device, u=u)
        # the spread of independent samples bounds the error of stratified ones
        tol = 6.0 * w.std(ddof=1) / np.sqrt(QMC_N) + float32_bias_bound(cfg) * ref
        assert abs(w.mean() - ref) <= tol, f"{technique} on {cfg.label}: mean {w.mean():.9g}, reference {ref:.9g}"
    assert checked >= 4


@wp.kernel
def light_and_phase_kernel(u: wp.array(dtype=wp.vec2), g: float, out_rect: wp.array(dtype=wp.vec3), out_disk: wp.array(dtype=wp.vec3), out_sphere: wp.array(dtype=wp.vec3), out_cos: wp.array(dtype=float)):
    i = wp.tid()
    u1 = u[i][0]
    u2 = u[i][1]
    out_rect[i] = ws.sample_rect(wp.vec3(1.0, 2.0, 3.0), wp.vec3(2.0, 0.0, 0.0), wp.vec3(0.0, 0.5, 0.0), wp.vec3(0.0, 0.0, -1.0), u1, u2).position
    out_disk[i] = ws.sample_disk(wp.vec3(0.0, 1.0, 0.0), wp.vec3(0.0, -1.0, 0.0), 0.75, u1, u2).position
    out_sphere[i] = ws.sample_sphere(wp.vec3(0.5, 0.0, 0.0), 2.0, u1, u2).position
    out_cos[i] = wp.dot(wp.vec3(0.0, 0.0, 1.0), ws.hg_sample(wp.vec3(0.0, 0.0, 1.0), g, u1, u2))


def test_light_points_and_phase_sampling_stay_exact_with_sobol_points(device):
    """Uniform on the rect, the disk and the sphere, and HG's closed-form CDF, from a light-point decision's points."""
    n, g = 200_000, 0.6
    u = wp.array(sobol_points(n, seed=3, pixel=17, decision=4).astype(np.float32), dtype=wp.vec2, device=device)
    rect, disk, sphere = (wp.zeros(n, dtype=wp.vec3, device=device) for _ in range(3))
    cos_t = wp.zeros(n, dtype=float, device=device)
    wp.launch(light_and_phase_kernel, dim=n, inputs=[u, g, rect, disk, sphere, cos_t], device=device)
    rect, disk, sphere = (a.numpy().astype(np.float64) for a in (rect, disk, sphere))
    assert chi_square_uniform(np.stack([(rect[:, 0] + 1) / 4, (rect[:, 1] - 1.5)], 1).clip(0, 1 - 1e-12), 16) >= 1e-4
    r2 = (disk[:, 0] ** 2 + disk[:, 2] ** 2) / 0.75**2
    phi = (np.arctan2(disk[:, 2], disk[:, 0]) / (2 * np.pi)) % 1.0
    assert chi_square_uniform(np.stack([r2, phi], 1).clip(0, 1 - 1e-12), 16) >= 1e-4
    assert stats.kstest((sphere[:, 1] / 2 + 1) / 2, "uniform").pvalue >= 1e-4  # Archimedes
    c = cos_t.numpy().astype(np.float64)
    cdf = lambda x: (1 - g * g) / (2 * g) * (1 / np.sqrt(1 + g * g - 2 * g * x) - 1 / (1 + g))  # noqa: E731
    assert stats.kstest(c, cdf).pvalue >= 1e-4
    assert abs(c.mean() - g) < 6 * c.std() / np.sqrt(n)


# ---------------------------------------------------------------------------
# renders
# ---------------------------------------------------------------------------


def seed_images(scene, seeds, spp, **kwargs):
    return np.array([wm.render(scene, spp=spp, seed=s, **kwargs) for s in seeds], dtype=np.float64)


def assert_unbiased(images, ref, ref_images=None, what=""):
    """The seeds' mean against ``ref``: every pixel within 6 standard errors, the image's mean within 4."""
    k = len(images)
    mean, se = images.mean(0), images.std(0, ddof=1) / np.sqrt(k)
    image_means = images.mean(axis=(1, 2, 3))
    image_se = image_means.std(ddof=1) / np.sqrt(k)
    if ref_images is not None:
        ref, ref_se = ref_images.mean(0), ref_images.std(0, ddof=1) / np.sqrt(len(ref_images))
        se = np.sqrt(se**2 + ref_se**2)
        ref_means = ref_images.mean(axis=(1, 2, 3))
        image_se = np.hypot(image_se, ref_means.std(ddof=1) / np.sqrt(len(ref_means)))
    ref_mean = float(np.mean(ref))
    off = abs(image_means.mean() - ref_mean)
    assert off <= 4.0 * image_se, f"{what}: image mean {image_means.mean():.6g} vs {ref_mean:.6g}: {off / image_se:.1f} standard errors"
    err = np.abs(mean - ref)
    worst = np.unravel_index(np.argmax(err - 6.0 * se), err.shape)
    assert np.all(err <= 6.0 * se + 1e-6 * np.abs(ref)), f"{what}: pixel {worst}: {mean[worst]:.6g} vs {ref[worst]:.6g} (se {se[worst]:.3g})"
    return off / image_se


def test_sobol_renders_of_a_rect_light_in_fog_match_quadrature(device):
    scene, light = open_medium_scene(0.7)
    ref = open_medium_reference(light, 0.7)[..., None] * np.ones(3)
    images = seed_images(scene, range(16), 32, technique="fitted_product_adaptive", sampler="sobol", device=device)
    assert_unbiased(images, ref, what="sobol, rect light in fog")
    # the image-mean check has power: a reference 1% off fails it
    image_means = images.mean(axis=(1, 2, 3))
    assert abs(image_means.mean() - 1.01 * ref.mean()) > 4.0 * image_means.std(ddof=1) / 4.0


def test_sobol_and_independent_renders_converge_to_the_same_image(device):
    """Several lights (the light choice), area lights (the light point), surfaces (their next-event sample), a bounded medium, depth 3."""
    scene = mixed_scene()
    sobol = seed_images(scene, range(16), 16, sampler="sobol", max_depth=3, device=device)
    independent = seed_images(scene, range(100, 116), 32, sampler="independent", max_depth=3, device=device)
    assert_unbiased(sobol, None, ref_images=independent, what="sobol vs independent, mixed scene")


def test_sobol_and_independent_renders_of_a_layered_floor_under_a_dome_converge_to_the_same_image(device):
    """The camera hit's BSDF sample of MIS (a dome is there) takes Sobol' points for its lobe and direction."""
    scene = light_choice_stage(medium="layered")
    sobol = seed_images(scene, range(16), 16, sampler="sobol", device=device)
    independent = seed_images(scene, range(100, 116), 32, sampler="independent", device=device)
    assert_unbiased(sobol, None, ref_images=independent, what="sobol vs independent, layered floor under a dome")


def test_sobol_furnace_is_unbiased_at_max_depth_200(device):
    """Black walls of radiance 1 around a non-absorbing medium: the image's mean over 64 seeds is 1 within 4 standard errors.

    Its next-event estimates near the walls have a heavy tail: per pixel, 16 seeds' spread understates the error.
    """
    from render_scenes import icosphere

    walls = icosphere(1.0, 2, inward=True, albedo=(0, 0, 0), emission=(1.0, 1.0, 1.0), name="walls")
    cam = wm.Camera.look_at([0.0, 0.0, 0.0], [0.0, 0.0, -1.0], fov_x_deg=60, resolution=(6, 4))
    scene = wm.Scene(camera=cam, meshes=[walls], media=[wm.Medium(0.0, [1.5, 1.0, 0.6], 0.5)], global_medium=0)
    means = seed_images(scene, range(64), 32, max_depth=200, sampler="sobol", device=device).mean(axis=(1, 2, 3))
    se = means.std(ddof=1) / np.sqrt(len(means))
    assert abs(means.mean() - 1.0) <= 4.0 * se, f"furnace: {means.mean():.4f}, {abs(means.mean() - 1) / se:.1f} standard errors"
    assert se < 0.05


def test_sobol_renders_of_a_fog_box_under_a_distant_light_match_quadrature(device):
    """The distant product's one-sample mixture, drawn with its second piece reversed (continuous_mixture_u)."""
    from test_distant_product import fog_box_reference, fog_box_scene

    images = seed_images(fog_box_scene(), range(16), 32, technique="fitted_product_adaptive", sampler="sobol", device=device)
    ref = fog_box_reference()
    assert np.all(ref > 0)
    assert_unbiased(images[..., :1], ref[..., None], what="sobol, fog box under a distant light")


@pytest.mark.slow  # an MIS render kernel of its own: the default tier compiles two (tests/precompile.py)
def test_sobol_one_sample_mis_matches_quadrature(device):
    scene, light = open_medium_scene(-0.7)
    ref = open_medium_reference(light, -0.7)[..., None] * np.ones(3)
    assert_unbiased(seed_images(scene, range(16), 32, technique="mis:point_normal", sampler="sobol", device=device), ref, what="sobol, mis:point_normal")


@wp.kernel
def mixture_u_kernel(u: wp.array(dtype=float), share: float, out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = continuous_mixture_u(u[i], share)


def test_continuous_mixture_u_reflects_the_second_piece():
    """Below the share u is kept, above it reflected: uniform numbers stay uniform, and the two pieces meet at the share's end."""
    u = (np.arange(2**16) + 0.5) / 2**16
    for share in (0.1, 0.5):
        out = wp.zeros(len(u), dtype=float)
        wp.launch(mixture_u_kernel, dim=len(u), inputs=[wp.array(u.astype(np.float32), dtype=float), share, out])
        v = out.numpy().astype(np.float64)
        below = u < share
        np.testing.assert_array_equal(v[below], u.astype(np.float32)[below])
        np.testing.assert_allclose(v[~below], 1.0 + share - u[~below], atol=2e-7)
        assert np.all(v[~below] >= np.float32(share)) and np.all(v < 1.0)
        # a reflection of [share, 1): every cell of 1/1024 still holds the same count
        counts = np.bincount(np.floor(v * 1024).astype(np.int64), minlength=1024)
        assert counts.max() - counts.min() <= 2


def test_sobol_is_bit_identical_at_one_and_two_threads_and_differs_from_independent(device):
    one = wm.render(mixed_scene(), spp=8, seed=3, threads=1, max_depth=2, sampler="sobol", device=device)
    two = wm.render(mixed_scene(), spp=8, seed=3, threads=2, max_depth=2, sampler="sobol", device=device)
    assert np.array_equal(one, two) and one.max() > 0
    assert not np.array_equal(one, wm.render(mixed_scene(), spp=8, seed=3, threads=2, max_depth=2, sampler="independent", device=device))


def test_sobol_lowers_the_error_of_single_scattering(device):
    """Stratified distances and jitter: over 8 seeds at 64 spp the spread of a pixel is well below independent sampling's."""
    scene, _ = open_medium_scene(0.0)
    spread = {s: seed_images(scene, range(8), 64, technique="fitted_product_adaptive", sampler=s, device=device).std(axis=0, ddof=1).mean() for s in SAMPLERS}
    assert spread["sobol"] < 0.5 * spread["independent"], spread


# ---------------------------------------------------------------------------
# the option, end to end
# ---------------------------------------------------------------------------


def test_defaults_agree():
    from warpmedia.cli import main
    from warpmedia.cli.jobs import Job
    from warpmedia.kernels.qmc import DEFAULT_SAMPLER

    assert main.SAMPLERS == SAMPLERS
    renderer_default = inspect.signature(wm.Renderer.__init__).parameters["sampler"].default
    assert main.DEFAULT_SAMPLER == DEFAULT_SAMPLER == Job(scene="s", spp=1, technique="t").sampler == renderer_default


def test_the_command_line_renders_with_the_sampler_asked_for_and_records_it(tmp_path):
    import subprocess
    import sys

    from test_cli import GALLERY_SCENE
    from warpmedia.io import read_exr
    from warpmedia.usd import load_usd

    images = {}
    for sampler in SAMPLERS:
        out = tmp_path / f"{sampler}.exr"
        r = subprocess.run([sys.executable, "-m", "warpmedia.cli.main", "render", GALLERY_SCENE, "-o", str(out), "--spp", "2", "--resolution", "16x12", "--sampler", sampler, "--seed", "4", "--quiet"], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        images[sampler], header = read_exr(out)
        assert header["warpmedia:sampler"] == sampler
        np.testing.assert_array_equal(images[sampler], wm.render(load_usd(GALLERY_SCENE), spp=2, seed=4, resolution=(16, 12), sampler=sampler))
    assert not np.array_equal(images["sobol"], images["independent"])
    bad = subprocess.run([sys.executable, "-m", "warpmedia.cli.main", "render", GALLERY_SCENE, "-o", str(tmp_path / "x.exr"), "--sampler", "halton"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "invalid choice: 'halton'" in bad.stderr and "Traceback" not in bad.stderr
