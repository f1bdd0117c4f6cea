"""The surface model: one BSDF for UsdPreviewSurface, OmniPBR/OmniGlass/OmniSurface and MaterialX surfaces.

From the top down, as MaterialX's UsdPreviewSurface graph layers it:

- a clear coat: GGX reflection, Schlick Fresnel (F0 from the coat's ior, F90 = 1),
  weight ``coat``; what lies beneath is seen through it, times
  T(mu) = 1 - coat E_coat(mu) on the way in and on the way out;
- the specular layer: GGX reflection with Schlick's Fresnel, a conductor's
  (``metal_f0`` to ``metal_f90``) and the dielectric layer's (``layer_f0`` to
  ``layer_f90``) mixed by ``metal`` (one lobe, as they share D and G), and each
  one's Kulla-Conty multiple-scattering lobe, so that a white metal reflects
  everything at every roughness;
- the base, weighed by ``base_weight`` (1 - metallic): Lambert diffuse
  (``base``) and, a share ``transmission`` of it, a smooth dielectric refraction
  at ``eta`` (or straight through, ``thin``), tinted ``tint``. The diffuse is
  coupled to the dielectric layer above it as Kelemen et al. couple them,
  (1 - E(mu_o)) (1 - E(mu_i)) / (1 - E_avg): reciprocal, and the whole white
  furnace comes back when base and layer are white.

GGX microfacets use the visible-normal distribution for sampling (Dupuy and
Benyoub 2023's spherical caps), the height-correlated Smith shadowing and
alpha = roughness^2 (at least ALPHA_MIN). Directions are in world space; the
frame is the shading normal ``ns``, and light below the geometric hemisphere
is not reflected. ``eval_bsdf`` gives f cos(theta_i), ``pdf_bsdf`` the
solid-angle density of ``sample_bsdf``'s non-delta lobes, ``sample_bsdf`` a
direction with its weight f cos / pdf. Energy the model does not keep: the
coat's inter-reflections with what lies under it (the coat's T(mu_o) T(mu_i)
loses them), and light the transmission's Fresnel would reflect back inside.
"""

import warp as wp

import warpmedia.sampling as ws

from ..constants import INV_PI, PI, TWO_PI
from ..device.microfacet import ALPHA_MIN, TABLE_MU, TABLE_ROUGHNESS
from .rgb import mean3

wp.set_module_options({"enable_backward": False})

# the albedo table's runs (device/microfacet.py)
TABLE_E1 = wp.constant(0)
TABLE_E5 = wp.constant(TABLE_MU * TABLE_ROUGHNESS)
TABLE_A1 = wp.constant(2 * TABLE_MU * TABLE_ROUGHNESS)
TABLE_A5 = wp.constant(2 * TABLE_MU * TABLE_ROUGHNESS + TABLE_ROUGHNESS)
TABLE_N_MU = wp.constant(TABLE_MU)
TABLE_N_ROUGHNESS = wp.constant(TABLE_ROUGHNESS)
GGX_ALPHA_MIN = wp.constant(ALPHA_MIN)
# cosines at or below this are grazing: nothing is reflected there
COSINE_MIN = wp.constant(1.0e-6)
# 1 / 21: the cosine-weighted hemispherical mean of Schlick's (1 - cos)^5
SCHLICK_MEAN = wp.constant(1.0 / 21.0)

# a specular layer at least this rough (alpha = roughness^2; UsdPreviewSurface's default roughness 0.5 gives
# 0.25) and at most this reflective at normal incidence (a dielectric up to ior 1.8) is broad and weak:
# next-event estimation alone then shades it with little more variance than MIS with BSDF sampling,
# and without the BSDF ray's cost (see is_broad)
BROAD_ALPHA_MIN = wp.constant(0.2)
WEAK_LAYER_F0_MAX = wp.constant(0.09)

# sample_bsdf's lobes
LOBE_NONE = wp.constant(-1)
LOBE_DIFFUSE = wp.constant(0)
LOBE_SPECULAR = wp.constant(1)
LOBE_COAT = wp.constant(2)
LOBE_MULTIPLE = wp.constant(3)
LOBE_TRANSMISSION = wp.constant(4)


