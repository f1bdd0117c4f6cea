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


def plane_in_an_emitting_box(surface, albedo, mu_o):
    """plane_under_dome's plane and camera inside a box whose inner faces emit 1: the same uniform light from
    every direction above the plane, but from a mesh light that next-event estimation samples (no dome)."""
    scene = plane_under_dome(surface, albedo, mu_o)
    h = 200.0
    corners = np.array([[x, y, z] for x in (-h, h) for y in (-1.0, h) for z in (-h, h)])  # index 4x + 2y + z
    # the ceiling and four walls, each quad's triangles wound so that their front faces point into the box
    quads = [(2, 6, 7, 3), (0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 6, 2), (1, 5, 7, 3)]
    triangles = []
    for a, b, c, d in quads:
        for tri in ((a, b, c), (a, c, d)):
            p0, p1, p2 = corners[list(tri)]
            inward = -(p0 + p1 + p2) / 3.0 + np.array([0.0, h / 2, 0.0])
            triangles.append(tri if np.dot(np.cross(p1 - p0, p2 - p0), inward) > 0 else tri[::-1])
    box = wm.Mesh(corners, triangles, albedo=(0.0, 0.0, 0.0), emission=(1.0, 1.0, 1.0), name="emitting box")
    return wm.Scene(camera=scene.camera, meshes=[scene.meshes[0], box])


@pytest.mark.parametrize("mu_o", [0.9, 0.4])
def test_a_rough_conductor_under_a_uniform_dome_matches_quadrature(mu_o):
    base, roughness = np.array([0.9, 0.6, 0.3]), 0.5
    surface = wm.SurfaceModel(specular=True, metallic=1.0, roughness=roughness)
    alpha = roughness**2
    e_ss, _ = ggx_albedo_quadrature(mu_o, alpha, base, np.ones(3))
    reference = e_ss + kulla_conty(mu_o, alpha, base, np.ones(3))
    mean, se = seeds_mean_and_error(plane_under_dome(surface, base, mu_o), range(8), 64, max_depth=1)
    assert_within(mean, np.broadcast_to(reference, mean.shape), se, sigmas=6.0, rel=0.01, what=f"conductor at mu_o {mu_o}")


# roughness 0.3: MIS of the light's and the BSDF's samples at the camera hit; 0.6: a broad, weak layer
# (kernels/bsdf.py: is_broad), which without a dome is shaded by next-event estimation alone
@pytest.mark.parametrize("lit_by", [plane_under_dome, plane_in_an_emitting_box])
@pytest.mark.parametrize("roughness", [0.3, 0.6])
@pytest.mark.parametrize("mu_o", [0.9, 0.4])
def test_a_dielectric_plane_under_uniform_light_matches_quadrature(mu_o, roughness, lit_by):
    base, ior = np.full(3, 0.5), 1.5
    surface = wm.SurfaceModel(specular=True, metallic=0.0, roughness=roughness, ior=ior)
    alpha = roughness**2
    f0 = ((1 - ior) / (1 + ior)) ** 2 * np.ones(3)
    e_ss, _ = ggx_albedo_quadrature(mu_o, alpha, f0, np.ones(3))
    layer = e_ss + kulla_conty(mu_o, alpha, f0, np.ones(3))
    reference = layer + (1 - layer) * base  # the coupled Lambert base returns (1 - E(mu_o)) x its albedo
    mean, se = seeds_mean_and_error(lit_by(surface, base, mu_o), range(8), 64, max_depth=1)
    assert_within(mean, np.broadcast_to(reference, mean.shape), se, sigmas=6.0, rel=0.01, what=f"dielectric of roughness {roughness} at mu_o {mu_o}, {lit_by.__name__}")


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


