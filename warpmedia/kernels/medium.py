"""The medium walk: one ray's way through the media, segment by segment, for every estimator.

A ray crosses medium boundaries (closed meshes whose material names a medium)
and may end on an opaque surface. ``walk_begin`` starts a :class:`MediumWalk`;
each ``walk_next_segment`` returns the next :class:`MediumSegment` (its medium,
its ends, the boundary normals there, and how it ended: at a boundary, on a
surface, or nowhere) and the walk advanced past that boundary. Estimators loop
at most ``MAX_CROSSINGS`` times and decide what a segment means to them:

- ``shadow_transmittance``: the product of the segments' transmittances;
- free flight (``flight_through``): the optical depth still to go, carried
  from segment to segment, used by path rays and by the camera ray's first vertex;
- the camera-segment single-scattering estimate (``integrator.py``).

Homogeneous media are the simplest case of pbrt-v4's ``SampleT_maj``: one
majorant segment per medium interval, with majorant sigma_t, so both steps are
closed forms. In a grid medium (``grid.py``) the segment's majorant
segments come from a DDA through its majorant grid: ``transmittance_over``
is then ratio tracking over the segment's ray (it takes the RNG, and draws
nothing in homogeneous media), and free flight is delta tracking
(``grid_flight``), whose weights multiply those of the flight, which carries
its optical depth on through the grid. The walk and the estimators stay.

A segment gives its length two ways: ``gap + reach``, measured from the walk's
last crossing, free of the cancellation in t1 - t0 (path and shadow rays), and
``t1 - t0`` in the ray parameters that the camera's distance samplers see.
"""

import warp as wp

from ..constants import FLOAT_INF
from ..device.structs import COUNTER_CROSSINGS, SceneData
from .geometry import Hit, boundary_hit, closest_hit, is_boundary, medium_after_crossing, occluded, offset_length
from .grid import grid_transmittance
from .rng import uniform

wp.set_module_options({"enable_backward": False})

# how many medium boundaries a ray may cross before it is given up
MAX_CROSSINGS = 64

# how a segment ends
SEGMENT_BOUNDARY = wp.constant(0)  # at a medium boundary: the walk goes on in the medium beyond
SEGMENT_SURFACE = wp.constant(1)  # on an opaque surface
SEGMENT_ESCAPE = wp.constant(2)  # nothing before the ray's end (or ever)


@wp.struct
class MediumWalk:
    """Where a walk along o + t d stands: just past its last boundary crossing."""

    direction: wp.vec3
    position: wp.vec3  # where the next surface query starts
    t: wp.float32  # the ray parameter of position
    t_start: wp.float32  # the ray parameter where the current medium's segment began
    t_end: wp.float32  # the ray's end (+inf: none)
    remaining: wp.float32  # how far past position the walk may look
    gap: wp.float32  # the stretch of the current medium that the last boundary's offset skipped
    medium: wp.int32  # -1: vacuum
    start_outward: wp.vec3  # the current medium's outward normal where its segment began, or 0
    boundaries_only: wp.int32  # 1: opaque surfaces are not looked for (shadow rays test them beforehand)


@wp.struct
class MediumSegment:
    """One medium interval of a walk, from one boundary (or the ray's start) to the next surface."""

    medium: wp.int32
    # the medium whose scattering a camera segment's estimate gathers: ``medium``, or in a grid's box the
    # global medium that adds to the grid there (single_scatter's second estimate)
    scatterer: wp.int32
    kind: wp.int32  # SEGMENT_BOUNDARY, SEGMENT_SURFACE or SEGMENT_ESCAPE
    start: wp.vec3  # where the surface query started: gap past the segment's first point
    start_t: wp.float32  # the ray parameter of start
    t0: wp.float32  # the ray parameters of the segment's ends
    t1: wp.float32
    gap: wp.float32
    reach: wp.float32  # from start to the segment's end
    hit: Hit  # the surface at the end (t = +inf when the segment escapes)
    end_point: wp.vec3  # the surface point at the end (boundary or opaque surface)
    start_outward: wp.vec3  # the medium's outward normal at an end that lies on its boundary, else 0
    end_outward: wp.vec3


