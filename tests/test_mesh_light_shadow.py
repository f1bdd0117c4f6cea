"""A floor lit by an emissive mesh: next-event shadow rays must not stop at the light's own triangle.

The shadow ray starts at a point offset from the floor; measured from the unoffset
point, its length reached the light's surface once the offset's share along the
ray outgrew the stop-short margin, and floor points away from the light went dark.
The expected radiance is a Gauss-Legendre quadrature of the quad's form factor.
"""

import numpy as np
import pytest

import warpmedia as wm
from render_scenes import quad_mesh

LIGHT_CENTER = np.array([0.0, 1.2, 0.0])
LIGHT_HALF = 0.5
EMISSION = np.array([2.0, 0.5, 2.0])
ALBEDO = 0.5


def expected_radiance(p, order=24):
    """albedo / pi * integral over the downward-facing quad of L cos_floor cos_light / r^2."""
    x, w = np.polynomial.legendre.leggauss(order)
    u, v = np.meshgrid(x * LIGHT_HALF, x * LIGHT_HALF, indexing="ij")
    weight = np.outer(w, w) * LIGHT_HALF**2
    q = np.stack([LIGHT_CENTER[0] + u, np.full_like(u, LIGHT_CENTER[1]), LIGHT_CENTER[2] + v], axis=-1)
    r = q - p
    r2 = np.sum(r * r, axis=-1)
    cos_floor = r[..., 1] / np.sqrt(r2)
    cos_light = r[..., 1] / np.sqrt(r2)  # the light faces straight down
    irradiance = np.sum(weight * cos_floor * cos_light / r2)
    return EMISSION * irradiance * ALBEDO / np.pi


@pytest.mark.parametrize("z", [0.0, 1.0, 2.0, 3.0])
def test_a_mesh_light_lights_floor_points_far_from_it(z):
    floor = quad_mesh([0, 0, 0], [6, 0, 0], [0, 0, -6], albedo=(ALBEDO,) * 3)
    light = quad_mesh(LIGHT_CENTER, [0, 0, -LIGHT_HALF], [LIGHT_HALF, 0, 0], albedo=(0, 0, 0), emission=EMISSION)
    target = np.array([0.0, 0.0, z])
    # a narrow camera straight above the point: every pixel sees the floor within 1.3 mm of it
    cam = wm.Camera.look_at(target + [0.0, 0.6, 0.0], target, up=(0.0, 0.0, -1.0), fov_x_deg=0.25, resolution=(4, 4))
    image = wm.render(wm.Scene(camera=cam, meshes=[floor, light]), spp=256, max_depth=1, seed=3, threads=1)
    pixels = image.reshape(-1, 3)
    mean = pixels.mean(axis=0)
    se = pixels.std(axis=0, ddof=1) / np.sqrt(len(pixels))  # the pixels are independent estimates of ~one point
    expected = expected_radiance(target)
    # 4 standard errors, and 1% for the 1.3 mm the pixels see around the point
    assert np.all(np.abs(mean - expected) <= 4.0 * se + 0.01 * expected), (z, mean, se, expected)