@wp.struct
class Bsdf:
    """The surface model's parameters at one point (``kernels/surface.py: bsdf_at`` fills them)."""

    base: wp.vec3  # diffuse colour
    metal: wp.float32  # the conductor's share of the specular layer (metallic; 0 in the specular workflow)
    metal_f0: wp.vec3  # the conductor's Schlick Fresnel at normal incidence and at grazing angles
    metal_f90: wp.vec3
    layer_f0: wp.vec3  # the dielectric layer over the base, a share 1 - metal (what the diffuse coupling sees)
    layer_f90: wp.vec3
    base_weight: wp.float32  # 1 - metallic (1 in the specular workflow)
    alpha: wp.float32
    coat: wp.float32
    coat_alpha: wp.float32
    coat_f0: wp.float32
    transmission: wp.float32  # the share of the base that refracts (1 - opacity)
    tint: wp.vec3
    eta: wp.float32  # index of refraction inside over outside
    thin: wp.int32  # 1: a thin sheet, transmitted straight through
    entering: wp.int32  # 1: the path arrives from the front (outside)
    specular: wp.int32  # 0: Lambert alone (base / pi), the model before issue 28


@wp.struct
class BsdfSample:
    direction: wp.vec3
    weight: wp.vec3  # f cos / pdf
    pdf: wp.float32  # solid-angle density of the non-delta lobes (0 for a delta lobe)
    delta: wp.int32
    lobe: wp.int32


@wp.func
def is_broad(b: wp.ref[Bsdf]) -> wp.bool:
    """Whether the model at this point has no lobe that next-event estimation samples poorly: a rough, weak
    dielectric layer over the diffuse base, no metal, coat or transmission (light sampling alone suffices)."""
    if b.specular == 0:
        return True
    if b.metal > 0.0 or b.coat > 0.0 or b.transmission > 0.0 or b.alpha < BROAD_ALPHA_MIN:
        return False
    return wp.max(b.layer_f0[0], wp.max(b.layer_f0[1], b.layer_f0[2])) <= WEAK_LAYER_F0_MAX


@wp.func
def table_lookup(table: wp.array(dtype=wp.float32), run: int, mu: float, roughness: float) -> float:
    """Bilinear lookup of a (mu, roughness) table run; mu = x^2 with x on the grid."""
    x = wp.sqrt(wp.clamp(mu, 0.0, 1.0)) * float(TABLE_N_MU - 1)
    y = wp.clamp(roughness, 0.0, 1.0) * float(TABLE_N_ROUGHNESS - 1)
    i = wp.min(int(x), TABLE_N_MU - 2)
    j = wp.min(int(y), TABLE_N_ROUGHNESS - 2)
    fx = x - float(i)
    fy = y - float(j)
    k = run + j * TABLE_N_MU + i
    a = table[k] * (1.0 - fx) + table[k + 1] * fx
    b = table[k + TABLE_N_MU] * (1.0 - fx) + table[k + TABLE_N_MU + 1] * fx
    return a * (1.0 - fy) + b * fy


@wp.func
def mean_lookup(table: wp.array(dtype=wp.float32), run: int, roughness: float) -> float:
    y = wp.clamp(roughness, 0.0, 1.0) * float(TABLE_N_ROUGHNESS - 1)
    j = wp.min(int(y), TABLE_N_ROUGHNESS - 2)
    fy = y - float(j)
    return table[run + j] * (1.0 - fy) + table[run + j + 1] * fy


@wp.func
def roughness_of(alpha: float) -> float:
    return wp.sqrt(alpha)


@wp.func
def schlick(f0: wp.vec3, f90: wp.vec3, cos_d: float) -> wp.vec3:
    m = wp.clamp(1.0 - cos_d, 0.0, 1.0)
    m2 = m * m
    return f0 + (f90 - f0) * (m2 * m2 * m)


