"""Blender Cycles against warpmedia at equal time on a fog-lamp stage (issue 18): optional tooling.

The stage (benchmarks/stages/fog_lamp.usda) is read here with pxr into a plain
description (camera, meshes, one rect lamp, one global medium), and that
description is built in Blender by this same file run as a worker under a
Python that has ``bpy`` (a separate virtual environment: never warpmedia's own).
Both renderers compute single scattering: the camera ray, direct light at one
scattering point or at the surface it ends on. Each renders a long reference in
independent chunks (the chunk means give the standard error of the mean), the
two references are compared in the mean, and then every technique renders for
the same wall time, 3 seeds, taking turns, judged against both references.
``benchmarks/discussion.md`` says how to run it; the results go to
``benchmarks/results/cycles.md``. Nothing here is imported by the test suite
unless bpy is present, and nothing in warpmedia depends on it.
"""

import argparse
import datetime
import hashlib
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
STAGE = os.path.join(HERE, "stages", "fog_lamp.usda")
RESULTS = os.path.join(HERE, "results", "cycles.md")
# issue 31: third-party .vdb volumes under one light (written by benchmarks/grid_stages.py)
GRID_STAGES = [os.path.join(HERE, "stages", f"{name}.usda") for name in ("vdb_smoke_lamp", "vdb_cloud_sun")]
GRID_RESULTS = os.path.join(HERE, "results", "cycles_grids.md")

# Cycles' per-volume distance sampling methods, by the names the table uses
CYCLES_METHODS = {"distance": "DISTANCE", "equiangular": "EQUIANGULAR", "mis": "MULTIPLE_IMPORTANCE"}
CYCLES_REFERENCE_METHOD = "mis"
# Cycles' default pattern for final renders is blue noise: one Sobol sequence shared by all pixels, a
# seed only reshuffling which pixel gets which part, so chunks of other seeds would not be independent.
# The reference chunks use tabulated Sobol, hashed per pixel and seed: their spread is a true error.
CYCLES_REFERENCE_PATTERN = "TABULATED_SOBOL"
CYCLES_PATTERNS = ("AUTOMATIC", "TABULATED_SOBOL", "SOBOL_BURLEY", "BLUE_NOISE", "BLUE_NOISE_FIRST")
# per kind of medium: warpmedia's techniques, its reference technique, the technique the figure names,
# and Cycles' guiding rows (False: off, True: on)
PROFILES = {
    "global": {"techniques": ("equiangular", "transmittance", "product", "fitted_product"), "reference": "fitted_product",
               "figure": "fitted_product", "guiding": (False,)},
    "grid": {"techniques": ("transmittance", "equiangular", "point_normal", "fitted_product_adaptive", "mis:point_normal"),
             "reference": "fitted_product_adaptive", "figure": "fitted_product_adaptive", "guiding": (False, True)},
}
# the guiding check renders Cycles' mis at this many samples with guiding off and on
GUIDING_CHECK_SPP = 256
# Cycles renders at most this many samples (Integrator::MAX_SAMPLES); a time limit stops it first
CYCLES_MAX_SAMPLES = 1 << 24
# seeds of the reference chunks: none of the equal-time seeds
REFERENCE_SEED_BASE = 1000


class StageError(Exception):
    """The stage uses something this comparison cannot build exactly in Cycles."""


# ---------------------------------------------------------------------------
# the stage, read with pxr (warpmedia's interpreter)
# ---------------------------------------------------------------------------


def _columns(m):
    """A Gf row-vector matrix as the column-vector 4x4 (list of rows) that Blender's matrix_world takes."""
    return [[float(m[c][r]) for c in range(4)] for r in range(4)]


def _rigid(m, what):
    """Refuse a transform with scale or shear: Cycles scales lamps and cameras in ways UsdLux does not."""
    for i in range(3):
        for j in range(3):
            dot = sum(float(m[i][k]) * float(m[j][k]) for k in range(3))
            if abs(dot - (1.0 if i == j else 0.0)) > 1e-6:
                raise StageError(f"{what}: only rotation and translation are supported (the transform scales or shears)")


def _diffuse_albedo(prim, UsdShade, UsdGeom):
    """The albedo of a Lambert surface: an unbound mesh's constant displayColor (0.5 without one, as warpmedia shades it),
    or a UsdPreviewSurface's constant diffuseColor (whose specular layer warpmedia renders and this set-up does not)."""
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    if not material:
        primvar = UsdGeom.PrimvarsAPI(prim).FindPrimvarWithInheritance("displayColor")
        value = primvar.Get() if primvar and primvar.HasValue() else None
        if value is None:
            return [0.5, 0.5, 0.5]
        if len(value) != 1:
            raise StageError(f"{prim.GetPath()}: only a constant displayColor is supported")
        return [float(c) for c in value[0]]
    shader = material.ComputeSurfaceSource()[0]
    if not shader or shader.GetIdAttr().Get() != "UsdPreviewSurface":
        raise StageError(f"{prim.GetPath()}: the surface must be a UsdPreviewSurface")
    for name, default in (("emissiveColor", (0, 0, 0)), ("metallic", 0.0), ("opacity", 1.0)):
        inp = shader.GetInput(name)
        if inp and (inp.HasConnectedSource() or (inp.Get() is not None and inp.Get() != default)):
            raise StageError(f"{prim.GetPath()}: only a constant diffuseColor is supported ({name} is authored)")
    inp = shader.GetInput("diffuseColor")
    if inp and inp.HasConnectedSource():
        raise StageError(f"{prim.GetPath()}: a textured diffuseColor is not supported")
    value = inp.Get() if inp else None
    return [float(c) for c in value] if value is not None else [0.18, 0.18, 0.18]


def _no_shear(m, what):
    """Refuse a transform Blender's object matrix cannot hold: its axes must be orthogonal (any scale along them)."""
    rows = [[float(m[i][k]) for k in range(3)] for i in range(3)]
    for i in range(3):
        for j in range(i + 1, 3):
            dot = sum(a * b for a, b in zip(rows[i], rows[j]))
            if abs(dot) > 1e-6 * math.sqrt(sum(a * a for a in rows[i]) * sum(b * b for b in rows[j])):
                raise StageError(f"{what}: the transform shears, which a Blender object cannot hold")


def _emitted(prim, lapi, size_factor):
    """Le as warpmedia's loader computes it: intensity x 2^exposure x color, / size_factor when normalize is on."""
    from pxr import UsdLux

    if prim.HasAPI(UsdLux.ShapingAPI) or lapi.GetEnableColorTemperatureAttr().Get():
        raise StageError(f"{prim.GetPath()}: shaping and colour temperature are not supported")
    for name in ("diffuse", "specular"):
        attr = prim.GetAttribute(f"inputs:{name}")
        if attr and attr.HasAuthoredValue() and float(attr.Get()) != 1.0:
            raise StageError(f"{prim.GetPath()}: inputs:{name} other than 1 is not supported")
    shadow = prim.GetAttribute("inputs:shadow:enable")
    if shadow and shadow.HasAuthoredValue() and not shadow.Get():
        raise StageError(f"{prim.GetPath()}: a light without shadows is not supported")
    scale = float(lapi.GetIntensityAttr().Get()) * 2.0 ** float(lapi.GetExposureAttr().Get())
    if lapi.GetNormalizeAttr().Get():
        scale /= size_factor
    return [scale * float(c) for c in lapi.GetColorAttr().Get()]


def _rect_lamp(prim, m, UsdLux):
    light = UsdLux.RectLight(prim)
    w, h = float(light.GetWidthAttr().Get()), float(light.GetHeightAttr().Get())
    return {"kind": "rect", "width": w, "height": h, "radiance": _emitted(prim, UsdLux.LightAPI(prim), w * h)}


def _sphere_lamp(prim, m, UsdLux):
    light = UsdLux.SphereLight(prim)
    if light.GetTreatAsPointAttr().Get():
        raise StageError(f"{prim.GetPath()}: treatAsPoint is not supported (a sphere light of its radius is)")
    r = float(light.GetRadiusAttr().Get())
    if not r > 0:
        raise StageError(f"{prim.GetPath()}: a sphere light needs a positive radius")
    return {"kind": "sphere", "radius": r, "radiance": _emitted(prim, UsdLux.LightAPI(prim), 4.0 * math.pi * r * r)}


