"""The backward pass (issue 30): gradients against quadrature, finite differences and identities.

Every check uses the default technique, whose backward kernel is the one new
compile of the default tier; the other techniques, paths of more vertices in
grids and the longer batteries are in test_gradients_slow.py. Statistics: K
seeds of the backward pass against K seeds of the forward renderer, tolerances
in standard errors of their difference (tests/gradient_checks.py).
"""

import os

import numpy as np
import pytest

import warpmedia as wm
from gradient_checks import check_directional, gradient_samples, loss, one_sided_difference
from render_reference import pixel_rays, rect_points, single_scatter_open_ray
from render_scenes import box_mesh, quad_mesh
from warpmedia.renderer.gradient import l2_loss, relative_l2_loss
from warpmedia.scene.parameters import ParameterError, trainable_density

ROOT = os.path.join(os.path.dirname(__file__), "..")

# ---------------------------------------------------------------------------
# 1. a rect light in an infinite medium: the derivative of an independent per-pixel quadrature
# ---------------------------------------------------------------------------

EYE, TARGET, FOV, W, H = np.zeros(3), np.array([0.0, 0.0, -1.0]), 40.0, 8, 6
LIGHT_CENTER = np.array([1.6, 1.1, -3.2])
LIGHT_NORMAL = np.array([-0.5, -0.4, -1.0]) / np.linalg.norm([-0.5, -0.4, -1.0])
LE = 4.0
SIGMA_S, SIGMA_A, G = 0.3, 0.2, 0.5


def open_medium_scene(size=0.5):
    light = wm.rect_light(LIGHT_CENTER, size, size, LIGHT_NORMAL, radiance=[LE, LE, LE], name="lamp")
    cam = wm.Camera.look_at(EYE, TARGET, fov_x_deg=FOV, resolution=(W, H))
    return wm.Scene(camera=cam, lights=[light], media=[wm.Medium(SIGMA_A, SIGMA_S, G, name="fog")], global_medium=0)


def quadrature(sigma_s, sigma_a, g, le=LE, size=0.5):
    """The image (H, W) of the open medium by quadrature (tests/render_reference.py), grey."""
    light = open_medium_scene(size).lights[0]
    dirs, pw = pixel_rays(EYE, TARGET, FOV, W, H, n=3)
    lp, lw = rect_points(light.center, light.axis_u, light.axis_v, 8 if size > 0.1 else 3)  # a small lamp: 3 x 3 Gauss points agree with 8 x 8 to 1e-11
    per_ray = single_scatter_open_ray(EYE, dirs.reshape(-1, 3), lp, LIGHT_NORMAL, sigma_s + sigma_a, sigma_s, g) @ lw
    return le * (per_ray.reshape(H, W, -1) @ pw)


def quadrature_derivatives(w, h=1e-4, size=0.5):
    """dL/d each fog parameter and dL/dLe for L = sum(w I), by central differences of the quadrature itself."""
    wsum = lambda img: np.einsum("hw,hwc->c", img, w)  # noqa: E731  (the loss per channel of a grey image)
    q = lambda s, a, g: quadrature(s, a, g, size=size)  # noqa: E731
    return {
        "fog.inputs:scattering": wsum((q(SIGMA_S + h, SIGMA_A, G) - q(SIGMA_S - h, SIGMA_A, G)) / (2 * h)),
        "fog.inputs:absorption": wsum((q(SIGMA_S, SIGMA_A + h, G) - q(SIGMA_S, SIGMA_A - h, G)) / (2 * h)),
        "fog.inputs:anisotropy": wsum((q(SIGMA_S, SIGMA_A, G + h) - q(SIGMA_S, SIGMA_A, G - h)) / (2 * h)).sum(),
        "lamp.inputs:color": wsum(q(SIGMA_S, SIGMA_A, G) / LE),
    }


# a lamp of 0.5 m lies within the near-light reach of every pixel's ray (the solid-angle orders); one of
# 0.05 m lies beyond it (the point first, then one distance on each side of d log HG / dg's sign change)
LAMP_SIZES = (0.5, 0.05)