@wp.func
def layer_albedo(table: wp.array(dtype=wp.float32), f0: wp.vec3, f90: wp.vec3, mu: float, roughness: float) -> wp.vec3:
    """The directional albedo of a GGX lobe with Schlick's Fresnel (f0, f90), its multiple scattering included."""
    e1 = table_lookup(table, TABLE_E1, mu, roughness)
    e5 = table_lookup(table, TABLE_E5, mu, roughness)
    return f0 * e1 + (f90 - f0) * e5 + multiple_factor(table, f0, f90, roughness) * (1.0 - e1)


@wp.func
def layer_mean(table: wp.array(dtype=wp.float32), f0: wp.vec3, f90: wp.vec3, roughness: float) -> wp.vec3:
    a1 = mean_lookup(table, TABLE_A1, roughness)
    a5 = mean_lookup(table, TABLE_A5, roughness)
    return f0 * a1 + (f90 - f0) * a5 + multiple_factor(table, f0, f90, roughness) * (1.0 - a1)


@wp.func
def multiple_factor(table: wp.array(dtype=wp.float32), f0: wp.vec3, f90: wp.vec3, roughness: float) -> wp.vec3:
    """Kulla and Conty's Fresnel of the multiple-scattering lobe: F_avg^2 E_avg / (1 - F_avg (1 - E_avg))."""
    a1 = mean_lookup(table, TABLE_A1, roughness)
    f_avg = f0 + (f90 - f0) * SCHLICK_MEAN
    one = wp.vec3(1.0, 1.0, 1.0)
    denominator = one - f_avg * (1.0 - a1)
    return wp.cw_div(wp.cw_mul(f_avg, f_avg) * a1, denominator)


@wp.func
def specular_f0(b: wp.ref[Bsdf]) -> wp.vec3:
    """The specular layer's F0: the conductor's and the dielectric layer's, mixed (one lobe, since Schlick is linear in F0)."""
    return b.metal_f0 * b.metal + b.layer_f0 * (1.0 - b.metal)


@wp.func
def specular_f90(b: wp.ref[Bsdf]) -> wp.vec3:
    return b.metal_f90 * b.metal + b.layer_f90 * (1.0 - b.metal)


@wp.func
def specular_multiple(table: wp.array(dtype=wp.float32), b: wp.ref[Bsdf], roughness: float) -> wp.vec3:
    """The multiple-scattering Fresnel of the mix: each lobe's own (it is not linear in F0), mixed."""
    return multiple_factor(table, b.metal_f0, b.metal_f90, roughness) * b.metal + multiple_factor(table, b.layer_f0, b.layer_f90, roughness) * (1.0 - b.metal)


@wp.func
def coat_albedo(table: wp.array(dtype=wp.float32), b: wp.ref[Bsdf], mu: float) -> float:
    r = roughness_of(b.coat_alpha)
    return b.coat * (b.coat_f0 * table_lookup(table, TABLE_E1, mu, r) + (1.0 - b.coat_f0) * table_lookup(table, TABLE_E5, mu, r))


@wp.func
def ggx_d(cos_h: float, alpha: float) -> float:
    a2 = alpha * alpha
    c2 = cos_h * cos_h
    k = c2 * (a2 - 1.0) + 1.0
    return a2 / (PI * k * k)


@wp.func
def ggx_lambda(cos_t: float, alpha: float) -> float:
    c2 = wp.max(cos_t * cos_t, 1.0e-12)
    tan2 = wp.max(1.0 - c2, 0.0) / c2
    return 0.5 * (wp.sqrt(1.0 + alpha * alpha * tan2) - 1.0)


@wp.func
def ggx_reflection(wo_l: wp.vec3, wi_l: wp.vec3, alpha: float) -> float:
    """D G2 / (4 mu_o): a GGX lobe's f cos(theta_i) without Fresnel, in the local frame (z up)."""
    if wo_l[2] <= COSINE_MIN or wi_l[2] <= COSINE_MIN:
        return 0.0
    h = wp.normalize(wo_l + wi_l)
    g2 = 1.0 / (1.0 + ggx_lambda(wo_l[2], alpha) + ggx_lambda(wi_l[2], alpha))
    return ggx_d(h[2], alpha) * g2 / (4.0 * wo_l[2])