def _distant_lamp(prim, m, UsdLux):
    light = UsdLux.DistantLight(prim)
    angle = float(light.GetAngleAttr().Get())
    if not 0.0 <= angle <= 180.0:
        raise StageError(f"{prim.GetPath()}: a distant light's angle must lie in [0, 180] degrees (it is {angle:g})")
    half = math.radians(angle) / 2.0
    # the sun's disk: pi sin^2(half), the cone's projected solid angle (1 for a delta light), as both renderers normalize
    size = math.pi * math.sin(half) ** 2 if half > 0 else 1.0
    return {"kind": "distant", "angle": angle, "radiance": _emitted(prim, UsdLux.LightAPI(prim), size)}


def _lamp_readers(UsdLux):
    """UsdLux schema -> its description (rect, sphere or distant); each has a radiance and the light's world matrix."""
    return {UsdLux.RectLight: _rect_lamp, UsdLux.SphereLight: _sphere_lamp, UsdLux.DistantLight: _distant_lamp}


def _medium_shader(prim, UsdShade):
    """The ND_anisotropic_vdf of a Volume's bound material (universal or mtlx context, or inside an ND_volume)."""
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    for context in ("", "mtlx"):
        output = (material.GetVolumeOutput(context) if context else material.GetVolumeOutput()) if material else None
        sources = output.GetConnectedSources()[0] if output and output.HasConnectedSource() else []
        if not sources:
            continue
        shader = UsdShade.Shader(sources[0].source.GetPrim())
        if shader.GetIdAttr().Get() == "ND_volume":
            inner = shader.GetInput("vdf")
            inner = inner.GetConnectedSources()[0] if inner and inner.HasConnectedSource() else []
            shader = UsdShade.Shader(inner[0].source.GetPrim()) if inner else shader
        if shader.GetIdAttr().Get() == "ND_anisotropic_vdf":
            for name in ("absorption", "scattering", "anisotropy"):
                inp = shader.GetInput(name)
                if inp and inp.HasConnectedSource():
                    raise StageError(f"{shader.GetPath()}: a connected inputs:{name} is not supported (give it a value)")
            return shader
    raise StageError(f"{prim.GetPath()}: the bound material's volume must be an ND_anisotropic_vdf (MaterialX)")


def _coefficients(shader, meters):
    """Absorption and scattering per scene unit (per metre in the stage), and g."""
    value = {n: shader.GetInput(n).Get() if shader.GetInput(n) else None for n in ("absorption", "scattering", "anisotropy")}
    return {
        "absorption": [float(c) * meters for c in (value["absorption"] if value["absorption"] is not None else (0.0, 0.0, 0.0))],
        "scattering": [float(c) * meters for c in (value["scattering"] if value["scattering"] is not None else (0.0, 0.0, 0.0))],
        "anisotropy": float(value["anisotropy"] or 0.0),
    }


def _grid_medium(prim, t, meters, Usd, UsdGeom, UsdShade, UsdVol):
    """A Volume with a density field: the .vdb, the grid's name, the Volume's world matrix and the coefficients."""
    from warpmedia.io.vdb import GridError, grid_names

    fields = {str(k): v for k, v in UsdVol.Volume(prim).GetFieldPaths().items()}
    if set(fields) != {"density"}:
        raise StageError(f"{prim.GetPath()}: only a Volume with one field, 'density', is supported (it has: {', '.join(sorted(fields))})")
    asset_prim = prim.GetStage().GetPrimAtPath(fields["density"])
    if not asset_prim or not asset_prim.IsA(UsdVol.OpenVDBAsset):
        raise StageError(f"{prim.GetPath()}: field 'density' must be an OpenVDBAsset")
    if UsdGeom.Xformable(asset_prim).GetOrderedXformOps():
        raise StageError(f"{asset_prim.GetPath()}: a transform on the field itself is not supported (put it on the Volume)")
    asset = UsdVol.OpenVDBAsset(asset_prim)
    file_path = asset.GetFilePathAttr().Get(t)
    path = file_path.resolvedPath if file_path else ""
    if not path or not path.lower().endswith(".vdb"):
        raise StageError(f"{asset_prim.GetPath()}: needs a filePath to a .vdb file that exists (Blender reads .vdb only)")
    name, index = str(asset.GetFieldNameAttr().Get() or ""), int(asset.GetFieldIndexAttr().Get() or 0)
    try:
        names = [n for n, _ in grid_names(path)]
    except GridError as err:
        raise StageError(f"{asset_prim.GetPath()}: {err}") from None
    chosen = [n for n in names if not name or n == name]
    if not 0 <= index < len(chosen):
        raise StageError(f"{asset_prim.GetPath()}: {path} has no grid {name or ''} at index {index} (it has: {', '.join(names)})")
    grid = chosen[index]
    if names.count(grid) != 1:
        raise StageError(f"{asset_prim.GetPath()}: {path} has {names.count(grid)} grids named '{grid}': Blender picks grids by name")
    m = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t)
    _no_shear(m, str(prim.GetPath()))
    return {"kind": "grid", "path": str(prim.GetPath()), "file": os.path.abspath(path), "grid": grid, "matrix": _columns(m),
            **_coefficients(_medium_shader(prim, UsdShade), meters)}


def _global_medium(prim, meters, UsdShade):
    """A Volume without fields: a homogeneous medium filling the scene."""
    return {"kind": "global", "path": str(prim.GetPath()), **_coefficients(_medium_shader(prim, UsdShade), meters)}