@pytest.mark.parametrize("size", LAMP_SIZES)
def test_homogeneous_gradients_match_the_derivative_of_quadrature(size, device):
    """dL/dsigma_s, dL/dsigma_a (per channel), dL/dg and dL/dLe against central differences of the quadrature."""
    w = np.random.default_rng(7).random((H, W, 3))
    ref = quadrature_derivatives(w, size=size)
    grads = gradient_samples(lambda: open_medium_scene(size), list(ref), w, range(8), 64, device=device)
    for path, expected in ref.items():
        g = np.array([np.atleast_1d(x[path]) for x in grads])
        mean, se = g.mean(axis=0), g.std(axis=0, ddof=1) / np.sqrt(len(g))
        expected = np.atleast_1d(expected)
        assert np.all(np.abs(mean - expected) <= 5.0 * se + 1e-4 * np.abs(expected)), f"{path}: {mean} vs quadrature {expected} (se {se})"
        assert np.all(np.abs(expected) > 20.0 * se), f"{path}: the check has no power"


# ---------------------------------------------------------------------------
# 2. every parameter against finite differences of the forward renderer
# ---------------------------------------------------------------------------


def mixed_scene(global_haze=True, floor_surface=None):
    """A floor, a box of smoke, haze, and four kinds of light; without the haze a distant light shines in.

    ``floor_surface``: a SurfaceModel for the floor (the layered model), else Lambert.
    """
    cam = wm.Camera.look_at([0.0, 1.0, 4.0], [0.0, 0.6, 0.0], fov_x_deg=50, resolution=(12, 8))
    floor = quad_mesh([0, 0, 0], [3, 0, 0], [0, 0, -3], albedo=(0.6, 0.5, 0.4), name="floor", surface=floor_surface)
    fog_box = box_mesh([-0.6, 0.0, -0.8], [0.4, 1.0, 0.2], interior_medium=1, name="fog box")
    media = [wm.Medium([0.02, 0.03, 0.04], [0.1, 0.12, 0.15], 0.0, "haze"), wm.Medium([0.1, 0.1, 0.1], [0.8, 0.6, 0.5], 0.6, "smoke")]
    lights = [
        wm.rect_light([0.5, 2.0, -0.5], 0.6, 0.4, [-0.3, -1.0, 0.2], radiance=[6.0, 5.0, 4.0], name="rect"),
        wm.PointLight([-1.2, 0.8, 0.8], [0.8, 0.9, 1.0], name="point"),
        wm.SphereLight([0.9, 1.4, 0.3], 0.1, [20.0, 20.0, 20.0], spot=wm.Spot([-0.3, -1.0, -0.2], 25.0, 0.3), name="spot"),
    ]
    if not global_haze:
        lights.append(wm.DistantLight([0.3, -1.0, -0.4], [1.5, 1.4, 1.2], angle_deg=30.0, name="sun"))
    return wm.Scene(camera=cam, meshes=[floor, fog_box], lights=lights, media=media, global_medium=0 if global_haze else None)


def test_medium_gradients_match_finite_differences(device):
    w = np.random.default_rng(2).random((8, 12, 3))
    directions = {
        "haze.inputs:scattering": np.array([1.0, 0.6, 0.3]),
        "haze.inputs:absorption": np.array([0.4, 1.0, 0.7]),
        "smoke.inputs:scattering": np.array([0.5, 1.0, 0.2]),
        "smoke.inputs:absorption": np.array([1.0, 0.3, 0.6]),
        "smoke.inputs:anisotropy": np.array(1.0),
    }
    check_directional(mixed_scene, directions, w, range(6), 64, 64, 0.01, device=device)


