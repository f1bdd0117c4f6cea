"""Small scenes for the renderer tests, built with the Scene API."""

import os
import sys

import numpy as np

import warpmedia as wm

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "scenes"))
import make_gallery  # noqa: E402


def box_mesh(lo, hi, **kwargs):
    """An axis-aligned box with outward-facing triangles."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    t = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    return wm.Mesh(vertices=v, triangles=t, **kwargs)


def quad_mesh(center, axis_u, axis_v, **kwargs):
    """A quad whose front faces along axis_u x axis_v."""
    c, u, v = (np.asarray(a, float) for a in (center, axis_u, axis_v))
    verts = [c - u - v, c + u - v, c + u + v, c - u + v]
    return wm.Mesh(vertices=verts, triangles=[[0, 1, 2], [0, 2, 3]], **kwargs)


def icosphere(radius=1.0, subdivisions=2, inward=False, **kwargs):
    verts, faces = make_gallery.icosphere(subdivisions)
    tri = np.array(faces)
    if inward:
        tri = tri[:, ::-1]
    return wm.Mesh(vertices=verts * radius, triangles=tri, **kwargs)
