"""Shared fixtures. The paper's robot is loaded once per session."""

import numpy as np
import pytest

from ssmm_pin import load_robot
from ssmm_pin.dynamics import SymbolicDynamics


@pytest.fixture(scope="session")
def robot():
    return load_robot()


@pytest.fixture(scope="session")
def sym(robot):
    return SymbolicDynamics.for_robot(robot)


@pytest.fixture()
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def circle_start(robot):
    """The undisturbed circle's reference and the state at its start, at rest (NMPC tests)."""
    from ssmm_pin.closed_loop.runner import initial_configuration
    from ssmm_pin.scenarios import load_scenario

    scen = load_scenario("circle-disturbance", ["disturbance.enabled=false"])
    ref = scen.build_reference(robot)
    return ref, np.concatenate([initial_configuration(scen, robot, ref), np.zeros(robot.nv)])