def test_medium_gradients_through_a_layered_floor_match_finite_differences(device):
    """The layered surface model's next-event estimate and its BSDF ray's transmittance (MIS at the camera hit)."""
    w = np.random.default_rng(2).random((8, 12, 3))
    directions = {"haze.inputs:scattering": np.array([1.0, 0.6, 0.3]), "smoke.inputs:absorption": np.array([1.0, 0.3, 0.6])}
    check_directional(lambda: mixed_scene(floor_surface=LAYERED_FLOORS["layered_mis"]), directions, w, range(12), 64, 256, 0.01, device=device)


def test_light_gradients_match_finite_differences(device):
    # a light's power moves the light choice's CDF: the finite differences decorrelate, so more samples
    w = np.random.default_rng(3).random((8, 12, 3))
    directions = {"rect.inputs:intensity": np.array(1.0), "point.inputs:color": np.array([1.0, 0.5, 0.2]), "spot.inputs:exposure": np.array(1.0)}
    check_directional(mixed_scene, directions, w, range(6), 64, 256, 0.01, device=device)


# a layered floor that takes MIS at the camera hit (not broad: metal, roughness 0.3), and one that takes next-event
# estimation alone there (broad); paths meet both kinds by BSDF sampling
LAYERED_FLOORS = {
    "lambert": None,
    "layered_mis": wm.SurfaceModel(specular=True, metallic=0.3, roughness=0.3),
    "layered_broad": wm.SurfaceModel(specular=True, roughness=0.7),
}


@pytest.mark.parametrize("floor", list(LAYERED_FLOORS))
def test_light_gradients_account_for_every_contribution(floor, device):
    """Radiance is linear in each light's: sum_i Le_i dL/dLe_i is the loss itself, at every depth, on every surface model.

    A distant light, area lights seen directly, surfaces, a bounded medium, three bounces: the
    backward pass's own radiance estimate must be all light gradient, against the forward renderer
    at the same seeds. The estimators are the same but for camera segments near an area light (the
    forward pass's solid-angle orders, which the backward pass does not differentiate), so the paired
    differences over 8 seeds must have mean 0 within 4 standard errors (plus float32 sums, 2e-5).
    """
    scene = mixed_scene(global_haze=False, floor_surface=LAYERED_FLOORS[floor])
    w = np.random.default_rng(4).random((8, 12, 3))
    paths = [f"{light.name}.inputs:intensity" for light in scene.lights]
    for depth in (1, 3):
        diffs, expected = [], []
        for seed in range(5, 13):
            r = wm.Renderer(scene, max_depth=depth, seed=seed, device=device)
            expected.append(loss(r.render(spp=32), w))
            grads = r.gradient(w, paths, spp=32, seed=seed)
            assert all(float(grads[p]) > 0 for p in paths)
            diffs.append(sum(float(grads[p]) for p in paths) - expected[-1])  # each intensity is 1: I dL/dI is dL/dI
        mean, se = np.mean(diffs), np.std(diffs, ddof=1) / np.sqrt(len(diffs))
        assert abs(mean) <= 4.0 * se + 2e-5 * np.mean(expected), f"max_depth {depth}: sum of light gradients - loss = {mean} +- {se}"


# ---------------------------------------------------------------------------
# 3. a trainable density grid
# ---------------------------------------------------------------------------

GRID_RNG = np.random.default_rng(3)
GRID_VALUES = (0.3 + 1.5 * GRID_RNG.random((6, 5, 7))).astype(np.float32)


def on_smoke_voxels(values, name="density"):
    """A grid on the smoke's voxels: 0.25 apart from (-0.6, 0, -0.7)."""
    return wm.DenseGrid.from_voxel_size(values, 0.25, origin=(-0.6, 0.0, -0.7), name=name)


