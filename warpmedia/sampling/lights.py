"""Points on lights: uniform in area, or uniform in the solid angle a light subtends from a point.

The distance samplers take one point on a light; these functions draw it.
The area samplers (``sample_rect``, ``sample_disk``, ``sample_sphere``,
``sample_triangle``, ``sample_mesh``) return an :class:`AreaSample` whose ``pdf``
is per unit area of the light's surface, and whose ``normal`` is the emitting
side's. The solid-angle samplers (``sample_rect_solid_angle``: Urena, Fajardo
and King's spherical rectangles, 2013; ``sample_disk_solid_angle``: the disk's
circumscribed square by the same map, the corners' directions missing;
``sample_sphere_solid_angle``: the cone of directions a sphere subtends) return
a :class:`SolidAngleSample`: its ``pdf`` is still per unit area, and its
``solid_angle`` is G / pdf, which stays bounded where the light is close.
"""

import warp as wp

from .phase import frame_from
from .types import AreaSample, SolidAngleSample

from ..constants import PI, TWO_PI

# a reference point within this squared distance of a sphere light's centre, in units of r^2, is on or inside
# it: its cone of directions is undefined (sample_sphere_solid_angle gives no point)
SPHERE_CONE_MIN_DISTANCE2 = wp.constant(1.0001)


@wp.func
def sample_rect(center: wp.vec3, axis_u: wp.vec3, axis_v: wp.vec3, normal: wp.vec3, u1: float, u2: float) -> AreaSample:
    """Uniform on the rectangle center + x axis_u + y axis_v, |x|, |y| <= 1 (axes are half-extents)."""
    p = center + axis_u * (2.0 * u1 - 1.0) + axis_v * (2.0 * u2 - 1.0)
    area = 4.0 * wp.length(wp.cross(axis_u, axis_v))
    return AreaSample(position=p, normal=normal, pdf=1.0 / area)


@wp.func
def concentric_disk(u1: float, u2: float) -> wp.vec2:
    """Shirley-Chiu concentric map of the unit square onto the unit disk (area preserving)."""
    a = 2.0 * u1 - 1.0
    b = 2.0 * u2 - 1.0
    if a == 0.0 and b == 0.0:
        return wp.vec2(0.0, 0.0)
    r = float(0.0)
    phi = float(0.0)
    if wp.abs(a) > wp.abs(b):
        r = a
        phi = (PI / 4.0) * (b / a)
    else:
        r = b
        phi = (PI / 2.0) - (PI / 4.0) * (a / b)
    return wp.vec2(r * wp.cos(phi), r * wp.sin(phi))


@wp.func
def sample_disk(center: wp.vec3, normal: wp.vec3, radius: float, u1: float, u2: float) -> AreaSample:
    """Uniform on the disk of ``radius`` around ``center`` in the plane orthogonal to the unit ``normal``."""
    d = concentric_disk(u1, u2)
    wx, wy = frame_from(normal)
    p = center + (wx * d[0] + wy * d[1]) * radius
    return AreaSample(position=p, normal=normal, pdf=1.0 / (PI * radius * radius))


@wp.func
def sample_sphere(center: wp.vec3, radius: float, u1: float, u2: float) -> AreaSample:
    """Uniform on the whole sphere; the normal points outward."""
    z = 1.0 - 2.0 * u1
    rxy = wp.sqrt(wp.max(0.0, 1.0 - z * z))
    phi = 2.0 * PI * u2
    n = wp.vec3(rxy * wp.cos(phi), rxy * wp.sin(phi), z)
    return AreaSample(position=center + n * radius, normal=n, pdf=1.0 / (4.0 * PI * radius * radius))


@wp.func
def sample_triangle(p0: wp.vec3, p1: wp.vec3, p2: wp.vec3, u1: float, u2: float) -> AreaSample:
    """Uniform on a triangle; the normal is that of the counter-clockwise winding p0, p1, p2."""
    su = wp.sqrt(u1)
    b0 = 1.0 - su
    b1 = u2 * su
    c = wp.cross(p1 - p0, p2 - p0)
    double_area = wp.length(c)
    p = p0 * b0 + p1 * b1 + p2 * (1.0 - b0 - b1)
    return AreaSample(position=p, normal=c / double_area, pdf=2.0 / double_area)


@wp.func
def pick_by_cdf(cdf: wp.array(dtype=float), first: int, count: int, u: float) -> int:
    """The index i in [first, first + count) with cdf[i-1] <= u < cdf[i] (cdf ends at 1), by bisection."""
    lo = first
    hi = first + count - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if cdf[mid] <= u:
            lo = mid + 1
        else:
            hi = mid
    return lo


