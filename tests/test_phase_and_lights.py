"""Henyey-Greenstein and the light-point samplers, against closed forms and quadrature."""

import numpy as np
import pytest
import warp as wp
from scipy import integrate, stats

import warpmedia.sampling as ws


@wp.kernel
def hg_kernel(g: float, seed: int, wi: wp.vec3, out_cos: wp.array(dtype=float), out_pdf: wp.array(dtype=float)):
    i = wp.tid()
    rng = wp.rand_init(seed, i)
    wo = ws.hg_sample(wi, g, wp.randf(rng), wp.randf(rng))
    c = wp.dot(wi, wo)
    out_cos[i] = c
    out_pdf[i] = ws.hg_eval(c, g)


@wp.kernel
def hg_eval_kernel(g: float, cos_t: wp.array(dtype=float), out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = ws.hg_eval(cos_t[i], g)


def hg_values(g, c, device):
    out = wp.zeros(len(c), dtype=float, device=device)
    wp.launch(hg_eval_kernel, dim=len(c), inputs=[g, wp.array(c.astype(np.float32), device=device), out], device=device)
    return out.numpy().astype(np.float64)


@pytest.mark.parametrize("g", [-0.9, -0.3, 0.0, 0.5, 0.95])
def test_hg_is_normalised_and_sampled_by_its_own_density(g, device):
    c = np.linspace(-1, 1, 200001)
    total = 2 * np.pi * integrate.simpson(hg_values(g, c, device), x=c)
    assert abs(total - 1) < 1e-4
    n = 200_000
    cos_out = wp.zeros(n, dtype=float, device=device)
    pdf_out = wp.zeros(n, dtype=float, device=device)
    wi = wp.vec3(0.267261, 0.534522, 0.801784)
    wp.launch(hg_kernel, dim=n, inputs=[g, 11, wi, cos_out, pdf_out], device=device)
    samples = cos_out.numpy().astype(np.float64)
    # the CDF of the cosine is 2 pi times the integral of HG, in closed form
    def cdf(x):
        if abs(g) < 1e-3:
            return (x + 1) / 2
        return (1 - g * g) / (2 * g) * (1 / np.sqrt(1 + g * g - 2 * g * x) - 1 / (1 + g))
    assert stats.kstest(samples, np.vectorize(cdf)).pvalue > 1e-3
    # the mean cosine of HG is g
    assert abs(samples.mean() - g) < 6 * samples.std() / np.sqrt(n)


@wp.kernel
def area_kernel(kind: int, seed: int, out_p: wp.array(dtype=wp.vec3), out_n: wp.array(dtype=wp.vec3), out_pdf: wp.array(dtype=float),
                points: wp.array(dtype=wp.vec3), indices: wp.array(dtype=wp.int32), cdf: wp.array(dtype=float)):
    i = wp.tid()
    rng = wp.rand_init(seed, i)
    u1 = wp.randf(rng)
    u2 = wp.randf(rng)
    u3 = wp.randf(rng)
    s = ws.AreaSample()
    if kind == 0:
        s = ws.sample_rect(wp.vec3(1.0, 2.0, 3.0), wp.vec3(2.0, 0.0, 0.0), wp.vec3(0.0, 0.5, 0.0), wp.vec3(0.0, 0.0, -1.0), u1, u2)
    elif kind == 1:
        s = ws.sample_disk(wp.vec3(0.0, 1.0, 0.0), wp.vec3(0.0, -1.0, 0.0), 0.75, u1, u2)
    elif kind == 2:
        s = ws.sample_sphere(wp.vec3(0.5, 0.0, 0.0), 2.0, u1, u2)
    elif kind == 3:
        s = ws.sample_triangle(wp.vec3(0.0, 0.0, 0.0), wp.vec3(2.0, 0.0, 0.0), wp.vec3(0.0, 1.0, 0.0), u1, u2)
    else:
        s = ws.sample_mesh(points, indices, cdf, 0, 2, 3.0, u3, u1, u2)
    out_p[i] = s.position
    out_n[i] = s.normal
    out_pdf[i] = s.pdf


def area_samples(kind, device, n=200_000):
    # a two-triangle mesh: areas 1 and 2 (total 3)
    points = wp.array(np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [5, 0, 0], [7, 0, 0], [5, 2, 0]], dtype=np.float32), dtype=wp.vec3, device=device)
    indices = wp.array(np.array([0, 1, 2, 3, 4, 5], dtype=np.int32), device=device)
    cdf = wp.array(np.array([1 / 3, 1.0], dtype=np.float32), device=device)
    p = wp.zeros(n, dtype=wp.vec3, device=device)
    nn = wp.zeros(n, dtype=wp.vec3, device=device)
    pdf = wp.zeros(n, dtype=float, device=device)
    wp.launch(area_kernel, dim=n, inputs=[kind, 3, p, nn, pdf, points, indices, cdf], device=device)
    return p.numpy().astype(np.float64), nn.numpy(), pdf.numpy()


def test_rect_is_uniform_with_area_pdf(device):
    p, n, pdf = area_samples(0, device)
    np.testing.assert_allclose(pdf, 1 / (4 * 2 * 0.5), rtol=1e-6)
    assert np.all(np.abs(p[:, 0] - 1) <= 2 + 1e-6) and np.all(np.abs(p[:, 1] - 2) <= 0.5 + 1e-6)
    assert np.allclose(p[:, 2], 3) and np.allclose(n, [0, 0, -1])
    assert stats.kstest((p[:, 0] + 1) / 4, "uniform").pvalue > 1e-3


def test_disk_is_uniform_with_area_pdf(device):
    p, n, pdf = area_samples(1, device)
    np.testing.assert_allclose(pdf, 1 / (np.pi * 0.75**2), rtol=1e-6)
    r = np.hypot(p[:, 0], p[:, 2])
    assert np.allclose(p[:, 1], 1) and r.max() <= 0.75 + 1e-6
    # uniform on a disk: (r / R)^2 is uniform
    assert stats.kstest((r / 0.75) ** 2, "uniform").pvalue > 1e-3


def test_sphere_is_uniform_with_area_pdf(device):
    p, n, pdf = area_samples(2, device)
    np.testing.assert_allclose(pdf, 1 / (4 * np.pi * 4.0), rtol=1e-6)
    d = p - [0.5, 0, 0]
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 2.0, rtol=1e-5)
    np.testing.assert_allclose(n, d / 2.0, atol=1e-5)
    # Archimedes: the height along any axis is uniform
    assert stats.kstest((d[:, 1] / 2 + 1) / 2, "uniform").pvalue > 1e-3


def test_triangle_is_uniform_with_area_pdf(device):
    p, n, pdf = area_samples(3, device)
    np.testing.assert_allclose(pdf, 1.0, rtol=1e-6)
    assert np.allclose(n, [0, 0, 1])
    assert np.all(p[:, 0] >= -1e-6) and np.all(p[:, 1] >= -1e-6) and np.all(p[:, 0] / 2 + p[:, 1] <= 1 + 1e-6)
    # the centroid of a uniform triangle
    assert np.allclose(p.mean(axis=0), [2 / 3, 1 / 3, 0], atol=6 * p.std(axis=0).max() / np.sqrt(len(p)))


def test_mesh_picks_triangles_by_area(device):
    p, n, pdf = area_samples(4, device)
    np.testing.assert_allclose(pdf, 1 / 3, rtol=1e-6)
    second = p[:, 0] >= 5
    k = second.sum()
    assert abs(k / len(p) - 2 / 3) < 6 * np.sqrt(2 / 9 / len(p))
