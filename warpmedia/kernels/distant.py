"""Distance sampling on camera segments lit by a distant light: both transmittances, from one ray.

A distant light has no point near the ray to build N, equi-angular or the
paper's products on, so every point technique falls back to free flight there,
which samples only the transmittance toward the camera. In a bounded medium
most of the variation along a segment is the transmittance toward the light:
a cloud lit from above is dark along most of a chord through its lower half.
For the techniques whose registry entry asks for it (``distant_product``), the
camera segments lit by a distant light sample
exp(-sigma_t (t - t_lo) - sigma_t depth(t)) instead, depth(t) the distance from
x(t) to the medium's boundary toward the light, fitted through three nodes
(``warpmedia.sampling.exponential``) from one ray:

- at the segment's middle, the ray toward the light gives the depth there and
  the boundary's tangent plane where it leaves;
- at an end on the boundary that faces the light, the depth is 0;
- at any other end, the depth is that tangent plane's (where the plane faces
  the light), or the middle's.

On a lit segment of optical depth at most ``THIN_SEGMENT_DEPTH`` the light's
optical depth varies about as little (through one face of a convex medium, by
the segment's times |d . n| / |toward . n|): free flight alone is sampled
there (``product_cannot_pay``), a choice of the segment's that the pdf shares.

The fit only shapes the proposal; the shadow ray at the sampled point still
measures the light's transmittance exactly. A share ``DEFENSIVE_SHARE`` of the
samples is plain free flight, so that wherever the fit is wrong (a concave
boundary, nested media, an occluder it does not see) the weights stay within
1 / DEFENSIVE_SHARE of free flight's.
"""

import warp as wp

import warpmedia.sampling as ws

from ..constants import FLOAT_INF
from ..device.structs import SceneData
from .geometry import boundary_hit

wp.set_module_options({"enable_backward": False})

DEFENSIVE_SHARE = wp.constant(wp.float64(0.1))
# lit segments of at most this optical depth are sampled by free flight alone (product_cannot_pay): as
# for fitted_product's flat ranges, the proposal's mismatch is then at most about e^(1/2) either way
THIN_SEGMENT_DEPTH = wp.constant(1.0)
# the tangent plane is read only where the boundary it leaves through faces the light by this cosine
PLANE_COS_MIN = wp.constant(1.0e-3)


@wp.func
def no_light_point(ray: ws.RaySegment) -> ws.LightPoint:
    """The light point that free-flight sampling takes and ignores: a distant light has none."""
    return ws.LightPoint(position=ray.origin, normal=wp.vec3(0.0))


@wp.func
def end_depth(outward: wp.vec3, toward: wp.vec3, mid_depth: float, slope: float, dt: float, plane: wp.bool) -> float:
    """The depth toward the light at a segment end dt from the middle; outward is 0 where the end is no boundary."""
    if wp.dot(outward, toward) > 0.0:
        return 0.0  # on a boundary that faces the light: the light's ray leaves the medium at once
    if plane:
        return wp.max(mid_depth + slope * dt, 0.0)
    return mid_depth


@wp.func
def product_cannot_pay(ray: ws.RaySegment, medium: ws.MediumParams) -> wp.bool:
    """Whether the segment is too thin for the product to pay (a function of the segment alone)."""
    return medium.sigma_t * (ray.tmax - ray.tmin) <= THIN_SEGMENT_DEPTH