@wp.func(inline=True)
def walk_begin(position: wp.vec3, direction: wp.vec3, t: float, t_end: float, medium: wp.int32, boundaries_only: wp.int32) -> MediumWalk:
    """A walk from ``position`` (ray parameter t) along the unit ``direction`` up to t_end, starting in ``medium``."""
    w = MediumWalk()
    w.direction = direction
    w.position = position
    w.t = t
    w.t_start = t
    w.t_end = t_end
    w.remaining = t_end - t
    w.gap = 0.0
    w.medium = medium
    w.start_outward = wp.vec3(0.0, 0.0, 0.0)
    w.boundaries_only = boundaries_only
    return w


@wp.func(inline=True)
def walk_next_segment(scene: wp.ref[SceneData], walk: wp.ref[MediumWalk]):
    """The walk's next segment, and the walk advanced past the boundary it ends at (unchanged otherwise)."""
    seg = MediumSegment()
    seg.medium = walk.medium
    seg.scatterer = walk.medium
    seg.start = walk.position
    seg.start_t = walk.t
    seg.t0 = walk.t_start
    seg.gap = walk.gap
    seg.start_outward = walk.start_outward
    seg.end_outward = wp.vec3(0.0, 0.0, 0.0)
    h = Hit()
    if walk.boundaries_only != 0:
        h = boundary_hit(scene, walk.position, walk.direction, walk.remaining)
    else:
        h = closest_hit(scene, walk.position, walk.direction, walk.remaining)
    seg.hit = h
    seg.reach = wp.min(h.t, walk.remaining)
    seg.t1 = wp.min(walk.t + h.t, walk.t_end)
    nxt = walk
    if h.t >= FLOAT_INF or walk.t + h.t >= walk.t_end:
        seg.kind = SEGMENT_ESCAPE
        return seg, nxt
    hit_point = walk.position + walk.direction * h.t
    seg.end_point = hit_point
    if not is_boundary(scene, h.material):
        seg.kind = SEGMENT_SURFACE
        return seg, nxt
    seg.kind = SEGMENT_BOUNDARY
    # through the front of a boundary the medium is outside it: its outward normal is -normal
    seg.end_outward = wp.where(h.front != 0, -h.normal, h.normal)
    gap = offset_length(scene, hit_point)
    nxt.medium = medium_after_crossing(scene, h)
    nxt.gap = gap
    nxt.position = hit_point + walk.direction * gap
    nxt.t = seg.t1 + gap
    nxt.t_start = seg.t1
    nxt.remaining = walk.remaining - h.t - gap
    nxt.start_outward = wp.where(h.front != 0, h.normal, -h.normal)
    return seg, nxt


@wp.func(inline=True)
def segment_transmittance(scene: wp.ref[SceneData], medium: wp.int32, length: float) -> wp.vec3:
    """RGB transmittance over ``length`` of a medium (1 in vacuum; 0 or 1 over an infinite length)."""
    if medium < 0:
        return wp.vec3(1.0, 1.0, 1.0)
    st = scene.media[medium].sigma_t
    if length >= FLOAT_INF:
        return wp.vec3(wp.where(st[0] > 0.0, 0.0, 1.0), wp.where(st[1] > 0.0, 0.0, 1.0), wp.where(st[2] > 0.0, 0.0, 1.0))
    if st[0] == st[1] and st[1] == st[2]:
        # a grey medium: one exp gives all three channels, and the same bits as three
        grey = wp.exp(-st[0] * length)
        return wp.vec3(grey, grey, grey)
    return wp.vec3(wp.exp(-st[0] * length), wp.exp(-st[1] * length), wp.exp(-st[2] * length))


@wp.func(inline=True)
def grid_of(scene: wp.ref[SceneData], medium: wp.int32) -> wp.int32:
    """The index of the medium's grid in scene.grids, or -1 (vacuum, or a homogeneous medium)."""
    if medium < 0:
        return -1
    return scene.media[medium].grid


