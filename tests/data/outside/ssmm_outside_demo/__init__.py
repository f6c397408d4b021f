"""A controller package outside ssmm_pin, as a user writes one: a PD controller with feedforward,
its frozen parameters dataclass with the knobs ``ssmm-pin tune`` searches, and its factory. The
folder beside it, ``ssmm_outside_demo-0.1.dist-info``, registers the factory under the entry
point group ``ssmm_pin.controllers`` as ``pd`` (what ``pip install`` of a package with that entry
point writes)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ssmm_pin.control import Command, Controller, tracking_errors
from ssmm_pin.studies.tuning import Knob


@dataclass(frozen=True)
class PdParams:
    """Gains of the PD loops: heading [N m/rad, N m s/rad], along-track [N/m, N s/m], arm joints
    [N m/rad, N m s/rad], and the heading correction per metre of cross-track error [rad/m]."""

    knobs: ClassVar[tuple] = (
        Knob("kp_along", "kp_along", None, "base", 5.0, 500.0, "N/m"),
        Knob("kp_heading", "kp_heading", None, "base", 3.0, 300.0, "N m/rad"),
        Knob("kp_arm", "kp_arm", None, "arm", 1.0, 100.0, "N m/rad"),
    )

    kp_heading: float = 30.0
    kd_heading: float = 8.0
    kp_along: float = 40.0
    kd_along: float = 30.0
    kp_arm: float = 8.0
    kd_arm: float = 1.5
    cross_to_heading: float = 0.6

    def __post_init__(self):
        for name, value in vars(self).items():
            if not value >= 0:
                raise ValueError(f"PdParams.{name}: needs a gain >= 0, got {value}")


class PdController(Controller):
    """PD loops on the heading, the along-track error and each arm joint, with the friction and
    gravity the reference needs fed forward."""

    name = "pd"

    def __init__(self, robot, period: float, params: PdParams):
        super().__init__(robot)
        self.period, self.params = period, params

    def reset(self) -> None:
        pass

    def step(self, t, measurement, reference) -> Command:
        p, r = self.params, self.robot
        ref = reference.sample([t])
        e = tracking_errors(r, measurement.q, measurement.v, ref)
        err = np.concatenate(
            [[e["yaw"][0] + np.clip(p.cross_to_heading * e["cross"][0], -0.6, 0.6), e["along"][0]], e["arm"]]
        )
        rate = np.concatenate([[e["w"][0], e["v"][0]], e["arm_v"]])
        kp = np.array([p.kp_heading, p.kp_along] + [p.kp_arm] * r.n_arm)
        kd = np.array([p.kd_heading, p.kd_along] + [p.kd_arm] * r.n_arm)
        ff = np.zeros(r.nu)
        ff[0] = r.damping[r.joint("base_yaw").idx_v] * ref["w"][0]
        ff[1] = r.damping[r.joint("base_x").idx_v] * ref["v"][0]
        ff[2:] = r.gravity(r.with_arm(measurement.q, ref["arm"][0]))[r.arm_idx_v]
        u = self.saturate(ff + kp * err + kd * rate)
        return Command(u_n=u, u_c=np.zeros_like(u), u=u)


def pd(robot, period: float, params: PdParams) -> PdController:
    """The factory ssmm_pin calls: ``pd(robot, period, params)``."""
    return PdController(robot, period, params)


def hold(robot, period: float) -> Controller:
    """A factory without parameters: a controller that commands nothing."""

    class Hold(Controller):
        def reset(self) -> None:
            pass

        def step(self, t, measurement, reference) -> Command:
            u = np.zeros(robot.nu)
            return Command(u_n=u, u_c=u, u=u)

    return Hold(robot)


def broken(robot, period: float) -> Controller:
    """A factory that fails."""
    raise RuntimeError("the gain schedule file is missing")
