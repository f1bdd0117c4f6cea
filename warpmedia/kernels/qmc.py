"""Quasi-Monte Carlo sample points: Owen-scrambled Sobol' points, padded per decision.

With ``sampler="sobol"`` the decisions of a camera sample that stratify well
take their numbers from here instead of the pixel's PCG stream: the pixel
jitter (2D); on each camera segment the light choice with the distance (one 2D
set, so that each light's distances are stratified too) and the point on the
light (2D); where the camera ray ends on a surface, next-event estimation's
light choice (1D) and light point (2D), and where MIS shades it, the BSDF
sample's lobe (1D) and direction (2D); for a thin lens the point on the lens
(2D), and for a moving camera the time in the shutter interval (1D); on a camera
segment in a grid, the first march offsets of the camera's and the shadow ray's
transmittance estimates (2D). Everything else (the path past its first vertex,
the rest of tracking, Russian roulette) keeps the PCG stream of ``sample_stream``.

Each decision draws from its own copy of the first two Sobol' dimensions (van
der Corput and its (0,2)-sequence partner), with its own nested uniform (Owen)
scramble and its own Owen-shuffled order of the sample indices ("padding", as
in Burley 2020 and pbrt-v4's PaddedSobol). The scramble is a hash that, on
bit-reversed integers, flips each bit by a function of the lower ones only
(Laine and Karras 2011, with Vegdahl's 2021 constants): it keeps every
(0,m,2)-net a net and makes each point uniform, so estimates stay unbiased.
The shuffle scrambles the index's bits from the top: the first 2^m samples
fill one aligned block of 2^m indices, so every prefix of 2^m samples of a
decision is still a net, and different decisions are decorrelated.

A point depends only on (seed, pixel, sample index, decision): images stay
bit-identical for every thread count, pass size and tile split. A pixel's
points are a progressive sequence: any spp is stratified, powers of two best.
docs/qmc.md derives the direction numbers, the scramble and the shuffle.
"""

import numpy as np
import warp as wp

import warpmedia.sampling as ws

from .rng import GOLDEN

SOBOL = "sobol"
INDEPENDENT = "independent"
SAMPLERS = (SOBOL, INDEPENDENT)
DEFAULT_SAMPLER = SOBOL
# the render kernel's ``sobol`` launch parameter for each sampler
SAMPLER_CODES = {SOBOL: 1, INDEPENDENT: 0}

# the decisions of a camera sample; camera segment c uses DECISION_SEGMENT + DECISIONS_PER_SEGMENT * c + 0, 1, 2
DECISION_CAMERA = wp.constant(0)  # 2D: the jitter in the pixel
DECISION_SURFACE_LIGHT = wp.constant(1)  # 1D: the light picked for the camera ray's surface hit
DECISION_SURFACE_POINT = wp.constant(2)  # 2D: the point on that light
# 2D (light choice, distance): one set, so that each light's distances are stratified; then 2D light point;
# then, in a grid, 2D: the first march offsets of the camera's and the shadow ray's transmittance estimates
DECISION_SEGMENT = wp.constant(3)
DECISIONS_PER_SEGMENT = wp.constant(3)
# the camera's own decisions, numbered down from -1 so that the segments' can grow without bound; a camera draws
# them only where they matter (kernels/camera.py), so a still pinhole's points are what they always were
DECISION_LENS = wp.constant(-1)  # 2D: the point on the lens
DECISION_TIME = wp.constant(-2)  # 1D: the time in the shutter interval
# where the camera ray ends on a layered surface that MIS shades: its BSDF sample's lobe (1D) and direction (2D)
DECISION_SURFACE_LOBE = wp.constant(-3)
DECISION_SURFACE_DIRECTION = wp.constant(-4)

# 24 bits of a point make a float32 in [0, 1) exactly, the largest being ONE_MINUS_EPSILON
UNIT_24 = wp.constant(1.0 / 16777216.0)
QMC_SALT = wp.constant(wp.uint32(0x68E31DA4))  # sets the pixel's scramble seed apart from its PCG stream

