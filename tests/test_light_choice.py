"""The light choice by contribution (kernels/lights.py: choose_light): its probabilities, its draws, and renders by it.

The probabilities at a point or on a camera segment sum to 1, are what ``choose_light`` returns with
its draw, and match the frequency of its draws (chi-square, fixed seed); each light keeps the power
floor; a light behind a planar light's plane gets the floor alone; above CONTRIBUTION_MAX_LIGHTS the
choice is the power CDF's. A render by contribution and one by power are two unbiased estimators of the
same image: their means agree within 4 standard errors, in fog (single and multiple scattering), in
a grid medium, and over a layered surface (MIS of light and BSDF sampling).
"""

import numpy as np
import pytest
import warp as wp
from scipy import stats

import warpmedia as wm
from warpmedia.device.lights import CONTRIBUTION_MAX_LIGHTS
from warpmedia.device.upload import DeviceScene
from warpmedia.kernels import lights as kl
from render_scenes import quad_mesh
from render_stats import assert_within, seeds_mean_and_error

MAX_LIGHTS = 24  # the test kernels' room for probabilities per query


@wp.func
def _query(scene: wm.device.structs.SceneData, o: wp.vec3, d: wp.vec3, span: wp.vec2, segment: int) -> kl.LightQuery:
    """A point query at o, or the segment [span] of o + t d in medium 0."""
    if segment != 0:
        return kl.segment_query(scene, o, d, span[0], span[1], 0)
    return kl.point_query(o)


@wp.kernel(enable_backward=False, module="unique")
def _draws(
    scene: wm.device.structs.SceneData,
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    spans: wp.array(dtype=wp.vec2),
    segment: int,
    us: wp.array(dtype=float),
    picks: wp.array2d(dtype=int),
    returned: wp.array2d(dtype=float),
    recomputed: wp.array2d(dtype=float),
    probabilities: wp.array2d(dtype=float),
):
    """Query k's draw j (light, returned probability, recomputed probability); draw 0 also writes every light's probability."""
    k, j = wp.tid()
    q = _query(scene, origins[k], directions[k], spans[k], segment)
    index, p = kl.choose_light(scene, q, us[j])
    picks[k, j] = index
    returned[k, j] = p
    recomputed[k, j] = kl.light_pick_probability(scene, q, index)
    if j == 0:
        for i in range(scene.light_count):
            probabilities[k, i] = kl.light_pick_probability(scene, q, i)


def _launch_draws(ds, segment, us, device):
    """(picks, returned, recomputed, probabilities) of the queries' draws with the numbers ``us``."""
    o, d, spans, flag = _queries(segment)
    shape = (len(o), len(us))
    outputs = [wp.zeros(shape, dtype=int, device=device), wp.zeros(shape, dtype=float, device=device), wp.zeros(shape, dtype=float, device=device), wp.zeros((len(o), MAX_LIGHTS), dtype=float, device=device)]
    inputs = [ds.data, wp.array(o, dtype=wp.vec3, device=device), wp.array(d, dtype=wp.vec3, device=device), wp.array(spans, dtype=wp.vec2, device=device), flag, wp.array(us, dtype=float, device=device)]
    wp.launch(_draws, dim=shape, inputs=inputs + outputs, device=device)
    picks, returned, recomputed, probabilities = (a.numpy() for a in outputs)
    return picks, returned, recomputed, probabilities[:, : ds.light_count].astype(np.float64)


