"""The GGX lobe's directional albedo tables, computed once on the host for the surface model's energy terms.

The surface model (``kernels/bsdf.py``) keeps its energy with three terms that
need the GGX single-scattering lobe's directional albedo E(mu, roughness): a
Kulla-Conty multiple-scattering lobe, the coupling of the diffuse base under
the specular layer (Kelemen et al.'s 1 - E(mu_o))(1 - E(mu_i)) / (1 - E_avg)),
and the clear coat's transmission. Schlick's Fresnel is linear in F0 and F90,
so two tables cover every colour: E1 (Fresnel 1) and E5 (the weight of
(1 - cos)^5), with their cosine-weighted hemispherical means A1 and A5.

Each entry is the integral over the visible-normal distribution's own sampling
domain (a change of variables that stays smooth however sharp the lobe is):
E = integral over [0,1]^2 of F(wo.h) G2/G1(wo) du1 du2, with a midpoint rule of
TABLE_QUADRATURE^2 points. The layout of the flat float32 array is E1, E5
(TABLE_MU x TABLE_ROUGHNESS each, mu fastest), then A1 and A5 (TABLE_ROUGHNESS each).
"""

import functools
import os

import numpy as np

TABLE_MU = 33  # cos(theta_o) = x^2 for x evenly from 0 to 1: E changes fastest at grazing angles
TABLE_ROUGHNESS = 33  # roughness (alpha = roughness^2) from 0 to 1
TABLE_QUADRATURE = 128
# the smallest GGX alpha the kernels use (roughness 0.0316): below it the lobe is a mirror in float32
ALPHA_MIN = 1.0e-3
MU_MIN = 1.0e-4


def ggx_lambda(z, alpha):
    z = np.clip(z, 1e-9, 1.0)
    tan2 = (1.0 - z * z) / (z * z)
    return 0.5 * (np.sqrt(1.0 + alpha * alpha * tan2) - 1.0)


def vndf_half_vectors(wo, alpha, u1, u2):
    """Half vectors of the GGX visible-normal distribution (Dupuy and Benyoub's spherical caps), as the kernels draw them."""
    s = np.stack([alpha * wo[0], alpha * wo[1], wo[2]])
    s = s / np.linalg.norm(s, axis=0)
    phi = 2.0 * np.pi * u1
    z = (1.0 - u2) * (1.0 + s[2]) - s[2]
    sin_t = np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0))
    c = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), z])
    h = c + s[:, None]
    h = np.stack([alpha * h[0], alpha * h[1], np.maximum(h[2], 0.0)])
    return h / np.maximum(np.linalg.norm(h, axis=0), 1e-30)


def directional_albedo(mu, alpha, n=TABLE_QUADRATURE):
    """(E1, E5) of the GGX lobe at cos(theta_o) = mu: Fresnel 1, and the (1 - wo.h)^5 weight."""
    mu = max(float(mu), MU_MIN)
    wo = np.array([np.sqrt(1.0 - mu * mu), 0.0, mu])
    g = (np.arange(n) + 0.5) / n
    u1, u2 = (a.ravel() for a in np.meshgrid(g, g))
    h = vndf_half_vectors(wo, alpha, u1, u2)
    cos_d = np.clip(wo @ h, 0.0, 1.0)
    wi = 2.0 * cos_d * h - wo[:, None]
    lo, li = ggx_lambda(mu, alpha), ggx_lambda(wi[2], alpha)
    weight = np.where(wi[2] > 0, (1.0 + lo) / (1.0 + lo + li), 0.0)
    return float(weight.mean()), float((weight * (1.0 - cos_d) ** 5).mean())


TABLE_FILE = os.path.join(os.path.dirname(__file__), "ggx_albedo.npy")


@functools.lru_cache(maxsize=1)
def albedo_table():
    """The flat float32 table of E1, E5, A1 and A5: the file shipped beside this module (``compute_albedo_table``'s output)."""
    if os.path.isfile(TABLE_FILE):
        return np.load(TABLE_FILE)
    return compute_albedo_table()


def compute_albedo_table():
    """The table computed (a few seconds); ``python -m warpmedia.device.microfacet`` writes TABLE_FILE."""
    mus = np.linspace(0.0, 1.0, TABLE_MU) ** 2
    roughness = np.linspace(0.0, 1.0, TABLE_ROUGHNESS)
    e1 = np.zeros((TABLE_ROUGHNESS, TABLE_MU))
    e5 = np.zeros((TABLE_ROUGHNESS, TABLE_MU))
    for j, r in enumerate(roughness):
        alpha = max(r * r, ALPHA_MIN)
        for i, mu in enumerate(mus):
            e1[j, i], e5[j, i] = directional_albedo(mu, alpha)
    # A = 2 integral of E(mu) mu dmu = 4 integral of E x^3 dx (mu = x^2), by Simpson's rule over the nodes
    x = np.sqrt(mus)
    weights = np.where(np.arange(TABLE_MU) % 2 == 1, 4.0, 2.0) / (3.0 * (TABLE_MU - 1))
    weights[[0, -1]] = 1.0 / (3.0 * (TABLE_MU - 1))
    a1 = 4.0 * (e1 * x**3) @ weights
    a5 = 4.0 * (e5 * x**3) @ weights
    return np.concatenate([e1.ravel(), e5.ravel(), a1, a5]).astype(np.float32)


if __name__ == "__main__":
    np.save(TABLE_FILE, compute_albedo_table())
