"""The camera: a camera sample's numbers, and its ray (pinhole or thin lens, still or moving).

A camera sample is a film position, a point on the lens and a time in the
shutter interval (``CameraSample``). The lens point and the time are drawn only
where they matter (a lens of non-zero radius, a camera that moves), each from
its own Sobol' decision (``qmc.DECISION_LENS``, ``qmc.DECISION_TIME``) or from
the pixel's stream after the jitter: a pinhole that does not move draws what it
drew before, and renders the same bits.

The thin lens is pbrt's and Cycles' model: the film keeps the pinhole's
projection, and the ray from a point on the lens disk goes through the point
that the pinhole ray meets on the plane in focus. A moving camera's transform
is interpolated between keys evenly spaced over the shutter: positions and
scales linearly, rotations by slerp.
"""

import warp as wp

import warpmedia.sampling as ws

from ..constants import FLOAT_INF
from ..device.structs import CameraData, SceneData
from .qmc import DECISION_CAMERA, DECISION_LENS, DECISION_TIME, PixelSample, pixel_sample, sobol_1d, sobol_2d
from .rng import sample_stream, uniform

wp.set_module_options({"enable_backward": False})


@wp.struct
class CameraSample:
    film: wp.vec2  # the film position, in pixels from the image's top-left corner
    lens: wp.vec2  # the point on the lens, in [0, 1)^2 (a pinhole ignores it)
    time: wp.float32  # the fraction of the shutter interval, in [0, 1) (a still camera ignores it)


@wp.struct
class CameraFrame:
    origin: wp.vec3
    right: wp.vec3
    up: wp.vec3
    back: wp.vec3


@wp.func
def camera_moves(cam: wp.ref[CameraData]) -> wp.bool:
    return cam.key_count > 1


@wp.func
def sample_state(seed: int, pixel: int, index: int, sobol: int):
    """(PCG stream, Sobol' coordinates) of camera sample ``index`` of a pixel; the coordinates only with ``sobol``."""
    rng = sample_stream(seed, pixel, index)
    qs = PixelSample()
    if sobol != 0:
        qs = pixel_sample(seed, pixel, index)
    return rng, qs


@wp.func
def camera_numbers(scene: wp.ref[SceneData], px: float, py: float, qs: PixelSample, sobol: int, rng: wp.ref[wp.uint32]) -> CameraSample:
    """The camera sample in pixel (px, py): the jitter, then the lens point and the time where they matter."""
    cs = CameraSample()
    cs.lens = wp.vec2(0.5, 0.5)
    cs.time = 0.5
    if sobol != 0:
        jitter = sobol_2d(qs, DECISION_CAMERA)
        cs.film = wp.vec2(px + jitter[0], py + jitter[1])
        if scene.camera.lens_radius > 0.0:
            cs.lens = sobol_2d(qs, DECISION_LENS)
        if camera_moves(scene.camera):
            cs.time = sobol_1d(qs, DECISION_TIME)
    else:
        jx = uniform(rng)
        jy = uniform(rng)
        cs.film = wp.vec2(px + jx, py + jy)
        if scene.camera.lens_radius > 0.0:
            lx = uniform(rng)
            ly = uniform(rng)
            cs.lens = wp.vec2(lx, ly)
        if camera_moves(scene.camera):
            cs.time = uniform(rng)
    return cs


@wp.func
def camera_frame(cam: wp.ref[CameraData], time: float) -> CameraFrame:
    """The camera's origin and axes at shutter fraction ``time``: the keys' interpolation, or the still frame."""
    f = CameraFrame()
    if not camera_moves(cam):
        f.origin = cam.origin
        f.right = cam.right
        f.up = cam.up
        f.back = cam.back
        return f
    x = wp.clamp(time, 0.0, 1.0) * float(cam.key_count - 1)
    k = wp.min(int(x), cam.key_count - 2)
    w = x - float(k)
    a = cam.keys[k]
    b = cam.keys[k + 1]
    q = wp.quat_slerp(a.rotation, b.rotation, w)
    s = a.scale * (1.0 - w) + b.scale * w
    f.origin = a.origin * (1.0 - w) + b.origin * w
    f.right = wp.quat_rotate(q, wp.vec3(s[0], 0.0, 0.0))
    f.up = wp.quat_rotate(q, wp.vec3(0.0, s[1], 0.0))
    f.back = wp.quat_rotate(q, wp.vec3(0.0, 0.0, s[2]))
    return f


@wp.func
def film_point(cam: wp.ref[CameraData], width: int, height: int, px: float, py: float) -> wp.vec2:
    """The point (x, y) on the film, in aperture units, of film position (px, py) in pixels from the top-left corner."""
    x = (2.0 * px / float(width) - 1.0) * cam.h_aperture * 0.5 + cam.h_offset
    y = (1.0 - 2.0 * py / float(height)) * cam.v_aperture * 0.5 + cam.v_offset
    return wp.vec2(x, y)


@wp.func
def camera_ray_direction(cam: wp.ref[CameraData], width: int, height: int, px: float, py: float) -> wp.vec3:
    """The unit world direction of the still pinhole through film position (px, py), in pixels from the top-left corner."""
    p = film_point(cam, width, height, px, py)
    return wp.normalize(cam.right * p[0] + cam.up * p[1] - cam.back * cam.focal_length)


@wp.func
def camera_clip(cam: wp.ref[CameraData], axis: wp.vec3, d: wp.vec3, depth: float) -> float:
    """The ray parameter at which direction d reaches ``depth`` along the unit optical ``axis``."""
    c = wp.dot(d, axis)
    if c <= 0.0:
        return FLOAT_INF
    return depth / c


@wp.func
def camera_ray(scene: wp.ref[SceneData], cs: CameraSample):
    """The camera ray of sample ``cs``: origin, unit direction, and the t of its near and far clips.

    A lens of radius R focused at distance F: the ray leaves the lens point (lx, ly) = R disk(lens), in the
    camera's local units, toward (x F / f, y F / f, -F), where the pinhole ray through (x, y) meets the plane
    in focus. The clips are measured along the optical axis from the lens plane.
    """
    cam = scene.camera
    o = wp.vec3()
    d = wp.vec3()
    axis = wp.vec3()
    if cam.lens_radius > 0.0 or camera_moves(cam):
        frame = camera_frame(cam, cs.time)
        p = film_point(cam, scene.width, scene.height, cs.film[0], cs.film[1])
        local = wp.vec3(p[0], p[1], -cam.focal_length)
        lens = wp.vec2(0.0, 0.0)
        if cam.lens_radius > 0.0:
            lens = ws.lights.concentric_disk(cs.lens[0], cs.lens[1]) * cam.lens_radius
            to_focus = cam.focus_distance / cam.focal_length
            local = wp.vec3(p[0] * to_focus - lens[0], p[1] * to_focus - lens[1], -cam.focus_distance)
        o = frame.origin + frame.right * lens[0] + frame.up * lens[1]
        d = wp.normalize(frame.right * local[0] + frame.up * local[1] + frame.back * local[2])
        axis = wp.normalize(-frame.back)
    else:
        # the still pinhole, exactly as it always was
        o = cam.origin
        d = camera_ray_direction(cam, scene.width, scene.height, cs.film[0], cs.film[1])
        axis = wp.normalize(-cam.back)
    t_far = camera_clip(cam, axis, d, cam.far)
    t_near = wp.min(camera_clip(cam, axis, d, cam.near), t_far)
    return o, d, t_near, t_far
