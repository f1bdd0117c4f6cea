"""Distance sampling on camera segments in grid media: the technique's product, block by block.

A camera segment's lit interval crosses the grid's majorant blocks B_1 .. B_n
(the DDA of ``grid.py``). The control medium is constant in each, sigma_k =
sigma * mean_k (the block's mean density), so in a block every technique
samples exactly as in a homogeneous medium. A block is drawn first, with

    P_k = (1 - BLOCK_DEFENSIVE_SHARE) m_k / sum(m) + BLOCK_DEFENSIVE_SHARE l_k / sum(l)

over the blocks of non-zero density, m_k an estimate of the block's share of
the single-scattering integrand and l_k its length; then the technique draws t
in B_k (a homogeneous medium of sigma_k on the block's interval). The pdf is
P_k times the technique's, exact; the weights use the true transmittances and
sigma_s(x), so every technique stays unbiased, however rough m_k is. The
defensive share keeps every block of non-zero density drawable, and bounds the
weight where m_k misjudges a block.

m_k = exp(-tau_k) times the block's integral of sigma_k exp(-sigma_k (t - t_k))
G(t) rho(t) T_L(t), tau_k the control depth before the block, G the light's
cosine over r^2, rho the phase function and T_L the control transmittance
toward the light from the light-side cache (``SceneData.light_cache``, built on
upload by ``device/grids.py``; 1 without one). For a light point, the integral
is taken in the angle seen from it, where G dt = dtheta / D is exact and the
rest is evaluated at two angles; for a distant light, the exponential's
integral is exact and T_L is read at the block's middle.
"""

import warp as wp

import warpmedia.sampling as ws

from ..device.structs import SceneData
from .grid import majorant_begin, majorant_block, to_box
from .lights import LightSample
from .medium import MediumSegment

wp.set_module_options({"enable_backward": False})

# a share of the block choice is by length alone, so that no block of non-zero density goes undrawn
BLOCK_DEFENSIVE_SHARE = wp.constant(0.1)
# a block's control density is its mean, but at least this much of its maximum (a positive density)
BLOCK_MEAN_FLOOR = wp.constant(1.0e-3)
# the light's distance from the ray, as a share of the block's length, below which the mass takes it as this
MIN_LIGHT_DISTANCE_SHARE = wp.constant(1.0e-3)


