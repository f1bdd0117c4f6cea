"""--aov and --denoise on the command line, and warpmedia.denoise: layers, names, the noisy image kept, the missing extra.

The denoiser's figure (relMSE against a long reference at most 0.3x the noisy
image's on the gallery at 16 spp) is benchmarks/denoise.py's.
"""

import subprocess
import sys

import numpy as np
import pytest

import warpmedia as wm
from warpmedia.io import EXR_LAYERS, read_exr, read_exr_layers, write_exr
from test_aovs import DEPTH, plane_stage

STAGE = """#usda 1.0
(
    metersPerUnit = 1
)
def Camera "Cam"
{
    double3 xformOp:translate = (0, 0, 3)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def Cube "Box"
{
    color3f[] primvars:displayColor = [(0.8, 0.3, 0.2)]
}
def SphereLight "Lamp"
{
    float inputs:radius = 0.2
    float inputs:intensity = 40
    double3 xformOp:translate = (1.5, 1.5, 2)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""


def run(*args, prelude=""):
    code = f"import sys; {prelude}from warpmedia.cli.main import main; sys.exit(main({[str(a) for a in args]!r}))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def box_stage(tmp_path_factory):
    path = tmp_path_factory.mktemp("denoise") / "box.usda"
    path.write_text(STAGE)
    return path


def test_aovs_are_layers_of_the_exr_under_cycles_names(box_stage, tmp_path):
    out = tmp_path / "box.exr"
    result = run("render", box_stage, "-o", out, "--spp", "4", "--resolution", "32x24", "--quiet", "--aov", "depth,albedo,alpha,normal", "--half")
    assert result.returncode == 0, result.stderr
    import OpenEXR

    with OpenEXR.File(str(out), separate_channels=True) as f:
        channels = {name: c.pixels for name, c in f.channels().items()}
        header = dict(f.header())
    expected = {"R", "G", "B", *(c for name in ("alpha", "albedo", "normal", "depth") for c in EXR_LAYERS[name])}
    assert set(channels) == expected
    assert channels["R"].dtype == np.float16 and channels["Denoising Albedo.R"].dtype == np.float16
    assert channels["Normal.X"].dtype == np.float32 and channels["Depth.Z"].dtype == np.float32  # data stay float32
    assert header["warpmedia:aovs"] == "albedo,normal,depth,alpha"
    layers = read_exr_layers(out)
    middle = layers["albedo"][12, 16]
    np.testing.assert_allclose(middle, [0.8, 0.3, 0.2], rtol=2e-3)  # the cube's face fills the middle pixel (half floats)
    assert layers["depth"][12, 16] == pytest.approx(2.0, rel=1e-5) and layers["alpha"][12, 16] == 1.0
    np.testing.assert_allclose(layers["normal"][12, 16], [0.0, 0.0, 1.0], atol=1e-6)
    image, _ = read_exr(out)
    assert image.shape == (24, 32, 3)


def test_denoise_keeps_the_noisy_image_as_a_layer(box_stage, tmp_path):
    pytest.importorskip("pyoidn")
    out = tmp_path / "box.exr"
    result = run("render", box_stage, "-o", out, "--spp", "2", "--resolution", "32x24", "--quiet", "--denoise", "--preview", tmp_path / "box.png")
    assert result.returncode == 0, result.stderr
    image, header = read_exr(out)
    layers = read_exr_layers(out)
    assert set(layers) == {"noisy"}  # the guides are rendered for the denoiser, written only when --aov asks
    assert "Open Image Denoise" in header["warpmedia:denoised"]
    noisy = layers["noisy"]
    assert not np.array_equal(image, noisy) and abs(image.mean() - noisy.mean()) < 0.1 * noisy.mean()
    assert (tmp_path / "box.png").is_file()


def test_denoise_without_the_extra_is_one_line(box_stage, tmp_path):
    out = tmp_path / "box.exr"
    result = run("render", box_stage, "-o", out, "--denoise", prelude="sys.modules['pyoidn'] = None; ")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warpmedia: error:") and "pip install 'warpmedia[denoise]'" in lines[0]
    assert not out.exists()


def test_unknown_aov_is_a_usage_error(box_stage, tmp_path):
    result = run("render", box_stage, "-o", tmp_path / "o.exr", "--aov", "albedo,Z")
    assert result.returncode == 2 and "valid AOVs: albedo, normal, depth, alpha" in result.stderr


def test_command_line_names_the_kernels_aovs():
    from warpmedia.cli.main import AOV_NAMES
    from warpmedia.kernels.aovs import AOV_NAMES as KERNEL_AOVS

    assert AOV_NAMES == KERNEL_AOVS == wm.renderer.AOV_NAMES


def test_denoise_guided_by_exact_aovs_keeps_a_flat_plane_flat():
    """warpmedia.denoise on a noisy render of the AOV test plane: closer to the long render than the noisy image is."""
    pytest.importorskip("pyoidn")
    scene = plane_stage(fog=True)
    renderer = wm.Renderer(scene, seed=1, threads=2, aovs=("albedo", "normal"))
    noisy = renderer.render(spp=2)
    guides = renderer.aov_images
    renderer.close()
    reference = wm.render(scene, spp=256, seed=2, threads=2)
    denoised = wm.denoise(noisy, guides["albedo"], guides["normal"])
    assert denoised.shape == noisy.shape and denoised.dtype == np.float32
    from warpmedia.io import relmse

    assert relmse(reference, denoised) < relmse(reference, noisy)
    with pytest.raises(ValueError, match="albedo guide"):
        wm.denoise(noisy, None, guides["normal"])


def test_write_exr_checks_its_layers(tmp_path):
    image = np.zeros((4, 5, 3), dtype=np.float32)
    with pytest.raises(ValueError, match="unknown EXR layer 'specular'"):
        write_exr(tmp_path / "x.exr", image, layers={"specular": image})
    with pytest.raises(ValueError, match="layer depth must be 4x5 with 1 channels"):
        write_exr(tmp_path / "x.exr", image, layers={"depth": image})
    write_exr(tmp_path / "x.exr", image, layers={"depth": np.full((4, 5), DEPTH)})
    assert read_exr_layers(tmp_path / "x.exr")["depth"].shape == (4, 5)


def test_aovs_of_a_partial_render_are_refused_in_one_line(box_stage, tmp_path):
    """A partial render writes sums and counts of the beauty only: --aov and --denoise say so before any work."""
    for option in (("--aov", "albedo"), ("--denoise",)):
        result = run("render", box_stage, "-o", tmp_path / "part.exr", "--samples", "0:4", *option)
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2 and len(lines) == 1 and option[0] in lines[0] and "--samples" in lines[0], result.stderr