MASK_1 = wp.constant(wp.uint32(0x55555555))
MASK_2 = wp.constant(wp.uint32(0x33333333))
MASK_4 = wp.constant(wp.uint32(0x0F0F0F0F))
MASK_8 = wp.constant(wp.uint32(0x00FF00FF))
# the scramble's multipliers (even: bit k of x * c depends on bits below k only)
OWEN_MIX_1 = wp.constant(wp.uint32(0x3D20ADEA))
OWEN_MIX_2 = wp.constant(wp.uint32(0x05526C56))
OWEN_MIX_3 = wp.constant(wp.uint32(0x53A22864))
# MurmurHash3's finalizer: every output bit depends on every input bit (a scramble seed's bits all matter)
FMIX_1 = wp.constant(wp.uint32(0x85EBCA6B))
FMIX_2 = wp.constant(wp.uint32(0xC2B2AE35))


@wp.struct
class PixelSample:
    """Where a camera sample sits in its pixel's point sets: the pixel's scramble seed and the sample's index.

    ``alt_mask`` bit 2 k + c, when set, takes the randomization of coordinate c of decision k (c = 0: its
    shuffle and its first coordinate's scramble; c = 1: its second coordinate's scramble) from ``alt_seed``
    instead of ``seed``. The renderer leaves it 0; the per-decision variance breakdown
    (benchmarks/lamp_variance.py) re-randomizes one decision at a time with it.
    """

    seed: wp.uint32
    index: wp.uint32
    alt_seed: wp.uint32
    alt_mask: wp.uint32


@wp.func
def mix_u32(x: wp.uint32) -> wp.uint32:
    """A full-avalanche 32-bit mixer (MurmurHash3's finalizer), for scramble seeds."""
    h = (x ^ (x >> wp.uint32(16))) * FMIX_1
    h = (h ^ (h >> wp.uint32(13))) * FMIX_2
    return h ^ (h >> wp.uint32(16))


@wp.func
def pixel_sample(seed: wp.int32, pixel: wp.int32, sample_index: wp.int32) -> PixelSample:
    """The Sobol' coordinates of one camera sample: a function of (seed, pixel, sample index) only."""
    p = PixelSample()
    p.seed = mix_u32((wp.uint32(pixel) * GOLDEN) ^ mix_u32(wp.uint32(seed) + QMC_SALT))
    p.index = wp.uint32(sample_index)
    return p


@wp.func
def reverse_bits(x: wp.uint32) -> wp.uint32:
    """x with its 32 bits in reverse order."""
    r = ((x >> wp.uint32(1)) & MASK_1) | ((x & MASK_1) << wp.uint32(1))
    r = ((r >> wp.uint32(2)) & MASK_2) | ((r & MASK_2) << wp.uint32(2))
    r = ((r >> wp.uint32(4)) & MASK_4) | ((r & MASK_4) << wp.uint32(4))
    r = ((r >> wp.uint32(8)) & MASK_8) | ((r & MASK_8) << wp.uint32(8))
    return (r >> wp.uint32(16)) | (r << wp.uint32(16))


@wp.func
def owen_reversed(x: wp.uint32, seed: wp.uint32) -> wp.uint32:
    """A nested uniform scramble of a bit-reversed integer: bit k flips by a hash of the seed and of bits 0..k-1."""
    r = x ^ (x * OWEN_MIX_1)
    r = r + seed
    r = r * ((seed >> wp.uint32(16)) | wp.uint32(1))
    r = r ^ (r * OWEN_MIX_2)
    return r ^ (r * OWEN_MIX_3)


@wp.func
def owen_scramble(x: wp.uint32, seed: wp.uint32) -> wp.uint32:
    """A nested uniform scramble of x as a binary fraction: bit k (from the top) flips by a hash of the bits above it."""
    return reverse_bits(owen_reversed(reverse_bits(x), seed))


