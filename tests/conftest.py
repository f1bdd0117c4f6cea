"""Shared test set-up: the tests' helper modules on the path, the Warp devices to test, and the slow tier.

``device`` is every device Warp finds, the way Warp's own tests list them
(``get_test_devices``): "cpu", and "cuda:N" for each CUDA device. A test that
launches kernels takes it as an argument and runs once per device; where there
is no CUDA device the CUDA case is reported as skipped, so that a CPU-only run
says what it did not test.

``WARP_CACHE_PATH`` (read by Warp itself) points the kernel cache elsewhere:
``WARP_CACHE_PATH=$(mktemp -d) python -m pytest`` times a cold start.
"""

import os
import subprocess
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))

import warp as wp  # noqa: E402

wp.config.quiet = True


def test_devices():
    """The devices a test that launches kernels runs on: "cpu" and every CUDA device."""
    wp.init()
    return ["cpu"] + [d.alias for d in wp.get_cuda_devices()]


test_devices.__test__ = False  # a helper, not a test

DEVICES = test_devices()
DEVICE_PARAMS = [pytest.param(d, id=d) for d in DEVICES]
if len(DEVICES) == 1:
    DEVICE_PARAMS.append(pytest.param("cuda:0", id="cuda:0", marks=pytest.mark.skip(reason="no CUDA device on this machine")))


@pytest.fixture(scope="session", params=DEVICE_PARAMS)
def device(request):
    """A Warp device: each test that takes it runs once per device."""
    return request.param


def pytest_configure(config):
    """Before the tests (in the xdist controller, or the only process): the shared render kernels, compiled two at a time."""
    if hasattr(config, "workerinput") or config.getoption("collectonly"):
        return
    from precompile import SHARED_MODULES, SHARED_TECHNIQUES

    halves = [SHARED_TECHNIQUES, SHARED_MODULES]
    script = os.path.join(os.path.dirname(__file__), "precompile.py")
    workers = [subprocess.Popen([sys.executable, script, *names]) for names in halves if names]
    try:
        for worker in workers:
            if worker.wait() != 0:
                raise pytest.UsageError("tests/precompile.py failed: the render kernels do not compile")
    except BaseException:
        # Ctrl-C: a compile holds its process until it ends, so the compiling children are killed, not left running
        for worker in workers:
            worker.kill()
        raise
