"""Techniques by name and by integer id.

``TECHNIQUES`` is the public tuple of names; a technique's id is its index there.
``sample_distance_by_id`` and ``pdf_distance_by_id`` dispatch on that id inside a
kernel. A kernel that knows its technique at build time should call the
technique's own functions (see ``technique_functions``) so that it compiles only
that one.
"""

from dataclasses import dataclass

import warp as wp

from .basic import (
    pdf_equiangular,
    pdf_equiangular_clamped,
    pdf_point_normal,
    pdf_transmittance,
    pdf_uniform,
    sample_equiangular,
    sample_equiangular_clamped,
    sample_point_normal,
    sample_transmittance,
    sample_uniform,
)
from .bezier import (
    pdf_bezier_phase_taylor_tr_normal,
    pdf_bezier_tr_taylor_phase,
    pdf_bezier_tr_taylor_phase_normal,
    sample_bezier_phase_taylor_tr_normal,
    sample_bezier_tr_taylor_phase,
    sample_bezier_tr_taylor_phase_normal,
)
from .fitted import pdf_fitted_product, sample_fitted_product
from .tabulated import pdf_tabulated_product, sample_tabulated_product
from .taylor import (
    pdf_taylor_phase_normal,
    pdf_taylor_tr_normal,
    sample_taylor_phase_normal,
    sample_taylor_tr_normal,
)
from .types import DistanceSample, LightPoint, MediumParams, RaySegment


@dataclass(frozen=True)
class Technique:
    name: str
    notation: str
    description: str
    sample: object
    pdf: object
    # on camera segments lit by a distant light, where no point-based technique applies, the renderer
    # samples free flight times the light's transmittance (render/distant.py) instead of free flight alone
    distant_product: bool = False


_TABLE = (
    Technique("uniform", "-", "uniform in t over the segment (equi-angular if it is open)", sample_uniform, pdf_uniform),
    Technique("transmittance", "-", "free-flight sampling, exp(-sigma_t t) truncated to the segment", sample_transmittance, pdf_transmittance),
    Technique("equiangular", "[KF12]", "equi-angular: uniform in the angle seen from the light point", sample_equiangular, pdf_equiangular),
    Technique(
        "equiangular_clamped", "[KF12] clamped", "equi-angular over the lit part of the segment only", sample_equiangular_clamped, pdf_equiangular_clamped
    ),
    Technique("point_normal", "N", "point-normal: the light cosine and 1/r^2, in closed form", sample_point_normal, pdf_point_normal),
    Technique("taylor_tr_normal", "T_T*N", "Taylor polynomial of the transmittance times N", sample_taylor_tr_normal, pdf_taylor_tr_normal),
    Technique("taylor_phase_normal", "T_rho*N", "Taylor polynomial of the phase function times N", sample_taylor_phase_normal, pdf_taylor_phase_normal),
    Technique(
        "bezier_phase_taylor_tr_normal",
        "B_rho(T_T*N)",
        "T_T*N warped by a Bezier fit of the phase function",
        sample_bezier_phase_taylor_tr_normal,
        pdf_bezier_phase_taylor_tr_normal,
    ),
    Technique(
        "bezier_tr_taylor_phase_normal",
        "B_T(T_rho*N)",
        "T_rho*N warped by a Bezier fit of the transmittance",
        sample_bezier_tr_taylor_phase_normal,
        pdf_bezier_tr_taylor_phase_normal,
    ),
    Technique(
        "bezier_tr_taylor_phase",
        "B_T(T_rho)",
        "T_rho warped by a Bezier fit of the transmittance, no cosine (point lights)",
        sample_bezier_tr_taylor_phase,
        pdf_bezier_tr_taylor_phase,
    ),
    Technique(
        "tabulated_product",
        "oracle",
        "64-bin piecewise-linear table of the full product (reference, slow)",
        sample_tabulated_product,
        pdf_tabulated_product,
    ),
    Technique(
        "fitted_product",
        "L_rhoT(N), ours",
        "beyond the paper: point-normal warped by a 10-piece linear fit of rho*T over the lit range; both transmittances for distant lights",
        sample_fitted_product,
        pdf_fitted_product,
        distant_product=True,
    ),
)

