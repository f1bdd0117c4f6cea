"""Public usd-wg assets through the loader and today's renderer: triangles, load and render seconds, warnings, previews.

    python benchmarks/usd_assets.py --assets DIR [--ftlab DIR] [--spp 16] [--only NAME ...]

``DIR`` holds a checkout (or an extract) of github:usd-wg/assets (Apache-2.0). Each
asset is opened under a layer of ours, in memory: a camera framing pxr's bound of
the stage, a rect light above it and a thin global fog, so that every asset renders
the same way. The intent-vfx layout is built first with its own script (seeded) if
it is missing. Writes ``benchmarks/results/usd_assets.md`` and, per asset, a PNG of
our render beside the asset's own screenshot from the repository.
"""

import argparse
import math
import os
import random
import runpy
import sys
import time
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results")
PREVIEWS = os.path.join(RESULTS, "usd_assets")
RESOLUTION = (320, 240)
FOCAL, H_AP, V_AP = 35.0, 36.0, 27.0

# name, stage, the repository's own picture of it, view direction (x, up, toward the viewer), the prim to frame
FRAME = {"StandardShaderBall": "/standard_shader_ball_scene/shader_ball", "RelationshipEncapsulationTests": "/World"}
ASSETS = [
    ("OpenChessSet", "full_assets/OpenChessSet/chess_set.usda", "full_assets/OpenChessSet/teaser.png", (0.2, 0.7, 1.0)),
    ("Teapot", "full_assets/Teapot/Teapot.usd", "full_assets/Teapot/screenshots/UtahTeapot.png", (0.5, 0.35, 1.0)),
    ("StandardShaderBall", "full_assets/StandardShaderBall/standard_shader_ball_scene.usda", "full_assets/StandardShaderBall/thumbnails/standard_shader_ball_scene.png", (0.0, 0.25, 1.0)),
    ("McUsd", "full_assets/McUsd/McUsd.usda", "full_assets/McUsd/screenshots/usdview.png", (0.8, 0.6, 1.0)),
    ("Vehicles sedan", "full_assets/Vehicles/USD_Mini_Car_Kit/assets/vehicles/sedan/asset/sedanFullAsset.usda", "full_assets/Vehicles/USD_Mini_Car_Kit/assets/vehicles/sedan/asset/thumbnails/sedanFullAsset.png", (0.8, 0.5, 1.0)),
    ("intent-vfx teapotScene_layout", "intent-vfx/scenes/teapotScene_layout.usd", "intent-vfx/images/teapotScene_default.png", (0.0, 1.2, 1.0)),
    ("RelationshipEncapsulationTests", "test_assets/RelationshipEncapsulationTests/InternalReferenceTest.usda", "test_assets/RelationshipEncapsulationTests/screenshots/InternalReferenceTest_23.05-plus.png", (0.6, 0.6, 1.0)),
    ("ElephantWithMonochord", "full_assets/ElephantWithMonochord/SoC-ElephantWithMonochord.usdc", "full_assets/ElephantWithMonochord/screenshots/20220604-screenshot.png", (0.7, 0.3, 1.0)),
]


# the kinds of USD issue 28 names beyond usd-wg's own layers: (name, kind, stage, its picture, view, how it is opened);
# "pack": the stage packed into a .usdz by pxr's UsdUtils first; "auto": no camera of ours (the loader frames it);
# stages under "ftlab:" come from github:ft-lab/sample_usd (--ftlab), authored in NVIDIA Omniverse
KINDS = [
    ("McUsd packed as .usdz", ".usdz (textures inside the package)", "full_assets/McUsd/McUsd.usda", "full_assets/McUsd/screenshots/usdview.png", (0.8, 0.6, 1.0), "pack"),
    ("Teapot without a camera", "no camera: --camera auto", "full_assets/Teapot/Teapot.usd", "full_assets/Teapot/screenshots/UtahTeapot.png", None, "auto"),
    ("Omniverse OmniPBR and UsdPreviewSurface", "Omniverse-authored (OmniPBR MDL materials)", "ftlab:samples/Material/OmniPBR/UsdPreviewSurfaceAndOmniPBR.usda", "ftlab:samples/Material/OmniPBR/images/UsdPreviewSurfaceAndOmniPBR.jpg", (0.6, 0.5, 1.0), "ours"),
    ("Omniverse OmniPBR emissive texture", "Omniverse-authored (OmniPBR MDL, an emissive texture)", "ftlab:samples/Material/OmniPBR/OmniPBR_emissive_texture.usda", "ftlab:samples/Material/OmniPBR/images/OmniPBR_emissive_texture.jpg", (0.6, 0.5, 1.0), "ours"),
]
# which of ASSETS shows which kind
ASSET_KINDS = {"OpenChessSet": "MaterialX (.mtlx documents referenced from USD)", "StandardShaderBall": "MaterialX and UsdPreviewSurface"}


