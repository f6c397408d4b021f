"""What a run's inputs are checked for before any work: what a run would otherwise find only
after its set-up (a compile, a symbolic generation) or at its end (the save).

:func:`check_inputs` raises the named error a run of the scenario would raise later: the world
that cannot run it, an NMPC too large for the machine's memory, an unreadable model file, an arm
square out of the arm's reach. The CLI calls it, with :func:`~ssmm_pin.files.output_folder`
(the output folder), before it runs anything; ``ssmm-pin run --check`` stops there.
"""

from __future__ import annotations

from collections.abc import Sequence

from ssmm_pin.closed_loop.runner import check_world
from ssmm_pin.control.nmpc.params import check_problem_size
from ssmm_pin.control.registry import SHIPPED
from ssmm_pin.errors import ModelValuesError


def check_inputs(scenario, robot, controllers: Sequence[str], reference: bool = True) -> None:
    """Check that ``controllers`` can run ``scenario`` with the true ``robot`` (``reference``:
    the arm square's inverse kinematics too, the slowest check: about 0.1 s).

    Raises:
        ScenarioError: the world cannot run the scenario (rough terrain on our plant, continuous
            joints on MuJoCo), or the model file is missing or not a model file.
        ControllerError: the NMPC's horizon would not fit in memory (the estimate and the limit
            in the message).
        ModelValuesError: the model file names a parameter the robot's prediction model does not
            have.
        UnreachableTargetError: the arm square is out of the arm's reach.
    """
    check_world(scenario, robot)
    predicting = [c for c in controllers if c in SHIPPED and c != "pid"]  # the NMPC's, the model file's
    if predicting:
        check_problem_size(scenario.control, robot.nq + robot.nv, robot.nu)
        _check_model_file(scenario, robot)
    if reference:
        scenario.build_reference(robot)


def _check_model_file(scenario, robot) -> None:
    """The model file read, and its names checked against the robot's prediction model."""
    values = scenario.model.values()
    if not values:
        return
    from ssmm_pin.dynamics.prediction import NominalModel, NominalModelParams

    try:
        NominalModel(robot, NominalModelParams(dt=scenario.timing.control_period), values=values)
    except ModelValuesError as exc:
        raise ModelValuesError(f"model.file {scenario.model.file}: {exc}") from None