def grid_scene(values=GRID_VALUES, **fields):
    """A box of smoke (a trainable density) over a floor, lit by a point lamp; ``fields``: more GridMedium fields (emission)."""
    cam = wm.Camera.look_at([0.0, 0.5, 3.0], [0.0, 0.5, 0.0], fov_x_deg=40, resolution=(10, 8))
    smoke = wm.GridMedium([0.3, 0.4, 0.5], [1.5, 1.2, 1.0], 0.3, name="smoke", density=on_smoke_voxels(values), **fields)
    floor = quad_mesh([0, 0, 0], [3, 0, 0], [0, 0, -3], name="floor")
    scene = wm.Scene(camera=cam, meshes=[floor, smoke.boundary(0)], lights=[wm.PointLight([0.8, 1.6, 0.5], [3, 3, 3], name="lamp")], media=[smoke])
    trainable_density(scene, "smoke.field:density")
    return scene


def grid_check(seed=5):
    """(dL/dI, directions): a positive direction through all the voxels, and the coefficients at density 1."""
    rng = np.random.default_rng(seed)
    w = rng.random((8, 10, 3))
    directions = {
        "smoke.field:density": np.abs(rng.standard_normal(GRID_VALUES.shape)),
        "smoke.inputs:scattering": np.array([1.0, 0.5, 0.2]),
        "smoke.inputs:absorption": np.array([0.3, 1.0, 0.6]),
        "smoke.inputs:anisotropy": np.array(1.0),
    }
    return w, directions


def test_grid_gradients_match_finite_differences(device):
    w, directions = grid_check()
    check_directional(grid_scene, directions, w, range(8), 64, 256, 0.02, device=device)


def test_empty_voxels_get_their_gradient(device):
    """Voxels of density 0 (the grid's left half): one-sided differences, density can only grow there."""
    values = GRID_VALUES.copy()
    values[:3] = 0.0
    rng = np.random.default_rng(6)
    w = rng.random((8, 10, 3))
    u = np.abs(rng.standard_normal(values.shape)) * (values == 0)
    make = lambda: grid_scene(values)  # noqa: E731
    grads = gradient_samples(make, ["smoke.field:density"], w, range(8), 64, device=device)
    g = np.array([np.sum(x["smoke.field:density"] * u) for x in grads])
    f = np.array([one_sided_difference(make, "smoke.field:density", values, u, 0.005, w, s, 256, device=device) for s in range(8)])
    se = np.sqrt(g.var(ddof=1) / 8 + f.var(ddof=1) / 8)
    # one-sided: an O(h) bias besides the noise, a few percent here
    assert abs(g.mean() - f.mean()) <= 4.0 * se + 0.05 * abs(f.mean()), f"{g.mean()} vs {f.mean()} (se {se})"
    assert g.mean() > 10 * g.std(ddof=1) / np.sqrt(8)


# ---------------------------------------------------------------------------
# 3b. an emitting grid: its emission and temperature fields, and the density through the light it emits
# ---------------------------------------------------------------------------

EMISSION_VALUES = (0.3 + 2.0 * GRID_RNG.random(GRID_VALUES.shape)).astype(np.float32)
KELVIN_VALUES = (1200.0 + 800.0 * GRID_RNG.random(GRID_VALUES.shape)).astype(np.float32)
EMISSION_PATHS = ("smoke.field:emission", "smoke.field:temperature")


def emitting_grid_scene(emission=EMISSION_VALUES, temperature=KELVIN_VALUES, colour=(1.0, 0.6, 0.3)):
    """grid_scene's smoke with an emission field (times a colour) and a temperature field, both trainable."""
    fields = {name: None if v is None else on_smoke_voxels(v, name) for name, v in (("emission", emission), ("temperature", temperature))}
    scene = grid_scene(GRID_VALUES, emission_color=colour, **fields)
    for path in EMISSION_PATHS:
        wm.trainable_emission(scene, path)
    return scene


def emission_check(seed=5):
    """(dL/dI, directions): positive directions through every voxel of each field, and the absorption."""
    rng = np.random.default_rng(seed)
    w = rng.random((8, 10, 3))
    directions = {
        "smoke.field:emission": np.abs(rng.standard_normal(GRID_VALUES.shape)),
        "smoke.field:temperature": 100.0 * np.abs(rng.standard_normal(GRID_VALUES.shape)),
        "smoke.field:density": np.abs(rng.standard_normal(GRID_VALUES.shape)),
        "smoke.inputs:absorption": np.array([0.3, 1.0, 0.6]),
    }
    return w, directions