def pack_usdz(stage_path, out_dir):
    """The stage and every asset it references packed into one .usdz by pxr (UsdUtils.CreateNewUsdzPackage)."""
    from pxr import Sdf, UsdUtils

    out = os.path.join(out_dir, os.path.splitext(os.path.basename(stage_path))[0] + ".usdz")
    if not UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(stage_path), out):
        raise RuntimeError(f"{stage_path}: UsdUtils could not pack it")
    return out


def build_layout(root):
    """intent-vfx's own build script writes teapotScene_layout.usd into its scenes folder (seeded, for repeatable runs)."""
    scenes = os.path.join(root, "intent-vfx", "scenes")
    cwd = os.getcwd()
    try:
        os.chdir(scenes)
        random.seed(19)
        runpy.run_path(os.path.join(root, "intent-vfx", "build_scene_teapot_layout.py"), run_name="__main__")
    finally:
        os.chdir(cwd)


def overlay(path, frame=None):
    """An in-memory stage: the asset as a sublayer, and our camera, rect light and fog over it."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, UsdVol

    from warpmedia.scene import Camera

    asset = Usd.Stage.Open(path)
    up_axis = UsdGeom.GetStageUpAxis(asset)
    mpu = UsdGeom.GetStageMetersPerUnit(asset)
    time_code = asset.GetStartTimeCode() if asset.HasAuthoredMetadata("startTimeCode") else Usd.TimeCode.Default()
    cache = UsdGeom.BBoxCache(time_code, [UsdGeom.Tokens.default_, UsdGeom.Tokens.render])
    box = cache.ComputeWorldBound(asset.GetPrimAtPath(frame) if frame else asset.GetPseudoRoot()).ComputeAlignedRange()
    lo, hi = np.array(box.GetMin()), np.array(box.GetMax())
    centre, size = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    stage = Usd.Stage.CreateInMemory()
    stage.GetRootLayer().subLayerPaths.append(path)
    UsdGeom.SetStageUpAxis(stage, up_axis)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    up = np.array([0.0, 0.0, 1.0]) if up_axis == "Z" else np.array([0.0, 1.0, 0.0])
    return stage, centre, size, up, mpu, (Gf, Sdf, UsdGeom, UsdLux, UsdShade, UsdVol, Camera)


def dress(stage, centre, size, up, mpu, view, mods, camera=True):
    """Our rect light and thin fog over the asset, and with ``camera`` our camera and render settings (else none:
    the loader then frames the stage itself, as ``--camera auto`` does)."""
    Gf, Sdf, UsdGeom, UsdLux, UsdShade, UsdVol, Camera = mods
    x, u, z = view or (0.6, 0.5, 1.0)
    toward = np.array([x, 0.0, z]) if up[1] else np.array([x, -z, 0.0])
    direction = toward + u * up
    direction /= np.linalg.norm(direction)
    half_fov = math.atan(min(H_AP, V_AP) / 2 / FOCAL)
    distance = 0.5 * size / math.sin(half_fov) * 1.05
    eye = centre + direction * distance

    def place(prim, eye, target):
        m = Camera.look_at(eye, target, up=up).to_world
        UsdGeom.Xformable(prim).AddTransformOp().Set(Gf.Matrix4d(*m.reshape(-1).tolist()))

    if camera:
        add_camera(stage, eye, centre, distance, size, place, Gf, UsdGeom)
    add_light_and_fog(stage, centre, size, up, mpu, direction, place, Gf, Sdf, UsdLux, UsdShade, UsdVol)


def add_camera(stage, eye, centre, distance, size, place, Gf, UsdGeom):
    cam = UsdGeom.Camera.Define(stage, "/WarpmediaBench/Camera")
    cam.CreateFocalLengthAttr(FOCAL)
    cam.CreateHorizontalApertureAttr(H_AP)
    cam.CreateVerticalApertureAttr(V_AP)
    cam.CreateClippingRangeAttr(Gf.Vec2f(distance * 1e-3, distance * 10 + size))
    place(cam, eye, centre)
    settings_path = "/WarpmediaBench/Render"
    from pxr import UsdRender

    settings = UsdRender.Settings.Define(stage, settings_path)
    settings.CreateResolutionAttr(Gf.Vec2i(*RESOLUTION))
    settings.CreateCameraRel().SetTargets([cam.GetPath()])
    stage.SetMetadata("renderSettingsPrimPath", settings_path)


def add_light_and_fog(stage, centre, size, up, mpu, direction, place, Gf, Sdf, UsdLux, UsdShade, UsdVol):
    light = UsdLux.RectLight.Define(stage, "/WarpmediaBench/Key")
    light.CreateWidthAttr(size * 0.5)
    light.CreateHeightAttr(size * 0.5)
    light.CreateIntensityAttr(25.0)
    side = np.cross(up, direction)
    place(light, centre + up * size * 0.9 + direction * size * 0.5 + side * size * 0.4, centre)
    # thin fog: an optical depth of 0.15 across the asset's bound
    per_metre = 0.15 / (size * mpu)
    mat = UsdShade.Material.Define(stage, "/WarpmediaBench/FogMedium")
    vdf = UsdShade.Shader.Define(stage, "/WarpmediaBench/FogMedium/Vdf")
    vdf.CreateIdAttr("ND_anisotropic_vdf")
    vdf.CreateInput("absorption", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*([0.2 * per_metre] * 3)))
    vdf.CreateInput("scattering", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*([per_metre] * 3)))
    vdf.CreateInput("anisotropy", Sdf.ValueTypeNames.Float).Set(0.3)
    mat.CreateVolumeOutput().ConnectToSource(vdf.ConnectableAPI(), "volume")
    fog = UsdVol.Volume.Define(stage, "/WarpmediaBench/Fog")
    UsdShade.MaterialBindingAPI.Apply(fog.GetPrim()).Bind(mat)


def side_by_side(ours, screenshot_path, out_path):
    """Our tonemapped render beside the asset's screenshot, both 240 pixels high."""
    import OpenImageIO as oiio

    from warpmedia.io.files import tonemap_srgb, write_png

    left = tonemap_srgb(ours)
    h = left.shape[0]
    right = np.zeros((h, 0, 3), dtype=np.uint8)
    if screenshot_path and os.path.isfile(screenshot_path):
        src = oiio.ImageBuf(screenshot_path)
        spec = src.spec()
        if not src.has_error:
            w = max(1, min(int(round(spec.width * h / spec.height)), 2 * h))
            small = oiio.ImageBufAlgo.resize(src, roi=oiio.ROI(0, w, 0, h, 0, 1, 0, spec.nchannels))
            pixels = np.asarray(small.get_pixels(oiio.UINT8)).reshape(h, w, spec.nchannels)
            right = pixels[:, :, :3] if spec.nchannels >= 3 else np.repeat(pixels[:, :, :1], 3, axis=2)
        else:
            src.geterror()
    gap = np.full((h, 4, 3), 255, dtype=np.uint8)
    write_png(out_path, np.concatenate([left, gap, right], axis=1))


