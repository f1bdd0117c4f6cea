"""Renders of the surface model against independent quadratures, and Lambert surfaces unchanged by it.

A large plane under a uniform dome of radiance 1, seen from one direction
(a narrow camera at max_depth 1): each pixel is the plane's directional albedo
at that viewing angle. The reference integrates the GGX lobe (D, height-correlated
G2, Schlick's Fresnel) over the hemisphere in NumPy, on a grid in (theta, phi),
with the Kulla-Conty term and, for the dielectric, the coupled Lambert base
(which returns (1 - E) x albedo exactly): no table and no sampling of the renderer's.
The tolerance is 6 standard errors of 8 seeds plus 1% for the albedo tables'
interpolation in the kernels.
"""

import numpy as np
import pytest
from render_stats import assert_within, seeds_mean_and_error

import warpmedia as wm


def ggx_albedo_quadrature(mu_o, alpha, f0, f90, n=600):
    """(E_ss per channel with Schlick(f0, f90), E1 with Fresnel 1) of the GGX lobe at cos(theta_o) = mu_o."""
    theta = (np.arange(n) + 0.5) / n * (np.pi / 2)
    phi = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * np.pi
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    wi = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], axis=-1)
    wo = np.array([np.sqrt(1 - mu_o**2), 0.0, mu_o])
    h = wi + wo
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    a2 = alpha * alpha
    d = a2 / (np.pi * (h[..., 2] ** 2 * (a2 - 1) + 1) ** 2)

    def lam(z):
        return 0.5 * (np.sqrt(1 + a2 * (1 - z * z) / (z * z)) - 1)

    g2 = 1 / (1 + lam(mu_o) + lam(wi[..., 2]))
    base = d * g2 / (4 * mu_o) * np.sin(tt) * (np.pi / 2 / n) * (2 * np.pi / (2 * n))
    s = (1 - np.clip(h @ wo, 0, 1)) ** 5
    e1 = base.sum()
    e5 = (base * s).sum()
    return np.asarray(f0) * e1 + (np.asarray(f90) - np.asarray(f0)) * e5, e1


def kulla_conty(mu_o, alpha, f0, f90):
    """The multiple-scattering lobe's albedo at mu_o: F_ms (1 - E1(mu_o)), with E1 and its mean by quadrature."""
    _, e1 = ggx_albedo_quadrature(mu_o, alpha, f0, f90)
    mus = (np.arange(64) + 0.5) / 64
    a1 = 2 * np.mean([ggx_albedo_quadrature(m, alpha, 1.0, 1.0, n=200)[1] * m for m in mus])
    f_avg = np.asarray(f0) + (np.asarray(f90) - np.asarray(f0)) / 21
    return f_avg**2 * a1 / (1 - f_avg * (1 - a1)) * (1 - e1)


def plane_under_dome(surface, albedo, mu_o):
    """A 40-unit plane at y = 0 under a uniform dome, seen at cos(theta) = mu_o by a 2x2 camera of 0.02 degrees.

    (Larger planes put float32 hit points below the surface by more than the ray offset at grazing views.)
    """
    s = 20.0
    plane = wm.Mesh([[-s, 0, -s], [s, 0, -s], [s, 0, s], [-s, 0, s]], [[0, 2, 1], [0, 3, 2]], albedo=albedo)
    plane.surface = surface
    theta = np.arccos(mu_o)
    eye = np.array([0.0, np.cos(theta), np.sin(theta)]) * 2.0
    cam = wm.Camera.look_at(eye, [0, 0, 0], fov_x_deg=0.02, resolution=(2, 2))
    return wm.Scene(camera=cam, meshes=[plane], dome_lights=[wm.DomeLight(radiance=np.ones(3))])


@pytest.mark.parametrize("mu_o", [0.9, 0.4])
def test_a_rough_conductor_under_a_uniform_dome_matches_quadrature(mu_o):
    base, roughness = np.array([0.9, 0.6, 0.3]), 0.5
    surface = wm.SurfaceModel(specular=True, metallic=1.0, roughness=roughness)
    alpha = roughness**2
    e_ss, _ = ggx_albedo_quadrature(mu_o, alpha, base, np.ones(3))
    reference = e_ss + kulla_conty(mu_o, alpha, base, np.ones(3))
    mean, se = seeds_mean_and_error(plane_under_dome(surface, base, mu_o), range(8), 64, max_depth=1)
    assert_within(mean, np.broadcast_to(reference, mean.shape), se, sigmas=6.0, rel=0.01, what=f"conductor at mu_o {mu_o}")