def test_emission_grid_gradients_match_finite_differences(device):
    """Emission voxels, temperature voxels (through the blackbody), and the density and absorption through
    what the grid emits toward the camera: the backward pass's emission estimate against the forward's."""
    w, directions = emission_check()
    check_directional(emitting_grid_scene, directions, w, range(8), 64, 256, 0.02, device=device)


def test_an_emission_grown_from_nothing_gets_its_gradient(device):
    """A medium with no emission field: trainable_emission makes one of zeros (and colour 1), whose voxels still get
    dL/dE, against one-sided differences (the emission is linear in its voxels: no step error)."""
    make = lambda: emitting_grid_scene(emission=None, temperature=None, colour=0.0)  # noqa: E731
    scene = make()
    assert np.all(scene.media[0].emission.values == 0) and np.all(scene.media[0].emission_color == 1.0)
    rng = np.random.default_rng(6)
    w = rng.random((8, 10, 3))
    u = np.abs(rng.standard_normal(GRID_VALUES.shape))
    grads = gradient_samples(make, ["smoke.field:emission"], w, range(8), 64, device=device)
    g = np.array([np.sum(x["smoke.field:emission"] * u) for x in grads])
    f = np.array([one_sided_difference(make, "smoke.field:emission", np.zeros(GRID_VALUES.shape), u, 0.05, w, s, 256, device=device) for s in range(8)])
    se = np.sqrt(g.var(ddof=1) / 8 + f.var(ddof=1) / 8)
    assert abs(g.mean() - f.mean()) <= 4.0 * se, f"{g.mean()} vs {f.mean()} (se {se})"
    assert g.mean() > 10 * g.std(ddof=1) / np.sqrt(8)


def test_the_blackbody_derivative_matches_finite_differences():
    """dE/dT of the uploaded blackbody (T^4 times the tabulated colour) off the table's knots, and 0 at 0 K."""
    from warpmedia.scene.grid import BLACKBODY_STEP, blackbody_radiance, blackbody_radiance_derivative

    kelvin = np.array([512.3, 1512.3, 3333.3, 6512.0, 11111.1])
    assert np.all(kelvin % BLACKBODY_STEP > 0.1)
    h = 1e-3
    numeric = (blackbody_radiance(kelvin + h) - blackbody_radiance(kelvin - h)) / (2 * h)
    np.testing.assert_allclose(blackbody_radiance_derivative(kelvin), numeric, rtol=1e-6, atol=1e-30)
    assert np.all(blackbody_radiance_derivative(np.array([0.0])) == 0.0)


EMITTING_STAGE = """#usda 1.0
def Camera "Camera"
{{
    double3 xformOp:translate = (0, 0, 40)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
def Volume "Fire"
{{
    rel field:density = </Fire/Density>
    rel field:temperature = </Fire/Temperature>
    def OpenVDBAsset "Density"
    {{
        asset filePath = @{vdb}@
        token fieldName = "density"
    }}
    def OpenVDBAsset "Temperature"
    {{
        asset filePath = @{vdb}@
        token fieldName = "temperature"
    }}
}}
def SphereLight "Lamp"
{{
    float inputs:radius = 0.5
    float inputs:intensity = 20
    double3 xformOp:translate = (0, 10, 10)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
"""


