"""The host API: the distance samplers on NumPy arrays, for tools and tests.

    t, pdf = sample_distance("point_normal", origin, direction, tmin, tmax,
                             light_position, light_normal, sigma_t, g, u)
    pdf = pdf_distance("point_normal", origin, direction, tmin, tmax,
                       light_position, light_normal, sigma_t, g, t)

Every argument is an array of N rows, (N, 3) for points and vectors and (N,)
for scalars, or a single row (a scalar, or a 3-vector) shared by all rows.
The work runs as one Warp kernel launch on ``device``, with Warp set up quietly
as for the renderer (no banner or module-load lines unless ``WARPMEDIA_VERBOSE=1``).
"""

import numpy as np
import warp as wp

from ..runtime import init_warp
from .registry import TECHNIQUES, pdf_distance_by_id, sample_distance_by_id, technique_id
from .types import LightPoint, MediumParams, RaySegment

UNIT_TOLERANCE = 1.0e-4

wp.set_module_options({"enable_backward": False})


SEGMENT_FIELDS = ("origin", "direction", "tmin", "tmax", "light_position", "light_normal", "sigma_t", "g")
VECTOR_FIELDS = ("origin", "direction", "light_position", "light_normal")


@wp.struct
class SegmentRows:
    """A sampler kernel's per-row inputs: row i is one ray segment, light point and medium (the host API's arguments)."""

    origin: wp.array(dtype=wp.vec3)
    direction: wp.array(dtype=wp.vec3)
    tmin: wp.array(dtype=float)
    tmax: wp.array(dtype=float)
    light_position: wp.array(dtype=wp.vec3)
    light_normal: wp.array(dtype=wp.vec3)
    sigma_t: wp.array(dtype=float)
    g: wp.array(dtype=float)


@wp.func
def segment_row(rows: SegmentRows, i: int):
    """Row i of ``rows`` as the samplers' arguments (ray, light, medium)."""
    ray = RaySegment(origin=rows.origin[i], direction=rows.direction[i], tmin=rows.tmin[i], tmax=rows.tmax[i])
    light = LightPoint(position=rows.light_position[i], normal=rows.light_normal[i])
    medium = MediumParams(sigma_t=rows.sigma_t[i], g=rows.g[i])
    return ray, light, medium


def segment_rows(arrays, device="cpu"):
    """A :class:`SegmentRows` from arrays keyed by its field names: (N, 3) vectors and (N,) scalars, as float32."""
    rows = SegmentRows()
    for name in SEGMENT_FIELDS:
        value = np.ascontiguousarray(arrays[name], dtype=np.float32)
        setattr(rows, name, wp.array(value, dtype=wp.vec3 if name in VECTOR_FIELDS else float, device=device))
    return rows


@wp.kernel
def sample_distance_kernel(
    technique: int,
    rows: SegmentRows,
    u: wp.array(dtype=float),
    out_t: wp.array(dtype=float),
    out_pdf: wp.array(dtype=float),
    out_weight: wp.array(dtype=float),
):
    i = wp.tid()
    ray, light, medium = segment_row(rows, i)
    ds = sample_distance_by_id(technique, ray, light, medium, u[i])
    out_t[i] = ds.t
    out_pdf[i] = ds.pdf
    out_weight[i] = ds.weight


@wp.kernel
def pdf_distance_kernel(
    technique: int,
    rows: SegmentRows,
    t: wp.array(dtype=float),
    out_pdf: wp.array(dtype=float),
):
    i = wp.tid()
    ray, light, medium = segment_row(rows, i)
    out_pdf[i] = pdf_distance_by_id(technique, ray, light, medium, t[i])




def _rows(name, value, width):
    arr = np.asarray(value, dtype=np.float64)
    if width == 3:
        if arr.ndim == 1 and arr.shape == (3,):
            return arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(f"{name} must have shape (N, 3) or (3,), got {arr.shape}")
        return arr
    if arr.ndim == 0:
        return arr[None]
    if arr.ndim != 1:
        raise ValueError(f"{name} must have shape (N,) or be a scalar, got {arr.shape}")
    return arr