@wp.func
def distant_product_fit(
    scene: wp.ref[SceneData], ray: ws.RaySegment, toward: wp.vec3, sigma_t: float, start_outward: wp.vec3, end_outward: wp.vec3
) -> ws.TwoPieceExponential:
    """exp(-sigma_t (t - t_lo + depth(t))) through three nodes, or total = 0 where there is none to fit.

    start_outward and end_outward: the medium's outward normal at the segment's
    ends where they lie on its boundary, else 0. ``toward``: the unit direction
    to the light.
    """
    fit = ws.TwoPieceExponential()
    fit.total = wp.float64(0.0)
    lo = ray.tmin
    hi = ray.tmax
    if not (sigma_t > 0.0) or not (hi > lo) or not (hi < FLOAT_INF):
        return fit
    mid = 0.5 * (lo + hi)
    exit_hit = boundary_hit(scene, ray.origin + ray.direction * mid, toward, FLOAT_INF)
    if not (exit_hit.t < FLOAT_INF):
        return fit  # no boundary toward the light: the medium is unbounded there, and the light is out
    slope = float(0.0)
    exit_cos = wp.dot(toward, exit_hit.normal)
    plane = exit_cos > PLANE_COS_MIN
    if plane:
        slope = -wp.dot(ray.direction, exit_hit.normal) / exit_cos
    depth_lo = end_depth(start_outward, toward, exit_hit.t, slope, lo - mid, plane)
    depth_hi = end_depth(end_outward, toward, exit_hit.t, slope, hi - mid, plane)
    sig = wp.float64(sigma_t)
    return ws.two_piece_exponential(
        wp.float64(lo),
        wp.float64(mid),
        wp.float64(hi),
        sig * wp.float64(depth_lo),
        sig * (wp.float64(mid - lo) + wp.float64(exit_hit.t)),
        sig * (wp.float64(hi - lo) + wp.float64(depth_hi)),
    )


@wp.func
def mixture_pdf(fit: wp.ref[ws.TwoPieceExponential], ray: ws.RaySegment, medium: ws.MediumParams, t: float) -> wp.float32:
    free = wp.float64(ws.pdf_transmittance(ray, no_light_point(ray), medium, t))
    return wp.float32(DEFENSIVE_SHARE * free + (wp.float64(1.0) - DEFENSIVE_SHARE) * ws.pdf_two_piece_exponential(fit, wp.float64(t)))


@wp.func
def sample_distant_product(
    scene: wp.ref[SceneData], ray: ws.RaySegment, medium: ws.MediumParams, toward: wp.vec3, start_outward: wp.vec3, end_outward: wp.vec3, u: float
) -> ws.DistanceSample:
    """A distance on the segment for a distant light toward ``toward``: the fit, or free flight for a share."""
    no_light = no_light_point(ray)
    if product_cannot_pay(ray, medium):
        return ws.sample_transmittance(ray, no_light, medium, u)
    fit = distant_product_fit(scene, ray, toward, medium.sigma_t, start_outward, end_outward)
    if not (fit.total > wp.float64(0.0)):
        return ws.sample_transmittance(ray, no_light, medium, u)
    uu = wp.float64(u)
    t = float(0.0)
    if uu < DEFENSIVE_SHARE:
        t = ws.sample_transmittance(ray, no_light, medium, wp.min(wp.float32(uu / DEFENSIVE_SHARE), ws.ONE_MINUS_EPSILON)).t
    else:
        drawn = ws.sample_two_piece_exponential(fit, (uu - DEFENSIVE_SHARE) / (wp.float64(1.0) - DEFENSIVE_SHARE))
        t = wp.min(wp.max(wp.float32(drawn), ray.tmin), ray.tmax)
    pdf = mixture_pdf(fit, ray, medium, t)
    return ws.DistanceSample(t=t, pdf=pdf, weight=wp.where(pdf > wp.float32(0.0), wp.float32(1.0) / pdf, wp.float32(0.0)))


@wp.func
def pdf_distant_product(
    scene: wp.ref[SceneData], ray: ws.RaySegment, medium: ws.MediumParams, toward: wp.vec3, start_outward: wp.vec3, end_outward: wp.vec3, t: float
) -> wp.float32:
    if product_cannot_pay(ray, medium):
        return ws.pdf_transmittance(ray, no_light_point(ray), medium, t)
    fit = distant_product_fit(scene, ray, toward, medium.sigma_t, start_outward, end_outward)
    if not (fit.total > wp.float64(0.0)):
        return ws.pdf_transmittance(ray, no_light_point(ray), medium, t)
    return mixture_pdf(fit, ray, medium, t)