def short(message, where):
    text = message[len(where) + 2 :] if message.startswith(where + ": ") else message
    return text.replace("|", "/")


def entries(root, ftlab):
    """(name, kind, stage path, picture path, view, how) of every asset to run."""
    def where(rel):
        if rel.startswith("ftlab:"):
            return os.path.join(ftlab, rel[len("ftlab:"):]) if ftlab else None
        return os.path.join(root, rel)

    for name, rel, shot, view in ASSETS:
        yield name, ASSET_KINDS.get(name, "USD layers (usd-wg)"), rel, where(rel), where(shot), view, "ours"
    for name, kind, rel, shot, view, how in KINDS:
        yield name, kind, rel, where(rel), where(shot), view, how


def run(root, spp, only, ftlab=None):
    import tempfile

    from warpmedia.renderer.renderer import render
    from warpmedia.usd import SceneWarning, load_usd

    rows = []
    os.makedirs(PREVIEWS, exist_ok=True)
    packed = tempfile.mkdtemp(prefix="usd_assets_")
    for name, kind, rel, path, shot, view, how in entries(root, ftlab):
        if only and name not in only:
            continue
        if path is not None and not os.path.isfile(path) and "teapotScene_layout" in rel:
            build_layout(root)
        if path is None or not os.path.isfile(path):
            rows.append((name, kind, None, f"not found: {rel}" + (" (give --ftlab DIR)" if path is None else "")))
            continue
        if how == "pack":
            path = pack_usdz(path, packed)
        t0 = time.perf_counter()
        stage, centre, size, up, mpu, mods = overlay(path, FRAME.get(name))
        open_s = time.perf_counter() - t0
        dress(stage, centre, size, up, mpu, view, mods, camera=how != "auto")
        where = stage.GetRootLayer().identifier
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            t0 = time.perf_counter()
            scene = load_usd(stage)
            load_s = time.perf_counter() - t0
        messages = [short(str(w.message), where) for w in caught if issubclass(w.category, SceneWarning)]
        t0 = time.perf_counter()
        image = render(scene, spp=spp, resolution=RESOLUTION)
        render_s = time.perf_counter() - t0
        slug = name.replace(" ", "_").replace(".", "")
        # ft-lab/sample_usd states no licence: its pictures are linked, not copied into ours
        side_by_side(image, None if rel.startswith("ftlab:") else shot, os.path.join(PREVIEWS, slug + ".png"))
        triangles = sum(len(m.triangles) for m in scene.meshes)
        rows.append((name, kind, (triangles, len(scene.meshes), open_s, load_s, render_s, messages, slug), rel))
        print(f"{name}: {triangles} triangles, open {open_s:.2f} s, load {load_s:.2f} s, render {render_s:.2f} s, {len(messages)} warnings", flush=True)
    return rows