def test_usd_emission_fields_are_named_by_their_relationships(tmp_path, device):
    """``/Fire.field:temperature`` (the Volume's relationship), ``/Fire.field:emission`` for the field it lacks;
    read from a file, not trainable until trainable_emission puts it on the density's voxels."""
    import warnings

    stage = tmp_path / "fire.usda"
    stage.write_text(EMITTING_STAGE.format(vdb=os.path.join(ROOT, "tests", "assets", "openvdb", "multi.vdb")))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the fallback medium's warning: not what this test is about
        scene = wm.load_usd(str(stage))
    assert {"/Fire.field:density", "/Fire.field:temperature", "/Fire.field:emission"} <= set(scene.parameters)
    r = wm.Renderer(scene, resolution=(6, 4), device=device)
    with pytest.raises(ParameterError, match=r"^/Fire\.field:temperature: the temperature field read from .*multi\.vdb is not trainable"):
        r.gradient(np.ones((4, 6, 3)), ["/Fire.field:temperature"])
    with pytest.raises(ParameterError, match=r"^/Fire\.field:emission: the medium has no emission field"):
        r.gradient(np.ones((4, 6, 3)), ["/Fire.field:emission"])
    r.close()
    medium = scene.media[scene.parameters["/Fire.field:temperature"].medium]
    grid = wm.trainable_emission(scene, "/Fire.field:temperature")
    assert grid.trainable and medium.temperature is grid and grid.values.shape == medium.density.values.shape
    r = wm.Renderer(scene, resolution=(6, 4), device=device)
    # the fixture's temperature lies outside its density's box: 0 K on the density's voxels, where dE/dT is 0
    assert np.all(grid.values == 0)
    assert np.all(r.gradient(np.ones((4, 6, 3)), ["/Fire.field:temperature"], spp=2)["/Fire.field:temperature"] == 0.0)
    r.set_parameters({"/Fire.field:temperature": np.full(grid.values.shape, 1500.0)})
    g = r.gradient(np.ones((4, 6, 3)), ["/Fire.field:temperature"], spp=4)["/Fire.field:temperature"]
    assert g.shape == medium.density.values.shape and np.all(np.isfinite(g)) and np.all(g >= 0) and np.any(g > 0)
    r.close()


# ---------------------------------------------------------------------------
# 4. exact zeros, threads, the mapping to USD attributes
# ---------------------------------------------------------------------------


def test_what_does_not_matter_gets_exactly_zero(device):
    """A light behind a wall, a medium the camera never sees, pixels of zero dL/dI: exactly 0.0."""
    scene = mixed_scene()
    wall = quad_mesh([0.0, 1.5, -6.0], [10, 0, 0], [0, 10, 0], name="wall")  # faces the camera, hides what is behind
    hidden_box = box_mesh([-0.5, 1.0, -9.0], [0.5, 2.0, -8.0], interior_medium=2, name="hidden box")
    scene.meshes += [wall, hidden_box]
    scene.media.append(wm.Medium(0.3, 0.4, 0.2, name="hidden"))
    scene.lights.append(wm.PointLight([0.0, 1.5, -8.5], [5.0, 5.0, 5.0], name="hidden lamp"))
    w = np.random.default_rng(8).random((8, 12, 3))
    r = wm.Renderer(scene, device=device)
    grads = r.gradient(w, ["hidden lamp.inputs:intensity", "hidden.inputs:scattering", "hidden.inputs:anisotropy", "rect.inputs:intensity"], spp=16)
    assert float(grads["hidden lamp.inputs:intensity"]) == 0.0
    assert np.all(grads["hidden.inputs:scattering"] == 0.0) and float(grads["hidden.inputs:anisotropy"]) == 0.0
    assert float(grads["rect.inputs:intensity"]) > 0.0
    nothing = r.gradient(np.zeros((8, 12, 3)), ["rect.inputs:intensity", "haze.inputs:absorption"], spp=4)
    assert float(nothing["rect.inputs:intensity"]) == 0.0 and np.all(nothing["haze.inputs:absorption"] == 0.0)


