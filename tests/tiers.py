"""The two tiers of a statistical test: a quick one in the default run, the full one in ``-m slow``."""

import pytest


def quick_and_full(quick, full):
    """Parameters for a test that runs on ``quick`` settings by default and on ``full`` ones in the slow tier."""
    return [pytest.param(quick, id="quick"), pytest.param(full, id="full", marks=pytest.mark.slow)]
