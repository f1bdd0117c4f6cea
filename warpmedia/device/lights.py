"""Lights uploaded: each host light becomes a device ``Light`` record and a power for light selection.

``LIGHT_UPLOADS`` is the table: one function per host light type, returning
the record and the luminance of its emitted flux (the light's share of the
selection CDF). A spot cone (UsdLux ShapingAPI) scales the flux by the share
inside the cone. Emissive meshes become one triangle light per triangle.
In a scene of at most ``CONTRIBUTION_MAX_LIGHTS`` lights the kernels choose by
contribution at each point (kernels/lights.py), each light scaled by its
``choice_strength``; above that (mesh lights: one light per triangle), by the power CDF alone.
"""

import numpy as np

from ..constants import luminance
from ..scene.model import DiskLight, DistantLight, PointLight, RectLight, SphereLight
from .structs import LIGHT_DISK, LIGHT_DISTANT, LIGHT_DOME, LIGHT_POINT, LIGHT_RECT, LIGHT_SPHERE, LIGHT_TRIANGLE, SOURCE_TEXTURE, Light, to_vec3

# the choice by contribution loops over every light at each point and segment: up to this many lights;
# above it the power CDF (a mesh light uploads one light per triangle, and a light tree is not built)
CONTRIBUTION_MAX_LIGHTS = 16
# the share of a dome's fluence that a point sees: the upper half, as a ground leaves it
DOME_SEEN_SHARE = 0.5

def _unit(v):
    return to_vec3(np.asarray(v) / np.linalg.norm(v))


def new_light(kind):
    """A Light record of ``kind``: no cone of directions, no spot cone."""
    d = Light()
    d.kind = kind
    d.cos_half_angle = 1.0
    d.cone_angle = -1.0
    return d


def upload_rect(light, scene_radius):
    d = new_light(LIGHT_RECT)
    d.position, d.axis_u, d.axis_v = to_vec3(light.center), to_vec3(light.axis_u), to_vec3(light.axis_v)
    d.normal = _unit(light.normal)
    area = 4.0 * float(np.linalg.norm(np.cross(light.axis_u, light.axis_v)))
    d.area = area
    d.radiance = to_vec3(light.radiance)
    return d, np.pi * area * luminance(light.radiance)


def upload_disk(light, scene_radius):
    d = new_light(LIGHT_DISK)
    d.position = to_vec3(light.center)
    d.normal = _unit(light.normal)
    d.radius = float(light.radius)
    area = np.pi * light.radius**2
    d.area = float(area)
    d.radiance = to_vec3(light.radiance)
    return d, np.pi * area * luminance(light.radiance)


def upload_sphere(light, scene_radius):
    d = new_light(LIGHT_SPHERE)
    d.position = to_vec3(light.center)
    d.radius = float(light.radius)
    area = 4.0 * np.pi * light.radius**2
    d.area = float(area)
    d.radiance = to_vec3(light.radiance)
    return d, np.pi * area * luminance(light.radiance)


def upload_point(light, scene_radius):
    d = new_light(LIGHT_POINT)
    d.position = to_vec3(light.position)
    d.radiance = to_vec3(light.intensity)
    return d, 4.0 * np.pi * luminance(light.intensity)


def upload_distant(light, scene_radius):
    d = new_light(LIGHT_DISTANT)
    d.normal = _unit(light.direction)
    half = np.radians(light.angle_deg) / 2.0
    d.cos_half_angle = float(np.cos(half)) if half > 0 else 1.0
    solid_angle = 2.0 * np.pi * (1.0 - np.cos(half)) if half > 0 else 1.0
    d.radiance = to_vec3(light.radiance)
    # the flux through the scene's bounding disk
    return d, luminance(light.radiance) * solid_angle * np.pi * scene_radius**2


# host light type -> its upload: (Light record, power)
LIGHT_UPLOADS = {RectLight: upload_rect, DiskLight: upload_disk, SphereLight: upload_sphere, PointLight: upload_point, DistantLight: upload_distant}
# the lights whose spot cone is measured from a surface (a cone of half-angle c passes sin^2 c of a Lambert emitter's flux)
SURFACE_EMITTERS = (RectLight, DiskLight)