@wp.func
def sobol_partner_reversed(index: wp.uint32) -> wp.uint32:
    """The second Sobol' dimension at ``index``, bit-reversed: bit r is digit r + 1 of the binary fraction.

    Index bit c adds direction number v_c, whose digits r are those with C(c, r) odd, i.e. (Lucas) with the
    bits of r a subset of the bits of c. So bit r is the parity of the index bits c that are supersets of r:
    a superset-sum transform, one butterfly per bit of r (docs/qmc.md).
    """
    y = index
    y = y ^ ((y >> wp.uint32(1)) & MASK_1)
    y = y ^ ((y >> wp.uint32(2)) & MASK_2)
    y = y ^ ((y >> wp.uint32(4)) & MASK_4)
    y = y ^ ((y >> wp.uint32(8)) & MASK_8)
    return y ^ (y >> wp.uint32(16))


@wp.func
def to_unit(x: wp.uint32) -> float:
    """A 32-bit binary fraction as a float32 in [0, 1): its top 24 bits, exactly."""
    return float(x >> wp.uint32(8)) * UNIT_24


@wp.func
def alt_bit(p: PixelSample, decision: wp.int32, coordinate: wp.int32) -> wp.uint32:
    """Bit 2 decision + coordinate of ``alt_mask``; 0 for the camera's negative decisions and past bit 31."""
    bit = 2 * decision + coordinate
    if bit < 0 or bit > 31:
        return wp.uint32(0)  # a shift by a negative or too large count is undefined in C++
    return (p.alt_mask >> wp.uint32(bit)) & wp.uint32(1)


@wp.func
def decision_seed(p: PixelSample, decision: wp.int32, coordinate: wp.int32) -> wp.uint32:
    """The scramble seed of a decision's coordinate (0: its shuffle and first coordinate; see PixelSample.alt_mask)."""
    base = p.seed
    if alt_bit(p, decision, coordinate) != wp.uint32(0):
        base = p.alt_seed
    return mix_u32(base ^ mix_u32(wp.uint32(decision) * GOLDEN + QMC_SALT))


@wp.func
def next_seed(seed: wp.uint32) -> wp.uint32:
    """Another scramble seed from one (the mixer's fixed point 0 is stepped over)."""
    return mix_u32(seed + GOLDEN)


@wp.func
def shuffled_index(p: PixelSample, seed: wp.uint32) -> wp.uint32:
    """The sample's index in the decision's own Owen-shuffled order: bit k flips by a hash of the bits above it.

    So the indices below 2^m go to one aligned block of 2^m indices, in some order.
    """
    return owen_scramble(p.index, seed)


@wp.func
def sobol_1d(p: PixelSample, decision: wp.int32) -> float:
    """The decision's number in [0, 1): scrambled van der Corput at the shuffled index."""
    seed = decision_seed(p, decision, 0)
    i = shuffled_index(p, seed)
    # van der Corput is reverse_bits(i); its scramble works on reverse_bits of that, i itself
    return to_unit(reverse_bits(owen_reversed(i, next_seed(seed))))


@wp.func
def sobol_2d(p: PixelSample, decision: wp.int32) -> wp.vec2:
    """The decision's point in [0, 1)^2: the first two Sobol' dimensions, scrambled, at the shuffled index."""
    seed = decision_seed(p, decision, 0)
    i = shuffled_index(p, seed)
    seed_x = next_seed(seed)
    seed_y = next_seed(seed_x)
    if alt_bit(p, decision, 0) != alt_bit(p, decision, 1):
        seed_y = next_seed(next_seed(decision_seed(p, decision, 1)))
    x = reverse_bits(owen_reversed(i, seed_x))
    y = reverse_bits(owen_reversed(sobol_partner_reversed(i), seed_y))
    return wp.vec2(to_unit(x), to_unit(y))


@wp.func
def segment_numbers(p: PixelSample, crossing: int) -> wp.vec4:
    """(light choice, light point u1, u2, distance) for the camera segment of medium crossing ``crossing``."""
    first = DECISION_SEGMENT + DECISIONS_PER_SEGMENT * crossing
    pick_distance = sobol_2d(p, first)
    point = sobol_2d(p, first + 1)
    return wp.vec4(pick_distance[0], point[0], point[1], pick_distance[1])