@wp.func
def ggx_pdf(wo_l: wp.vec3, wi_l: wp.vec3, alpha: float) -> float:
    """The density of a reflection drawn from the visible normals: G1(wo) D(h) / (4 mu_o)."""
    if wo_l[2] <= COSINE_MIN or wi_l[2] <= COSINE_MIN:
        return 0.0
    h = wp.normalize(wo_l + wi_l)
    g1 = 1.0 / (1.0 + ggx_lambda(wo_l[2], alpha))
    return g1 * ggx_d(h[2], alpha) / (4.0 * wo_l[2])


@wp.func
def ggx_sample(wo_l: wp.vec3, alpha: float, u1: float, u2: float) -> wp.vec3:
    """A reflected direction about a visible normal (Dupuy and Benyoub 2023), in the local frame."""
    s = wp.normalize(wp.vec3(alpha * wo_l[0], alpha * wo_l[1], wo_l[2]))
    phi = TWO_PI * u1
    z = (1.0 - u2) * (1.0 + s[2]) - s[2]
    sin_t = wp.sqrt(wp.clamp(1.0 - z * z, 0.0, 1.0))
    c = wp.vec3(sin_t * wp.cos(phi), sin_t * wp.sin(phi), z)
    hs = c + s
    h = wp.normalize(wp.vec3(alpha * hs[0], alpha * hs[1], wp.max(hs[2], 0.0)))
    return h * (2.0 * wp.dot(wo_l, h)) - wo_l


@wp.func
def to_local(d: wp.vec3, ns: wp.vec3) -> wp.vec3:
    wx, wy = ws.frame_from(ns)
    return wp.vec3(wp.dot(d, wx), wp.dot(d, wy), wp.dot(d, ns))


@wp.func
def from_local(d: wp.vec3, ns: wp.vec3) -> wp.vec3:
    wx, wy = ws.frame_from(ns)
    return wx * d[0] + wy * d[1] + ns * d[2]


@wp.func
def lobe_weights(table: wp.array(dtype=wp.float32), b: wp.ref[Bsdf], mu_o: float) -> wp.vec4:
    """The probabilities of drawing the diffuse, specular, coat and multiple-scattering lobes (transmission the rest)."""
    r = roughness_of(b.alpha)
    through = 1.0 - coat_albedo(table, b, mu_o)
    e1 = table_lookup(table, TABLE_E1, mu_o, r)
    f0 = specular_f0(b)
    spec = through * mean3(f0 * e1 + (specular_f90(b) - f0) * table_lookup(table, TABLE_E5, mu_o, r))
    multiple = through * mean3(specular_multiple(table, b, r)) * (1.0 - e1)
    under = through * b.base_weight * (1.0 - mean3(layer_albedo(table, b.layer_f0, b.layer_f90, mu_o, r)))
    diffuse = under * (1.0 - b.transmission) * mean3(b.base)
    transmit = under * b.transmission * mean3(b.tint)
    coat = coat_albedo(table, b, mu_o)
    total = diffuse + spec + coat + multiple + transmit
    if not (total > 0.0):
        return wp.vec4(0.0, 0.0, 0.0, 0.0)
    return wp.vec4(diffuse, spec, coat, multiple) / total