def apply_spot(d, light, flux):
    """Set a ShapingAPI cone on the record; the flux scaled to the part inside the cone."""
    spot = getattr(light, "spot", None)
    if spot is None:
        return flux
    cutoff = np.radians(float(spot.cone_angle_deg))
    axis = np.asarray(spot.axis, dtype=np.float64)
    d.spot_axis = to_vec3(axis / np.linalg.norm(axis))
    d.cone_angle = float(cutoff)
    d.cone_start = float(cutoff * (1.0 - np.clip(spot.softness, 0.0, 1.0)))
    # select spots by the flux inside their cones
    if isinstance(light, SURFACE_EMITTERS):
        return flux * np.sin(min(cutoff, np.pi / 2)) ** 2
    return flux * (1.0 - np.cos(min(cutoff, np.pi))) / 2.0


def upload_light(light, scene_radius):
    """(Light record, power) of a host light, through its type's entry in ``LIGHT_UPLOADS``."""
    upload = LIGHT_UPLOADS.get(type(light))
    if upload is None:
        raise ValueError(f"unknown light type {type(light).__name__}")
    d, flux = upload(light, scene_radius)
    return d, apply_spot(d, light, flux)


def upload_mesh_lights(meshes, first_triangle, shading):
    """One triangle light per triangle of positive area of each emissive mesh, and their powers.

    ``first_triangle``: id(mesh) -> its first triangle in the BVH; ``shading``: the SurfaceShading
    records, one per mesh with triangles, in order (a textured emitter's radiance is looked up per sample).
    """
    lights, power = [], []
    materials = {id(m): k for k, m in enumerate(m for m in meshes if len(m.triangles))}
    for mesh in meshes:
        if not mesh.is_emissive:
            continue
        v = mesh.vertices[mesh.triangles]
        areas = mesh.triangle_areas()
        textured = id(mesh) in materials and shading[materials[id(mesh)]].emission_source == SOURCE_TEXTURE
        for k in np.nonzero(areas > 0)[0]:
            d = new_light(LIGHT_TRIANGLE)
            d.position, d.axis_u, d.axis_v = to_vec3(v[k, 0]), to_vec3(v[k, 1] - v[k, 0]), to_vec3(v[k, 2] - v[k, 0])
            n = np.cross(v[k, 1] - v[k, 0], v[k, 2] - v[k, 0])
            d.normal = to_vec3(n / np.linalg.norm(n))
            d.radiance = to_vec3(mesh.emission)
            d.area = float(areas[k])
            # a textured emitter's radiance is looked up at each sample; it is picked by area x its mean
            d.textured_face = int(first_triangle[id(mesh)] + k + 1) if textured else 0
            lights.append(d)
            power.append(np.pi * areas[k] * luminance(mesh.emission))
    return lights, power


def choice_strength(d, mean_radiance=None):
    """A light record's scale in the choice by contribution (kernels/lights.py: light_importance).

    What each light sends to a point at distance r, times r^2 for the local ones: a point light's
    intensity, a sphere's radiance x pi r^2 (its intensity toward any side), a planar light's radiance x
    its area (times the cosine bound the kernel applies), a distant light's irradiance (radiance x the
    solid angle of its cone), a dome's mean radiance x 4 pi x DOME_SEEN_SHARE (its fluence over the upper
    half). Luminance of each. ``mean_radiance``: a textured light's mean (the dome's, a textured emitter's).
    """
    radiance = np.asarray([d.radiance[0], d.radiance[1], d.radiance[2]], dtype=np.float64) if mean_radiance is None else np.asarray(mean_radiance, dtype=np.float64)
    value = max(float(luminance(radiance)), 0.0)
    if d.kind == LIGHT_POINT:
        return value
    if d.kind == LIGHT_SPHERE:
        return value * np.pi * float(d.radius) ** 2
    if d.kind in (LIGHT_RECT, LIGHT_DISK, LIGHT_TRIANGLE):
        return value * float(d.area)
    if d.kind == LIGHT_DISTANT:
        cos_half = float(d.cos_half_angle)
        return value * (2.0 * np.pi * (1.0 - cos_half) if cos_half < 1.0 else 1.0)
    if d.kind == LIGHT_DOME:
        return value * 4.0 * np.pi * DOME_SEEN_SHARE
    raise ValueError(f"unknown light kind {d.kind}")
