"""The MuJoCo world's own settings."""

from __future__ import annotations

from dataclasses import dataclass

from ssmm_pin.errors import ScenarioError


@dataclass(frozen=True)
class MujocoParams:
    """The MuJoCo world's own settings (the scenario's ``[plant]`` section, ``mujoco_*`` keys).

    Attributes:
        timestep: MuJoCo's time step [s]; a divisor of the control period.
        wheel_mass: mass of each wheel [kg], taken out of the base's mass.
        impratio: ratio of frictional to normal constraint impedance (MuJoCo's ``impratio``).
        settle_time: at reset, how long the robot settles onto the ground with its arm held [s].
        tyre_stiffness: vertical stiffness of each tyre [N/m] (a preloaded slide joint under the
            wheel; 0: rigid wheels). A rigid four-wheel chassis rocks on three wheels on bumps.
        tyre_damping: the tyre's vertical damping [N s/m].
        wheel_rated_speed, wheel_max_speed: the wheel drives' torque-speed curve
            (:func:`~ssmm_pin.plant.mujoco.drive_torque`) [rad/s]: 20 and 40, i.e. 2 and 4 m/s
            at the rim, 4-8x the paper's 0.5 m/s.
        drive_period: how often the drives update their torque from the wheels' speed [s]
            (2 ms: a 500 Hz current loop; each update is one C call of MuJoCo's steps).
    """

    timestep: float = 0.001
    wheel_mass: float = 0.5
    impratio: float = 10.0
    settle_time: float = 0.3
    tyre_stiffness: float = 4000.0
    tyre_damping: float = 120.0
    wheel_rated_speed: float = 20.0
    wheel_max_speed: float = 40.0
    drive_period: float = 0.002

    def __post_init__(self) -> None:
        if not (0 < self.timestep <= 0.01):
            raise ScenarioError(f"plant.mujoco_timestep: needs 0 < dt <= 0.01 s, got {self.timestep}")
        if not (self.wheel_mass > 0):
            raise ScenarioError(f"plant.wheel_mass: needs > 0 kg, got {self.wheel_mass}")
        if not (self.impratio >= 1):
            raise ScenarioError(f"plant.mujoco_impratio: needs >= 1, got {self.impratio}")
        if not (self.tyre_stiffness >= 0 and self.tyre_damping >= 0):
            raise ScenarioError(
                f"plant.tyre_stiffness ({self.tyre_stiffness} N/m) and plant.tyre_damping "
                f"({self.tyre_damping} N s/m): need >= 0"
            )
        if not (0 < self.wheel_rated_speed < self.wheel_max_speed):
            raise ScenarioError(
                f"plant.wheel_rated_speed ({self.wheel_rated_speed}) and plant.wheel_max_speed "
                f"({self.wheel_max_speed}): need 0 < rated < max [rad/s]"
            )
        if not (0 < self.drive_period <= 0.01):
            raise ScenarioError(f"plant.drive_period: needs 0 < period <= 0.01 s, got {self.drive_period}")
        if not (self.settle_time >= 0):
            raise ScenarioError(f"plant.settle_time: needs >= 0 s, got {self.settle_time}")
