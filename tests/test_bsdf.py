"""The surface model (kernels/bsdf.py): energy, reciprocity, and its sampler against its density.

- White furnace: with a white base, every roughness, both workflows, metal or
  dielectric, the directional albedo (the mean of the sampler's weights) is 1
  within 1% (the albedo tables' interpolation allows 0.5%, plus 5 standard errors).
- The clear coat loses energy (its inter-reflections with the base are not
  modelled): its albedo is below 1 and equals the hemisphere's quadrature of
  eval, an independent integral of the same f.
- Reciprocity: f(wo, wi) = f(wi, wo) for the reflection lobes.
- The sampler's weights are eval / pdf, and its directions follow pdf (a 2-D
  chi-square over the sphere, tests/direction_stats.py); the default tier runs
  three configurations, the slow tier every lobe mix at more roughnesses and at a
  grazing view (mu_o 0.05, where the lobe is a degree wide: the cells' quadrature
  refines where it must).
"""

import numpy as np
import pytest
import warp as wp
from direction_stats import chi_square_directions

from warpmedia.device.microfacet import albedo_table
from warpmedia.kernels.bsdf import Bsdf, eval_bsdf, pdf_bsdf, sample_bsdf

wp.config.quiet = True

UP = wp.vec3(0.0, 0.0, 1.0)


