"""The controllers of a scenario: the model they predict with and the controller built from the
scenario's settings. Every experiment (a run, a comparison, a sweep, a tune) builds them here,
the shipped ones and those from outside (:mod:`ssmm_pin.control.registry`) alike."""

from __future__ import annotations

from pathlib import Path

from ssmm_pin.control import make_controller
from ssmm_pin.control.registry import SHIPPED, ControllerEntry, resolve
from ssmm_pin.errors import ModelTooStiffError, ModelValuesError
from ssmm_pin.model.variants import PAPER_MISMATCH, mismatched_robot
from ssmm_pin.scenarios.config import build

__all__ = ["check_controllers", "controller_name", "controller_params", "controller_robot", "scenario_controller"]


def controller_robot(scenario, robot, folder: Path):
    """The robot model the controllers predict with: the true one, or the mismatched one."""
    m = scenario.mismatch
    if not m.enabled:
        return robot
    return mismatched_robot(robot, folder, **{key: getattr(m, key) for key in PAPER_MISMATCH})


def controller_name(spec: str) -> str:
    """The name a controller's runs, folders and table go by: a shipped name as it is, an
    installed one's entry point name, ``module:factory``'s factory name."""
    return spec if spec in SHIPPED else resolve(spec).name


def controller_params(scenario, entry: ControllerEntry):
    """The parameters of a controller from outside: its dataclass filled from the scenario's table
    of its name (``None`` for a factory without parameters).

    Raises:
        ScenarioError: a key its dataclass does not have, or a bad value (naming the table).
    """
    table = scenario.tables.get(entry.name, {})
    if entry.params_class is None:
        if table:
            from ssmm_pin.errors import ScenarioError

            raise ScenarioError(
                f"{scenario.source or 'scenario'}: [{entry.name}]: controller {entry.spec} takes no parameters "
                "(its factory has no parameters dataclass)"
            )
        return None
    where = scenario.source or "scenario"
    try:
        return build(entry.params_class, table, where, entry.name)
    except (ValueError, TypeError) as exc:  # a user's dataclass validates with its own errors
        from ssmm_pin.errors import ScenarioError

        raise ScenarioError(f"{where}: {entry.name}: {exc}") from exc


def check_controllers(scenario, names) -> list[str]:
    """Resolve every controller of ``names`` and read its parameters from ``scenario`` before
    any run starts; their names.

    Raises:
        ControllerNotFoundError: a name that is no controller (listing the valid ones).
        ScenarioError: a controller's table is wrong.
    """
    out = []
    for spec in names:
        if spec not in SHIPPED:
            controller_params(scenario, resolve(spec))
        out.append(controller_name(spec))
    if len(set(out)) != len(out):
        from ssmm_pin.errors import ControllerError

        raise ControllerError(f"controllers {list(names)}: the same controller twice ({out})")
    return out


def scenario_controller(scenario, controller_name: str, model_robot):
    """The controller ``controller_name`` (shipped, installed or ``module:factory``) with the
    scenario's settings (``[control]`` and the MPC's ``[weights.<name>]`` for an NMPC, ``[pid]``,
    ``[adrc]``, ``[offset_free]``; a controller from outside: the table of its name) for the robot
    model it predicts with.

    Raises:
        ModelValuesError: the ``model.file``'s values do not fit the robot (the file named).
        ModelTooStiffError: the prediction model (with ``model.file``'s values, named) is too
            stiff for the NMPC's RK4 step.
    """
    period = scenario.timing.control_period
    if controller_name not in SHIPPED:
        entry = resolve(controller_name)
        return entry.build(model_robot, period, controller_params(scenario, entry))
    options = scenario.nmpc_options(controller_name) if controller_name != "pid" else {}
    try:
        return make_controller(
            controller_name,
            model_robot,
            period,
            pid=scenario.pid,
            adrc=scenario.adrc,
            offset_free=scenario.offset_free,
            model_values=scenario.model.values() if controller_name != "pid" else None,
            disturbance_model=scenario.control.disturbance_model,
            **options,
        )
    except ModelValuesError as exc:
        raise ModelValuesError(f"model.file {scenario.model.file}: {exc}") from None
    except ModelTooStiffError as exc:
        if not scenario.model.file:
            raise
        raise ModelTooStiffError(f"model.file {scenario.model.file}: {exc}") from exc