TECHNIQUES = tuple(t.name for t in _TABLE)
# the paper's techniques, its oracle included; the others go beyond it
PAPER_TECHNIQUES = TECHNIQUES[: TECHNIQUES.index("tabulated_product") + 1]
TECHNIQUE_INFO = {t.name: t for t in _TABLE}


def technique_id(name: str) -> int:
    """The integer id of a technique name, or ValueError listing the valid names."""
    try:
        return TECHNIQUES.index(name)
    except ValueError:
        raise ValueError(f"unknown technique {name!r}; valid techniques: {', '.join(TECHNIQUES)}") from None


def technique_functions(name: str):
    """The (sample, pdf) pair of Warp functions of a technique."""
    info = TECHNIQUE_INFO.get(name)
    if info is None:
        technique_id(name)
    return info.sample, info.pdf


# inlined into the calling kernel: compiled as a function of its own, the switch over every
# technique made clang build each branch less well, adding 0 to 70 ns per sample (equiangular: 55)
@wp.func(inline=True)
def sample_distance_by_id(technique: wp.int32, ray: RaySegment, light: LightPoint, medium: MediumParams, u: wp.float32) -> DistanceSample:
    """Sample a distance with the technique of id ``technique`` (its index in ``TECHNIQUES``)."""
    if technique == 0:
        return sample_uniform(ray, light, medium, u)
    if technique == 1:
        return sample_transmittance(ray, light, medium, u)
    if technique == 2:
        return sample_equiangular(ray, light, medium, u)
    if technique == 3:
        return sample_equiangular_clamped(ray, light, medium, u)
    if technique == 4:
        return sample_point_normal(ray, light, medium, u)
    if technique == 5:
        return sample_taylor_tr_normal(ray, light, medium, u)
    if technique == 6:
        return sample_taylor_phase_normal(ray, light, medium, u)
    if technique == 7:
        return sample_bezier_phase_taylor_tr_normal(ray, light, medium, u)
    if technique == 8:
        return sample_bezier_tr_taylor_phase_normal(ray, light, medium, u)
    if technique == 9:
        return sample_bezier_tr_taylor_phase(ray, light, medium, u)
    if technique == 10:
        return sample_tabulated_product(ray, light, medium, u)
    if technique == 11:
        return sample_fitted_product(ray, light, medium, u)
    return DistanceSample(t=ray.tmin, pdf=wp.float32(0.0))


# inlined into the calling kernel: compiled as a function of its own, the switch over every
# technique made clang build each branch less well, adding 0 to 70 ns per sample (equiangular: 55)
@wp.func(inline=True)
def pdf_distance_by_id(technique: wp.int32, ray: RaySegment, light: LightPoint, medium: MediumParams, t: wp.float32) -> wp.float32:
    """The t-density of technique ``technique`` at t."""
    if technique == 0:
        return pdf_uniform(ray, light, medium, t)
    if technique == 1:
        return pdf_transmittance(ray, light, medium, t)
    if technique == 2:
        return pdf_equiangular(ray, light, medium, t)
    if technique == 3:
        return pdf_equiangular_clamped(ray, light, medium, t)
    if technique == 4:
        return pdf_point_normal(ray, light, medium, t)
    if technique == 5:
        return pdf_taylor_tr_normal(ray, light, medium, t)
    if technique == 6:
        return pdf_taylor_phase_normal(ray, light, medium, t)
    if technique == 7:
        return pdf_bezier_phase_taylor_tr_normal(ray, light, medium, t)
    if technique == 8:
        return pdf_bezier_tr_taylor_phase_normal(ray, light, medium, t)
    if technique == 9:
        return pdf_bezier_tr_taylor_phase(ray, light, medium, t)
    if technique == 10:
        return pdf_tabulated_product(ray, light, medium, t)
    if technique == 11:
        return pdf_fitted_product(ray, light, medium, t)
    return wp.float32(0.0)
