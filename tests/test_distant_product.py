"""Camera segments lit by a distant light: the two-piece exponential and the renderer's product sampler.

The distribution is checked against NumPy closed forms (its density, its CDF,
chi^2 of its samples); the renderer against per-pixel quadrature of a fog box
lit by a delta distant light, within 6 standard errors over 16 seeds.
"""

import numpy as np
import pytest
import warp as wp

import warpmedia as wm
import warpmedia.sampling as ws
from render_reference import gauss, pixel_rays
from render_scenes import box_mesh
from render_stats import assert_within, seeds_mean_and_error
from warpmedia.kernels import distant
from warpmedia.device.structs import SceneData
from warpmedia.renderer.renderer import Renderer

# (t0, t1, t2, tau0, tau1, tau2): falling, rising, flat, a hump, a dip, rates of 1e-9 and 1e3 per unit
CONFIGS = np.array(
    [
        [0.0, 1.0, 3.0, 0.0, 1.5, 4.0],
        [2.0, 2.5, 4.0, 6.0, 3.0, 0.0],
        [0.0, 0.5, 1.0, 2.0, 2.0, 2.0],
        [1.0, 2.0, 3.0, 0.0, 3.0, 0.5],
        [1.0, 1.2, 5.0, 4.0, 0.0, 9.0],
        [0.0, 1.0, 2.0, 1.0, 1.0 + 1e-9, 1.0 - 1e-9],
        [0.0, 0.1, 0.2, 0.0, 100.0, 0.0],
        [-3.0, -1.0, 7.0, 800.0, 0.0, 20.0],
    ]
)


def closed_form(cfg):
    """(density at points, CDF at points) of exp(-tau), tau linear per piece, in NumPy."""
    t0, t1, t2, a, b, c = cfg
    nodes, taus = np.array([t0, t1, t2]), np.array([a, b, c]) - min(a, b, c)

    def piece_mass(ta, tb, width):
        # (exp(-ta) - exp(-tb)) / (tb - ta) from the smaller tau, through libm's expm1
        gap = abs(tb - ta)
        share = 1.0 if gap == 0 else -np.expm1(-gap) / gap
        return np.exp(-min(ta, tb)) * width * share

    masses = [piece_mass(taus[0], taus[1], t1 - t0), piece_mass(taus[1], taus[2], t2 - t1)]
    total = sum(masses)

    def tau_at(t):
        return np.interp(t, nodes, taus)

    def density(t):
        return np.where((t >= t0) & (t <= t2), np.exp(-tau_at(t)) / total, 0.0)

    def cdf(t):
        t = np.clip(t, t0, t2)
        first = np.array([piece_mass(taus[0], tau_at(x), x - t0) for x in np.minimum(t, t1)])
        second = np.array([piece_mass(taus[1], tau_at(x), x - t1) for x in np.maximum(t, t1)])
        return (first + np.where(t > t1, second, 0.0)) / total

    return density, cdf


@wp.kernel
def two_piece_kernel(
    cfg: wp.array2d(dtype=wp.float64),
    us: wp.array(dtype=wp.float64),
    points: wp.array(dtype=wp.float64),
    drawn: wp.array2d(dtype=wp.float64),
    drawn_cdf: wp.array2d(dtype=wp.float64),
    density: wp.array2d(dtype=wp.float64),
    cdf: wp.array2d(dtype=wp.float64),
):
    i, k = wp.tid()
    pe = ws.two_piece_exponential(cfg[i, 0], cfg[i, 1], cfg[i, 2], cfg[i, 3], cfg[i, 4], cfg[i, 5])
    if k < us.shape[0]:
        t = ws.sample_two_piece_exponential(pe, us[k])
        drawn[i, k] = t
        drawn_cdf[i, k] = ws.cdf_two_piece_exponential(pe, t)
    if k < points.shape[0]:
        x = cfg[i, 0] + points[k] * (cfg[i, 2] - cfg[i, 0])
        density[i, k] = ws.pdf_two_piece_exponential(pe, x)
        cdf[i, k] = ws.cdf_two_piece_exponential(pe, x)