def describe_stage(path, resolution=None):
    """The stage as a JSON-able dict that both renderers' set-ups can be checked against; StageError if not exact.

    One lamp (a rect, sphere or distant UsdLux light), one medium (a homogeneous global
    Volume or a Volume over a .vdb density grid), diffuse meshes, a pinhole camera.
    ``resolution`` (width, height) replaces the RenderSettings' resolution.
    """
    from pxr import Gf, Usd, UsdGeom, UsdLux, UsdRender, UsdShade, UsdVol

    stage = Usd.Stage.Open(path)
    if stage is None:
        raise StageError(f"{path}: cannot open the stage")
    meters = UsdGeom.GetStageMetersPerUnit(stage)
    t = Usd.TimeCode.Default()
    settings = [p for p in stage.Traverse() if p.IsA(UsdRender.Settings)]
    if not settings:
        raise StageError(f"{path}: needs a RenderSettings prim with a camera and a resolution")
    rs = UsdRender.Settings(settings[0])
    cam_targets = rs.GetCameraRel().GetTargets()
    if not cam_targets:
        raise StageError(f"{settings[0].GetPath()}: no camera relationship")
    cam_prim = stage.GetPrimAtPath(cam_targets[0])
    cam = UsdGeom.Camera(cam_prim)
    if cam.GetProjectionAttr().Get() != "perspective":
        raise StageError(f"{cam_prim.GetPath()}: only a perspective camera is supported")
    width, height = (int(v) for v in (resolution or rs.GetResolutionAttr().Get()))
    h_ap, v_ap = float(cam.GetHorizontalApertureAttr().Get()), float(cam.GetVerticalApertureAttr().Get())
    if cam.GetHorizontalApertureOffsetAttr().Get() or cam.GetVerticalApertureOffsetAttr().Get():
        raise StageError(f"{cam_prim.GetPath()}: aperture offsets are not supported")
    if abs(h_ap / v_ap - width / height) > 1e-6:
        raise StageError(f"{cam_prim.GetPath()}: the apertures' aspect ratio must be the image's ({width}x{height})")
    cam_m = UsdGeom.Xformable(cam_prim).ComputeLocalToWorldTransform(t)
    _rigid(cam_m, str(cam_prim.GetPath()))
    clip = cam.GetClippingRangeAttr().Get()
    desc = {
        "stage": os.path.abspath(path),
        "meters_per_unit": meters,
        "resolution": [width, height],
        "camera": {
            "matrix": _columns(cam_m),
            "focal_length": float(cam.GetFocalLengthAttr().Get()),
            "horizontal_aperture": h_ap,
            "vertical_aperture": v_ap,
            "clip": [float(clip[0]), float(clip[1])],
        },
        "meshes": [],
        "lamp": None,
        "medium": None,
    }
    lamp_readers = _lamp_readers(UsdLux)
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Imageable) and UsdGeom.Imageable(prim).ComputeVisibility(t) == UsdGeom.Tokens.invisible:
            continue
        reader = next((read for schema, read in lamp_readers.items() if prim.IsA(schema)), None)
        if prim.IsA(UsdGeom.Mesh):
            mesh = UsdGeom.Mesh(prim)
            m = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t)
            points = [list(m.Transform(Gf.Vec3d(p))) for p in mesh.GetPointsAttr().Get()]
            counts, indices = list(mesh.GetFaceVertexCountsAttr().Get()), list(mesh.GetFaceVertexIndicesAttr().Get())
            faces, k = [], 0
            for n in counts:
                faces.append(indices[k:k + n])
                k += n
            if mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
                faces = [f[::-1] for f in faces]
            desc["meshes"].append({"path": str(prim.GetPath()), "points": points, "faces": faces, "albedo": _diffuse_albedo(prim, UsdShade, UsdGeom)})
        elif reader is not None:
            if desc["lamp"] is not None:
                raise StageError(f"{prim.GetPath()}: only one lamp is supported")
            m = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t)
            _rigid(m, str(prim.GetPath()))
            desc["lamp"] = {"path": str(prim.GetPath()), "matrix": _columns(m), **reader(prim, m, UsdLux)}
        elif prim.IsA(UsdLux.BoundableLightBase) or prim.IsA(UsdLux.NonboundableLightBase):
            raise StageError(f"{prim.GetPath()}: only a RectLight, SphereLight or DistantLight is supported (a {prim.GetTypeName()})")
        elif prim.IsA(UsdVol.Volume):
            if desc["medium"] is not None:
                raise StageError(f"{prim.GetPath()}: only one medium is supported")
            if UsdVol.Volume(prim).GetFieldPaths():
                desc["medium"] = _grid_medium(prim, t, meters, Usd, UsdGeom, UsdShade, UsdVol)
            else:
                desc["medium"] = _global_medium(prim, meters, UsdShade)
        elif prim.IsA(UsdGeom.Gprim):
            raise StageError(f"{prim.GetPath()}: only UsdGeom.Mesh surfaces are supported (a {prim.GetTypeName()})")
    if desc["lamp"] is None or desc["medium"] is None:
        raise StageError(f"{path}: needs one lamp and one medium")
    return desc


# ---------------------------------------------------------------------------
# the worker: the description built and rendered in Blender (the bpy interpreter)
# ---------------------------------------------------------------------------


def _rect_light(bpy, lamp):
    """A Blender area light emits toward its local -Z, centred in local XY, like UsdLux's RectLight; with
    normalize off its radiance is energy x color / pi whatever its size (measured: discussion.md)."""
    peak = max(lamp["radiance"])
    light = bpy.data.lights.new("Lamp", "AREA")
    light.shape = "RECTANGLE"
    light.size, light.size_y = lamp["width"], lamp["height"]
    light.normalize = False
    light.energy = math.pi * peak
    light.spread = math.pi  # Lambertian
    return light, peak


def _sphere_light(bpy, lamp):
    """A Blender point light of radius r with soft falloff off is Cycles' sphere light (uniform radiance over the
    sphere; soft falloff makes it a disk facing the shading point); with normalize off its radiance is
    energy x color / pi (measured: discussion.md)."""
    peak = max(lamp["radiance"])
    light = bpy.data.lights.new("Lamp", "POINT")
    light.shadow_soft_size = lamp["radius"]
    light.use_soft_falloff = False
    light.normalize = False
    light.energy = math.pi * peak
    return light, peak


def _sun_light(bpy, lamp):
    """A Blender sun shines along its local -Z, uniform over a cone of its angular diameter; with normalize off
    its radiance is its strength (measured: discussion.md)."""
    peak = max(lamp["radiance"])
    light = bpy.data.lights.new("Lamp", "SUN")
    light.angle = math.radians(lamp["angle"])
    light.normalize = False
    light.energy = peak
    return light, peak


# the description's lamp kind -> its Blender light (and the peak radiance its colour is divided by)
BLENDER_LIGHTS = {"rect": _rect_light, "sphere": _sphere_light, "distant": _sun_light}


def _medium_nodes(bpy, tree, output, med, density=None):
    """sigma_s and sigma_a of the description into ``output``: Volume Scatter gives sigma_s = density x color (and as
    much extinction), Volume Absorption sigma_a = density x (1 - color); ``density`` (a node socket) multiplies both."""
    nodes, links = tree.nodes, tree.links
    s_peak, a_peak = max(med["scattering"]), max(med["absorption"])
    scatter = nodes.new("ShaderNodeVolumeScatter")
    scatter.phase = "HENYEY_GREENSTEIN"
    scatter.inputs["Color"].default_value = (*[v / s_peak if s_peak > 0 else 0.0 for v in med["scattering"]], 1.0)
    scatter.inputs["Anisotropy"].default_value = med["anisotropy"]
    absorb = nodes.new("ShaderNodeVolumeAbsorption")
    absorb.inputs["Color"].default_value = (*[1.0 - v / a_peak if a_peak > 0 else 1.0 for v in med["absorption"]], 1.0)
    for shader, peak in ((scatter, s_peak), (absorb, a_peak)):
        shader.inputs["Density"].default_value = peak
        if density is not None:
            scale = nodes.new("ShaderNodeMath")
            scale.operation = "MULTIPLY"
            scale.use_clamp = False
            links.new(density, scale.inputs[0])
            scale.inputs[1].default_value = peak
            links.new(scale.outputs[0], shader.inputs["Density"])
    add = nodes.new("ShaderNodeAddShader")
    links.new(scatter.outputs[0], add.inputs[0])
    links.new(absorb.outputs[0], add.inputs[1])
    links.new(add.outputs[0], output)


def _global_volume(bpy, scene, med):
    """The homogeneous medium as the world's volume (the world has no surface shader: a black background)."""
    tree = scene.world.node_tree
    _medium_nodes(bpy, tree, tree.nodes["World Output"].inputs["Volume"], med)


def _grid_volume(bpy, scene, med):
    """A Volume object over the .vdb: density in world units (space WORLD, else Cycles divides it by the object's
    scale), 32-bit floats, nothing clipped, the step size from the voxels; sigma(x) = coefficient x the grid's
    trilinear value, read by an Attribute node named after the grid."""
    from mathutils import Matrix

    volume = bpy.data.volumes.new(med["path"])
    volume.filepath = med["file"]
    volume.render.space = "WORLD"
    volume.render.precision = "FULL"
    volume.render.clipping = 0.0
    volume.render.step_size = 0.0
    if not volume.grids.load() or med["grid"] not in [g.name for g in volume.grids]:
        raise StageError(f"{med['file']}: Blender cannot read grid '{med['grid']}' ({volume.grids.error_message or 'not in the file'})")
    material = bpy.data.materials.new(med["path"])
    material.use_nodes = True
    tree = material.node_tree
    tree.nodes.clear()
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    attribute = tree.nodes.new("ShaderNodeAttribute")
    attribute.attribute_type = "GEOMETRY"
    attribute.attribute_name = med["grid"]
    _medium_nodes(bpy, tree, out.inputs["Volume"], med, density=attribute.outputs["Fac"])
    material.cycles.volume_interpolation = "LINEAR"
    volume.materials.append(material)
    obj = bpy.data.objects.new(med["path"], volume)
    obj.matrix_world = Matrix(med["matrix"])
    scene.collection.objects.link(obj)


# the description's medium kind -> how Blender holds it
BLENDER_MEDIA = {"global": _global_volume, "grid": _grid_volume}