@wp.func
def sample_mesh(
    points: wp.array(dtype=wp.vec3),
    indices: wp.array(dtype=wp.int32),
    area_cdf: wp.array(dtype=float),
    first: int,
    count: int,
    total_area: float,
    u_pick: float,
    u1: float,
    u2: float,
) -> AreaSample:
    """Uniform on a triangle mesh: a triangle picked in proportion to its area, then a point on it.

    ``area_cdf[first:first + count]`` is the running share of the triangles' areas,
    ending at 1; ``indices`` holds three vertex indices per triangle.
    """
    tri = pick_by_cdf(area_cdf, first, count, u_pick)
    s = sample_triangle(points[indices[3 * tri]], points[indices[3 * tri + 1]], points[indices[3 * tri + 2]], u1, u2)
    return AreaSample(position=s.position, normal=s.normal, pdf=1.0 / total_area)


# ---------------------------------------------------------------------------
# uniform in solid angle
# ---------------------------------------------------------------------------


@wp.struct
class SphericalRect:
    """A rectangle as seen from a point x, in the frame of Urena et al. (2013) at x: what sampling it needs.

    The rectangle spans [x0, x1] x [y0, y1] at height z0 < 0 along (ex, ey, ez), ez turned away from the
    rectangle's side that x is on; ``solid_angle`` is the area of its spherical rectangle (0 for x in its
    plane); (cos_k, sin_k) is the paper's angle k, 2 pi less the inner angles at its last two corners.
    """

    origin: wp.vec3
    ex: wp.vec3
    ey: wp.vec3
    ez: wp.vec3
    x0: wp.float32
    x1: wp.float32
    y0: wp.float32
    y1: wp.float32
    z0: wp.float32
    b0: wp.float32
    b1: wp.float32
    cos_k: wp.float32
    sin_k: wp.float32
    solid_angle: wp.float32


@wp.func
def complex_mul(a: wp.vec2d, b: wp.vec2d) -> wp.vec2d:
    return wp.vec2d(a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])


@wp.func
def spherical_rect(center: wp.vec3, axis_u: wp.vec3, axis_v: wp.vec3, x: wp.vec3) -> SphericalRect:
    """The rectangle center + s axis_u + t axis_v (|s|, |t| <= 1, orthogonal half-extents) seen from x.

    The inner angle g_i at each corner of the spherical rectangle is the argument of a complex number
    (cos g_i, sin g_i) up to a positive factor, in closed form in the corners' coordinates; the solid
    angle, g_0 + g_1 + g_2 + g_3 - 2 pi, is then the argument of their product, free of the cancellation
    against 2 pi that leaves a far rectangle's solid angle to float32 rounding (3e-4 sr lost 0.2%). The
    products are formed in float64, where the float32 coordinates' products are exact.
    """
    q = SphericalRect()
    q.origin = x
    half_u = wp.length(axis_u)
    half_v = wp.length(axis_v)
    q.ex = axis_u / half_u
    q.ey = axis_v / half_v
    q.ez = wp.cross(q.ex, q.ey)
    corner = center - axis_u - axis_v - x
    q.x0 = wp.dot(corner, q.ex)
    q.y0 = wp.dot(corner, q.ey)
    q.z0 = wp.dot(corner, q.ez)
    if q.z0 > 0.0:
        q.z0 = -q.z0
        q.ez = -q.ez
    q.x1 = q.x0 + 2.0 * half_u
    q.y1 = q.y0 + 2.0 * half_v
    if q.z0 == 0.0:
        return q  # x in the rectangle's plane: it sees no solid angle of it
    x0 = wp.float64(q.x0)
    x1 = wp.float64(q.x1)
    y0 = wp.float64(q.y0)
    y1 = wp.float64(q.y1)
    z0 = wp.float64(q.z0)
    zz = z0 * z0
    h = -z0
    # (cos g_i, sin g_i) times (the lengths of the two edge-plane normals that meet at corner i)
    c0 = wp.vec2d(y0 * x1, h * wp.sqrt(x1 * x1 + y0 * y0 + zz))
    c1 = wp.vec2d(-x1 * y1, h * wp.sqrt(x1 * x1 + y1 * y1 + zz))
    c2 = wp.vec2d(x0 * y1, h * wp.sqrt(x0 * x0 + y1 * y1 + zz))
    c3 = wp.vec2d(-x0 * y0, h * wp.sqrt(x0 * x0 + y0 * y0 + zz))
    last = complex_mul(c2, c3)
    whole = complex_mul(complex_mul(c0, c1), last)
    # the argument in float32, of the product scaled to at most 1: each component keeps its relative digits
    scale = wp.max(wp.abs(whole[0]), wp.abs(whole[1]))
    sa = wp.atan2(float(whole[1] / scale), float(whole[0] / scale))
    if sa < 0.0:
        sa = sa + TWO_PI
    q.solid_angle = sa
    # k = 2 pi - g2 - g3
    norm = wp.sqrt(last[0] * last[0] + last[1] * last[1])
    q.cos_k = float(last[0] / norm)
    q.sin_k = float(-last[1] / norm)
    # the z components of the normals of the planes through x and the edges y = y0 and y = y1
    q.b0 = -q.y0 / wp.sqrt(q.z0 * q.z0 + q.y0 * q.y0)
    q.b1 = q.y1 / wp.sqrt(q.z0 * q.z0 + q.y1 * q.y1)
    return q


