"""The manual stays true to the code: a cross-reference to ssmm_pin resolves only when its object
exists (docs/_ext/live_refs.py, which the nitpicky -W build of tests/test_docs.py uses), and the
user pages and code describe the software as it is, not the history of its making."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "_ext"))

import live_refs  # noqa: E402 (docs/_ext is no package)


@pytest.mark.parametrize(
    "path",
    [
        "ssmm_pin.control.NmpcController",  # a re-exported class
        "ssmm_pin.control.nmpc.condensed.CondensedRti",
        "ssmm_pin.reference.arm.IK_TRUST",  # a module constant
        "ssmm_pin.dynamics.prediction.NominalModel.theta_value",  # set in __init__
        "ssmm_pin.control.nmpc.params.NmpcParams.horizon",  # a dataclass field
        "ssmm_pin.experiments",  # a package
    ],
)
def test_an_existing_object_is_found(path):
    assert live_refs.lookup(path) is not None


@pytest.mark.parametrize(
    "path",
    [
        "ssmm_pin.control.nmpc.solvers.CondensedRti",  # no module solvers
        "ssmm_pin.plant.mujoco_world.MujocoParams",  # no module mujoco_world
        "ssmm_pin.model.robot.Robot.symbolic",  # no such method
        "ssmm_pin.dynamics.prediction.NominalModel.thetas",  # no attribute of the class or its instances
    ],
)
def test_a_stale_name_is_not_found(path):
    with pytest.raises(LookupError):
        live_refs.lookup(path)


def test_the_documented_name_of_a_re_export():
    from ssmm_pin.control import NmpcController

    assert live_refs.canonical(NmpcController, "ssmm_pin.control.NmpcController") == (
        "ssmm_pin.control.nmpc.controller.NmpcController"
    )