@pytest.fixture(scope="module")
def two_piece_results(device):
    n_samples = 200_000
    us = np.random.default_rng(7).random(n_samples)
    points = np.linspace(-0.05, 1.05, 1101)
    shape = (len(CONFIGS), n_samples)
    out = [wp.zeros(shape, dtype=wp.float64, device=device) for _ in range(2)]
    out += [wp.zeros((len(CONFIGS), len(points)), dtype=wp.float64, device=device) for _ in range(2)]
    wp.launch(
        two_piece_kernel,
        dim=(len(CONFIGS), n_samples),
        inputs=[wp.array(a, dtype=wp.float64, device=device) for a in (CONFIGS, us, points)],
        outputs=out,
        device=device,
    )
    drawn, drawn_cdf, density, cdf = (a.numpy() for a in out)
    return us, points, drawn, drawn_cdf, density, cdf


@pytest.mark.parametrize("index", range(len(CONFIGS)))
def test_two_piece_exponential_matches_its_closed_form(two_piece_results, index):
    us, points, drawn, drawn_cdf, density, cdf = two_piece_results
    cfg = CONFIGS[index]
    ref_density, ref_cdf = closed_form(cfg)
    x = cfg[0] + points * (cfg[2] - cfg[0])
    np.testing.assert_allclose(density[index], ref_density(x), rtol=1e-10, atol=1e-300)
    np.testing.assert_allclose(cdf[index], ref_cdf(x), rtol=1e-10, atol=1e-13)
    # the sampler inverts the CDF: u -> t -> u
    np.testing.assert_allclose(drawn_cdf[index], us, rtol=0, atol=1e-11)
    assert np.all((drawn[index] >= cfg[0]) & (drawn[index] <= cfg[2]))


@pytest.mark.parametrize("index", range(len(CONFIGS)))
def test_two_piece_exponential_samples_pass_chi_square(two_piece_results, index):
    _, _, drawn, _, _, _ = two_piece_results
    cfg = CONFIGS[index]
    _, ref_cdf = closed_form(cfg)
    edges = ref_cdf(np.linspace(cfg[0], cfg[2], 41))
    # bins of equal reference mass where the density allows: the quantiles of the closed form
    qs = np.interp(np.linspace(0, 1, 21), edges, np.linspace(cfg[0], cfg[2], 41))
    counts, _ = np.histogram(drawn[index], bins=qs)
    expected = np.diff(ref_cdf(qs)) * drawn.shape[1]
    keep = expected > 20
    chi2 = np.sum((counts[keep] - expected[keep]) ** 2 / expected[keep])
    dof = keep.sum() - 1
    # 6 standard deviations of chi^2 above its mean
    assert chi2 < dof + 6 * np.sqrt(2 * dof), f"chi2 {chi2:.1f} for {dof} degrees of freedom"


# ---------------------------------------------------------------------------
# a fog box lit by a delta distant light, filling the view
# ---------------------------------------------------------------------------

BOX_LO, BOX_HI = np.array([-2.0, -2.0, -2.0]), np.array([2.0, 2.0, 2.0])
EYE, TARGET, FOV, W, H = np.array([0.0, -1.0, 3.0]), np.array([0.3, -1.4, 0.0]), 40.0, 8, 6
TRAVEL = np.array([-0.3, -1.0, -0.2]) / np.linalg.norm([-0.3, -1.0, -0.2])
SIGMA_S, SIGMA_A, G, E = 0.8, 0.2, 0.5, 3.0


def fog_box_scene():
    cam = wm.Camera.look_at(EYE, TARGET, fov_x_deg=FOV, resolution=(W, H))
    box = box_mesh(BOX_LO, BOX_HI, interior_medium=0, name="fog box")
    light = wm.DistantLight(TRAVEL, [E, E, E], angle_deg=0.0)
    return wm.Scene(camera=cam, meshes=[box], lights=[light], media=[wm.Medium(SIGMA_A, SIGMA_S, G)])


