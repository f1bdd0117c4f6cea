import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))

import warp as wp  # noqa: E402

wp.config.quiet = True


@pytest.fixture(scope="session")
def warp_cpu():
    wp.init()
    return "cpu"