@pytest.mark.parametrize("mu_o", [0.9, 0.4])
def test_a_dielectric_plane_under_a_uniform_dome_matches_quadrature(mu_o):
    base, roughness, ior = np.full(3, 0.5), 0.3, 1.5
    surface = wm.SurfaceModel(specular=True, metallic=0.0, roughness=roughness, ior=ior)
    alpha = roughness**2
    f0 = ((1 - ior) / (1 + ior)) ** 2 * np.ones(3)
    e_ss, _ = ggx_albedo_quadrature(mu_o, alpha, f0, np.ones(3))
    layer = e_ss + kulla_conty(mu_o, alpha, f0, np.ones(3))
    reference = layer + (1 - layer) * base  # the coupled Lambert base returns (1 - E(mu_o)) x its albedo
    mean, se = seeds_mean_and_error(plane_under_dome(surface, base, mu_o), range(8), 64, max_depth=1)
    assert_within(mean, np.broadcast_to(reference, mean.shape), se, sigmas=6.0, rel=0.01, what=f"dielectric at mu_o {mu_o}")


def test_a_white_furnace_plane_at_depth_four_returns_the_dome():
    """The dielectric over a white base conserves energy: under a dome of 1 it is 1 (paths of every length up to 4)."""
    surface = wm.SurfaceModel(specular=True, metallic=0.0, roughness=0.6)
    mean, se = seeds_mean_and_error(plane_under_dome(surface, np.ones(3), 0.7), range(8), 32, max_depth=4)
    assert_within(mean, np.ones_like(mean), se, sigmas=6.0, rel=0.01, what="white furnace")


def test_a_lambert_mesh_renders_bit_identically_with_or_without_a_lambert_surface_model():
    """Mesh.surface None and SurfaceModel(specular=False) are the Lambert surface of before: the same bits."""
    cam = wm.Camera.look_at([0, 1.0, 3.0], [0, 0, 0], resolution=(8, 6))
    images = []
    for surface in (None, wm.SurfaceModel()):
        floor = wm.Mesh([[-2, 0, -2], [2, 0, -2], [2, 0, 2], [-2, 0, 2]], [[0, 2, 1], [0, 3, 2]], albedo=(0.8, 0.7, 0.6))
        floor.surface = surface
        scene = wm.Scene(camera=cam, meshes=[floor], lights=[wm.SphereLight([0, 1.5, 0], 0.2, [20, 20, 20])], dome_lights=[wm.DomeLight(radiance=np.full(3, 0.2))])
        images.append(wm.render(scene, spp=4, max_depth=3, seed=2))
    np.testing.assert_array_equal(images[0], images[1])


@pytest.mark.parametrize("toward", [1.0, -1.0])
def test_a_tangent_space_normal_map_tilts_the_shading_normal_along_the_uv_tangent(tmp_path, toward):
    """A one-texel normal map of (sin t, 0, cos t): the plane shades as if tilted by t toward +s (its uv's +x).

    The layered model with no specular layer is Lambert, and a delta light has no noise: pixel =
    albedo / pi x E x (n . L) with n the texel's normal, 8-bit quantised, in the frame (dp/ds, dp/dt, front).
    """
    oiio = pytest.importorskip("OpenImageIO")
    tilt = np.radians(30.0)
    code = np.round((np.array([np.sin(tilt), 0.0, np.cos(tilt)]) + 1.0) / 2.0 * 255.0)
    buf = oiio.ImageBuf(oiio.ImageSpec(1, 1, 3, oiio.UINT8))
    buf.set_pixels(oiio.ROI(0, 1, 0, 1), code.astype(np.uint8).reshape(1, 1, 3))
    assert buf.write(str(tmp_path / "n.png"))
    s = 2.0
    plane = wm.Mesh([[-s, 0, -s], [s, 0, -s], [s, 0, s], [-s, 0, s]], [[0, 2, 1], [0, 3, 2]], albedo=(0.5, 0.5, 0.5))
    plane.uvs = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])  # s along +x, t along +z
    plane.uv_indices = plane.triangles.copy()
    plane.textures = {"normal": wm.Texture(file=str(tmp_path / "n.png"), source_color_space="raw", wrap_s="repeat", wrap_t="repeat", scale=np.array([2.0, 2.0, 2.0, 1.0]), bias=np.array([-1.0, -1.0, -1.0, 0.0]))}
    plane.surface = wm.SurfaceModel(specular=True, specular_color=np.zeros(3))
    light_dir = np.array([toward * np.sin(np.radians(40.0)), np.cos(np.radians(40.0)), 0.0])
    cam = wm.Camera.look_at([0, 3.0, 0.001], [0, 0, 0], fov_x_deg=1.0, resolution=(2, 2))
    scene = wm.Scene(camera=cam, meshes=[plane], lights=[wm.DistantLight(-light_dir, np.full(3, 2.0), angle_deg=0.0)])
    image = wm.render(scene, spp=4, max_depth=1)
    n = code / 255.0 * 2.0 - 1.0
    n = n / np.linalg.norm(n)
    world_n = np.array([n[0], n[2], n[1]])  # tangent +x, front +y, bitangent +z
    expected = 0.5 / np.pi * 2.0 * max(world_n @ light_dir, 0.0)
    np.testing.assert_allclose(image, expected, rtol=2e-4)
