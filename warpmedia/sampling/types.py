"""The structs and constants of the public Warp API.

Every distance sampler takes a :class:`RaySegment`, a :class:`LightPoint` and a
:class:`MediumParams`, plus one uniform number, and returns a
:class:`DistanceSample`. All four are plain float32 structs so that they can be
filled in any user kernel.
"""

import warp as wp

from ..constants import ONE_MINUS_EPSILON  # noqa: F401 - part of the public API: uniform numbers stay below it


@wp.struct
class RaySegment:
    """The part ``[tmin, tmax]`` of the ray ``origin + t * direction`` that lies in the medium.

    ``direction`` must be unit length, so that ``t`` is a distance. ``tmax`` may be
    ``+inf`` for a ray that leaves a global medium through open space.
    """

    origin: wp.vec3
    direction: wp.vec3
    tmin: wp.float32
    tmax: wp.float32


@wp.struct
class LightPoint:
    """A point on a light and the unit normal of the side that emits.

    A zero normal marks an isotropic point emitter: the techniques with an ``N``
    factor then drop the cosine and the whole ray is lit.
    """

    position: wp.vec3
    normal: wp.vec3


@wp.struct
class MediumParams:
    """A homogeneous medium: the scalar extinction the sampler uses, and the HG asymmetry g."""

    sigma_t: wp.float32
    g: wp.float32


@wp.struct
class DistanceSample:
    """A sampled distance along the ray, its density in t-measure, and the light's geometry over that density.

    ``pdf == 0`` means "no sample": the technique found nothing lit on the segment.
    ``weight`` is G / pdf at the sample, G = the light point's cosine toward it (1 for an
    isotropic point) over the squared distance: what single scattering multiplies by, in
    place of a G of its own over ``pdf``. Each technique computes it where the factors it
    shares with G cancel (point-normal's N, for one), in float64 at the sampled point: G
    evaluated anew at the float32 t, where the cosine vanishes at the lit range's ends,
    carries a rounding error the pdf does not, and their ratio has no bound there.
    """

    t: wp.float32
    pdf: wp.float32
    weight: wp.float32


@wp.struct
class AreaSample:
    """A point sampled on a light's surface, with its density in area measure."""

    position: wp.vec3
    normal: wp.vec3
    pdf: wp.float32


@wp.struct
class SolidAngleSample:
    """A point on a light drawn uniformly in a solid angle seen from a reference point x.

    ``pdf`` is the point's density in area measure, |cos at the light| / (r^2 solid_angle); 0 means
    "no point": the direction missed the light (a disk, sampled through its square) or x sees none of it.
    ``solid_angle`` is the solid angle sampled, 1 / the density in solid angle: for the point drawn it is
    G / pdf exactly (G = |cos at the light| / r^2), free of the cosine and the r^2 that it cancels.
    """

    position: wp.vec3
    normal: wp.vec3
    pdf: wp.float32
    solid_angle: wp.float32