@wp.func
def spherical_rect_point(q: SphericalRect, u1: float, u2: float) -> wp.vec3:
    """The point of the rectangle whose direction from q.origin is (u1, u2) under the area-preserving map.

    cos and sin of the paper's angle u1 S + k by the angle sum, so that a small S keeps its digits. The
    paper's x_u = -c_u z0 / sqrt(1 - c_u^2), c_u = sign(f_u) / sqrt(f_u^2 + b0^2), f_u = n / sin(a_u), is
    taken as -sign(n) sin(a_u) z0 / sqrt(n^2 - (1 - b0^2) sin^2(a_u)), the same number with one square
    root and one division instead of three of each in a row (n^2 below (1 - b0^2) sin^2 where c_u's
    magnitude passes 1: x_u at the edge on f_u's side).
    """
    phi = u1 * q.solid_angle
    cos_phi = wp.cos(phi)
    sin_phi = wp.sin(phi)
    cos_au = q.cos_k * cos_phi - q.sin_k * sin_phi
    sin_au = q.sin_k * cos_phi + q.cos_k * sin_phi
    n = cos_au * q.b0 - q.b1
    along = wp.where(n * sin_au > 0.0, wp.abs(sin_au), -wp.abs(sin_au))  # sign(f_u) |sin(a_u)|, f_u = 0 negative
    rest = n * n - (1.0 - q.b0 * q.b0) * (sin_au * sin_au)
    xu = -(along * q.z0) / wp.sqrt(wp.max(rest, 1.0e-30))
    xu = wp.clamp(xu, q.x0, q.x1)
    dd2 = xu * xu + q.z0 * q.z0
    h0 = q.y0 / wp.sqrt(dd2 + q.y0 * q.y0)
    h1 = q.y1 / wp.sqrt(dd2 + q.y1 * q.y1)
    hv = h0 + u2 * (h1 - h0)
    hv2 = hv * hv
    yv = q.y1
    if hv2 < 1.0 - 1.0e-6:
        yv = wp.clamp(hv * wp.sqrt(dd2 / (1.0 - hv2)), q.y0, q.y1)
    return q.origin + q.ex * xu + q.ey * yv + q.ez * q.z0


@wp.func
def rect_solid_angle(center: wp.vec3, axis_u: wp.vec3, axis_v: wp.vec3, x: wp.vec3) -> float:
    """The solid angle the rectangle center + s axis_u + t axis_v (|s|, |t| <= 1) subtends from x."""
    return spherical_rect(center, axis_u, axis_v, x).solid_angle


@wp.func
def solid_angle_area_pdf(x: wp.vec3, y: wp.vec3, normal: wp.vec3, solid_angle: float) -> float:
    """The area density at y of a point drawn uniformly in ``solid_angle`` from x: |cos at y| / (r^2 solid_angle)."""
    w = y - x
    r2 = wp.dot(w, w)
    return wp.abs(wp.dot(normal, w)) / (r2 * wp.sqrt(r2) * solid_angle)


@wp.func
def sample_rect_solid_angle(center: wp.vec3, axis_u: wp.vec3, axis_v: wp.vec3, normal: wp.vec3, x: wp.vec3, u1: float, u2: float) -> SolidAngleSample:
    """A point of the rectangle (orthogonal half-extents axis_u, axis_v) uniform in the solid angle it subtends from x.

    Either side of the rectangle is sampled; the caller decides whether that side emits.
    No point (pdf 0) where x is in the rectangle's plane.
    """
    s = SolidAngleSample()
    s.normal = normal
    q = spherical_rect(center, axis_u, axis_v, x)
    if not (q.solid_angle > 0.0):
        return s
    s.position = spherical_rect_point(q, u1, u2)
    s.solid_angle = q.solid_angle
    s.pdf = solid_angle_area_pdf(x, s.position, normal, q.solid_angle)
    return s


@wp.func
def disk_square(center: wp.vec3, normal: wp.vec3, radius: float, x: wp.vec3) -> SphericalRect:
    """The square circumscribing a disk, as seen from x (its axes those of ``frame_from(normal)``)."""
    wx, wy = frame_from(normal)
    return spherical_rect(center, wx * radius, wy * radius, x)


