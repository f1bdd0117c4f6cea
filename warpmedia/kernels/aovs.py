"""First-hit outputs (AOVs): what each camera sample sees first, summed per pixel by a kernel of its own.

The AOV kernel draws each sample's camera ray exactly as the render kernel does
(``camera_numbers``, ``camera_ray``: the same jitter, lens point and time), so
that the AOVs line up with the beauty, and walks it through the media to the
first opaque surface. The render kernel is untouched: a render without AOVs
pays nothing for them. Per camera sample:

- ``albedo``: the reflectance the camera sees, through media: each medium
  segment adds beta (sigma_s / sigma_t) (1 - T_segment), which is exactly the
  integral of beta T sigma_s over it (sigma_s / sigma_t is constant in a grid
  too), and the surface adds beta times its albedo; beta is the transmittance
  from the camera. 0 for the background and for lights seen directly. So in
  vacuum it is the first surface's albedo, and in fog what the fog lets through.
- ``normal``: the first surface's shading normal, facing the camera, weighed
  by the mean of beta (0 where nothing is hit).
- ``depth``: the first surface's distance along the optical axis (Cycles'
  camera z depth), and a count of the samples that hit one.
- ``alpha``: 1 - the mean transmittance to the background: 1 where the ray ends
  on a surface or a light, 0 where it leaves through vacuum.

Grid media's transmittances are ratio-tracking estimates from the sample's
own stream, after the camera's numbers.
"""

import warp as wp

from ..device.structs import SceneData
from .camera import camera_frame, camera_numbers, camera_ray, sample_state
from .geometry import facing_normal
from .integrator import clip_to_seen_light
from .medium import MAX_CROSSINGS, SEGMENT_ESCAPE, SEGMENT_SURFACE, transmittance_over, walk_begin, walk_next_segment
from .qmc import PixelSample
from .rgb import mean3
from .surface import shading_normal, surface_albedo

wp.set_module_options({"enable_backward": False})

AOV_NAMES = ("albedo", "normal", "depth", "alpha")


@wp.struct
class FirstHit:
    albedo: wp.vec3
    normal: wp.vec3
    depth_hit_alpha: wp.vec3  # (depth, 1 if a surface was hit, alpha)


@wp.func
def medium_albedo(scene: wp.ref[SceneData], medium: wp.int32) -> wp.vec3:
    """sigma_s / sigma_t per channel (0 where sigma_t is 0)."""
    m = scene.media[medium]
    return wp.vec3(
        wp.where(m.sigma_t[0] > 0.0, m.sigma_s[0] / m.sigma_t[0], 0.0),
        wp.where(m.sigma_t[1] > 0.0, m.sigma_s[1] / m.sigma_t[1], 0.0),
        wp.where(m.sigma_t[2] > 0.0, m.sigma_s[2] / m.sigma_t[2], 0.0),
    )


@wp.func
def first_hit(scene: wp.ref[SceneData], px: float, py: float, qs: PixelSample, sobol: int, rng: wp.ref[wp.uint32]) -> FirstHit:
    """The AOVs of one camera sample in pixel (px, py)."""
    cs = camera_numbers(scene, px, py, qs, sobol, rng)
    o, d, t_near, t_far = camera_ray(scene, cs)
    axis = wp.normalize(-camera_frame(scene.camera, cs.time).back)
    out = FirstHit()
    beta = wp.vec3(1.0, 1.0, 1.0)
    ended = wp.bool(False)
    walk = walk_begin(o + d * t_near, d, t_near, t_far, scene.camera_medium, 0)
    for crossing in range(MAX_CROSSINGS):
        seg, walk = walk_next_segment(scene, walk)
        seg, light_index = clip_to_seen_light(scene, seg, d)
        if seg.medium >= 0:
            seg_tr = transmittance_over(scene, seg.medium, o, d, seg.t0, seg.t1, seg.t1 - seg.t0, rng)
            out.albedo = out.albedo + wp.cw_mul(wp.cw_mul(beta, medium_albedo(scene, seg.medium)), wp.vec3(1.0, 1.0, 1.0) - seg_tr)
            beta = wp.cw_mul(beta, seg_tr)
        if light_index >= 0:
            ended = True
            break
        if seg.kind == SEGMENT_SURFACE:
            h = seg.hit
            out.albedo = out.albedo + wp.cw_mul(beta, surface_albedo(scene, h.face, h.u, h.v))
            out.normal = shading_normal(scene, h.face, h.u, h.v, facing_normal(h)) * mean3(beta)
            out.depth_hit_alpha = wp.vec3(seg.t1 * wp.dot(d, axis), 1.0, 0.0)
            ended = True
            break
        if seg.kind == SEGMENT_ESCAPE:
            break
    alpha = float(1.0)
    if not ended:
        alpha = 1.0 - mean3(beta)
    out.depth_hit_alpha = wp.vec3(out.depth_hit_alpha[0], out.depth_hit_alpha[1], alpha)
    return out


@wp.kernel(enable_backward=False)
def aov_kernel(
    scene: SceneData,
    seed: int,
    first_pixel: int,
    pixel_end: int,
    pixels_per_task: int,
    sample_start: int,
    sample_count: int,
    sobol: int,
    albedo: wp.array(dtype=wp.vec3),
    normal: wp.array(dtype=wp.vec3),
    depth_hit_alpha: wp.array(dtype=wp.vec3),
):
    """Sums over samples sample_start .. + sample_count - 1 of each pixel's AOVs, written at the pixel's index."""
    tid = wp.tid()
    begin = first_pixel + tid * pixels_per_task
    for pixel in range(begin, wp.min(begin + pixels_per_task, pixel_end)):
        px = float(pixel % scene.width)
        py = float(pixel // scene.width)
        a = wp.vec3(0.0, 0.0, 0.0)
        n = wp.vec3(0.0, 0.0, 0.0)
        dha = wp.vec3(0.0, 0.0, 0.0)
        for s in range(sample_count):
            rng, qs = sample_state(seed, pixel, sample_start + s, sobol)
            hit = first_hit(scene, px, py, qs, sobol, rng)
            a = a + hit.albedo
            n = n + hit.normal
            dha = dha + hit.depth_hit_alpha
        albedo[pixel] = a
        normal[pixel] = n
        depth_hit_alpha[pixel] = dha
