"""The integrator core: the medium walk, free flight along it, and the technique dispatch built from the table.

The walk is checked against NumPy slab intersections of the same boxes: its
segments (media and ray parameters), its transmittance against the closed
form exp(-sum sigma_i l_i), and free flight through two media against the
analytic distribution of the flight's end (chi-square, fixed seed). The
dispatch by id is checked against each technique's own functions, named by
the technique, bit for bit.
"""

import numpy as np
import pytest
import warp as wp
from scipy import stats

import warpmedia as wm
import warpmedia.sampling as ws
from render_scenes import box_mesh, quad_mesh
from warpmedia.kernels import integrator, medium
from warpmedia.device.structs import SceneData
from warpmedia.device.upload import RAY_EPSILON
from warpmedia.renderer.renderer import Renderer

# two boxes of media in a global medium whose green channel is clear, and an opaque wall at x = WALL_X
BOX_A = (np.array([-3.0, -1.0, -1.0]), np.array([-1.0, 1.0, 1.0]))
BOX_B = (np.array([0.5, -1.0, -1.0]), np.array([2.5, 1.0, 1.0]))
WALL_X, WALL_HALF = 4.0, 5.0
SIGMA = {  # (sigma_a, sigma_s) per medium
    0: (np.array([0.6, 0.1, 1.5]), np.array([0.4, 0.4, 0.5])),  # box A
    1: (np.array([0.1, 0.5, 0.2]), np.array([0.1, 1.0, 0.5])),  # box B
    2: (np.array([0.1, 0.0, 0.05]), np.array([0.2, 0.0, 0.05])),  # the global medium
}
GLOBAL = 2


def sigma_t(m):
    return SIGMA[m][0] + SIGMA[m][1]


def walk_scene():
    media = [wm.Medium(SIGMA[m][0], SIGMA[m][1], g=0.3) for m in range(3)]
    meshes = [
        box_mesh(*BOX_A, interior_medium=0, name="box A"),
        box_mesh(*BOX_B, interior_medium=1, name="box B"),
        # faces -x, toward the boxes
        quad_mesh([WALL_X, 0.0, 0.0], [0.0, 0.0, WALL_HALF], [0.0, WALL_HALF, 0.0], albedo=(0.5, 0.5, 0.5), name="wall"),
    ]
    cam = wm.Camera.look_at([-6.0, 0.3, 0.2], [0.0, 0.0, 0.0], resolution=(8, 6))
    lights = [wm.PointLight([0.0, 3.0, 0.0], [1.0, 1.0, 1.0])]
    return wm.Scene(camera=cam, meshes=meshes, lights=lights, media=media, global_medium=GLOBAL)


@pytest.fixture(scope="module")
def renderer():
    # the renderer owns the arrays (and the BVH) that SceneData points to: it must outlive the launches
    return Renderer(walk_scene())