def test_the_gradient_is_the_same_for_every_thread_count(device):
    """Bit for bit: 24x24 pixels are three blocks (renderer/gradient.py), which two threads run at once."""
    from warpmedia.renderer.gradient import gradient_blocks

    assert len(gradient_blocks(24 * 24, GRID_VALUES.size)) == 3
    w = np.random.default_rng(9).random((24, 24, 3))
    paths = ["smoke.field:density", "smoke.inputs:scattering", "lamp.inputs:intensity"]
    out = []
    for threads in (1, 2):
        r = wm.Renderer(grid_scene(), threads=threads, resolution=(24, 24), device=device)
        out.append(r.gradient(w, paths, spp=4, seed=3))
        r.close()
    for p in paths:
        np.testing.assert_array_equal(out[0][p], out[1][p])


USD_STAGE = """#usda 1.0
(
    metersPerUnit = 0.5
)
def Camera "Camera"
{
    float focalLength = 35
    float horizontalAperture = 36
    float verticalAperture = 24
    float2 clippingRange = (0.01, 1000)
    double3 xformOp:translate = (0, 1, 6)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def Material "Fog"
{
    token outputs:volume.connect = </Fog/Medium.outputs:volume>
    def Shader "Medium"
    {
        uniform token info:id = "ND_anisotropic_vdf"
        color3f inputs:absorption = (0.05, 0.06, 0.07)
        float inputs:scattering = 0.3
        float inputs:anisotropy = 0.2
        token outputs:volume
    }
}
def Volume "Air" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    rel material:binding = </Fog>
}
def SphereLight "Lamp"
{
    float inputs:radius = 0.2
    float inputs:intensity = 30
    float inputs:exposure = 0.5
    color3f inputs:color = (1, 0.8, 0.6)
    bool inputs:normalize = true
    double3 xformOp:translate = (0.8, 1.6, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""


def test_usd_attributes_get_their_own_gradients(tmp_path, device):
    """metersPerUnit, a float input broadcast to RGB, exposure, normalize: finite differences of the stage's attributes."""
    from pxr import Gf, Usd

    path = tmp_path / "fog.usda"
    path.write_text(USD_STAGE)
    attributes = {
        "/Fog/Medium.inputs:scattering": (0.3, 0.01),
        "/Fog/Medium.inputs:absorption": (Gf.Vec3f(0.05, 0.06, 0.07), 0.005),
        "/Lamp.inputs:intensity": (30.0, 0.5),
        "/Lamp.inputs:exposure": (0.5, 0.01),
    }
    w = np.random.default_rng(10).random((6, 8, 3))
    r = wm.Renderer(wm.load_usd(str(path)), resolution=(8, 6), device=device)
    assert r.parameters(["/Fog/Medium.inputs:scattering"])["/Fog/Medium.inputs:scattering"].shape == ()
    grads = [r.gradient(w, list(attributes), spp=64, seed=100 + s) for s in range(6)]

    def rendered(prop, value, seed):
        stage = Usd.Stage.CreateInMemory()  # a layer of its own: the file's layer is never edited
        stage.GetRootLayer().ImportFromString(USD_STAGE)
        prim_path, name = prop.split(".")
        stage.GetPrimAtPath(prim_path).GetAttribute(name).Set(value)
        rr = wm.Renderer(wm.load_usd(stage), resolution=(8, 6), seed=seed, device=device)
        return loss(rr.render(spp=64), w)

    for prop, (value, h) in attributes.items():
        g = np.array([float(np.sum(x[prop])) for x in grads])  # the absorption: its channels' sum, a step along (1, 1, 1)
        step = Gf.Vec3f(h, h, h) if isinstance(value, Gf.Vec3f) else h
        f = np.array([(rendered(prop, value + step, s) - rendered(prop, value - step, s)) / (2 * h) for s in range(6)])
        se = np.sqrt(g.var(ddof=1) / 6 + f.var(ddof=1) / 6)
        assert abs(g.mean() - f.mean()) <= 4.0 * se + 2e-3 * abs(f.mean()), f"{prop}: {g.mean()} vs {f.mean()} (se {se})"


# ---------------------------------------------------------------------------
# 5. bad input, losses
# ---------------------------------------------------------------------------