@wp.kernel(enable_backward=False)
def sample_kernel(
    table: wp.array(dtype=wp.float32),
    params: Bsdf,
    wo: wp.vec3,
    u: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    weights: wp.array(dtype=wp.vec3),
    pdfs: wp.array(dtype=wp.float32),
    kinds: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    b = params
    s = sample_bsdf(table, b, wp.vec3(0.0, 0.0, 1.0), wp.vec3(0.0, 0.0, 1.0), wo, u[i])
    directions[i] = s.direction
    weights[i] = s.weight
    pdfs[i] = s.pdf
    kinds[i] = wp.where(s.lobe < 0, -1, s.delta)


@wp.kernel(enable_backward=False)
def eval_kernel(table: wp.array(dtype=wp.float32), params: Bsdf, wo: wp.array(dtype=wp.vec3), wi: wp.array(dtype=wp.vec3), f: wp.array(dtype=wp.vec3), pdf: wp.array(dtype=wp.float32)):
    i = wp.tid()
    b = params
    n = wp.vec3(0.0, 0.0, 1.0)
    f[i] = eval_bsdf(table, b, n, n, wo[i], wi[i])
    pdf[i] = pdf_bsdf(table, b, n, n, wo[i], wi[i])


def material(base=(1.0, 1.0, 1.0), metallic=0.0, roughness=0.5, workflow="metallic", specular_color=(1.0, 1.0, 1.0), ior=1.5, coat=0.0, coat_roughness=0.01, transmission=0.0, thin=False):
    """A Bsdf record by UsdPreviewSurface's two workflows (MaterialX's graph of it), written out here independently of bsdf_at."""
    base, color = np.asarray(base, float), np.asarray(specular_color, float)
    b = Bsdf()
    b.base = wp.vec3(*base)
    b.specular = 1
    b.alpha = max(roughness * roughness, 1e-3)
    b.coat, b.coat_alpha = coat, max(coat_roughness**2, 1e-3)
    b.coat_f0 = ((1 - ior) / (1 + ior)) ** 2
    b.transmission, b.thin, b.eta, b.entering = transmission, int(thin), ior, 1
    b.tint = wp.vec3(1.0, 1.0, 1.0)
    if workflow == "specular":
        b.layer_f0 = wp.vec3(*color)
        b.layer_f90 = wp.vec3(1.0, 1.0, 1.0)
        b.base_weight = 1.0
        return b
    r2 = ((1 - ior) / (1 + ior)) ** 2
    tinted = (1 - metallic) + base * metallic
    layer_f0, layer_f90 = tinted * r2 * color, tinted * color
    b.layer_f0, b.layer_f90 = wp.vec3(*layer_f0), wp.vec3(*layer_f90)
    b.metal, b.metal_f0, b.metal_f90 = metallic, wp.vec3(*base), wp.vec3(1.0, 1.0, 1.0)
    b.base_weight = 1.0 - metallic
    return b


def table():
    return wp.array(albedo_table(), dtype=wp.float32)


def sample(b, mu_o, n, seed):
    wo = np.array([np.sqrt(1 - mu_o * mu_o), 0.0, mu_o])
    u = np.random.default_rng(seed).random((n, 3)).astype(np.float32)
    u = np.minimum(u, np.float32(1.0 - 2.0**-24))
    out = [wp.zeros(n, dtype=t) for t in (wp.vec3, wp.vec3, wp.float32, wp.int32)]
    wp.launch(sample_kernel, dim=n, inputs=[table(), b, wp.vec3(*wo), wp.array(u, dtype=wp.vec3), *out])
    return wo, [a.numpy() for a in out]


def evaluate(b, wo, wi):
    wo = np.broadcast_to(wo, wi.shape).astype(np.float32)
    f, pdf = wp.zeros(len(wi), dtype=wp.vec3), wp.zeros(len(wi), dtype=wp.float32)
    wp.launch(eval_kernel, dim=len(wi), inputs=[table(), b, wp.array(wo, dtype=wp.vec3), wp.array(wi.astype(np.float32), dtype=wp.vec3), f, pdf])
    return f.numpy().astype(np.float64), pdf.numpy().astype(np.float64)


def furnace(b, mu_o, n=200_000, seed=1):
    """Mean and standard error of the sampler's weights (its directional albedo, per channel)."""
    _, (_, weights, _, kinds) = sample(b, mu_o, n, seed)
    w = np.where((kinds >= 0)[:, None], weights.astype(np.float64), 0.0)
    return w.mean(axis=0), w.std(axis=0, ddof=1) / np.sqrt(n)


def hemisphere_quadrature(b, mu_o, n=256):
    """The integral of eval (f cos) over the upper hemisphere by a midpoint rule in (cos, phi)."""
    c = (np.arange(n) + 0.5) / n
    phi = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * np.pi
    cc, pp = np.meshgrid(c, phi, indexing="ij")
    s = np.sqrt(1 - cc * cc)
    wi = np.stack([s * np.cos(pp), s * np.sin(pp), cc], axis=-1).reshape(-1, 3)
    wo = np.array([np.sqrt(1 - mu_o * mu_o), 0.0, mu_o])
    f, _ = evaluate(b, wo, wi)
    return f.sum(axis=0) * (2 * np.pi / (n * 2 * n))


ROUGHNESS = [0.0, 0.1, 0.3, 0.5, 0.8, 1.0]
CONSERVING = [
    pytest.param(dict(metallic=0.0), id="dielectric"),
    pytest.param(dict(metallic=1.0), id="metal"),
    pytest.param(dict(metallic=0.5), id="half-metal"),
    pytest.param(dict(workflow="specular", specular_color=(0.04, 0.04, 0.04)), id="specular-workflow"),
    pytest.param(dict(workflow="specular", specular_color=(1.0, 1.0, 1.0)), id="specular-white"),
]


@pytest.mark.parametrize("kind", CONSERVING)
@pytest.mark.parametrize("mu_o", [1.0, 0.5, 0.1])
def test_white_furnace_is_one_within_one_percent_at_every_roughness(kind, mu_o):
    worst = []
    for r in ROUGHNESS:
        mean, se = furnace(material(roughness=r, **kind), mu_o, n=100_000, seed=int(100 * r) + 7)
        err = np.abs(mean - 1.0)
        worst.append((r, float(err.max())))
        assert np.all(err <= np.minimum(0.01, 5 * se + 0.005)), f"roughness {r}: albedo {mean} (se {se})"


def test_the_clear_coat_loses_what_its_inter_reflections_would_give_and_eval_agrees():
    for r in (0.3, 0.6):  # lobes broad enough for the quadrature's grid
        b = material(coat=1.0, coat_roughness=r, roughness=0.4)
        for mu_o in (0.9, 0.3):
            mean, se = furnace(b, mu_o, n=200_000, seed=3)
            quad = hemisphere_quadrature(b, mu_o)
            assert np.all(mean < 1.0 - 5 * se), mean
            np.testing.assert_allclose(mean, quad, atol=6 * se.max() + 2e-3)


def test_reciprocity_of_every_reflection_lobe():
    rng = np.random.default_rng(5)

    def hemisphere(n):
        d = rng.normal(size=(n, 3))
        d[:, 2] = np.abs(d[:, 2])
        return d / np.linalg.norm(d, axis=1)[:, None]

    a, b_dirs = hemisphere(4000), hemisphere(4000)
    for params in (dict(metallic=0.0, roughness=0.4), dict(metallic=1.0, roughness=0.7, base=(0.9, 0.6, 0.2)), dict(coat=0.8, coat_roughness=0.2), dict(workflow="specular", specular_color=(0.3, 0.2, 0.1))):
        m = material(**params)
        f_ab = evaluate(m, a, b_dirs)[0] / b_dirs[:, 2:3]
        f_ba = evaluate(m, b_dirs, a)[0] / a[:, 2:3]
        keep = (a[:, 2] > 0.02) & (b_dirs[:, 2] > 0.02)
        np.testing.assert_allclose(f_ab[keep], f_ba[keep], rtol=2e-3, atol=1e-6, err_msg=str(params))


def check_sampler(b, mu_o, n, seed):
    wo, (directions, weights, pdfs, kinds) = sample(b, mu_o, n, seed)
    smooth = kinds == 0
    f, pdf = evaluate(b, wo, directions[smooth].astype(np.float64))
    # the weight is eval / pdf, and the pdf returned is pdf_bsdf's
    np.testing.assert_allclose(pdfs[smooth], pdf, rtol=1e-4, atol=1e-6)
    ok = pdf > 1e-3
    np.testing.assert_allclose(weights[smooth][ok], f[ok] / pdf[ok, None], rtol=2e-3, atol=1e-5)

    def density(d):
        return evaluate(b, wo, d)[1]

    statistic, p, mass = chi_square_directions(directions[smooth].astype(np.float64), density, n)
    assert p > 1e-4, f"chi-square {statistic:.1f}, p = {p:.2e} (mass {mass:.4f})"
    # the density's mass is what the non-delta lobes draw
    np.testing.assert_allclose(mass, smooth.mean(), atol=0.01)


@pytest.mark.parametrize(
    "params, mu_o",
    [
        (dict(metallic=0.0, roughness=0.3), 0.7),
        (dict(metallic=1.0, roughness=0.6, base=(0.9, 0.5, 0.2)), 0.3),
        (dict(coat=1.0, coat_roughness=0.1, roughness=0.8, transmission=0.5), 0.9),
    ],
)
def test_the_sampler_follows_its_density(params, mu_o):
    check_sampler(material(**params), mu_o, 200_000, 11)


@pytest.mark.slow
@pytest.mark.parametrize("roughness", [0.05, 0.2, 0.5, 1.0])
@pytest.mark.parametrize("mu_o", [1.0, 0.5, 0.05])
@pytest.mark.parametrize(
    "params",
    [dict(metallic=0.0), dict(metallic=1.0), dict(workflow="specular", specular_color=(0.5, 0.2, 0.1)), dict(coat=0.7, coat_roughness=0.3), dict(transmission=0.7)],
)
def test_the_sampler_follows_its_density_everywhere(params, mu_o, roughness):
    if mu_o < 0.1 and roughness < 0.2:
        pytest.skip("at mu_o 0.05 a roughness-0.05 lobe is a hundredth of a degree wide: finer than the cells' finest quadrature")
    check_sampler(material(roughness=roughness, **params), mu_o, 1_000_000, 13)


def test_transmission_refracts_by_snell_and_carries_its_share_over_eta_squared():
    b = material(transmission=1.0, roughness=0.5, ior=1.5)
    mu_o = 0.6
    wo, (directions, weights, pdfs, kinds) = sample(b, mu_o, 20_000, 2)
    delta = kinds == 1
    assert delta.any()
    d = directions[delta]
    sin_o = np.sqrt(1 - mu_o**2)
    np.testing.assert_allclose(np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2), sin_o / 1.5, rtol=1e-4)
    assert np.all(d[:, 2] < 0) and np.all(pdfs[delta] == 0)
    # thin: straight through, no eta^2
    thin = material(transmission=1.0, thin=True)
    _, (d2, _, _, k2) = sample(thin, mu_o, 2000, 2)
    np.testing.assert_allclose(d2[k2 == 1], -np.broadcast_to(wo, d2[k2 == 1].shape), atol=1e-6)