def box_span(lo, hi, o, d, t0, t1):
    """The part of [t0, t1] of o + t d inside the box, as (a, b) with b <= a when empty (NumPy, per row)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (lo - o) / d, (hi - o) / d
    near = np.where(d != 0, np.minimum(ta, tb), np.where((o >= lo) & (o <= hi), -np.inf, np.inf))
    far = np.where(d != 0, np.maximum(ta, tb), np.where((o >= lo) & (o <= hi), np.inf, -np.inf))
    return np.maximum(near.max(axis=1), t0), np.minimum(far.min(axis=1), t1)


def medium_at(x):
    inside = lambda box: np.all((x > box[0]) & (x < box[1]), axis=1)  # noqa: E731
    return np.where(inside(BOX_A), 0, np.where(inside(BOX_B), 1, GLOBAL))


def random_rays(n, seed):
    """Rays from points in and around the boxes (none on a boundary), in random directions."""
    rng = np.random.default_rng(seed)
    x = rng.uniform([-4.0, -1.5, -1.5], [3.5, 1.5, 1.5], (n, 3))
    d = rng.normal(size=(n, 3))
    # a quarter of the rays run along +x, through both boxes
    d[: n // 4] = [1.0, 0.0, 0.0] + 0.05 * rng.normal(size=(n // 4, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return x, d


@wp.kernel(enable_backward=False)
def shadow_kernel(scene: SceneData, x: wp.array(dtype=wp.vec3), d: wp.array(dtype=wp.vec3), med: wp.array(dtype=int),
                  dist: wp.array(dtype=float), out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    rng = wp.uint32(0)
    tr = medium.shadow_transmittance(scene, x[i], med[i], d[i], dist[i], rng)
    out[i] = tr


def test_shadow_transmittance_matches_the_closed_form(renderer):
    n = 4000
    x, d = random_rays(n, seed=11)
    dist = np.random.default_rng(12).uniform(0.5, 9.0, n)
    dist[::7] = np.inf  # toward a distant light
    med = medium_at(x)
    reach = dist * (1.0 - 2.0 * RAY_EPSILON)
    out = wp.zeros(n, dtype=wp.vec3)
    wp.launch(shadow_kernel, n, inputs=[renderer.scene.data, wp.array(x, dtype=wp.vec3), wp.array(d, dtype=wp.vec3),
                                        wp.array(med.astype(np.int32), dtype=int), wp.array(dist, dtype=float), out])
    got = out.numpy()

    depth = np.zeros((n, 3))
    inside_total = np.zeros(n)
    for m, box in ((0, BOX_A), (1, BOX_B)):
        a, b = box_span(*box, x, d, 0.0, reach)
        length = np.maximum(b - a, 0.0)
        depth += length[:, None] * sigma_t(m)
        inside_total += length
    with np.errstate(invalid="ignore"):
        global_length = reach - inside_total
        depth += np.where(sigma_t(GLOBAL) > 0, global_length[:, None] * sigma_t(GLOBAL), 0.0)
    expected = np.exp(-depth)
    # the wall blocks the segments that cross x = WALL_X inside it
    with np.errstate(divide="ignore", invalid="ignore"):
        t_wall = (WALL_X - x[:, 0]) / d[:, 0]
    at_wall = x + d * np.where(np.isfinite(t_wall), t_wall, 0.0)[:, None]
    blocked = (t_wall > 0) & (t_wall < reach) & np.all(np.abs(at_wall[:, 1:]) < WALL_HALF, axis=1)
    expected[blocked] = 0.0
    assert blocked.sum() > 50 and (~blocked).sum() > 1000
    # offsets past each boundary (1e-5 of the scene's size) and float32 rays: 1e-4 of the optical depth
    with np.errstate(invalid="ignore"):
        tol = 1e-4 * np.where(np.isfinite(depth), 1.0 + depth, 0.0) * expected + 1e-6
    err = np.abs(got - expected)
    worst = np.unravel_index(np.argmax(err - tol), err.shape)
    assert np.all(err <= tol), f"ray {worst[0]}: {got[worst[0]]} vs closed form {expected[worst[0]]}"


MAX_SEGMENTS = 8


@wp.kernel(enable_backward=False)
def segments_kernel(scene: SceneData, x: wp.array(dtype=wp.vec3), d: wp.array(dtype=wp.vec3), med: wp.array(dtype=int),
                    t_end: float, media: wp.array2d(dtype=int), spans: wp.array2d(dtype=wp.vec2), kinds: wp.array2d(dtype=int)):
    i = wp.tid()
    walk = medium.walk_begin(x[i], d[i], 0.0, t_end, med[i], 0)
    for k in range(MAX_SEGMENTS):
        seg, walk = medium.walk_next_segment(scene, walk)
        media[i, k] = seg.medium
        spans[i, k] = wp.vec2(seg.t0, seg.t1)
        kinds[i, k] = seg.kind
        if seg.kind != medium.SEGMENT_BOUNDARY:
            break


def test_walk_segments_are_the_media_along_the_ray(renderer):
    n = 2000
    x, d = random_rays(n, seed=21)
    med = medium_at(x)
    t_end = 12.0
    media = wp.full((n, MAX_SEGMENTS), -9, dtype=int)
    spans = wp.zeros((n, MAX_SEGMENTS), dtype=wp.vec2)
    kinds = wp.full((n, MAX_SEGMENTS), -9, dtype=int)
    wp.launch(segments_kernel, n, inputs=[renderer.scene.data, wp.array(x, dtype=wp.vec3), wp.array(d, dtype=wp.vec3),
                                          wp.array(med.astype(np.int32), dtype=int), t_end, media, spans, kinds])
    media, spans, kinds = media.numpy(), spans.numpy(), kinds.numpy()

    with np.errstate(divide="ignore", invalid="ignore"):
        t_wall = (WALL_X - x[:, 0]) / d[:, 0]
    at_wall = x + d * np.where(np.isfinite(t_wall), t_wall, 0.0)[:, None]
    hits_wall = (t_wall > 0) & (t_wall < t_end) & np.all(np.abs(at_wall[:, 1:]) < WALL_HALF, axis=1)
    ray_end = np.where(hits_wall, t_wall, t_end)
    checked_crossings = 0
    for i in range(n):
        # the expected segments: the boxes' spans in order, the global medium between them
        cuts = []
        for m, box in ((0, BOX_A), (1, BOX_B)):
            a, b = box_span(*box, x[i : i + 1], d[i : i + 1], 0.0, ray_end[i])
            if b[0] > a[0]:
                cuts.append((a[0], b[0], m))
        cuts.sort()
        want, t = [], 0.0
        for a, b, m in cuts:
            if a > t:
                want.append((GLOBAL, t, a))
            want.append((m, a, b))
            t = b
        if t < ray_end[i]:
            want.append((GLOBAL, t, ray_end[i]))
        k = len(want)
        assert list(media[i, :k]) == [w[0] for w in want], f"ray {i}: media {media[i]} vs {want}"
        np.testing.assert_allclose(spans[i, :k], [(w[1], w[2]) for w in want], atol=1e-4, err_msg=f"ray {i}")
        assert list(kinds[i, : k - 1]) == [medium.SEGMENT_BOUNDARY] * (k - 1), f"ray {i}: kinds {kinds[i]}"
        last = kinds[i, k - 1]
        assert last == (medium.SEGMENT_SURFACE if hits_wall[i] else medium.SEGMENT_ESCAPE), f"ray {i}: last segment kind {last}"
        checked_crossings += k - 1
    assert checked_crossings > 1000


FLIGHT_O = np.array([-2.5, 0.1, 0.2])  # inside box A, flying along +x through A, the gap, B, the gap, to the wall
FLIGHT_NODES = np.array([0.0, 1.5, 3.0, 5.0, WALL_X - FLIGHT_O[0]])  # where the medium changes, and the wall
FLIGHT_MEDIA = [0, GLOBAL, 1, GLOBAL]


@wp.kernel(enable_backward=False)
def flight_kernel(scene: SceneData, o: wp.vec3, d: wp.vec3, seed: int, kind: wp.array(dtype=int),
                  pos: wp.array(dtype=wp.vec3), weight: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    rng = wp.rand_init(seed, i)
    v = integrator.free_flight(scene, o, d, 0, rng)
    kind[i] = v.kind
    pos[i] = v.position
    weight[i] = v.weight


def optical_depth(t):
    """tau_c(t) along the flight ray, (len(t), 3)."""
    tau = np.zeros((len(t), 3))
    for k, m in enumerate(FLIGHT_MEDIA):
        tau += np.clip(t - FLIGHT_NODES[k], 0.0, FLIGHT_NODES[k + 1] - FLIGHT_NODES[k])[:, None] * sigma_t(m)
    return tau


def test_free_flight_through_two_media_follows_the_analytic_distribution(renderer):
    n = 400_000
    kind = wp.zeros(n, dtype=int)
    pos = wp.zeros(n, dtype=wp.vec3)
    weight = wp.zeros(n, dtype=wp.vec3)
    wp.launch(flight_kernel, n, inputs=[renderer.scene.data, wp.vec3(*FLIGHT_O), wp.vec3(1.0, 0.0, 0.0), 5, kind, pos, weight])
    kind, pos, weight = kind.numpy(), pos.numpy().astype(np.float64), weight.numpy().astype(np.float64)
    scattered = kind == integrator.VERTEX_MEDIUM
    on_wall = kind == integrator.VERTEX_SURFACE
    assert np.all(scattered | on_wall)  # nothing escapes: the wall closes the ray
    t = pos[scattered, 0] - FLIGHT_O[0]

    # the channel is uniform, so the end lies beyond t with probability mean_c exp(-tau_c(t))
    edges = np.linspace(0.0, FLIGHT_NODES[-1], 53)
    survive = np.exp(-optical_depth(edges)).mean(axis=1)
    expected = np.append(n * (survive[:-1] - survive[1:]), n * survive[-1])
    observed = np.append(np.histogram(t, bins=edges)[0], on_wall.sum())
    assert expected.min() > 200
    chi2 = ((observed - expected) ** 2 / expected).sum()
    p = stats.chi2.sf(chi2, len(expected) - 1)
    assert p > 1e-4, f"chi2 {chi2:.1f} on {len(expected) - 1} dof, p = {p:.2g}"

    # the weights: T sigma_s / mean(sigma_t T) at a scattering point, T / mean(T) on the wall
    tau = optical_depth(t)
    m_at = np.array(FLIGHT_MEDIA)[np.searchsorted(FLIGHT_NODES, t, side="right") - 1]
    # away from the boundaries, where the boundary offsets decide the medium
    clear = np.min(np.abs(t[:, None] - FLIGHT_NODES[None, :]), axis=1) > 1e-3
    st = np.array([sigma_t(m) for m in m_at])
    ss = np.array([SIGMA[m][1] for m in m_at])
    tr = np.exp(-tau)
    want = tr * ss / (st * tr).mean(axis=1, keepdims=True)
    np.testing.assert_allclose(weight[scattered][clear], want[clear], rtol=2e-4)
    tr_wall = np.exp(-optical_depth(np.array([FLIGHT_NODES[-1]])))
    np.testing.assert_allclose(weight[on_wall], np.broadcast_to(tr_wall / tr_wall.mean(), (on_wall.sum(), 3)), rtol=2e-4)


# ---------------------------------------------------------------------------
# the dispatch by id (through the host API's kernels), against each technique's own functions
# ---------------------------------------------------------------------------

# named by the technique, not read from the table's entries
OWN_SAMPLE = [getattr(ws, f"sample_{name}") for name in ws.TECHNIQUES]
OWN_PDF = [getattr(ws, f"pdf_{name}") for name in ws.TECHNIQUES]


# a module of its own: it compiles every technique, which the walk's kernels above need not wait for
@wp.kernel(module="unique")
def own_functions_kernel(origin: wp.array(dtype=wp.vec3), direction: wp.array(dtype=wp.vec3), tmax: wp.array(dtype=float),
                         light_p: wp.array(dtype=wp.vec3), light_n: wp.array(dtype=wp.vec3), sigma_t: wp.array(dtype=float),
                         g: wp.array(dtype=float), u: wp.array(dtype=float), at: wp.array(dtype=float), out: wp.array3d(dtype=float)):
    i = wp.tid()
    ray = ws.RaySegment(origin=origin[i], direction=direction[i], tmin=0.0, tmax=tmax[i])
    light = ws.LightPoint(position=light_p[i], normal=light_n[i])
    med = ws.MediumParams(sigma_t=sigma_t[i], g=g[i])
    for k in range(wp.static(len(OWN_SAMPLE))):
        ds = wp.static(OWN_SAMPLE[k])(ray, light, med, u[i])
        out[k, i, 0] = ds.t
        out[k, i, 1] = ds.pdf
        out[k, i, 2] = wp.static(OWN_PDF[k])(ray, light, med, at[i])


@pytest.mark.slow  # its kernel compiles every technique (about 20 s of one core)
def test_dispatch_by_id_is_each_techniques_own_function():
    n = 256
    rng = np.random.default_rng(4)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    normal = rng.normal(size=(n, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    normal[::5] = 0.0  # point emitters
    rows = dict(
        origin=rng.normal(size=(n, 3)), direction=direction, tmin=np.zeros(n), tmax=np.where(np.arange(n) % 3 == 0, np.inf, rng.uniform(0.5, 6.0, n)),
        light_position=rng.normal(size=(n, 3)), light_normal=normal, sigma_t=rng.uniform(0.05, 2.0, n),
        g=np.where(np.arange(n) % 2 == 0, 0.0, rng.uniform(-0.9, 0.9, n)),
    )
    u = rng.uniform(0.0, 0.999, n).astype(np.float32)
    at = rng.uniform(0.0, 4.0, n).astype(np.float32)  # where the pdfs are evaluated
    order = ("origin", "direction", "tmax", "light_position", "light_normal", "sigma_t", "g")
    arrays = [wp.array(rows[k].astype(np.float32), dtype=wp.vec3 if rows[k].ndim == 2 else float) for k in order]
    k = len(ws.TECHNIQUES)
    own = wp.zeros((k, n, 3), dtype=float)
    wp.launch(own_functions_kernel, n, inputs=[*arrays, wp.array(u), wp.array(at), own])
    own = own.numpy()
    for tech, name in enumerate(ws.TECHNIQUES):
        t, pdf = ws.sample_distance(name, u=u, **rows)
        pdf_at = ws.pdf_distance(name, t=at, **rows)
        assert np.mean(pdf > 0) > 0.5, name
        np.testing.assert_array_equal(np.stack([t, pdf, pdf_at], axis=1), own[tech], err_msg=name)
    # no two techniques agree everywhere, so a dispatch to the wrong entry could not pass
    flat = own.reshape(k, -1)
    assert all(not np.array_equal(flat[a], flat[b]) for a in range(k) for b in range(a))