def exit_distance(x, d):
    """Distance from points x (N, 3) inside the box to its boundary along unit d."""
    far = np.where(d > 0, BOX_HI, BOX_LO)
    with np.errstate(divide="ignore"):
        t = np.where(d != 0, (far - x) / d, np.inf)
    return t.min(axis=-1)


def fog_box_reference(n_pixel=8, n_t=64, pieces=16):
    dirs, pw = pixel_rays(EYE, TARGET, FOV, W, H, n=n_pixel)
    d = dirs.reshape(-1, 3)
    near = np.where(d > 0, BOX_LO, BOX_HI)
    t_in = ((near - EYE) / d).max(axis=1)
    t_out = exit_distance(np.repeat(EYE[None], len(d), 0), d)
    toward = -TRAVEL
    cos = d @ toward
    phase = (1 - G * G) / (4 * np.pi * (1 + G * G - 2 * G * cos) ** 1.5)
    sigma_t = SIGMA_S + SIGMA_A
    total = np.zeros(len(d))
    # composite Gauss in t: the exit face toward the light changes along a ray, a kink in the integrand
    for p in range(pieces):
        a = t_in + (t_out - t_in) * p / pieces
        b = t_in + (t_out - t_in) * (p + 1) / pieces
        xs, ws_ = gauss(n_t)
        t = a[:, None] + (b - a)[:, None] * xs[None, :]
        x = EYE + t[..., None] * d[:, None, :]
        depth = exit_distance(x.reshape(-1, 3), np.broadcast_to(toward, (x.size // 3, 3))).reshape(t.shape)
        f = np.exp(-sigma_t * (t - t_in[:, None]) - sigma_t * depth)
        total += (f * ws_[None, :]).sum(axis=1) * (b - a)
    per_ray = SIGMA_S * E * phase * total
    return per_ray.reshape(H, W, -1) @ pw


@pytest.mark.slow  # a finer quadrature than the tests use: a check of their reference, not of the renderer
def test_fog_box_reference_is_converged():
    # the pixel rule converges slowly where the exit face toward the light changes across a pixel
    np.testing.assert_allclose(fog_box_reference(), fog_box_reference(n_pixel=12, n_t=96, pieces=24), rtol=3e-4)


class FogBoxRenders(dict):
    """The fog box's mean and standard error per technique, rendered on first use (free flight only in the slow tier)."""

    def __init__(self, device):
        super().__init__()
        self.device = device

    def __missing__(self, technique):
        # independent numbers: the variance ratio below is the distance samplers' (tests/test_qmc.py renders the box with Sobol' points)
        self[technique] = seeds_mean_and_error(fog_box_scene(), range(16), 32, technique=technique, device=self.device, sampler="independent")
        return self[technique]


@pytest.fixture(scope="module")
def fog_box_renders(device):
    return FogBoxRenders(device)


# free flight's render kernel is compiled for these tests alone: they run in the slow tier
@pytest.mark.parametrize("technique", ["fitted_product_adaptive", pytest.param("transmittance", marks=pytest.mark.slow)])
def test_distant_light_on_a_fog_box_matches_quadrature(fog_box_renders, technique):
    mean, se = fog_box_renders[technique]
    ref = fog_box_reference()
    assert np.all(ref > 0)
    assert_within(mean[..., 0], ref, se[..., 0], what=technique)


@pytest.mark.slow
def test_product_sampler_cuts_the_variance_of_free_flight(fog_box_renders):
    """Half the box's light comes through its top: the product must beat free flight by far, pixel by pixel."""
    ratio = (fog_box_renders["fitted_product_adaptive"][1][..., 0] / fog_box_renders["transmittance"][1][..., 0]) ** 2
    print(f"variance ratio: median {np.median(ratio):.3f}, max {ratio.max():.3f}")
    assert np.median(ratio) < 0.3, f"variance ratio median {np.median(ratio):.3f}"


@wp.kernel(enable_backward=False)
def distant_draws_kernel(
    scene: SceneData,
    origins: wp.array(dtype=wp.vec3),
    dirs: wp.array(dtype=wp.vec3),
    spans: wp.array(dtype=wp.vec2),
    toward: wp.vec3,
    start_outward: wp.vec3,
    us: wp.array(dtype=float),
    quad: wp.array(dtype=float),
    quad_w: wp.array(dtype=float),
    sampled_pdf: wp.array2d(dtype=float),
    pdf_again: wp.array2d(dtype=float),
    mass: wp.array(dtype=float),
    sampled_t: wp.array2d(dtype=float),
):
    i, k = wp.tid()
    ray = ws.RaySegment(origin=origins[i], direction=dirs[i], tmin=spans[i][0], tmax=spans[i][1])
    medium = ws.MediumParams(sigma_t=1.0, g=0.5)
    none = wp.vec3(0.0, 0.0, 0.0)
    ds = distant.sample_distant_product(scene, ray, medium, toward, start_outward, none, us[k])
    sampled_pdf[i, k] = ds.pdf
    sampled_t[i, k] = ds.t
    pdf_again[i, k] = distant.pdf_distant_product(scene, ray, medium, toward, start_outward, none, ds.t)
    if k < quad.shape[0]:
        t = ray.tmin + quad[k] * (ray.tmax - ray.tmin)
        wp.atomic_add(mass, i, quad_w[k] * (ray.tmax - ray.tmin) * distant.pdf_distant_product(scene, ray, medium, toward, start_outward, none, t))


def test_product_sampler_density_is_normalised_and_is_the_pdf_at_the_sample(device):
    renderer = Renderer(fog_box_scene(), device=device)
    rng = np.random.default_rng(3)
    n_rays = 24
    origins = rng.uniform(-1.9, 1.9, (n_rays, 3))
    origins[:6] = rng.uniform(-0.2, 0.2, (6, 3))  # the cut spans below: 1.8 from any face
    dirs = rng.normal(size=(n_rays, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    spans = np.stack([np.zeros(n_rays), exit_distance(origins, dirs)], axis=1)
    # sigma_t = 1 in the kernel: segments on both sides of the switch to free flight (product_cannot_pay),
    # and just above, at and just below it
    threshold = float(distant.THIN_SEGMENT_DEPTH)
    lengths = np.array([0.25, 0.5, threshold * (1 - 1e-6), threshold, threshold * (1 + 1e-6), 1.5])
    spans[:len(lengths), 1] = np.minimum(spans[:len(lengths), 1], lengths)
    assert np.all(spans[:len(lengths), 1] == lengths), "the short spans must fit in the box"
    thin = spans[:, 1] - spans[:, 0] <= threshold
    assert thin.sum() >= 3 and (~thin).sum() >= 10
    us = rng.random(4096)
    # 8 pieces of 32 Gauss points: the density has kinks at the middle and at the free-flight share's ends
    xs, wq = gauss(32)
    quad = np.concatenate([(p + xs) / 8 for p in range(8)])
    quad_w = np.tile(wq / 8, 8)
    sampled = wp.zeros((n_rays, len(us)), dtype=float, device=device)
    again = wp.zeros((n_rays, len(us)), dtype=float, device=device)
    mass = wp.zeros(n_rays, dtype=float, device=device)
    ts = wp.zeros((n_rays, len(us)), dtype=float, device=device)
    wp.launch(
        distant_draws_kernel,
        dim=(n_rays, len(us)),
        inputs=[
            renderer.scene.data,
            wp.array(origins, dtype=wp.vec3, device=device),
            wp.array(dirs, dtype=wp.vec3, device=device),
            wp.array(spans, dtype=wp.vec2, device=device),
            wp.vec3(*(-TRAVEL)),
            wp.vec3(0.0, 0.0, 0.0),
            wp.array(us, dtype=float, device=device),
            wp.array(quad, dtype=float, device=device),
            wp.array(quad_w, dtype=float, device=device),
        ],
        outputs=[sampled, again, mass, ts],
        device=device,
    )
    np.testing.assert_allclose(sampled.numpy(), again.numpy(), rtol=1e-6)
    np.testing.assert_allclose(mass.numpy(), 1.0, rtol=2e-5)
    # free flight alone on the thin segments: its density in closed form, sigma_t e^(-sigma_t t) / (1 - e^(-sigma_t L));
    # on the others the product's, which is not
    length = (spans[:, 1] - spans[:, 0])[:, None]
    free = np.exp(-ts.numpy()) / -np.expm1(-length)
    np.testing.assert_allclose(sampled.numpy()[thin], free[thin], rtol=1e-5)
    assert np.all(np.abs(sampled.numpy()[~thin] / free[~thin] - 1).max(axis=1) > 1e-3)


@wp.kernel(enable_backward=False)
def distant_robustness_kernel(
    scene: SceneData,
    seed: int,
    t_out: wp.array(dtype=float),
    pdf_out: wp.array(dtype=float),
    span_out: wp.array(dtype=wp.vec2),
):
    i = wp.tid()
    rng = wp.rand_init(seed, i)
    origin = wp.vec3(wp.randf(rng, -1.99, 1.99), wp.randf(rng, -1.99, 1.99), wp.randf(rng, -1.99, 1.99))
    d = wp.sample_unit_sphere_surface(rng)
    toward = wp.sample_unit_sphere_surface(rng)
    pick = wp.randi(rng) % 4
    if pick == 0:
        d = wp.vec3(0.0, 0.0, 1.0)  # along a face's plane
    if pick == 1:
        toward = wp.vec3(1.0, 0.0, 0.0)  # light grazing the faces it leaves through
    length = wp.pow(10.0, wp.randf(rng, -7.0, 0.7))
    if wp.randi(rng) % 16 == 0:
        length = 0.0
    t0 = wp.randf(rng, 0.0, 1.0)
    ray = ws.RaySegment(origin=origin, direction=d, tmin=t0, tmax=t0 + length)
    medium = ws.MediumParams(sigma_t=wp.pow(10.0, wp.randf(rng, -4.0, 3.0)), g=0.0)
    start_outward = wp.vec3(0.0)
    end_outward = wp.vec3(0.0)
    if wp.randi(rng) % 2 == 0:
        start_outward = wp.sample_unit_sphere_surface(rng)
        end_outward = wp.sample_unit_sphere_surface(rng)
    ds = distant.sample_distant_product(scene, ray, medium, toward, start_outward, end_outward, wp.randf(rng))
    t_out[i] = ds.t
    pdf_out[i] = ds.pdf
    span_out[i] = wp.vec2(ray.tmin, ray.tmax)


def test_product_sampler_is_robust_over_a_million_segments(device):
    """Segments from 1e-7 to 5 long (and empty ones), sigma_t from 1e-4 to 1e3, grazing lights and rays."""
    renderer = Renderer(fog_box_scene(), device=device)
    n = 1_000_000
    t = wp.zeros(n, dtype=float, device=device)
    pdf = wp.zeros(n, dtype=float, device=device)
    span = wp.zeros(n, dtype=wp.vec2, device=device)
    wp.launch(distant_robustness_kernel, dim=n, inputs=[renderer.scene.data, 11], outputs=[t, pdf, span], device=device)
    t, pdf, span = t.numpy(), pdf.numpy(), span.numpy()
    assert np.all(np.isfinite(t)) and np.all(np.isfinite(pdf))
    assert np.all((t >= span[:, 0]) & (t <= span[:, 1]))
    # free flight's share alone keeps the density positive on every segment that has a length
    has_length = span[:, 1] > span[:, 0]
    assert np.all(pdf[has_length] > 0)