def write_table(rows, spp, load_average):
    lines = [
        "# Third-party USD through the loader: usd-wg's assets, a .usdz, a stage without a camera, Omniverse-authored stages",
        "",
        "`python benchmarks/usd_assets.py --assets DIR --ftlab DIR` over github:usd-wg/assets (Apache-2.0) and github:ft-lab/sample_usd. Each asset under our own layer",
        f"(camera framing pxr's bound, a rect light, a thin global fog), rendered at {RESOLUTION[0]}x{RESOLUTION[1]}, {spp} spp, single",
        "scattering, textures, per-corner colours, shading normals and cut-outs shaded in the kernels (a dome light lies beyond the",
        "global fog, an infinite medium, so it lights nothing here).",
        "Open seconds: pxr opening and composing the stage (twice: once to frame it); load seconds: `load_usd` on the composed stage;",
        "render seconds include building the scene on the device (kernels were compiled already). The machine was shared with",
        "other sessions (2 cores, under load from their tests): the times are indicative only, not measurements to compare.",
        f"This run: load average {load_average[0]:.1f} / {load_average[1]:.1f} (1 / 5 min) before it, {load_average[2]:.1f} after it, on {os.cpu_count()} cores.",
        "Left: ours; right: the asset's own screenshot or thumbnail from the repository.",
        "",
        "| asset | kind | triangles (meshes) | open s | load s | render s | warnings | ours / theirs |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, kind, row, rel in rows:
        if row is None:
            lines.append(f"| {name} | {kind} | - | - | - | - | {rel} | |")
            continue
        triangles, meshes, open_s, load_s, render_s, messages, slug = row
        warn = "<br>".join(messages) if messages else "none"
        theirs = ""
        shot = next((k[3] for k in KINDS if k[0] == name), "")
        if shot.startswith("ftlab:"):
            theirs = f"<br>theirs: [{os.path.basename(shot)}](https://github.com/ft-lab/sample_usd/blob/main/{shot[len('ftlab:'):]})"
        lines.append(f"| {name} | {kind} | {triangles:,} ({meshes}) | {open_s:.2f} | {load_s:.2f} | {render_s:.1f} | {warn} | ![{name}](usd_assets/{slug}.png){theirs} |")
    with open(os.path.join(RESULTS, "usd_assets.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--assets", required=True, help="a checkout or extract of github:usd-wg/assets")
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--only", nargs="*", default=None, help="asset names to run (default: all)")
    parser.add_argument("--ftlab", default=None, help="a checkout or extract of github:ft-lab/sample_usd (the Omniverse-authored stages)")
    args = parser.parse_args(argv)
    before = os.getloadavg()
    rows = run(os.path.abspath(args.assets), args.spp, args.only, args.ftlab and os.path.abspath(args.ftlab))
    if not args.only:
        write_table(rows, args.spp, (before[0], before[1], os.getloadavg()[0]))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(HERE))
    sys.exit(main())