def test_bad_input_is_refused_before_any_work(device):
    r = wm.Renderer(open_medium_scene(), device=device)
    good = np.ones((H, W, 3))
    with pytest.raises(ParameterError, match=r"^/World/Nope\.inputs:scattering: the scene has no such parameter"):
        r.gradient(good, ["/World/Nope.inputs:scattering"])
    bad = good.copy()
    bad[2, 3, 1] = np.nan
    with pytest.raises(ValueError, match=r"non-finite value\(s\), the first at pixel \(row 2, column 3\)"):
        r.gradient(bad, ["fog.inputs:scattering"])
    with pytest.raises(ValueError, match="must have the image's shape"):
        r.gradient(np.ones((H, W)), ["fog.inputs:scattering"])
    assert r._backward is None  # nothing was compiled or launched
    with pytest.raises(ParameterError, match="anisotropy must satisfy"):
        r.set_parameters({"fog.inputs:anisotropy": np.array(1.0)})


def test_a_grid_inside_a_global_medium_is_refused_by_name(device):
    """The backward pass does not add the global medium to the grid in its box: refused before any work."""
    scene = grid_scene()
    scene.media.append(wm.Medium([0.01, 0.01, 0.01], [0.05, 0.05, 0.05], 0.0, "haze"))
    scene.global_medium = len(scene.media) - 1
    r = wm.Renderer(scene, device=device)
    with pytest.raises(ParameterError, match=r"^smoke: a grid inside the global medium haze is not differentiable yet"):
        r.gradient(np.ones((8, 10, 3)), ["smoke.field:density"])
    assert r._backward is None


def test_a_grid_read_from_a_file_is_not_trainable(device):
    scene = wm.load_usd(os.path.join(ROOT, "scenes", "smoke_plume.usda"))
    path = next(p for p in scene.parameters if p.endswith(".field:density"))
    r = wm.Renderer(scene, resolution=(8, 6), device=device)
    with pytest.raises(ParameterError, match=r"the density grid read from .*smoke_plume_density\.nvdb is not trainable"):
        r.gradient(np.ones((6, 8, 3)), [path])
    medium = scene.media[scene.parameters[path].medium]
    bounds, old = medium.world_bounds(), medium.density.values
    grid = trainable_density(scene, path, resolution=8)
    assert grid.trainable and grid.values.shape == (8, 8, 8) and medium.density is grid
    np.testing.assert_allclose(medium.world_bounds(), bounds, atol=1e-9)
    np.testing.assert_allclose(grid.values[0, 0, 0], old[0, 0, 0]) and np.testing.assert_allclose(grid.values[-1, -1, -1], old[-1, -1, -1])


@pytest.mark.parametrize("loss_fn", [l2_loss, relative_l2_loss])
def test_loss_gradients(loss_fn):
    rng = np.random.default_rng(11)
    image, target = rng.random((3, 4, 3)), rng.random((3, 4, 3))
    value, grad = loss_fn(image, target)
    d = rng.standard_normal(image.shape)
    h = 1e-6
    numeric = (loss_fn(image + h * d, target)[0] - loss_fn(image - h * d, target)[0]) / (2 * h)
    assert abs(np.sum(grad * d) - numeric) <= 1e-6 * abs(numeric)
    assert loss_fn(target, target)[0] == 0.0


def test_empty_voxels_at_depth_are_warned_about_once(device):
    """Past the first vertex no path lands where the density is 0 (docs/gradients.md): said once, with a count."""
    values = GRID_VALUES.copy()
    values[:2] = 0.0
    r = wm.Renderer(grid_scene(values), max_depth=2, device=device)
    with pytest.warns(wm.RenderWarning, match=f"^{2 * 5 * 7} trainable voxel\\(s\\) of density 0: at max_depth > 1") as record:
        r.gradient(np.ones((8, 10, 3)), ["smoke.field:density"], spp=1)
        r.gradient(np.ones((8, 10, 3)), ["smoke.field:density"], spp=1)
    assert len([w for w in record if issubclass(w.category, wm.RenderWarning)]) == 1
