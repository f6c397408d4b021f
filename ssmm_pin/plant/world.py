"""What the runner needs from a world: the plant contract.

A world holds the true robot and advances it under an input held for one control period; for the
record it reports the slip it applied and the friction under each wheel during the last period,
and describes itself for the run's metadata. :class:`~ssmm_pin.plant.Plant` (Pinocchio's ABA and
our wheel-terrain law) and :class:`~ssmm_pin.plant.nominal_plant.NominalPlant` (the controller's
own model) implement it, and so does :class:`~ssmm_pin.plant.mujoco.MujocoPlant` (MuJoCo).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ssmm_pin.plant.simulator import Measurement

#: The worlds a scenario can run in (``[plant] engine``): our plant, MuJoCo's.
ENGINES = ("pinocchio", "mujoco")


@runtime_checkable
class World(Protocol):
    """The plant contract of :func:`~ssmm_pin.closed_loop.runner.run` (and of every command
    that runs a scenario: the scenario's ``[plant] engine`` picks the world,
    :func:`~ssmm_pin.closed_loop.runner.build_plant`).

    Attributes:
        robot: the true :class:`~ssmm_pin.model.Robot`.
        duration: the run length the world's disturbances are scheduled over [s].
        control_period: how long :meth:`advance` holds an input [s].
    """

    robot: object
    duration: float
    control_period: float

    def reset(self, q0: np.ndarray, v0: np.ndarray | None = None) -> Measurement:
        """Put the robot at ``q0`` (velocity ``v0``, default rest) at t = 0; the measurement."""
        ...

    def advance(self, u: np.ndarray) -> Measurement:
        """Hold ``u = [tau_b, F_b, arm torques]`` for one control period; the next measurement."""
        ...

    def record(self) -> dict[str, np.ndarray]:
        """What the last period was for the run's record: ``slip`` (linear [m/s] along the
        heading, angular [rad/s]) applied at its start and ``mu`` under wheels fl, fr, rl, rr
        (NaN where the world has no such notion)."""
        ...

    def describe(self) -> dict:
        """The world for the run's metadata: ``engine``, ``disturbance_step_times`` [s], and any
        engine facts (e.g. ``codegen``)."""
        ...

    def model_files(self) -> dict[str, str]:
        """Files that describe the world's model, for the run folder: name -> text (may be empty)."""
        ...