@wp.func(inline=True)
def stratified_transmittance(
    scene: wp.ref[SceneData], medium: wp.int32, o: wp.vec3, d: wp.vec3, t0: float, t1: float, length: float, u_offset: float, rng: wp.ref[wp.uint32]
) -> wp.vec3:
    """The RGB transmittance over [t0, t1] of the ray o + t d in ``medium``.

    Homogeneous media: ``segment_transmittance`` over ``length`` (no random numbers drawn).
    Grid media: the telescoping estimate (kernels/grid.py), unbiased; ``u_offset`` in [0, 1) is its first
    march's offset (a Sobol' number), negative for the stream's.
    """
    gi = grid_of(scene, medium)
    if gi >= 0:
        return grid_transmittance(scene.grids[gi], scene.majorants, o, d, t0, t1, u_offset, rng)
    return segment_transmittance(scene, medium, length)


@wp.func(inline=True)
def transmittance_over(
    scene: wp.ref[SceneData], medium: wp.int32, o: wp.vec3, d: wp.vec3, t0: float, t1: float, length: float, rng: wp.ref[wp.uint32]
) -> wp.vec3:
    """``stratified_transmittance`` with every number from the stream."""
    return stratified_transmittance(scene, medium, o, d, t0, t1, length, -1.0, rng)


@wp.func(inline=True)
def stratified_shadow_transmittance(
    scene: wp.ref[SceneData], x: wp.vec3, medium: wp.int32, d: wp.vec3, dist: float, u_offset: float, rng: wp.ref[wp.uint32]
) -> wp.vec3:
    """RGB transmittance from x toward d over dist (inf for a distant light), 0 if an opaque surface blocks it.

    ``u_offset``: the first grid segment's first march offset (``stratified_transmittance``), negative for the stream's.
    """
    zero = wp.vec3(0.0, 0.0, 0.0)
    reach = dist * (1.0 - 2.0 * scene.epsilon)  # stop short of the light's own surface
    if occluded(scene, x, d, reach):
        return zero
    if scene.has_boundaries == 0:
        # one medium all the way: the walk below would make one segment of it, [0, reach]
        return stratified_transmittance(scene, medium, x, d, 0.0, reach, reach, u_offset, rng)
    tr = wp.vec3(1.0, 1.0, 1.0)
    offset = u_offset
    walk = walk_begin(x, d, 0.0, reach, medium, 1)
    for crossing in range(MAX_CROSSINGS):
        seg, walk = walk_next_segment(scene, walk)
        seg_tr = stratified_transmittance(scene, seg.medium, x, d, seg.t0, seg.t1, seg.gap + seg.reach, offset, rng)
        if grid_of(scene, seg.medium) >= 0:
            offset = -1.0  # the segments' estimates multiply: the one number stratifies one of them
        tr = wp.cw_mul(tr, seg_tr)
        if seg.kind != SEGMENT_BOUNDARY:
            return tr
    wp.atomic_add(scene.counters, COUNTER_CROSSINGS, 1)  # given up: counted, and the renderer warns
    return zero


@wp.func(inline=True)
def shadow_transmittance(scene: wp.ref[SceneData], x: wp.vec3, medium: wp.int32, d: wp.vec3, dist: float, rng: wp.ref[wp.uint32]) -> wp.vec3:
    """``stratified_shadow_transmittance`` with every number from the stream."""
    return stratified_shadow_transmittance(scene, x, medium, d, dist, -1.0, rng)


@wp.struct
class FreeFlight:
    """A free flight under way: the RGB channel that draws the distance, and the optical depth still to go in it.

    The channel is chosen uniformly (spectral MIS over RGB), so the density of a
    flight is the mean over the channels of what each would give.
    """

    channel: wp.int32
    depth_left: wp.float32


@wp.func(inline=True)
def begin_free_flight(rng: wp.ref[wp.uint32]) -> FreeFlight:
    """A free flight's channel and optical depth, from two random numbers."""
    f = FreeFlight()
    f.channel = wp.min(int(uniform(rng) * 3.0), 2)
    f.depth_left = -wp.log(1.0 - uniform(rng))
    return f


@wp.func(inline=True)
def flight_through(scene: wp.ref[SceneData], flight: FreeFlight, medium: wp.int32, length: float):
    """Fly over ``length`` of ``medium``: (scattered there, distance to the event, the flight that goes on)."""
    sc = scene.media[medium].sigma_t[flight.channel]
    if sc * length >= flight.depth_left:
        return True, flight.depth_left / sc, flight
    rest = flight
    rest.depth_left = flight.depth_left - sc * length
    return False, 0.0, rest

