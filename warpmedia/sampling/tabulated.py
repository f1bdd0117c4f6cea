"""The oracle: a piecewise-linear table of the full product rho . T . N over the lit range.

``tabulated_product`` evaluates the exact integrand at ``TABLE_BINS + 1`` nodes
evenly spaced in theta, interpolates linearly between them and samples that
density through its CDF. It is an evaluation oracle, not a production sampler:
it costs about ``TABLE_BINS`` integrand evaluations per sample and per pdf. Its
variance shows what a sampler of the full product can reach.

Nodes are floored at ``TABLE_FLOOR`` times the largest node, so that the table
is positive wherever the integrand is, even where T underflows.
"""

import warp as wp

from .basic import advance_angle, angle_span, no_sample
from .frame import F64_INF, SegmentFrame, dist_to_light, geometry_at, in_support, make_frame, phase_rel, support_point, to_ray_t, transmittance_rel
from .types import DistanceSample, LightPoint, MediumParams, RaySegment

TABLE_BINS = 64
TABLE_BINS_F64 = wp.constant(wp.float64(TABLE_BINS))
TABLE_FLOOR = wp.constant(wp.float64(1.0e-4))

table_nodes = wp.types.vector(length=TABLE_BINS + 1, dtype=wp.float64)


@wp.func
def integrand_at(fr: SegmentFrame, s: wp.float64) -> wp.float64:
    """rho . T . N at s, up to a constant, in theta-measure (G dt = N / D dtheta)."""
    if s >= F64_INF:
        return wp.float64(0.0)
    cosine = wp.float64(1.0)
    if fr.isotropic == 0:
        cosine = wp.max((fr.a * fr.dist + fr.b * s) / dist_to_light(fr, s), wp.float64(0.0))
    return cosine * phase_rel(fr, s) * transmittance_rel(fr, s, fr.s_lo)


@wp.struct
class ProductTable:
    """Node values at angles j * step from the start of the lit range (angles measured from there)."""

    nodes: table_nodes
    step: wp.float64
    total: wp.float64  # integral of the interpolated table in theta


@wp.func
def build_table(fr: SegmentFrame) -> ProductTable:
    tab = ProductTable()
    tab.step = angle_span(fr.dist, fr.s_lo, fr.s_hi) / TABLE_BINS_F64
    largest = wp.float64(0.0)
    for j in range(TABLE_BINS + 1):
        s = advance_angle(fr.dist, fr.s_lo, fr.s_hi, wp.tan(wp.float64(0.5) * wp.float64(j) * tab.step))
        value = integrand_at(fr, s)
        tab.nodes[j] = value
        largest = wp.max(largest, value)
    floor = TABLE_FLOOR * largest
    total = wp.float64(0.0)
    for j in range(TABLE_BINS + 1):
        tab.nodes[j] = wp.max(tab.nodes[j], floor)
        if j > 0:
            total += wp.float64(0.5) * (tab.nodes[j - 1] + tab.nodes[j])
    tab.total = total * tab.step
    return tab


@wp.func
def table_density(fr: SegmentFrame, tab: ProductTable, s: wp.float64) -> wp.float64:
    """The table's density at s, in t-measure."""
    if s < fr.s_lo or s > fr.s_hi or s >= F64_INF:
        return wp.float64(0.0)
    x = angle_span(fr.dist, fr.s_lo, s) / tab.step
    j = wp.clamp(wp.int32(wp.floor(x)), 0, TABLE_BINS - 1)
    frac = wp.clamp(x - wp.float64(j), wp.float64(0.0), wp.float64(1.0))
    value = tab.nodes[j] + frac * (tab.nodes[j + 1] - tab.nodes[j])
    return value / tab.total * fr.dist / (fr.dist * fr.dist + s * s)


@wp.func
def table_invert(fr: SegmentFrame, tab: ProductTable, u: wp.float64) -> wp.float64:
    target = u * tab.total / tab.step  # in units of node value x bin
    cumulative = wp.float64(0.0)
    j = TABLE_BINS - 1
    mass = wp.float64(0.0)
    for i in range(TABLE_BINS):
        mass = wp.float64(0.5) * (tab.nodes[i] + tab.nodes[i + 1])
        if cumulative + mass >= target:
            j = i
            break
        cumulative += mass
    if j == TABLE_BINS - 1:
        mass = wp.float64(0.5) * (tab.nodes[j] + tab.nodes[j + 1])
    # inside bin j the density is linear, f0 + (f1 - f0) x: solve its CDF by the stable root
    f0 = tab.nodes[j]
    slope = tab.nodes[j + 1] - f0
    area = wp.clamp(target - cumulative, wp.float64(0.0), mass)
    x = wp.float64(2.0) * area / (f0 + wp.sqrt(wp.max(f0 * f0 + wp.float64(2.0) * slope * area, wp.float64(0.0))))
    alpha = (wp.float64(j) + wp.clamp(x, wp.float64(0.0), wp.float64(1.0))) * tab.step
    return advance_angle(fr.dist, fr.s_lo, fr.s_hi, wp.tan(wp.float64(0.5) * alpha))


@wp.func
def sample_tabulated_product(ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
    """The oracle: a 64-bin piecewise-linear fit of rho . T . N in theta, sampled by its CDF."""
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return no_sample(ray)
    tab = build_table(fr)
    if not (tab.total > wp.float64(0.0)):
        return no_sample(ray)
    s = table_invert(fr, tab, wp.float64(u))
    if s >= F64_INF:
        return no_sample(ray)
    t = to_ray_t(fr, s, ray)
    sc = support_point(fr, fr.s_lo, fr.s_hi, t)
    density = table_density(fr, tab, sc)
    # the table's nodes are floored above 0, so G over it in float64 at sc is bounded and vanishes with the cosine
    weight = wp.where(density > wp.float64(0.0), geometry_at(fr, sc) / density, wp.float64(0.0))
    return DistanceSample(t=t, pdf=wp.float32(density), weight=wp.float32(weight))


@wp.func
def pdf_tabulated_product(ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
    fr = make_frame(ray, light, medium)
    if fr.lit == 0:
        return wp.float32(0.0)
    if not in_support(fr, fr.s_lo, fr.s_hi, t):
        return wp.float32(0.0)
    tab = build_table(fr)
    if not (tab.total > wp.float64(0.0)):
        return wp.float32(0.0)
    return wp.float32(table_density(fr, tab, support_point(fr, fr.s_lo, fr.s_hi, t)))