@wp.func
def transmittance_numbers(p: PixelSample, crossing: int) -> wp.vec2:
    """(camera's, shadow ray's) first march offset of the grid transmittance estimates of camera segment ``crossing``."""
    return sobol_2d(p, DECISION_SEGMENT + DECISIONS_PER_SEGMENT * crossing + 2)


@wp.func
def surface_numbers(p: PixelSample) -> wp.vec3:
    """(light choice, light point u1, u2) of next-event estimation where the camera ray ends on a surface."""
    point = sobol_2d(p, DECISION_SURFACE_POINT)
    return wp.vec3(sobol_1d(p, DECISION_SURFACE_LIGHT), point[0], point[1])


@wp.func
def surface_bsdf_numbers(p: PixelSample) -> wp.vec3:
    """(lobe, direction u1, u2) of the BSDF sample where the camera ray ends on a surface that MIS shades."""
    direction = sobol_2d(p, DECISION_SURFACE_DIRECTION)
    return wp.vec3(sobol_1d(p, DECISION_SURFACE_LOBE), direction[0], direction[1])


@wp.func
def continuous_mixture_u(u: float, share: float) -> float:
    """u for a one-sample mixture that draws piece 1 for u < share and piece 2 above, each sweeping the segment forward.

    Piece 2 runs backward instead, so the distance is a continuous function of u across the split and
    stratified numbers keep their gain there; u stays uniform (the map is a reflection of [share, 1)).
    """
    if u < share:
        return u
    return wp.min(1.0 + share - u, ws.ONE_MINUS_EPSILON)


# ---------------------------------------------------------------------------
# host access, for tests and figures
# ---------------------------------------------------------------------------

POINTS_RANDOMIZED = 0  # shuffled and scrambled, as the renderer draws them
POINTS_SCRAMBLED = 1  # scrambled, in the sequence's own order
POINTS_PLAIN = 2  # the Sobol' points themselves


@wp.kernel(enable_backward=False)
def points_kernel(seed: int, pixel: int, first: int, decision: int, dims: int, mode: int, out: wp.array(dtype=wp.vec2)):
    k = wp.tid()
    p = pixel_sample(seed, pixel, first + k)
    if mode == POINTS_RANDOMIZED:
        if dims == 1:
            out[k] = wp.vec2(sobol_1d(p, decision), 0.0)
        else:
            out[k] = sobol_2d(p, decision)
        return
    i = p.index
    y = sobol_partner_reversed(i)
    if mode == POINTS_SCRAMBLED:
        seed_x = next_seed(decision_seed(p, decision, 0))
        i = owen_reversed(i, seed_x)
        y = owen_reversed(y, next_seed(seed_x))
    out[k] = wp.vec2(to_unit(reverse_bits(i)), to_unit(reverse_bits(y)))


def sobol_points(n, seed=0, pixel=0, decision=0, dims=2, first=0, mode="randomized", device="cpu"):
    """Points ``first .. first + n - 1`` of a pixel's decision as float64 (n, dims).

    ``mode``: ``"randomized"`` (what the renderer draws), ``"scrambled"`` (Owen-scrambled, not shuffled)
    or ``"plain"`` (the unscrambled Sobol' points, the same for every seed and pixel).
    """
    from ..runtime import init_warp

    modes = {"randomized": POINTS_RANDOMIZED, "scrambled": POINTS_SCRAMBLED, "plain": POINTS_PLAIN}
    if mode not in modes:
        raise ValueError(f"unknown mode {mode!r}; valid modes: {', '.join(modes)}")
    if dims not in (1, 2):
        raise ValueError(f"dims must be 1 or 2, got {dims}")
    init_warp()
    out = wp.zeros(int(n), dtype=wp.vec2, device=device)
    wp.launch(points_kernel, dim=int(n), inputs=[int(seed), int(pixel), int(first), int(decision), int(dims), modes[mode], out], device=device)
    return out.numpy().astype(np.float64)[:, :dims]


def resolve_sampler(name):
    """The sampler's name, checked; ValueError naming the valid ones otherwise."""
    if name not in SAMPLERS:
        raise ValueError(f"unknown sampler {name!r}; valid samplers: {', '.join(SAMPLERS)}")
    return name
