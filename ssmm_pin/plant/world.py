"""What a world is built from, what it measures, and what the runner needs from it.

:class:`WorldSetup` is what every world is built from, whatever its engine: the terrain, the
contact, the disturbance, the run length and the control period. A world holds the true robot and advances it under an input held for one control period; for the
record it reports the slip it applied and the friction under each wheel during the last period,
and describes itself for the run's metadata. :class:`~ssmm_pin.plant.Plant` (Pinocchio's ABA and
our wheel-terrain law) and :class:`~ssmm_pin.plant.nominal_plant.NominalPlant` (the controller's
own model) implement it, and so does :class:`~ssmm_pin.plant.mujoco.MujocoPlant` (MuJoCo).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from ssmm_pin.dynamics.contact import ContactParams
from ssmm_pin.errors import ScenarioError
from ssmm_pin.plant.disturbances import SpeedDisturbance
from ssmm_pin.plant.terrain import Terrain

if TYPE_CHECKING:
    from ssmm_pin.model.robot import Robot

#: The worlds a scenario can run in (``[plant] engine``): our plant, MuJoCo's.
ENGINES = ("pinocchio", "mujoco")


@dataclass(frozen=True)
class Measurement:
    """What the controller measures at one control instant.

    Attributes:
        t: time [s].
        q: configuration (Pinocchio layout).
        v: rate of the configuration in generalized coordinates [m/s, rad/s]: the velocity
            relative to the ground plus the ground's slip velocity.
    """

    t: float
    q: np.ndarray
    v: np.ndarray


#: The types of :class:`WorldSetup`'s parts, by field.
_PARTS = {"terrain": Terrain, "contact": ContactParams, "disturbance": SpeedDisturbance}


@dataclass(frozen=True)
class WorldSetup:
    """What a world is built from, whatever its engine (:class:`~ssmm_pin.plant.Plant`,
    :class:`~ssmm_pin.plant.mujoco.MujocoPlant`; a scenario's world:
    :func:`~ssmm_pin.closed_loop.runner.build_plant`).

    Attributes:
        terrain: the friction map (and, on MuJoCo, the ground's relief).
        contact: the wheel-terrain contact parameters.
        disturbance: the slip velocities over the run.
        duration: the run length [s]; the disturbance's instants are fractions of it.
        control_period: how long the world holds an input (zero-order hold) [s].

    Raises:
        ScenarioError: a part of the wrong type, or a duration or control period that is not a
            finite number > 0 (the message names the field and the value).
    """

    terrain: Terrain = field(default_factory=Terrain)
    contact: ContactParams = field(default_factory=ContactParams)
    disturbance: SpeedDisturbance = field(default_factory=lambda: SpeedDisturbance(enabled=False))
    duration: float = 60.0
    control_period: float = 0.05

    def __post_init__(self) -> None:
        for name, kind in _PARTS.items():
            value = getattr(self, name)
            if not isinstance(value, kind):
                raise ScenarioError(f"world setup: {name} needs a {kind.__name__}, got {type(value).__name__}")
        for name in ("duration", "control_period"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value > 0)
            ):
                raise ScenarioError(f"world setup: {name} must be a finite number > 0 s, got {value!r}")
            object.__setattr__(self, name, float(value))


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

    robot: Robot
    duration: float
    control_period: float

    def reset(self, q0: np.ndarray, v0: np.ndarray | None = None) -> Measurement:
        """Put the robot at ``q0`` (velocity ``v0``, default rest) at t = 0; the measurement.

        Returns:
            The measurement at t = 0.
        """
        ...

    def advance(self, u: np.ndarray) -> Measurement:
        """Hold ``u = [tau_b, F_b, arm torques]`` for one control period; the next measurement.

        Returns:
            The measurement at the end of the period.
        """
        ...

    def record(self) -> dict[str, np.ndarray]:
        """What the last period was for the run's record: ``slip`` (linear [m/s] along the
        heading, angular [rad/s]) applied at its start and ``mu`` under wheels fl, fr, rl, rr
        (NaN where the world has no such notion).

        Returns:
            ``slip`` (2,) and ``mu`` (4,), and what else the world records.
        """
        ...

    def describe(self) -> dict:
        """The world for the run's metadata: ``engine``, ``disturbance_step_times`` [s], and any
        engine facts (e.g. ``codegen``).

        Returns:
            The description, TOML- and JSON-able.
        """
        ...

    def model_files(self) -> dict[str, str]:
        """Files that describe the world's model, for the run folder: name -> text (may be empty).

        Returns:
            File name -> text.
        """
        ...