def set_volume_sampling(scene, method):
    """Cycles' distance sampling method, on the world's volume and on every material's."""
    import bpy

    scene.world.cycles.volume_sampling = method
    for material in bpy.data.materials:
        material.cycles.volume_sampling = method


def set_guiding(scene, on):
    """Path guiding as a user switches it on: Cycles' defaults for surfaces and volumes, training included."""
    cy = scene.cycles
    cy.use_guiding = bool(on)
    cy.use_surface_guiding = cy.use_volume_guiding = True


def build_blender_scene(desc, threads, pattern="AUTOMATIC"):
    """A Cycles scene equal to the description, single scattering, no filter wider than a pixel, nothing adaptive."""
    import bpy
    from mathutils import Matrix

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    cy = scene.cycles
    cy.device = "CPU"
    scene.render.threads_mode = "FIXED"
    scene.render.threads = int(threads)
    scene.render.resolution_x, scene.render.resolution_y = desc["resolution"]
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    scene.render.film_transparent = False
    scene.render.use_persistent_data = False
    # film: a box filter one pixel wide, i.e. uniform over the pixel like warpmedia's; raw linear output
    cy.pixel_filter_type = "BOX"
    cy.filter_width = 1.0
    cy.film_exposure = 1.0
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    # sampling: no denoiser, no adaptive sampling, no clamping, no light tree, no light-sample roulette; guiding
    # off until a render asks for it (set_guiding)
    cy.use_denoising = False
    cy.use_adaptive_sampling = False
    cy.sample_clamp_direct = 0.0
    cy.sample_clamp_indirect = 0.0
    cy.use_light_tree = False
    cy.light_sampling_threshold = 0.0
    cy.use_guiding = False
    cy.use_animated_seed = False
    if pattern != "AUTOMATIC":
        # the other patterns are listed only with Cycles' debug settings on
        bpy.context.preferences.experimental.use_cycles_debug = True
        bpy.context.preferences.view.show_developer_ui = True
    cy.sampling_pattern = pattern
    cy.volume_biased = False
    # single scattering: a bounce budget of 0 keeps the camera ray's direct light (at its one volume
    # scattering point and at the surface it ends on, MIS with the BSDF/phase ray, which may only
    # collect emission) and ends every path after it (path_state.h: PATH_RAY_TERMINATE_AFTER_TRANSPARENT)
    cy.max_bounces = 0
    cy.diffuse_bounces = cy.glossy_bounces = cy.transmission_bounces = cy.volume_bounces = 0
    cy.transparent_max_bounces = 0
    cy.min_light_bounces = cy.min_transparent_bounces = 0

    cam_data = bpy.data.cameras.new("Camera")
    c = desc["camera"]
    cam_data.type = "PERSP"
    cam_data.lens_unit = "MILLIMETERS"
    cam_data.lens = c["focal_length"]
    cam_data.sensor_fit = "HORIZONTAL"
    cam_data.sensor_width = c["horizontal_aperture"]
    cam_data.sensor_height = c["vertical_aperture"]
    cam_data.shift_x = cam_data.shift_y = 0.0
    cam_data.clip_start, cam_data.clip_end = c["clip"]
    cam_data.dof.use_dof = False
    cam = bpy.data.objects.new("Camera", cam_data)
    cam.matrix_world = Matrix(c["matrix"])
    scene.collection.objects.link(cam)
    scene.camera = cam

    for m in desc["meshes"]:
        mesh = bpy.data.meshes.new(m["path"])
        mesh.from_pydata([tuple(p) for p in m["points"]], [], [tuple(f) for f in m["faces"]])
        mat = bpy.data.materials.new(m["path"])
        mat.use_nodes = True
        nodes = mat.node_tree.nodes
        nodes.clear()
        bsdf = nodes.new("ShaderNodeBsdfDiffuse")  # roughness 0: Lambert
        bsdf.inputs["Color"].default_value = (*m["albedo"], 1.0)
        bsdf.inputs["Roughness"].default_value = 0.0
        out = nodes.new("ShaderNodeOutputMaterial")
        mat.node_tree.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
        mesh.materials.append(mat)
        obj = bpy.data.objects.new(m["path"], mesh)
        scene.collection.objects.link(obj)

    lamp = desc["lamp"]
    light, peak = BLENDER_LIGHTS[lamp["kind"]](bpy, lamp)
    light.exposure = 0.0
    light.color = tuple(v / peak for v in lamp["radiance"])
    light.use_shadow = True
    light.cycles.use_multiple_importance_sampling = True
    lobj = bpy.data.objects.new("Lamp", light)
    lobj.matrix_world = Matrix(lamp["matrix"])
    lobj.visible_camera = True  # warpmedia shows a lamp the camera sees
    scene.collection.objects.link(lobj)

    # no surface shader on the world: a black background, which is no light
    world = bpy.data.worlds.new("World")
    scene.world = world
    world.use_nodes = True
    world.node_tree.nodes.clear()
    world.node_tree.nodes.new("ShaderNodeOutputWorld")
    world.cycles.sampling_method = "NONE"
    if desc.get("medium"):  # none only in the light-unit checks (test_cycles_benchmark.py)
        BLENDER_MEDIA[desc["medium"]["kind"]](bpy, scene, desc["medium"])

    img = scene.render.image_settings
    img.media_type = "IMAGE"
    img.file_format = "OPEN_EXR"
    img.color_mode = "RGB"
    img.color_depth = "32"
    img.exr_codec = "ZIP"
    return scene


def run_worker(job_path):
    """Render every entry of a job file in Blender; write, per render, the spp reached and Cycles' own times."""
    import bpy

    with open(job_path) as f:
        job = json.load(f)
    scene = build_blender_scene(job["scene"], job["threads"], job["pattern"])
    stats = []
    bpy.app.handlers.render_stats.append(lambda line: stats.append(line))
    results = []
    for r in job["renders"]:
        stats.clear()
        set_volume_sampling(scene, r["method"])
        set_guiding(scene, r.get("guiding", False))
        scene.cycles.seed = int(r["seed"])
        scene.cycles.time_limit = float(r.get("time_limit") or 0.0)
        scene.cycles.samples = int(r.get("samples") or CYCLES_MAX_SAMPLES)
        scene.render.filepath = r["out"]
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        wall = time.perf_counter() - t0
        # the status line reports the samples completed after each round; the last one is the total
        done = [int(m.group(1)) for line in stats for m in [re.search(r"Sample (\d+)/\d+", line)] if m]
        results.append({"out": r["out"], "samples": max(done) if done else 0, "wall": wall, "load": load})
    with open(job["result"], "w") as f:
        json.dump({"renders": results, "bpy_version": bpy.app.version_string, "build_hash": bpy.app.build_hash.decode()}, f)


# ---------------------------------------------------------------------------
# the comparison (warpmedia's interpreter)
# ---------------------------------------------------------------------------


def cycles_python(explicit=None):
    """The interpreter that has bpy: --cycles-python, $WARPMEDIA_CYCLES_PYTHON, or this one if it has bpy; None if none."""
    candidates = [explicit] if explicit else [os.environ.get("WARPMEDIA_CYCLES_PYTHON"), sys.executable]
    for exe in candidates:
        if exe and subprocess.run([exe, "-c", "import bpy"], capture_output=True).returncode == 0:
            return exe
    return None