def _stage(extra_point_lights=0, medium="fog"):
    """A dome, a small bright sphere, a rect facing down, a spot, a distant light and a disk, over a floor, in fog.

    ``medium``: "fog" (global), "grid" (a lumpy box of smoke in vacuum), or "layered" (fog, and a
    floor of the layered surface model, whose direct light is MIS of light and BSDF sampling).
    """
    cam = wm.Camera.look_at([0.0, 1.5, 6.0], [0.0, 0.8, 0.0], fov_x_deg=50.0, resolution=(12, 8))
    surface = wm.SurfaceModel(specular=True, metallic=0.3, roughness=0.3) if medium == "layered" else None
    floor = quad_mesh([0, 0, 0], [4, 0, 0], [0, 0, -4], albedo=(0.5, 0.5, 0.5), surface=surface)
    meshes = [floor]
    lights = [
        wm.SphereLight(np.array([1.5, 1.0, -1.0]), 0.05, np.array([4000.0, 3600.0, 3000.0])),
        wm.RectLight(np.array([-1.0, 2.0, 0.0]), np.array([0.3, 0.0, 0.0]), np.array([0.0, 0.0, 0.2]), np.array([0.0, -1.0, 0.0]), np.array([20.0, 20.0, 20.0])),
        wm.PointLight(np.array([0.0, 2.5, 1.0]), np.array([30.0, 30.0, 30.0]), spot=wm.Spot(np.array([0.0, -1.0, 0.0]), 30.0, 0.2)),
        wm.DistantLight(np.array([0.3, -1.0, 0.2]), np.array([2.0, 2.0, 2.0]), angle_deg=2.0),
        wm.DiskLight(np.array([0.5, 0.3, 2.0]), np.array([0.0, 0.0, -1.0]), 0.15, np.array([40.0, 40.0, 40.0])),
    ]
    for k in range(extra_point_lights):
        lights.append(wm.PointLight(np.array([-1.5 + 0.2 * k, 1.0, -1.5]), np.array([1.0, 1.0, 1.0])))
    media, global_medium = [wm.Medium(sigma_a=np.array([0.02, 0.02, 0.02]), sigma_s=np.array([0.1, 0.1, 0.1]), g=0.3)], 0
    if medium == "grid":
        values = (0.2 + 1.5 * np.random.default_rng(3).random((8, 6, 8))).astype(np.float32)
        smoke = wm.GridMedium([0.1, 0.1, 0.1], [0.8, 0.7, 0.6], 0.3, name="smoke", density=wm.DenseGrid.from_voxel_size(values, 0.3, origin=(-1.0, 0.05, -1.2)))
        media, global_medium = [smoke], None
        meshes.append(smoke.boundary(0))
    return wm.Scene(camera=cam, meshes=meshes, lights=lights, media=media, global_medium=global_medium, dome_lights=[wm.DomeLight(np.array([0.5, 0.55, 0.6]))])


# points: beside the sphere, under the rect, inside the spot's cone, behind the disk (z > 2), far off
POINTS = np.array([[1.45, 1.0, -1.0], [-1.0, 1.0, 0.0], [0.0, 0.5, 1.0], [0.5, 0.3, 2.5], [10.0, 5.0, 10.0]])
# camera segments: past the sphere, through the spot's cone, along the floor far from everything, one to infinity
SEGMENTS = [([0.0, 1.0, 4.0], [0.3, 0.0, -1.0], 0.0, 8.0), ([-2.0, 1.0, 1.0], [1.0, 0.0, 0.0], 0.0, 4.0), ([8.0, 0.2, 8.0], [1.0, 0.0, 0.0], 0.0, 3.0), ([0.0, 1.0, 4.0], [0.0, 0.0, -1.0], 0.0, float("inf"))]


def _queries(segment):
    if not segment:
        o = POINTS
        return o, np.tile([0.0, 0.0, 1.0], (len(o), 1)), np.zeros((len(o), 2)), 0
    o = np.array([s[0] for s in SEGMENTS], dtype=float)
    d = np.array([s[1] for s in SEGMENTS], dtype=float)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return o, d, np.array([[s[2], s[3]] for s in SEGMENTS], dtype=float), 1


def _probabilities_of(ds, segment, device):
    return _launch_draws(ds, segment, np.full(1, 0.5, dtype=np.float32), device)[3]


def _power(ds):
    cdf = ds.arrays["light_cdf"].numpy()[: ds.light_count].astype(np.float64)
    return np.diff(np.concatenate([[0.0], cdf]))


