"""Shared fixtures. The paper's robot is loaded once per session."""

import numpy as np
import pytest

from ssmm_pin import load_robot


@pytest.fixture(scope="session")
def robot():
    return load_robot()


@pytest.fixture(scope="session")
def sym(robot):
    return robot.symbolic()


@pytest.fixture()
def rng():
    return np.random.default_rng(1234)
