"""Techniques by name and by integer id: the one table of distance-sampling techniques.

``TECHNIQUES`` is the public tuple of names; a technique's id is its index
there. Each entry names the module that defines its ``sample_<name>`` and
``pdf_<name>`` Warp functions; ``sample_distance_by_id`` and
``pdf_distance_by_id`` dispatch on the id inside a kernel, their branches
written from the table. Adding a technique is one entry here (and its module). A
kernel that knows its technique at build time should call the technique's own
functions (``technique_functions``) so that it compiles only that one.
"""

import linecache
from dataclasses import dataclass, field

import warp as wp

from . import basic, bezier, fitted, tabulated, taylor
from .types import DistanceSample, LightPoint, MediumParams, RaySegment


@dataclass(frozen=True)
class Technique:
    name: str
    notation: str
    description: str
    module: object  # defines sample_<name> and pdf_<name>
    # on camera segments lit by a distant light, where no point-based technique applies, the renderer
    # samples free flight times the light's transmittance (kernels/distant.py) instead of free flight alone
    distant_product: bool = False
    sample: object = field(init=False, repr=False)
    pdf: object = field(init=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "sample", getattr(self.module, f"sample_{self.name}"))
        object.__setattr__(self, "pdf", getattr(self.module, f"pdf_{self.name}"))


_TABLE = (
    Technique("uniform", "-", "uniform in t over the segment (equi-angular if it is open)", basic),
    Technique("transmittance", "-", "free-flight sampling, exp(-sigma_t t) truncated to the segment", basic),
    Technique("equiangular", "[KF12]", "equi-angular: uniform in the angle seen from the light point", basic),
    Technique("equiangular_clamped", "[KF12] clamped", "equi-angular over the lit part of the segment only", basic),
    Technique("point_normal", "N", "point-normal: the light cosine and 1/r^2, in closed form", basic),
    Technique("taylor_tr_normal", "T_T*N", "Taylor polynomial of the transmittance times N", taylor),
    Technique("taylor_phase_normal", "T_rho*N", "Taylor polynomial of the phase function times N", taylor),
    Technique("bezier_phase_taylor_tr_normal", "B_rho(T_T*N)", "T_T*N warped by a Bezier fit of the phase function", bezier),
    Technique("bezier_tr_taylor_phase_normal", "B_T(T_rho*N)", "T_rho*N warped by a Bezier fit of the transmittance", bezier),
    Technique("bezier_tr_taylor_phase", "B_T(T_rho)", "T_rho warped by a Bezier fit of the transmittance, no cosine (point lights)", bezier),
    Technique("tabulated_product", "oracle", "64-bin piecewise-linear table of the full product (reference, slow)", tabulated),
    Technique(
        "fitted_product",
        "L_rhoT(N), ours",
        "beyond the paper: point-normal warped by a 10-piece linear fit of rho*T over the lit range; both transmittances for distant lights",
        fitted,
        distant_product=True,
    ),
    Technique(
        "fitted_product_adaptive",
        "L_rhoT(N) | N, ours",
        "the renderer's default: fitted_product, but N alone where rho*T is nearly flat over the lit range (where the fit costs more time than it saves)",
        fitted,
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


def _dispatch_source(kind, arg, returns, fallback):
    """The source of a function that calls technique k's ``kind`` function where the id is k, for every k."""
    lines = [f"def {kind}_distance_by_id(technique: wp.int32, ray: RaySegment, light: LightPoint, medium: MediumParams, {arg}: wp.float32) -> {returns}:"]
    for k, t in enumerate(_TABLE):
        lines += [f"    if technique == {k}:", f"        return {kind}_{t.name}(ray, light, medium, {arg})"]
    lines.append(f"    return {fallback}")
    return "\n".join(lines) + "\n"


def _dispatch(kind, arg, returns, fallback, doc):
    """Compile the dispatch from the table, as dataclasses compile their methods.

    The branches are written out, not a wp.static loop over the table: Warp (1.20) hashes deferred
    wp.static expressions only with the function's own module, so kernels elsewhere would keep
    stale cached code when a technique changed. Written-out calls are hashed with what they call.
    """
    source = _dispatch_source(kind, arg, returns, fallback)
    filename = f"<warpmedia.sampling.registry: {kind}_distance_by_id>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    scope = {"wp": wp, "RaySegment": RaySegment, "LightPoint": LightPoint, "MediumParams": MediumParams, "DistanceSample": DistanceSample}
    scope.update({f"{kind}_{t.name}": getattr(t, kind) for t in _TABLE})
    exec(compile(source, filename, "exec"), scope)
    function = scope[f"{kind}_distance_by_id"]
    function.__module__ = __name__
    function.__doc__ = doc
    # inlined into the calling kernel: compiled as a function of its own, the switch over every
    # technique made clang build each branch less well (measured in the sampler benchmark)
    return wp.func(function, inline=True)


sample_distance_by_id = _dispatch(
    "sample", "u", "DistanceSample", "DistanceSample(t=ray.tmin, pdf=wp.float32(0.0), weight=wp.float32(0.0))",
    "Sample a distance with the technique of id ``technique`` (its index in ``TECHNIQUES``); pdf 0 past the table.",
)
pdf_distance_by_id = _dispatch("pdf", "t", "wp.float32", "wp.float32(0.0)", "The t-density of technique ``technique`` at t.")