@wp.func
def cached_light_transmittance(scene: wp.ref[SceneData], gi: int, slot: int, x: wp.vec3) -> float:
    """The light-side cache's control transmittance at x (trilinear between its nodes), 1 without a cache."""
    if slot < 0:
        return 1.0
    g = scene.grids[gi]
    q = to_box(g, x)
    n = g.cache_cells
    i = wp.vec3i()
    f = wp.vec3()
    for a in range(3):
        c = float(0.0)
        if g.box_max[a] > 0.0:
            c = wp.clamp(q[a] / g.box_max[a], 0.0, 1.0) * float(n[a])
        i[a] = wp.min(int(c), wp.max(n[a] - 1, 0))
        f[a] = wp.clamp(c - float(i[a]), 0.0, 1.0)
    sy = n[2] + 1
    sx = (n[1] + 1) * sy
    base = slot + i[0] * sx + i[1] * sy + i[2]
    total = float(0.0)
    for corner in range(8):
        dx = corner // 4
        dy = (corner // 2) % 2
        dz = corner % 2
        wx = wp.where(dx == 1, f[0], 1.0 - f[0])
        wy = wp.where(dy == 1, f[1], 1.0 - f[1])
        wz = wp.where(dz == 1, f[2], 1.0 - f[2])
        step = wp.min(dx, n[0]) * sx + wp.min(dy, n[1]) * sy + wp.min(dz, n[2])
        total = total + wx * wy * wz * scene.light_cache[base + step]
    return total


@wp.func
def light_cosine(ls: wp.ref[LightSample], x: wp.vec3) -> float:
    """The light point's cosine toward x (1 for a point emitter)."""
    if wp.length_sq(ls.normal) > 0.0:
        return wp.max(wp.dot(ls.normal, wp.normalize(x - ls.position)), 0.0)
    return 1.0


@wp.func
def block_mass(
    scene: wp.ref[SceneData],
    gi: int,
    slot: int,
    medium: int,
    o: wp.vec3,
    d: wp.vec3,
    ls: wp.ref[LightSample],
    sigma_k: float,
    tau: float,
    s0: float,
    s1: float,
) -> float:
    """m_k: the block [s0, s1]'s estimated share of the integrand, its control depth before it ``tau``."""
    g_phase = scene.media[medium].g
    if ls.distant != 0:
        mid = o + d * (0.5 * (s0 + s1))
        free = 1.0 - wp.exp(-sigma_k * (s1 - s0))  # the exponential's integral over the block
        return wp.exp(-tau) * free * cached_light_transmittance(scene, gi, slot, mid) * ws.hg_eval(wp.dot(ls.direction, d), g_phase)
    delta = wp.dot(ls.position - o, d)
    dist = wp.length(ls.position - o - d * delta)
    dist = wp.max(dist, MIN_LIGHT_DISTANCE_SHARE * (s1 - s0))
    theta0 = wp.atan2(s0 - delta, dist)
    theta1 = wp.atan2(s1 - delta, dist)
    total = float(0.0)
    for i in range(2):
        theta = theta0 + (theta1 - theta0) * (0.25 + 0.5 * float(i))
        t = wp.clamp(delta + dist * wp.tan(theta), s0, s1)
        x = o + d * t
        to_light = wp.normalize(ls.position - x)
        h = sigma_k * wp.exp(-sigma_k * (t - s0)) * light_cosine(ls, x) * ws.hg_eval(wp.dot(to_light, d), g_phase)
        total = total + h * cached_light_transmittance(scene, gi, slot, x)
    return wp.exp(-tau) * 0.5 * total * (theta1 - theta0) / dist


@wp.func
def sample_grid_distance(
    scene: wp.ref[SceneData],
    gi: int,
    light_index: int,
    o: wp.vec3,
    d: wp.vec3,
    lo: float,
    hi: float,
    ls: wp.ref[LightSample],
    params: ws.MediumParams,
    seg: wp.ref[MediumSegment],
    u: float,
    sobol: int,
    segment_distance: wp.Function,
) -> ws.DistanceSample:
    """A distance on [lo, hi] of the camera ray o + t d in grid ``gi``: a block by P_k, then the technique in it.

    ``params.sigma_t``: the samplers' extinction at density 1. A distant light's block samples free flight;
    a light point's, ``segment_distance`` (the technique). pdf 0: no sample (nothing of non-zero density).
    """
    none = ws.DistanceSample(t=lo, pdf=0.0, weight=0.0)
    slot = int(-1)
    if scene.light_count > 0:
        slot = scene.cache_slot[gi * scene.light_count + light_index]
    g = scene.grids[gi]
    # the first walk: the blocks' masses and lengths
    total_mass = float(0.0)
    total_length = float(0.0)
    dense = int(0)
    tau = float(0.0)
    w = majorant_begin(g, o, d, lo, hi)
    alive = w.alive != 0
    while alive:
        alive, s0, s1, dmax, dmin, dmean, w = majorant_block(g, scene.majorants, w)
        if alive and dmax > 0.0:
            sigma_k = params.sigma_t * wp.max(dmean, BLOCK_MEAN_FLOOR * dmax)
            total_mass = total_mass + block_mass(scene, gi, slot, seg.medium, o, d, ls, sigma_k, tau, s0, s1)
            total_length = total_length + (s1 - s0)
            tau = tau + sigma_k * (s1 - s0)
            dense = dense + 1
    if dense == 0 or not (total_length > 0.0):
        return none
    share = BLOCK_DEFENSIVE_SHARE
    if not (total_mass > 0.0):
        share = 1.0
    # the second walk: the block that u falls in, its masses recomputed exactly as in the first
    cumulative = float(0.0)
    seen = int(0)
    tau = float(0.0)
    w = majorant_begin(g, o, d, lo, hi)
    alive = w.alive != 0
    while alive:
        alive, s0, s1, dmax, dmin, dmean, w = majorant_block(g, scene.majorants, w)
        if alive and dmax > 0.0:
            sigma_k = params.sigma_t * wp.max(dmean, BLOCK_MEAN_FLOOR * dmax)
            mass = float(0.0)
            if share < 1.0:
                mass = block_mass(scene, gi, slot, seg.medium, o, d, ls, sigma_k, tau, s0, s1)
            p_block = (1.0 - share) * mass / wp.max(total_mass, 1.0e-38) + share * (s1 - s0) / total_length
            seen = seen + 1
            if p_block > 0.0 and (u < cumulative + p_block or seen == dense):
                u_in = wp.clamp((u - cumulative) / p_block, 0.0, ws.ONE_MINUS_EPSILON)
                ray = ws.RaySegment(origin=o, direction=d, tmin=s0, tmax=s1)
                local = ws.MediumParams(sigma_t=sigma_k, g=params.g)
                ds = ws.DistanceSample()
                if ls.distant != 0:
                    ds = ws.sample_transmittance(ray, ws.LightPoint(position=o, normal=wp.vec3(0.0)), local, u_in)
                    ds.weight = wp.where(ds.pdf > 0.0, 1.0 / ds.pdf, 0.0)
                else:
                    ds = segment_distance(scene, ray, local, ls, seg, u_in, sobol)
                ds.pdf = ds.pdf * p_block
                ds.weight = ds.weight / p_block
                return ds
            cumulative = cumulative + p_block
            tau = tau + sigma_k * (s1 - s0)
    return none