def rough_metal_under_a_light(mu_o, light_points, light_normal, radiance, f0, roughness, n=400):
    """The radiance a rough conductor at the origin (normal +y) reflects toward mu_o from a flat emitter,
    by quadrature over the emitter's area: sum of f cos_i L cos_l / r^2 dA, f with its Kulla-Conty term."""
    a, b, c = (np.asarray(p, dtype=np.float64) for p in light_points)  # a parallelogram a + s (b - a) + t (c - a)
    s = (np.arange(n) + 0.5) / n
    ss, tt = np.meshgrid(s, s, indexing="ij")
    p = a + ss[..., None] * (b - a) + tt[..., None] * (c - a)
    area = np.linalg.norm(np.cross(b - a, c - a)) / n**2
    r2 = (p**2).sum(-1)
    wi = p / np.sqrt(r2)[..., None]
    wi_local = wi[..., [0, 2, 1]]  # +y is the local z
    wo = np.array([np.sqrt(1 - mu_o**2), 0.0, mu_o])
    alpha = roughness**2
    h = wi_local + wo
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    a2 = alpha * alpha
    d = a2 / (np.pi * (h[..., 2] ** 2 * (a2 - 1) + 1) ** 2)

    def lam(z):
        return 0.5 * (np.sqrt(1 + a2 * (1 - z * z) / (z * z)) - 1)

    mu_i = wi_local[..., 2]
    g2 = 1 / (1 + lam(mu_o) + lam(mu_i))
    fresnel = f0 + (1 - f0) * ((1 - np.clip(h @ wo, 0, 1)) ** 5)[..., None]
    single = (d * g2 / (4 * mu_o))[..., None] * fresnel
    # Kulla-Conty: F_ms (1 - E1(mu_o)) (1 - E1(mu_i)) / (pi (1 - A1)) mu_i, E1 by quadrature on nodes, interpolated
    nodes = np.linspace(0.02, 1.0, 25)
    e1 = np.array([ggx_albedo_quadrature(m, alpha, 1.0, 1.0, n=200)[1] for m in nodes])
    a1 = 2 * np.trapezoid(e1 * nodes, nodes) + 2 * e1[0] * nodes[0] ** 2 / 2
    f_avg = f0 + (1 - f0) / 21
    f_ms = f_avg**2 * a1 / (1 - f_avg * (1 - a1))
    e_o = np.interp(mu_o, nodes, e1)
    multiple = f_ms * ((1 - e_o) * (1 - np.interp(mu_i, nodes, e1)) / (np.pi * (1 - a1)) * mu_i)[..., None]
    cos_l = np.clip(-(wi @ np.asarray(light_normal, dtype=np.float64)), 0, None)
    return ((single + multiple) * (radiance * cos_l / r2 * area)[..., None]).sum(axis=(0, 1))


@pytest.mark.parametrize("emitter", ["rect light", "mesh light"])
def test_a_rough_conductor_lit_by_an_area_or_mesh_light_matches_quadrature(emitter):
    """MIS between the light's sample and the BSDF's at a camera hit: the rect light (seen by first_visible_light)
    and an emissive quad (tri_light) near the mirror direction of a roughness-0.3 metal."""
    f0, roughness, mu_o = np.array([0.9, 0.6, 0.3]), 0.3, 0.6
    theta = np.arccos(mu_o)
    cx = -1.0 * np.tan(theta)  # the mirror direction meets the plane y = 1 here
    corners = [[cx - 0.3, 1.0, -0.3], [cx + 0.3, 1.0, -0.3], [cx - 0.3, 1.0, 0.3]]
    s = 2.0
    plane = wm.Mesh([[-s, 0, -s], [s, 0, -s], [s, 0, s], [-s, 0, s]], [[0, 2, 1], [0, 3, 2]], albedo=f0)
    plane.surface = wm.SurfaceModel(specular=True, metallic=1.0, roughness=roughness)
    eye = np.array([np.sin(theta), np.cos(theta), 0.0]) * 2.0
    cam = wm.Camera.look_at(eye, [0, 0, 0], up=(0, 0, 1), fov_x_deg=0.02, resolution=(2, 2))
    lights, meshes = [], [plane]
    if emitter == "rect light":
        lights = [wm.rect_light([cx, 1.0, 0.0], 0.6, 0.6, [0, -1, 0], [5.0, 5.0, 5.0])]
    else:
        quad = [[cx - 0.3, 1.0, -0.3], [cx + 0.3, 1.0, -0.3], [cx + 0.3, 1.0, 0.3], [cx - 0.3, 1.0, 0.3]]
        meshes.append(wm.Mesh(quad, [[0, 1, 2], [0, 2, 3]], albedo=(0, 0, 0), emission=(5.0, 5.0, 5.0)))  # front faces -y
    scene = wm.Scene(camera=cam, meshes=meshes, lights=lights)
    reference = rough_metal_under_a_light(mu_o, corners, [0, -1, 0], 5.0, f0, roughness)
    mean, se = seeds_mean_and_error(scene, range(8), 64, max_depth=1)
    assert_within(mean, np.broadcast_to(reference, mean.shape), se, sigmas=6.0, rel=0.01, what=emitter)