def cycles_render(python, desc, threads, pattern, renders, workdir):
    """Run the worker once for a list of renders; returns (images, per-render info, worker info)."""
    from warpmedia.io import read_exr

    fd, job_path = tempfile.mkstemp(suffix=".json", dir=workdir)
    os.close(fd)
    result_path = job_path[:-5] + ".result.json"
    with open(job_path, "w") as f:
        json.dump({"scene": desc, "threads": threads, "pattern": pattern, "renders": renders, "result": result_path}, f)
    proc = subprocess.run([python, os.path.abspath(__file__), "--worker", job_path], capture_output=True, text=True)
    if proc.returncode != 0 or not os.path.exists(result_path):
        raise RuntimeError(f"the Cycles worker failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    with open(result_path) as f:
        info = json.load(f)
    images = []
    for r in info["renders"]:
        img, header = read_exr(r["out"])
        r["render_time"] = _cycles_seconds(header.get("cycles.ViewLayer.render_time"))
        images.append(img)
    os.remove(job_path)
    os.remove(result_path)
    return images, info["renders"], info


def _cycles_seconds(value):
    """Cycles' 'MM:SS.ss' (or 'HH:MM:SS.ss') time stamp in seconds; None if absent."""
    if value is None:
        return None
    if isinstance(value, bytes):
        value = value.decode()
    seconds = 0.0
    for part in str(value).split(":"):
        seconds = seconds * 60.0 + float(part)
    return seconds


def warpmedia_renderer(scene, technique, seed, threads, sampler, resolution):
    from warpmedia.renderer import Renderer

    kwargs = {} if sampler is None else {"sampler": sampler}
    try:
        r = Renderer(scene, technique=technique, max_depth=1, seed=seed, threads=threads, resolution=tuple(resolution), **kwargs)
    except TypeError as e:
        if sampler is not None and "sampler" in str(e):
            raise SystemExit(f"cycles_compare: this warpmedia has no sampler option (--sampler {sampler})") from None
        raise
    r.compile()  # compilation is not part of the budget
    return r


def weighted_mean(images, weights):
    total = sum(weights)
    return sum(im.astype("float64") * (w / total) for im, w in zip(images, weights))


QUADRANTS = ("top left", "top right", "bottom left", "bottom right")


def measures(image):
    """What the references are compared by: mean luminance, the mean of each channel, mean luminance per quadrant.

    A flipped film, a shifted pixel or a light in the wrong place agrees in the mean but not quadrant by quadrant.
    """
    import numpy as np

    from warpmedia.io.compare import luminance

    lum = luminance(image)
    h, w = lum.shape
    quadrants = [lum[rows, cols].mean() for rows in (slice(0, h // 2), slice(h // 2, h)) for cols in (slice(0, w // 2), slice(w // 2, w))]
    return np.array([lum.mean(), *image.reshape(-1, 3).mean(axis=0), *quadrants], dtype=np.float64)


def reference_statistics(ref):
    """The measures of a reference (its spp-weighted image) and their standard errors, from its chunks' spread."""
    import numpy as np

    per_chunk = np.array([measures(c) for c in ref["chunks"]])
    return measures(ref["image"]), per_chunk.std(axis=0, ddof=1) / math.sqrt(len(per_chunk))


def reference_key(desc, args, extra):
    h = hashlib.sha256()
    with open(desc["stage"], "rb") as f:
        h.update(f.read())
    where = {k: v for k, v in desc.items() if k != "stage"}  # the same stage elsewhere reuses its references
    budget = ["spp", args.reference_spp] if args.reference_spp else [args.reference_time]
    h.update(json.dumps([where, *budget, args.chunks, args.threads, extra], sort_keys=True).encode())
    return h.hexdigest()[:20]


def references(desc, scene, args, profile, python, workdir, log):
    """Both references, each the spp-weighted mean of independent chunks, cached under workdir.

    Each chunk renders for --reference-time / --chunks seconds, or --reference-spp samples (then a rerun is
    bit-identical: the quick test's references are deterministic).
    """
    import numpy as np

    from warpmedia.cli.benchmark import code_version
    from warpmedia.io import read_exr, write_exr

    chunk_time = args.reference_time / args.chunks
    budget = f"{args.reference_spp} spp" if args.reference_spp else f"{chunk_time:.0f} s"
    technique = profile["reference"]
    out = {}
    # warpmedia, always with its default sampler: the reference stays put while --sampler varies
    key = reference_key(desc, args, ["warpmedia", technique, code_version()])
    paths = [os.path.join(workdir, f"ref-warpmedia-{key}-{k}.exr") for k in range(args.chunks)]
    chunks, spp, loads = [], [], []
    for k, path in enumerate(paths):
        if os.path.exists(path):
            img, header = read_exr(path)
            chunks.append(img)
            spp.append(int(header["warpmedia:spp"]))
            loads.append(float(header.get("warpmedia:load", "nan")))
            continue
        log(f"reference: warpmedia {technique}, chunk {k + 1}/{args.chunks}, {budget}")
        load = os.getloadavg()[0]
        r = warpmedia_renderer(scene, technique, REFERENCE_SEED_BASE + k, args.threads, None, desc["resolution"])
        if args.reference_spp:
            r.render(spp=args.reference_spp)
        else:
            r.render(spp=None, time_budget=chunk_time)
        write_exr(path, r.image, {"warpmedia:spp": int(r.spp), "warpmedia:load": f"{load:.2f}"})
        chunks.append(r.image)
        spp.append(r.spp)
        loads.append(load)
    out["warpmedia"] = {"chunks": chunks, "spp": spp, "image": weighted_mean(chunks, spp).astype(np.float32), "loads": loads, "technique": technique}
    # Cycles
    key = reference_key(desc, args, ["cycles", CYCLES_REFERENCE_METHOD, CYCLES_REFERENCE_PATTERN, cycles_version(python)])
    paths = [os.path.join(workdir, f"ref-cycles-{key}-{k}.exr") for k in range(args.chunks)]
    meta_path = os.path.join(workdir, f"ref-cycles-{key}.json")
    if all(os.path.exists(p) for p in paths) and os.path.exists(meta_path):
        chunks = [read_exr(p)[0] for p in paths]
        with open(meta_path) as f:
            meta = json.load(f)
    else:
        log(f"reference: Cycles {CYCLES_REFERENCE_METHOD}, {args.chunks} chunks of {budget}")
        renders = [{"method": CYCLES_METHODS[CYCLES_REFERENCE_METHOD], "seed": REFERENCE_SEED_BASE + k, "out": p,
                    **({"samples": args.reference_spp} if args.reference_spp else {"time_limit": chunk_time})} for k, p in enumerate(paths)]
        chunks, infos, _ = cycles_render(python, desc, args.threads, CYCLES_REFERENCE_PATTERN, renders, workdir)
        meta = {"spp": [i["samples"] for i in infos], "loads": [i["load"] for i in infos]}
        with open(meta_path, "w") as f:
            json.dump(meta, f)
    out["cycles"] = {"chunks": chunks, "spp": meta["spp"], "image": weighted_mean(chunks, meta["spp"]).astype(np.float32), "loads": meta["loads"]}
    return out


_CYCLES_VERSION = {}


def cycles_version(python):
    if python not in _CYCLES_VERSION:
        proc = subprocess.run([python, "-c", "import bpy; print(bpy.app.version_string, bpy.app.build_hash.decode())"], capture_output=True, text=True)
        _CYCLES_VERSION[python] = proc.stdout.strip().splitlines()[-1] if proc.returncode == 0 else "unknown"
    return _CYCLES_VERSION[python]


def cycles_row_name(method, guiding):
    return f"{method}, guided" if guiding else method


def guiding_effect(desc, args, python, workdir, log):
    """Cycles' mis at a fixed sample count with guiding off and on, one seed: does guiding change the image at all?"""
    import numpy as np

    from warpmedia.io.compare import luminance

    log(f"guiding: Cycles mis, {GUIDING_CHECK_SPP} spp, guiding off and on")
    renders = [{"method": CYCLES_METHODS["mis"], "seed": 7, "samples": GUIDING_CHECK_SPP, "guiding": g, "out": os.path.join(workdir, f"guiding-{int(g)}.exr")} for g in (False, True)]
    (off, on), _, _ = cycles_render(python, desc, args.threads, args.cycles_pattern, renders, workdir)
    diff = np.abs(on.astype(np.float64) - off)
    return {"spp": GUIDING_CHECK_SPP, "identical": bool(np.array_equal(on, off)), "max_abs": float(diff.max()),
            "mean_abs_relative": float(diff.mean() / max(float(np.abs(off).mean()), 1e-30)),
            "mean_ratio": float(luminance(on).mean() / luminance(off).mean())}


def equal_time(desc, scene, args, profile, python, workdir, refs, log):
    """Every technique for args.time seconds per seed, Cycles' and ours taking turns; a list of result dicts."""
    from warpmedia.io import relmse, smape

    cycles_rows = [(m, g) for g in profile["guiding"] for m in args.cycles_methods]
    entries = []
    for i in range(max(len(cycles_rows), len(profile["techniques"]))):
        if i < len(cycles_rows):
            entries.append(("Cycles", cycles_rows[i]))
        if i < len(profile["techniques"]):
            entries.append(("warpmedia", profile["techniques"][i]))
    rows = []
    for seed in args.seeds:
        for renderer, what in entries:
            if renderer == "Cycles":
                method, guiding = what
                name = cycles_row_name(method, guiding)
                log(f"equal time: seed {seed}, Cycles {name}, {args.time:g} s")
                out = os.path.join(workdir, f"cycles-{method}-{int(guiding)}-{seed}.exr")
                (img,), (info,), _ = cycles_render(python, desc, args.threads, args.cycles_pattern,
                                                   [{"method": CYCLES_METHODS[method], "guiding": guiding, "seed": seed, "time_limit": args.time, "out": out}], workdir)
                spp, seconds, load = info["samples"], info["render_time"], info["load"]
            else:
                name = what
                log(f"equal time: seed {seed}, warpmedia {name}, {args.time:g} s")
                r = warpmedia_renderer(scene, name, seed, args.threads, args.sampler, desc["resolution"])
                load = os.getloadavg()[0]
                r.render(spp=None, time_budget=args.time)
                img, spp, seconds = r.image, r.spp, r.timings["render"]
            rows.append({
                "renderer": renderer, "technique": name, "seed": seed, "spp": spp, "seconds": seconds, "load": load,
                "smape": {k: smape(refs[k]["image"], img) for k in refs},
                "relmse": {k: relmse(refs[k]["image"], img) for k in refs},
            })
    return rows


def summarise(rows):
    """Per technique: mean spp, seconds, and mean (and spread over seeds) of each metric against each reference."""
    import numpy as np

    out = []
    for renderer, name in dict.fromkeys((r["renderer"], r["technique"]) for r in rows):
        mine = [r for r in rows if r["renderer"] == renderer and r["technique"] == name]
        own = "cycles" if renderer == "Cycles" else "warpmedia"
        other = "warpmedia" if own == "cycles" else "cycles"
        s = {"renderer": renderer, "technique": name, "seeds": len(mine),
             "spp": float(np.mean([r["spp"] for r in mine])), "seconds": float(np.mean([r["seconds"] or float("nan") for r in mine]))}
        for metric in ("smape", "relmse"):
            for which, ref in (("own", own), ("other", other)):
                values = np.array([r[metric][ref] for r in mine])
                s[f"{metric}_{which}"] = float(values.mean())
                s[f"{metric}_{which}_spread"] = float(values.max() - values.min())
        out.append(s)
    return out


def agreement_of(refs):
    """The two references compared in the mean, per channel and per quadrant, each ratio with its standard error."""
    from warpmedia.io import relmse, smape

    (wm, wm_se), (cy, cy_se) = reference_statistics(refs["warpmedia"]), reference_statistics(refs["cycles"])
    ratio = wm / cy
    ratio_se = ratio * ((wm_se / wm) ** 2 + (cy_se / cy) ** 2) ** 0.5
    sigmas = abs(ratio - 1.0) / ratio_se
    a, b = refs["warpmedia"]["image"], refs["cycles"]["image"]
    return {
        "wm_mean": float(wm[0]), "wm_se": float(wm_se[0]), "cy_mean": float(cy[0]), "cy_se": float(cy_se[0]),
        "ratio": float(ratio[0] - 1.0), "ratio_se": float(ratio_se[0]), "sigmas": float(sigmas[0]),
        "channels": [float(v - 1.0) for v in ratio[1:4]], "channel_se": [float(v) for v in ratio_se[1:4]],
        "channel_sigmas": [float(v) for v in sigmas[1:4]],
        "quadrants": [float(v) for v in ratio[4:]], "quadrant_se": [float(v) for v in ratio_se[4:]],
        "quadrant_sigmas": [float(v) for v in sigmas[4:]],
        "max_sigmas": float(sigmas.max()),
        "smape": smape(b, a), "relmse": relmse(b, a),
    }


def run_stage(stage, args, python, workdir, log):
    """One stage: its description, both references and their agreement, the guiding check, the equal-time rows."""
    from warpmedia.usd import load_usd

    desc = describe_stage(stage, args.resolution)
    profile = dict(PROFILES[desc["medium"]["kind"]])
    if args.techniques:
        profile["techniques"] = args.techniques
    if args.guiding:
        profile["guiding"] = args.guiding
    scene = load_usd(stage)
    run = {"desc": desc, "profile": profile, "load_start": os.getloadavg()[0]}
    refs = references(desc, scene, args, profile, python, workdir, log)
    run["load_mid"] = os.getloadavg()[0]
    run["agreement"] = agreement_of(refs)
    a = run["agreement"]
    log(f"references: warpmedia/Cycles - 1 = {a['ratio'] * 100:+.3f}% +- {a['ratio_se'] * 100:.3f}% in the mean; "
        f"channels {', '.join(f'{v * 100:+.3f}%' for v in a['channels'])}; quadrants {', '.join(f'{v:.4f}' for v in a['quadrants'])}; "
        f"at most {a['max_sigmas']:.1f} standard errors")
    run["guiding"] = guiding_effect(desc, args, python, workdir, log) if True in profile["guiding"] else None
    run["rows"] = equal_time(desc, scene, args, profile, python, workdir, refs, log)
    run["summary"] = summarise(run["rows"])
    run["reference_spp"] = {k: refs[k]["spp"] for k in refs}
    run["load_end"] = os.getloadavg()[0]
    return run


def _relative(path):
    return os.path.relpath(path, os.path.join(HERE, ".."))


def _values(v):
    return ", ".join(f"{x:g}" for x in v) if len(set(v)) > 1 else f"{v[0]:g}"


def _sentence(text):
    return text[:1].upper() + text[1:]


def _lamp_words(lamp):
    if lamp["kind"] == "rect":
        return f"a {lamp['width']:g} x {lamp['height']:g} m rect lamp of radiance {_values(lamp['radiance'])}"
    if lamp["kind"] == "sphere":
        return f"a sphere lamp of radius {lamp['radius']:g} m and radiance {_values(lamp['radiance'])}"
    half = math.radians(lamp["angle"]) / 2.0
    irradiance = [v * math.pi * math.sin(half) ** 2 for v in lamp["radiance"]] if half > 0 else lamp["radiance"]
    return (f"a distant light of {lamp['angle']:g} degrees, radiance {_values([round(v, 4) for v in lamp['radiance']])} "
            f"(irradiance {_values([round(v, 4) for v in irradiance])} at normal incidence)")


def _medium_words(med):
    coefficients = f"sigma_s {_values(med['scattering'])}, sigma_a {_values(med['absorption'])}"
    if med["kind"] == "global":
        return f"fog {coefficients} per m, HG g = {med['anisotropy']:g}"
    scale = (sum(med["matrix"][r][0] ** 2 for r in range(3))) ** 0.5
    return (f"`{_relative(med['file'])}` (grid '{med['grid']}', placed by the Volume's transform, scale {scale:.4g}), "
            f"{coefficients} per m times the grid's trilinear density, HG g = {med['anisotropy']:g}")


def _stage_words(desc):
    c = desc["camera"]
    floors = ", ".join(f"`{m['path']}` albedo {_values(m['albedo'])}" for m in desc["meshes"]) or "no surfaces"
    return (f"`{_relative(desc['stage'])}`, {desc['resolution'][0]}x{desc['resolution'][1]}, metres: {_medium_words(desc['medium'])}; "
            f"{_lamp_words(desc['lamp'])}; {floors}; a {c['focal_length']:g} mm pinhole on a "
            f"{c['horizontal_aperture']:g} x {c['vertical_aperture']:g} mm film.")


CYCLES_LAMPS = {
    "rect": "the rect lamp an area light, normalize off, energy = pi x radiance",
    "sphere": "the sphere lamp a point light of that radius with soft falloff off (Cycles' true sphere: uniform radiance over it), normalize off, energy = pi x radiance",
    "distant": "the distant light a sun of that angle, normalize off, strength = radiance",
}
CYCLES_MEDIA = {
    "global": "the fog a homogeneous world volume (Volume Scatter + Volume Absorption)",
    "grid": ("the grid a Volume object loading the same .vdb (render space World, so that Cycles does not divide the "
             "density by the object's scale; precision Full; clipping 0; step size automatic), its material Volume Scatter "
             "+ Volume Absorption whose densities are the coefficients times an Attribute node of the grid's name, "
             "interpolation Linear; volume_biased off: Cycles 5's null-scattering integration, unbiased (weighted delta "
             "tracking through its majorant octree, shadows by a telescoping series of ray-marched estimates), so "
             "volume_step_rate and the step size do not enter"),
}


FULL_COMMAND = "PYTHONPATH=$PWD nice python benchmarks/cycles_compare.py --cycles-python /work/cyclesenv/bin/python"
FULL_GRID_COMMAND = FULL_COMMAND + " --grids --chunks 8"


def quick_run(args):
    """Whether this run is shorter or smaller than the defaults' (its figures are not the comparison's)."""
    return args.time < 5.0 or args.resolution is not None or len(args.seeds) < 3 or args.reference_spp is not None or args.reference_time < 240.0


def write_report(path, args, runs, info):
    """benchmarks/results/cycles.md (the fog lamp) or cycles_grids.md (the grid stages), from this run's figures."""
    grids = any(r["desc"]["medium"]["kind"] == "grid" for r in runs)
    all_rows = [row for r in runs for row in r["rows"]]
    loads = [row["load"] for row in all_rows]
    L = []
    L.append("# Blender Cycles against warpmedia at equal time" + (" on third-party .vdb volumes (issue 31)\n" if grids else " (issue 18)\n"))
    L.append(f"Written by `benchmarks/cycles_compare.py` on {info['date']}; rerun with\n")
    L.append(f"    {info['command']}\n")
    if quick_run(args):
        L.append("**A quick run** (shorter renders and references than the defaults, or a smaller image): its figures show "
                 "that the comparison runs and that the references agree, not how the two renderers compare. The full run:\n")
        L.append(f"    {FULL_GRID_COMMAND if grids else FULL_COMMAND}\n")
    L.append("## Set-up\n")
    kinds = {(r["desc"]["lamp"]["kind"], r["desc"]["medium"]["kind"]) for r in runs}
    guided = any(True in r["profile"]["guiding"] for r in runs)
    L.append(f"- Cycles: bpy {info['bpy']} from PyPI in its own virtual environment, CPU, {args.threads} threads. "
             "Box filter 1 px wide, Standard view transform, EXR scene linear; no denoising, no adaptive sampling, "
             "no clamping, light tree off, light threshold 0, seed fixed per render (not animated); "
             + ("path guiding off, and on in the rows marked guided (Cycles' defaults: surface and volume guiding, "
                "128 training samples, deterministic); " if guided else "guiding off; ")
             + f"sampling pattern {args.cycles_pattern}" + (" (Cycles' default: blue noise for final renders)" if args.cycles_pattern == "AUTOMATIC" else "")
             + f" in the equal-time renders, {CYCLES_REFERENCE_PATTERN} in the reference chunks. Max bounces 0 (and every per-type bounce 0): the camera "
             "ray with direct light, MIS with the phase/BSDF ray, at its one volume scattering point and at the "
             "floor. " + _sentence("; ".join(sorted({CYCLES_MEDIA[m] for _, m in kinds}) + sorted({CYCLES_LAMPS[k] for k, _ in kinds})))
             + ". Time: Cycles' `time_limit`, which counts path tracing "
             "from the first sample (scene sync and kernel load excluded); spp is the last count on Cycles' status line "
             "(a time-limited render is bit-identical to a render of that sample subset: discussion.md).")
    L.append(f"- warpmedia: {info['warpmedia']}, max_depth 1, {args.threads} threads, sampler "
             f"{args.sampler or 'the default'}; `Renderer.render(time_budget=...)` after `compile()` (compile excluded).")
    budget = f"{args.reference_spp} spp each" if args.reference_spp else f"{args.reference_time / args.chunks:.0f} s each"
    L.append(f"- References: {args.chunks} independent chunks of {budget} per renderer (warpmedia with its default sampler, "
             f"Cycles `{CYCLES_REFERENCE_METHOD}` unguided), seeds {REFERENCE_SEED_BASE} and up (no equal-time render uses them).")
    L.append(f"- Load average (1 min) on this shared 2-core machine: {info['load_start']:.2f} at the start, "
             f"{info['load_end']:.2f} at the end; per render: {min(loads):.2f} to {max(loads):.2f}. "
             + ("Figures taken at a load above 1 share the cores with other work: treat them as noise." if max(loads) > 1.0 else ""))
    L.append("")
    for run in runs:
        L.extend(_stage_section(run, args, titled=len(runs) > 1 or grids))
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as f:
        f.write("\n".join(L))
    with open(os.path.splitext(path)[0] + ".json", "w") as f:
        json.dump({"info": info, "stages": [{k: v for k, v in r.items() if k != "desc"} | {"stage": _relative(r["desc"]["stage"])} for r in runs],
                   # the first stage's figures at the top level, as the fog-lamp report has always had them
                   **{k: runs[0][k] for k in ("agreement", "summary", "rows", "reference_spp")}}, f, indent=1)


def _stage_section(run, args, titled):
    desc, a, summary, rows, profile = run["desc"], run["agreement"], run["summary"], run["rows"], run["profile"]
    L = []
    if titled:
        L.append(f"## {os.path.splitext(os.path.basename(desc['stage']))[0]}\n")
    L.append(f"Stage: {_stage_words(desc)} References: warpmedia `{profile['reference']}` {sum(run['reference_spp']['warpmedia'])} spp "
             f"in all, Cycles `{CYCLES_REFERENCE_METHOD}` {sum(run['reference_spp']['cycles'])} spp in all. Load "
             f"{run['load_start']:.2f} at the start, {run['load_mid']:.2f} after the references, {run['load_end']:.2f} at the end.\n")
    head = "###" if titled else "##"
    L.append(f"{head} The references agree in the mean\n")
    L.append(f"Mean luminance: warpmedia {a['wm_mean']:.6g} +- {a['wm_se']:.2g}, Cycles {a['cy_mean']:.6g} +- {a['cy_se']:.2g} "
             f"(standard errors from the chunks). Ratio warpmedia/Cycles - 1 = {a['ratio'] * 100:+.3f}% +- {a['ratio_se'] * 100:.3f}% "
             f"({a['sigmas']:.1f} standard errors). Per channel (R, G, B): "
             + ", ".join(f"{v * 100:+.3f}% +- {se * 100:.3f}%" for v, se in zip(a["channels"], a["channel_se"]))
             + ". By quadrant (" + ", ".join(QUADRANTS) + "): "
             + ", ".join(f"{(v - 1) * 100:+.2f}% +- {se * 100:.2f}%" for v, se in zip(a["quadrants"], a["quadrant_se"]))
             + f". The largest of these 8 differences is {a['max_sigmas']:.1f} standard errors. "
             f"SMAPE between the two references: {a['smape']:.4f}; relMSE {a['relmse']:.3g}.\n")
    g = run.get("guiding")
    if g:
        L.append(f"Guiding at equal samples: Cycles `mis`, {g['spp']} spp, seed 7, guiding off and on: "
                 + ("bit-identical images." if g["identical"] else
                    f"mean |difference| {g['mean_abs_relative'] * 100:.2f}% of the mean, largest {g['max_abs']:.3g}; "
                    f"mean ratio on/off {g['mean_ratio']:.4f}.") + "\n")
    L.append(f"{head} Equal time\n")
    L.append(f"{args.time:g} s per render, seeds {', '.join(str(s) for s in args.seeds)}, means over the seeds "
             "(spread = max - min over the seeds). `own`: against the renderer's own reference; `other`: against the "
             "other renderer's.\n")
    L.append("| renderer | technique | spp | time (s) | SMAPE own | SMAPE other | spread | relMSE own | relMSE other |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for s in summary:
        L.append(f"| {s['renderer']} | `{s['technique']}` | {s['spp']:.0f} | {s['seconds']:.2f} | {s['smape_own']:.4f} | "
                 f"{s['smape_other']:.4f} | {s['smape_own_spread']:.4f} | {s['relmse_own']:.4g} | {s['relmse_other']:.4g} |")
    L.append("")
    cyc = [s for s in summary if s["renderer"] == "Cycles"]
    ours = [s for s in summary if s["renderer"] == "warpmedia"]
    figure = next((s for s in ours if s["technique"] == profile["figure"]), None)
    if cyc and ours:
        best = min(cyc, key=lambda s: s["smape_own"])
        best_relmse = min(cyc, key=lambda s: s["relmse_own"])
        our_best = min(ours, key=lambda s: s["smape_own"])
        line = f"Cycles' best SMAPE: `{best['technique']}` {best['smape_own']:.4f}; warpmedia's best: `{our_best['technique']}` {our_best['smape_own']:.4f} = {our_best['smape_own'] / best['smape_own']:.2f}x. "
        if figure:
            line += (f"warpmedia `{figure['technique']}` {figure['smape_own']:.4f} = {figure['smape_own'] / best['smape_own']:.2f}x "
                     f"(against the other renderer's reference: {figure['smape_other'] / best['smape_other']:.2f}x); Cycles' best relMSE: "
                     f"`{best_relmse['technique']}` {best_relmse['relmse_own']:.4g}, `{figure['technique']}` {figure['relmse_own'] / best_relmse['relmse_own']:.2f}x. "
                     f"The issue's figure, SMAPE <= 0.5x Cycles' best: {'met' if figure['smape_own'] <= 0.5 * best['smape_own'] else 'not met'} in this run.")
        L.append(line + "\n")
    L.append("Per seed:\n")
    L.append("| renderer | technique | seed | spp | time (s) | load | SMAPE own | SMAPE other | relMSE own | relMSE other |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        own = "cycles" if r["renderer"] == "Cycles" else "warpmedia"
        other = "warpmedia" if own == "cycles" else "cycles"
        L.append(f"| {r['renderer']} | `{r['technique']}` | {r['seed']} | {r['spp']} | {r['seconds']:.2f} | {r['load']:.2f} | "
                 f"{r['smape'][own]:.4f} | {r['smape'][other]:.4f} | {r['relmse'][own]:.4g} | {r['relmse'][other]:.4g} |")
    L.append("")
    return L


def parse_args(argv):
    p = argparse.ArgumentParser(description="Cycles against warpmedia at equal time: the fog-lamp stage (issue 18) or, with --grids, two third-party .vdb stages (issue 31).")
    p.add_argument("--stage", action="append", help=f"a stage (repeatable; default {_relative(STAGE)}, or the grid stages with --grids)")
    p.add_argument("--grids", action="store_true", help="the grid stages: " + ", ".join(_relative(s) for s in GRID_STAGES))
    p.add_argument("--resolution", default=None, help="WxH instead of the stages' own (e.g. 48x32 for a quick run)")
    p.add_argument("--cycles-python", help="a Python with bpy (default: $WARPMEDIA_CYCLES_PYTHON, else this one)")
    p.add_argument("--time", type=float, default=5.0, help="seconds per equal-time render (default 5)")
    p.add_argument("--reference-time", type=float, default=240.0, help="seconds per reference, split into --chunks (default 240)")
    p.add_argument("--reference-spp", type=int, default=None, help="samples per reference chunk instead of a time (deterministic)")
    p.add_argument("--chunks", type=int, default=4, help="independent chunks per reference, for the standard error (default 4)")
    p.add_argument("--seeds", default="1,2,3")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--techniques", default=None, help="warpmedia techniques (default: the stage kind's: " + "; ".join(f"{k}: {','.join(v['techniques'])}" for k, v in PROFILES.items()) + ")")
    p.add_argument("--cycles-methods", default=",".join(CYCLES_METHODS), help="Cycles volume sampling methods")
    p.add_argument("--guiding", default=None, help="Cycles rows with path guiding off, on or off,on (default: off on the fog lamp, off,on on grids)")
    p.add_argument("--cycles-pattern", default="AUTOMATIC", choices=CYCLES_PATTERNS, help="Cycles' sampling pattern for the equal-time renders (default AUTOMATIC, Cycles' own: blue noise)")
    p.add_argument("--sampler", default=None, help="warpmedia's sampler (default: warpmedia's own default)")
    p.add_argument("--workdir", default=None, help="where references are cached (default ~/.cache/warpmedia/cycles)")
    p.add_argument("-o", "--output", default=None, help="the report (default benchmarks/results/cycles.md, or cycles_grids.md with --grids)")
    args = p.parse_args(argv)
    if args.stage and args.grids:
        p.error("give --stage or --grids, not both")
    args.stages = args.stage or (list(GRID_STAGES) if args.grids else [STAGE])
    args.output = args.output or (GRID_RESULTS if args.grids else RESULTS)
    args.seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    args.techniques = [t.strip() for t in args.techniques.split(",") if t.strip()] if args.techniques else None
    args.cycles_methods = [t.strip() for t in args.cycles_methods.split(",") if t.strip()]
    for m in args.cycles_methods:
        if m not in CYCLES_METHODS:
            p.error(f"unknown Cycles method {m!r}; valid: {', '.join(CYCLES_METHODS)}")
    if args.guiding is not None:
        words = [w.strip() for w in args.guiding.split(",") if w.strip()]
        if not words or any(w not in ("off", "on") for w in words):
            p.error("--guiding takes off, on or off,on")
        args.guiding = [w == "on" for w in words]
    if args.resolution is not None:
        match = re.fullmatch(r"(\d+)x(\d+)", args.resolution)
        if not match or min(int(match.group(1)), int(match.group(2))) < 2:
            p.error("--resolution takes WxH, e.g. 48x32")
        args.resolution = (int(match.group(1)), int(match.group(2)))
    if args.chunks < 2:
        p.error("--chunks must be at least 2 (the standard error needs them)")
    return args


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        run_worker(argv[1])
        return 0
    args = parse_args(argv)
    python = cycles_python(args.cycles_python)
    if python is None:
        print("cycles_compare: no Python with bpy found: pass --cycles-python or set WARPMEDIA_CYCLES_PYTHON", file=sys.stderr)
        return 2
    try:
        for stage in args.stages:
            describe_stage(stage, args.resolution)  # every stage checked before anything renders
    except StageError as e:
        print(f"cycles_compare: {e}", file=sys.stderr)
        return 2

    import warpmedia
    from warpmedia.cli.benchmark import code_version

    def log(msg):
        print(f"[{time.strftime('%H:%M:%S')} load {os.getloadavg()[0]:.2f}] {msg}", file=sys.stderr, flush=True)

    workdir = args.workdir or os.path.join(os.environ.get("WARPMEDIA_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "warpmedia"), "cycles")
    os.makedirs(workdir, exist_ok=True)
    info = {"date": datetime.date.today().isoformat(), "bpy": cycles_version(python), "load_start": os.getloadavg()[0],
            "warpmedia": f"warpmedia {warpmedia.__version__} (code {code_version()})",
            "command": "PYTHONPATH=$PWD nice python benchmarks/cycles_compare.py " + " ".join(
                argv if args.cycles_python else ["--cycles-python", python] + list(argv))}
    runs = []
    for stage in args.stages:
        log(f"stage {_relative(stage)}")
        runs.append(run_stage(stage, args, python, workdir, log))
    info["load_end"] = os.getloadavg()[0]
    write_report(args.output, args, runs, info)
    log(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