@wp.func
def sample_disk_solid_angle(center: wp.vec3, normal: wp.vec3, radius: float, x: wp.vec3, u1: float, u2: float) -> SolidAngleSample:
    """A point of the disk uniform in the solid angle of its circumscribed square from x; pdf 0 where it misses the disk.

    The square's spherical rectangle has an exact area-preserving map and the disk does not (its spherical
    ellipse needs a numerical inversion): its corners' directions, at most 1 - pi/4 of them, give no point,
    and every point of the disk has density 1 / the square's solid angle.
    """
    s = SolidAngleSample()
    s.normal = normal
    q = disk_square(center, normal, radius, x)
    if not (q.solid_angle > 0.0):
        return s
    p = spherical_rect_point(q, u1, u2)
    s.position = p
    s.solid_angle = q.solid_angle
    off = p - center
    if wp.dot(off, off) <= radius * radius:
        s.pdf = solid_angle_area_pdf(x, p, normal, q.solid_angle)
    return s


@wp.func
def sphere_cone(center: wp.vec3, radius: float, x: wp.vec3) -> wp.vec2:
    """(1 - cos of the half-angle, solid angle) of the cone of directions a sphere subtends from x outside it."""
    to_center = center - x
    sin2_max = radius * radius / wp.dot(to_center, to_center)
    one_minus_cos = sin2_max / (1.0 + wp.sqrt(wp.max(0.0, 1.0 - sin2_max)))
    return wp.vec2(one_minus_cos, TWO_PI * one_minus_cos)


@wp.func
def sample_cone(axis: wp.vec3, one_minus_cos_max: float, u1: float, u2: float) -> wp.vec3:
    """Uniform direction in the cone of half-angle acos(1 - one_minus_cos_max) around the unit axis.

    The cone is given by 1 - cos of its half-angle, and the sine by (1 - c)(1 + c), so that a narrow
    cone (a small sphere far away) keeps its digits: 1 - cos_max formed in float32 lost 12% of a 1e-6 sr one.
    """
    below = u1 * one_minus_cos_max
    c = 1.0 - below
    s = wp.sqrt(wp.max(0.0, below * (2.0 - below)))
    phi = TWO_PI * u2
    wx, wy = frame_from(axis)
    return wp.normalize(wx * (s * wp.cos(phi)) + wy * (s * wp.sin(phi)) + axis * c)


@wp.func
def sample_sphere_solid_angle(center: wp.vec3, radius: float, x: wp.vec3, u1: float, u2: float) -> SolidAngleSample:
    """A point of the sphere uniform in the cone of directions it subtends from x: the cap x sees, outward normal.

    No point (pdf 0) for x on or inside the sphere (within SPHERE_CONE_MIN_DISTANCE2). The intersection is
    found from the ray's distance to the centre, r^2 - |perp|^2, not from b^2 - (|c|^2 - r^2): for a small
    sphere far away those two differ in their 8th digit, and float32 left the point, and the cosine at it,
    to rounding.
    """
    s = SolidAngleSample()
    to_center = center - x
    dist2 = wp.dot(to_center, to_center)
    r2 = radius * radius
    if dist2 <= r2 * SPHERE_CONE_MIN_DISTANCE2:
        return s
    dist = wp.sqrt(dist2)
    axis = to_center / dist
    cone = sphere_cone(center, radius, x)
    d = sample_cone(axis, cone[0], u1, u2)
    # the near intersection of x + s d with the sphere (tangent when rounding misses it): perp is the
    # centre's offset from the ray's line, so r^2 - |perp|^2 = (half the chord)^2, free of cancellation
    b = wp.dot(to_center, d)
    perp = to_center - d * b
    half_chord = wp.sqrt(wp.max(r2 - wp.dot(perp, perp), 0.0))
    t = b - half_chord
    s.position = x + d * t
    # position - centre = -(perp + d half_chord), of length r: its cosine with -d is half_chord / r
    s.normal = -(perp + d * half_chord) / radius
    s.solid_angle = cone[1]
    # a direction that rounding puts past the limb meets it tangentially: its cosine is floored, so that
    # every direction of the cone gives a point (pdf > 0), as it does in exact arithmetic
    s.pdf = wp.max(half_chord / radius, 1.0e-7) / (t * t * cone[1])
    return s


@wp.func
def pdf_sphere_solid_angle(center: wp.vec3, radius: float, x: wp.vec3, y: wp.vec3) -> float:
    """The area density at y (on the sphere) of ``sample_sphere_solid_angle`` from x: 0 off the cap x sees."""
    to_center = center - x
    if wp.dot(to_center, to_center) <= radius * radius * SPHERE_CONE_MIN_DISTANCE2:
        return 0.0
    w = y - x
    r2 = wp.dot(w, w)
    cos_light = -wp.dot((y - center) / radius, w) / wp.sqrt(r2)
    if not (cos_light > 0.0):
        return 0.0
    return cos_light / (r2 * sphere_cone(center, radius, x)[1])
