"""Small scenes for the renderer tests, built with the Scene API."""

import numpy as np

import warpmedia as wm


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
    t = (1 + 5**0.5) / 2
    v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
         [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    for _ in range(subdivisions):
        cache, faces = {}, []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            faces += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        f = faces
    tri = np.array(f)
    if inward:
        tri = tri[:, ::-1]
    return wm.Mesh(vertices=np.array(verts) * radius, triangles=tri, **kwargs)
