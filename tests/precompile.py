"""Compile the kernels that many tests share, before the tests start: ``python precompile.py NAME...``.

conftest.py runs it in two processes at once (a Warp CPU compile uses one
core): one compiles the render kernel, the other the modules in SHARED_MODULES,
so that the default tier's workers start on a warm kernel cache instead of
compiling the same kernels side by side. It compiles into whatever cache
``WARP_CACHE_PATH`` names, as the tests then use it.
"""

import importlib
import sys

import numpy as np
import warp as wp

import warpmedia as wm

# the only render kernel the default tier renders with (a kernel serves both samplers): a technique's kernel
# takes about a minute of one core to compile, so the tests of every other technique are in the slow tier
SHARED_TECHNIQUES = ("fitted_product_adaptive",)
# what the other core compiles meanwhile: the backward pass's kernel, then Warp modules that the default tier
# loads (a package's or a test file's), largest first, as long as the render kernel's compile lasts
SHARED_MODULES = ("gradient", "warpmedia.sampling.host", "test_core_walk", "test_grid_tracking", "warpmedia.kernels.aovs",
                  "warpmedia.kernels.qmc", "test_distant_product", "test_bsdf")


def tiny_scene():
    cam = wm.Camera.look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], resolution=(2, 2))
    return wm.Scene(camera=cam, lights=[wm.PointLight([0.0, 1.0, 0.0], [1.0, 1.0, 1.0])], media=[wm.Medium(0.1, 0.1)], global_medium=0)


def compile_module(name):
    """Load one of SHARED_MODULES (compiling it into the cache), through the public calls the tests make."""
    if name == "gradient":
        renderer = wm.Renderer(tiny_scene(), threads=1)
        renderer.gradient(np.ones((renderer.height, renderer.width, 3)), ["medium.inputs:scattering"], spp=1)
        renderer.close()
    else:
        wp.load_module(importlib.import_module(name), device="cpu")


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        if arg in SHARED_MODULES:
            compile_module(arg)
        else:
            renderer = wm.Renderer(tiny_scene(), technique=arg, threads=1)
            renderer.compile()
            renderer.close()
