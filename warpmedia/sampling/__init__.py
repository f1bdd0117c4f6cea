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
points on lights (``sample_rect``, ``sample_disk``, ``sample_sphere``,
``sample_triangle``, ``sample_mesh``), the two-piece exponential that the
renderer fits on segments lit by a distant light (``two_piece_exponential``
and its sample, pdf and cdf) and the NumPy host API
(``sample_distance``, ``pdf_distance``).
"""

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
from .exponential import (
    TwoPieceExponential,
    cdf_two_piece_exponential,
    pdf_two_piece_exponential,
    sample_two_piece_exponential,
    two_piece_exponential,
)
from .fitted import pdf_fitted_product, sample_fitted_product
from .host import pdf_distance, sample_distance
from .lights import sample_disk, sample_mesh, sample_rect, sample_sphere, sample_triangle
from .phase import hg_eval, hg_sample, hg_sample_cos
from .registry import (
    PAPER_TECHNIQUES,
    TECHNIQUE_INFO,
    TECHNIQUES,
    pdf_distance_by_id,
    sample_distance_by_id,
    technique_functions,
    technique_id,
)
from .tabulated import pdf_tabulated_product, sample_tabulated_product
from .taylor import (
    pdf_taylor_phase_normal,
    pdf_taylor_tr_normal,
    sample_taylor_phase_normal,
    sample_taylor_tr_normal,
)
from .types import AreaSample, DistanceSample, LightPoint, MediumParams, RaySegment
