"""The controllers of a scenario: the model they predict with and the controller built from the
scenario's settings. Every experiment (a run, a comparison, a sweep, a tune) builds them here."""

from __future__ import annotations

from pathlib import Path

from ssmm_pin.control import make_controller
from ssmm_pin.errors import ModelTooStiffError
from ssmm_pin.model.variants import PAPER_MISMATCH, mismatched_robot

__all__ = ["controller_robot", "scenario_controller"]


def controller_robot(scenario, robot, folder: Path):
    """The robot model the controllers predict with: the true one, or the mismatched one."""
    m = scenario.mismatch
    if not m.enabled:
        return robot
    return mismatched_robot(robot, folder, **{key: getattr(m, key) for key in PAPER_MISMATCH})


def scenario_controller(scenario, controller_name: str, model_robot):
    """The controller ``controller_name`` with the scenario's settings (``[control]`` for the
    NMPC, ``[pid]``, ``[adrc]``) for the robot model it predicts with.

    Raises:
        ModelTooStiffError: the prediction model (with ``model.file``'s values, named) is too
            stiff for the NMPC's RK4 step.
    """
    options = scenario.control.nmpc_options() if controller_name != "pid" else {}
    try:
        return make_controller(
            controller_name,
            model_robot,
            scenario.timing.control_period,
            pid=scenario.pid,
            adrc=scenario.adrc,
            offset_free=scenario.offset_free,
            model_values=scenario.model.values() if controller_name != "pid" else None,
            disturbance_model=scenario.control.disturbance_model,
            **options,
        )
    except ModelTooStiffError as exc:
        if not scenario.model.file:
            raise
        raise ModelTooStiffError(f"model.file {scenario.model.file}: {exc}") from exc
