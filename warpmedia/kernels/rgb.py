"""Small operations on RGB triples (wp.vec3), shared by every estimator."""

import warp as wp

from ..constants import FLOAT_MAX, LUMINANCE

LUMINANCE_R = wp.constant(float(LUMINANCE[0]))
LUMINANCE_G = wp.constant(float(LUMINANCE[1]))
LUMINANCE_B = wp.constant(float(LUMINANCE[2]))

wp.set_module_options({"enable_backward": False})


@wp.func
def mean3(v: wp.vec3) -> float:
    return (v[0] + v[1] + v[2]) / 3.0


@wp.func
def max3(v: wp.vec3) -> float:
    return wp.max(wp.max(v[0], v[1]), v[2])


@wp.func(inline=True)
def all_finite(v: wp.vec3) -> wp.bool:
    """Whether no component is inf or NaN (NaN fails every comparison): wp.isfinite, without its call into Warp's runtime."""
    return wp.abs(v[0]) <= FLOAT_MAX and wp.abs(v[1]) <= FLOAT_MAX and wp.abs(v[2]) <= FLOAT_MAX


@wp.func(inline=True)
def luminance(v: wp.vec3) -> float:
    """The luminance of linear RGB (warpmedia.constants.LUMINANCE)."""
    return LUMINANCE_R * v[0] + LUMINANCE_G * v[1] + LUMINANCE_B * v[2]