@wp.func
def eval_local(table: wp.array(dtype=wp.float32), b: wp.ref[Bsdf], wo_l: wp.vec3, wi_l: wp.vec3) -> wp.vec3:
    """f cos(theta_i) of the reflection lobes in the shading frame (transmission is a delta lobe: 0 here)."""
    zero = wp.vec3(0.0, 0.0, 0.0)
    if wo_l[2] <= COSINE_MIN or wi_l[2] <= COSINE_MIN:
        return zero
    if b.specular == 0:
        return b.base * (wi_l[2] * INV_PI)
    r = roughness_of(b.alpha)
    h = wp.normalize(wo_l + wi_l)
    cos_d = wp.dot(wo_l, h)
    spec = schlick(specular_f0(b), specular_f90(b), cos_d) * ggx_reflection(wo_l, wi_l, b.alpha)
    e1_o = table_lookup(table, TABLE_E1, wo_l[2], r)
    e1_i = table_lookup(table, TABLE_E1, wi_l[2], r)
    a1 = mean_lookup(table, TABLE_A1, r)
    multiple = specular_multiple(table, b, r) * ((1.0 - e1_o) * (1.0 - e1_i) / (PI * wp.max(1.0 - a1, 1.0e-6)) * wi_l[2])
    one = wp.vec3(1.0, 1.0, 1.0)
    layer_o = one - layer_albedo(table, b.layer_f0, b.layer_f90, wo_l[2], r)
    layer_i = one - layer_albedo(table, b.layer_f0, b.layer_f90, wi_l[2], r)
    layer_avg = one - layer_mean(table, b.layer_f0, b.layer_f90, r)
    coupling = wp.cw_div(wp.cw_mul(layer_o, layer_i), wp.vec3(wp.max(layer_avg[0], 1.0e-6), wp.max(layer_avg[1], 1.0e-6), wp.max(layer_avg[2], 1.0e-6)))
    diffuse = wp.cw_mul(b.base, coupling) * (b.base_weight * (1.0 - b.transmission) * wi_l[2] * INV_PI)
    total = spec + multiple + diffuse
    if b.coat > 0.0:
        through = (1.0 - coat_albedo(table, b, wo_l[2])) * (1.0 - coat_albedo(table, b, wi_l[2]))
        coat_f = b.coat * schlick(wp.vec3(b.coat_f0, b.coat_f0, b.coat_f0), one, cos_d)[0] * ggx_reflection(wo_l, wi_l, b.coat_alpha)
        total = total * through + one * coat_f
    return total


@wp.func
def pdf_local(table: wp.array(dtype=wp.float32), b: wp.ref[Bsdf], wo_l: wp.vec3, wi_l: wp.vec3) -> float:
    """The solid-angle density with which sample_bsdf draws wi_l through its non-delta lobes."""
    if wo_l[2] <= COSINE_MIN or wi_l[2] <= COSINE_MIN:
        return 0.0
    if b.specular == 0:
        return wi_l[2] * INV_PI
    p = lobe_weights(table, b, wo_l[2])
    cosine = wi_l[2] * INV_PI
    return (p[0] + p[3]) * cosine + p[1] * ggx_pdf(wo_l, wi_l, b.alpha) + p[2] * ggx_pdf(wo_l, wi_l, b.coat_alpha)


@wp.func
def frame_normal(ng: wp.vec3, ns: wp.vec3, wo: wp.vec3) -> wp.vec3:
    """The shading normal, or the geometric one where the viewer is below the shading normal's hemisphere."""
    if wp.dot(ns, wo) <= COSINE_MIN:
        return ng
    return ns


@wp.func
def eval_bsdf(table: wp.array(dtype=wp.float32), b: wp.ref[Bsdf], ng: wp.vec3, ns: wp.vec3, wo: wp.vec3, wi: wp.vec3) -> wp.vec3:
    """f(wo, wi) cos(theta_i) at a surface point (ng faces the viewer wo); 0 below the geometric hemisphere."""
    zero = wp.vec3(0.0, 0.0, 0.0)
    if wp.dot(ng, wi) <= 0.0:
        return zero
    n = frame_normal(ng, ns, wo)
    return eval_local(table, b, to_local(wo, n), to_local(wi, n))


@wp.func
def pdf_bsdf(table: wp.array(dtype=wp.float32), b: wp.ref[Bsdf], ng: wp.vec3, ns: wp.vec3, wo: wp.vec3, wi: wp.vec3) -> float:
    if wp.dot(ng, wi) <= 0.0:
        return 0.0
    n = frame_normal(ng, ns, wo)
    return pdf_local(table, b, to_local(wo, n), to_local(wi, n))


@wp.func
def refracted(wo: wp.vec3, n: wp.vec3, eta: float) -> wp.vec3:
    """The direction wo refracts into through a surface of normal n (on wo's side), eta = inside over outside; 0 at total internal reflection."""
    cos_o = wp.dot(wo, n)
    sin2_t = wp.max(0.0, 1.0 - cos_o * cos_o) / (eta * eta)
    if sin2_t >= 1.0:
        return wp.vec3(0.0, 0.0, 0.0)
    cos_t = wp.sqrt(1.0 - sin2_t)
    return -wo / eta + n * (cos_o / eta - cos_t)