@pytest.mark.parametrize("segment", [False, True], ids=["points", "segments"])
def test_probabilities_sum_to_one_and_match_the_draws(segment, device):
    ds = DeviceScene(_stage(), device=device)
    assert ds.data.light_choice == 1 and ds.light_count == 6
    n = 200_000
    rng = np.random.default_rng(7)
    us = rng.random(n, dtype=np.float32)
    us[:2] = (0.0, 1.0 - 2.0**-24)  # the ends
    picks, returned, recomputed, p = _launch_draws(ds, segment, us, device)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=2e-6)
    # the floor: every light keeps POWER_SHARE of its power's probability
    assert np.all(p >= kl.POWER_SHARE * _power(ds) * (1 - 1e-5))
    assert picks.min() >= 0 and picks.max() < ds.light_count and returned.min() > 0.0
    # the probability returned with a draw is the one every weight recomputes for that light
    np.testing.assert_allclose(returned, recomputed, rtol=1e-6)
    np.testing.assert_allclose(returned, p[np.arange(len(p))[:, None], picks], rtol=1e-6)
    for k in range(len(p)):
        counts = np.bincount(picks[k], minlength=ds.light_count)
        expected = p[k] * n
        chi2 = np.sum((counts - expected) ** 2 / expected)
        assert stats.chi2.sf(chi2, ds.light_count - 1) > 1e-4, f"query {k}: counts {counts} against {expected.round(1)}"


def test_choice_follows_what_each_light_gives(device):
    """Beside the bright sphere it takes nearly every draw; far off, the dome and distant light lead; behind the disk it has the floor alone."""
    ds = DeviceScene(_stage(), device=device)
    p = _probabilities_of(ds, False, device)
    power = _power(ds)
    floor = kl.POWER_SHARE * power
    sphere, rect, spot, distant, disk, dome = range(6)
    assert p[0, sphere] > 0.85
    assert p[1, rect] > p[1, spot] and p[1, rect] > p[1, disk]
    np.testing.assert_allclose(p[3, disk], floor[disk], rtol=1e-5)  # z = 2.5 > 2: behind the disk, which faces -z
    assert p[4, dome] + p[4, distant] > 0.8
    # the power choice would give the dome far less where it leads
    assert p[4, dome] > 2 * power[dome]
    ps = _probabilities_of(ds, True, device)
    # the segment along the floor far from every lamp: the dome and distant light; the one past the sphere: the sphere
    assert ps[2, dome] + ps[2, distant] > 0.8
    assert ps[0, sphere] > 0.5
    assert np.isfinite(ps[3]).all()


def test_power_choice_above_the_light_count_and_by_option(device):
    ds = DeviceScene(_stage(extra_point_lights=CONTRIBUTION_MAX_LIGHTS), device=device)
    assert ds.light_count > CONTRIBUTION_MAX_LIGHTS and ds.data.light_choice == 0
    p = _probabilities_of(ds, False, device)
    np.testing.assert_allclose(p, np.tile(_power(ds), (len(p), 1)), rtol=1e-6)
    by_power = DeviceScene(_stage(), device=device, light_choice="power")
    assert by_power.data.light_choice == 0
    with pytest.raises(ValueError, match="light choice"):
        DeviceScene(_stage(), device=device, light_choice="tree")


@pytest.mark.parametrize("medium, max_depth", [("fog", 1), ("fog", 3), ("grid", 1), ("layered", 1)])
def test_contribution_and_power_renders_agree(medium, max_depth, device):
    """Two unbiased estimators of one image: the means of 12 seeds each agree within 4 standard errors of their difference.

    The power choice is the noisier here, with rare large samples (a skewed mean, whose spread
    over few seeds understates its error): it gets 8 times the samples.
    """
    scene = _stage(medium=medium)
    spp = 16 if max_depth == 1 else 8
    a, sa = seeds_mean_and_error(scene, range(12), spp, device=device, max_depth=max_depth, light_choice="contribution")
    b, sb = seeds_mean_and_error(scene, range(100, 112), 8 * spp, device=device, max_depth=max_depth, light_choice="power")
    assert_within(a, b, np.sqrt(sa**2 + sb**2), sigmas=4.0, rel=1e-4, what=f"contribution against power, {medium}, max_depth {max_depth}")
    assert a.mean() > 0
