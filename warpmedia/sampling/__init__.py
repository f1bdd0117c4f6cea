"""Distance sampling for single scattering in homogeneous media, as Warp functions.

Every technique NAME of ``TECHNIQUES`` has two ``@wp.func``s that any kernel can call::

    import warpmedia.sampling as ws

    ds = ws.sample_point_normal(ray, light, medium, u)   # -> DistanceSample(t, pdf)
    p = ws.pdf_point_normal(ray, light, medium, t)       # -> float32

``ray`` is a :class:`RaySegment`, ``light`` a :class:`LightPoint` and ``medium`` a
:class:`MediumParams`. Pdfs are t-densities; a pdf of 0 means "no sample", and
happens only where nothing on the segment is lit. ``sample_distance_by_id``
picks the technique by its index in ``TECHNIQUES``.

Also here: the Henyey-Greenstein phase function (``hg_eval``, ``hg_sample``),
points on lights by area (``sample_rect``, ``sample_disk``, ``sample_sphere``,
``sample_triangle``, ``sample_mesh``) and by solid angle from a point
(``sample_rect_solid_angle``, ``sample_disk_solid_angle``,
``sample_sphere_solid_angle``), the two-piece exponential that the
renderer fits on segments lit by a distant light (``two_piece_exponential``
and its sample, pdf and cdf) and the NumPy host API
(``sample_distance``, ``pdf_distance``).
"""

from . import registry as _registry
from .exponential import (
    TwoPieceExponential,
    cdf_two_piece_exponential,
    pdf_two_piece_exponential,
    sample_two_piece_exponential,
    two_piece_exponential,
)
from .host import pdf_distance, sample_distance
from .lights import (
    SPHERE_CONE_MIN_DISTANCE2,
    SphericalRect,
    disk_square,
    pdf_sphere_solid_angle,
    pick_by_cdf,
    rect_solid_angle,
    sample_disk,
    sample_cone,
    sample_disk_solid_angle,
    sample_mesh,
    sample_rect,
    sample_rect_solid_angle,
    sample_sphere,
    sample_sphere_solid_angle,
    sample_triangle,
    solid_angle_area_pdf,
    sphere_cone,
    spherical_rect,
    spherical_rect_point,
)
from .phase import frame_from, hg_eval, hg_sample, hg_sample_cos
from .registry import (
    PAPER_TECHNIQUES,
    TECHNIQUE_INFO,
    TECHNIQUES,
    pdf_distance_by_id,
    sample_distance_by_id,
    technique_functions,
    technique_id,
)
from .types import ONE_MINUS_EPSILON, AreaSample, DistanceSample, LightPoint, MediumParams, RaySegment, SolidAngleSample

# every technique's sample_<name> and pdf_<name>, from the one table
for _technique in _registry.TECHNIQUE_INFO.values():
    globals()[f"sample_{_technique.name}"] = _technique.sample
    globals()[f"pdf_{_technique.name}"] = _technique.pdf
del _technique