@wp.func
def sample_bsdf(table: wp.array(dtype=wp.float32), b: wp.ref[Bsdf], ng: wp.vec3, ns: wp.vec3, wo: wp.vec3, u: wp.vec3) -> BsdfSample:
    """A direction from the surface model at a point (ng faces the viewer wo), with its weight f cos / pdf.

    The lobe is drawn with u[0] by ``lobe_weights``; the weight of a non-delta sample is
    eval / pdf over all non-delta lobes (one-sample MIS over the lobes). Transmission is a
    delta lobe: its weight is its share over its probability, with eta^-2 for radiance.
    """
    s = BsdfSample()
    s.lobe = LOBE_NONE
    n = frame_normal(ng, ns, wo)
    wo_l = to_local(wo, n)
    if wo_l[2] <= COSINE_MIN:
        return s
    if b.specular == 0:
        d = ws.lights.concentric_disk(u[1], u[2])
        z = wp.sqrt(wp.max(0.0, 1.0 - d[0] * d[0] - d[1] * d[1]))
        wi = wp.normalize(from_local(wp.vec3(d[0], d[1], z), n))
        if wp.dot(ng, wi) <= 0.0:
            return s
        s.direction = wi
        s.pdf = pdf_bsdf(table, b, ng, ns, wo, wi)
        if s.pdf > 0.0:
            s.weight = eval_bsdf(table, b, ng, ns, wo, wi) / s.pdf
            s.lobe = LOBE_DIFFUSE
        return s
    p = lobe_weights(table, b, wo_l[2])
    pick = u[0]
    wi_l = wp.vec3()
    if pick < p[0] + p[1] + p[2] + p[3]:
        if pick < p[0]:
            s.lobe = LOBE_DIFFUSE
        elif pick < p[0] + p[1]:
            s.lobe = LOBE_SPECULAR
        elif pick < p[0] + p[1] + p[2]:
            s.lobe = LOBE_COAT
        else:
            s.lobe = LOBE_MULTIPLE
        if s.lobe == LOBE_SPECULAR:
            wi_l = ggx_sample(wo_l, b.alpha, u[1], u[2])
        elif s.lobe == LOBE_COAT:
            wi_l = ggx_sample(wo_l, b.coat_alpha, u[1], u[2])
        else:
            d = ws.lights.concentric_disk(u[1], u[2])
            wi_l = wp.vec3(d[0], d[1], wp.sqrt(wp.max(0.0, 1.0 - d[0] * d[0] - d[1] * d[1])))
        wi = wp.normalize(from_local(wi_l, n))
        s.direction = wi
        s.pdf = pdf_bsdf(table, b, ng, ns, wo, wi)
        if not (s.pdf > 0.0):
            s.lobe = LOBE_NONE
            return s
        s.weight = eval_bsdf(table, b, ng, ns, wo, wi) / s.pdf
        return s
    # the transmission: what the base refracts, seen through the coat and the dielectric layer
    share = 1.0 - (p[0] + p[1] + p[2] + p[3])
    if not (share > 0.0):
        return s
    r = roughness_of(b.alpha)
    one = wp.vec3(1.0, 1.0, 1.0)
    through = (1.0 - coat_albedo(table, b, wo_l[2])) * b.base_weight * b.transmission
    carried = wp.cw_mul(one - layer_albedo(table, b.layer_f0, b.layer_f90, wo_l[2], r), b.tint) * through
    wi = -wo
    if b.thin == 0:
        eta = wp.where(b.entering != 0, b.eta, 1.0 / b.eta)
        wi = refracted(wo, n, eta)
        if wp.length_sq(wi) == 0.0:
            wi = n * (2.0 * wp.dot(wo, n)) - wo  # total internal reflection: the light stays inside
        else:
            carried = carried / (eta * eta)
        wi = wp.normalize(wi)
    s.direction = wi
    s.delta = 1
    s.pdf = 0.0
    s.lobe = LOBE_TRANSMISSION
    s.weight = carried / share
    return s
