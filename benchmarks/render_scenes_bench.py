"""Benchmark scenes built with the Scene API (the USD gallery has its own suite)."""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))

import warpmedia as wm  # noqa: E402
from render_scenes import icosphere, quad_mesh  # noqa: E402


def fog_scene(subdivisions=4, resolution=(160, 120), g=0.0):
    """A rect light in fog over a floor with two spheres: about 10k triangles at 4 subdivisions."""
    cam = wm.Camera.look_at([0, 1.5, 5], [0, 0.6, 0], fov_x_deg=50, resolution=resolution)
    floor = quad_mesh([0, 0, 0], [5, 0, 0], [0, 0, -5], albedo=(0.6, 0.6, 0.6))
    a = icosphere(0.6, subdivisions, albedo=(0.7, 0.4, 0.3))
    a.vertices += [-0.8, 0.6, 0.0]
    b = icosphere(0.5, subdivisions, albedo=(0.3, 0.5, 0.7))
    b.vertices += [0.9, 0.5, -0.6]
    light = wm.rect_light([0.0, 2.4, -0.3], 1.0, 1.0, [0.2, -1.0, 0.1], radiance=[15, 15, 15])
    return wm.Scene(camera=cam, meshes=[floor, a, b], lights=[light], media=[wm.Medium(0.05, 0.3, g)], global_medium=0)


def triangle_count(scene):
    return sum(len(m.triangles) for m in scene.meshes)


def big_mesh_scene(target_triangles):
    """A floor grid of about target_triangles triangles under a rect light in fog."""
    n = int(np.sqrt(target_triangles / 2)) + 1
    x = np.linspace(-5, 5, n)
    xx, zz = np.meshgrid(x, x)
    yy = 0.05 * np.sin(3 * xx) * np.cos(2 * zz)
    v = np.stack([xx, yy, zz], axis=-1).reshape(-1, 3)
    i = np.arange(n - 1)
    a = (i[:, None] * n + i[None, :]).reshape(-1)
    tris = np.concatenate([np.stack([a, a + n, a + 1], 1), np.stack([a + 1, a + n, a + n + 1], 1)])
    cam = wm.Camera.look_at([0, 2, 6], [0, 0, 0], fov_x_deg=50, resolution=(128, 96))
    light = wm.rect_light([0.0, 2.5, 0.0], 1.0, 1.0, [0, -1, 0], radiance=[10, 10, 10])
    return wm.Scene(camera=cam, meshes=[wm.Mesh(v, tris)], lights=[light], media=[wm.Medium(0.05, 0.2)], global_medium=0)