def _prepare(technique, values, last_name):
    init_warp()
    tech = technique_id(technique)
    arrays = {}
    for name, value in values.items():
        arrays[name] = _rows(name, value, 3 if name in VECTOR_FIELDS else 1)
    lengths = {name: len(a) for name, a in arrays.items()}
    n = max(lengths.values())
    bad = {name: m for name, m in lengths.items() if m not in (1, n)}
    if bad:
        listing = ", ".join(f"{k}: {v}" for k, v in lengths.items())
        raise ValueError(f"mismatched row counts ({listing}); every argument needs {n} rows or 1")
    arrays = {name: np.broadcast_to(a, (n,) + a.shape[1:]) for name, a in arrays.items()}

    g = arrays["g"]
    if not np.all(np.abs(g) < 1.0):
        raise ValueError("g must satisfy |g| < 1 (Henyey-Greenstein); valid range is the open interval (-1, 1)")
    if not np.all(arrays["sigma_t"] >= 0.0):
        raise ValueError("sigma_t must be finite and >= 0")
    if not np.all(np.isfinite(arrays["sigma_t"])):
        raise ValueError("sigma_t must be finite and >= 0")
    if not np.all(np.isfinite(arrays["tmin"])):
        raise ValueError("tmin must be finite; only tmax may be +inf")
    if np.any(np.isnan(arrays["tmax"])) or np.any(arrays["tmax"] < arrays["tmin"]):
        raise ValueError("tmax must satisfy tmin <= tmax (+inf allowed)")
    lengths3 = np.linalg.norm(arrays["direction"], axis=1)
    if not np.all(np.abs(lengths3 - 1.0) <= UNIT_TOLERANCE):
        raise ValueError("direction must be unit length (|direction| = 1 within 1e-4)")
    for name in VECTOR_FIELDS:
        if not np.all(np.isfinite(arrays[name])):
            raise ValueError(f"{name} must be finite")
    if not np.all(np.isfinite(arrays[last_name])):
        raise ValueError(f"{last_name} must be finite")
    return tech, n, arrays


def sample_distance(technique, origin, direction, tmin, tmax, light_position, light_normal, sigma_t, g, u, device="cpu", weights=False):
    """Draw one distance per row with ``technique``; returns float32 arrays ``(t, pdf)``, and ``weight`` with ``weights``.

    ``u`` holds uniform numbers in [0, 1). ``pdf`` is the t-density of the sample,
    and 0 where the technique finds nothing lit; ``weight`` is G / pdf, the light's
    cosine over r^2 over pdf (``DistanceSample.weight``). Raises ValueError for an unknown
    technique, mismatched shapes, |g| >= 1, a negative sigma_t or a non-unit direction.
    """
    values = dict(
        origin=origin, direction=direction, tmin=tmin, tmax=tmax, light_position=light_position,
        light_normal=light_normal, sigma_t=sigma_t, g=g, u=u,
    )
    tech, n, arrays = _prepare(technique, values, "u")
    if not np.all((arrays["u"] >= 0.0) & (arrays["u"] <= 1.0)):
        raise ValueError("u must lie in [0, 1]")
    arrays["u"] = np.minimum(arrays["u"].astype(np.float32), np.float32(1.0 - 2.0**-24))
    u = wp.array(arrays["u"], dtype=float, device=device)
    out_t = wp.zeros(n, dtype=float, device=device)
    out_pdf = wp.zeros(n, dtype=float, device=device)
    out_weight = wp.zeros(n, dtype=float, device=device)
    wp.launch(sample_distance_kernel, dim=n, inputs=[tech, segment_rows(arrays, device), u, out_t, out_pdf, out_weight], device=device)
    if weights:
        return out_t.numpy(), out_pdf.numpy(), out_weight.numpy()
    return out_t.numpy(), out_pdf.numpy()


def pdf_distance(technique, origin, direction, tmin, tmax, light_position, light_normal, sigma_t, g, t, device="cpu"):
    """The t-density of ``technique`` at ``t``, one value per row (float32)."""
    values = dict(
        origin=origin, direction=direction, tmin=tmin, tmax=tmax, light_position=light_position,
        light_normal=light_normal, sigma_t=sigma_t, g=g, t=t,
    )
    tech, n, arrays = _prepare(technique, values, "t")
    t = wp.array(np.ascontiguousarray(arrays["t"], dtype=np.float32), dtype=float, device=device)
    out_pdf = wp.zeros(n, dtype=float, device=device)
    wp.launch(pdf_distance_kernel, dim=n, inputs=[tech, segment_rows(arrays, device), t, out_pdf], device=device)
    return out_pdf.numpy()


__all__ = ["SEGMENT_FIELDS", "TECHNIQUES", "VECTOR_FIELDS", "SegmentRows", "pdf_distance", "sample_distance", "segment_row", "segment_rows"]
