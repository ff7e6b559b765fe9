"""Fixtures of the control tests."""

import pytest

from gen2real.config import load_config


@pytest.fixture(scope="module")
def control_cfg():
    return load_config("quick").control
