"""PID baseline: one loop per channel, with anti-windup and a filtered derivative.

Channels: forward force ``F_b`` from the along-track error, yaw torque ``tau_b`` from the heading
error plus a cross-track correction (the heading is steered towards the path), and one loop per
arm joint. Each has feed-forward of the nominal friction/gravity the reference needs.

Gains: the defaults of :class:`PidGains` are hand-placed; the gains a scenario runs with are
its world's, from the project's one tuning procedure (:mod:`ssmm_pin.studies.tuning`) on
random disturbed and mismatched training conditions. The integrator is clamped when the output
saturates (conditional integration).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ssmm_pin.control.base import Command, Controller, StepStats, check_gains, tracking_errors


@dataclass(frozen=True)
class PidGains:
    """Gains (kp, ki, kd) per channel: base along-track [N/m, N/(m s), N s/m], heading [N m/rad,
    N m/(rad s), N m s/rad], arm joints [same as heading]. The defaults are hand-placed (pole
    placement on the base mass, yaw inertia and joint inertia; the shipped ``hand-tuned`` gains
    file holds the same values) and are where ``ssmm-pin tune`` starts; a scenario starts from
    its world's tuned gains instead (``tuned-pinocchio``, ``tuned-mujoco``)."""

    along: tuple[float, float, float] = (40.0, 4.0, 30.0)
    heading: tuple[float, float, float] = (30.0, 5.0, 8.0)
    cross_to_heading: float = 0.6  # rad of heading correction per metre of cross-track error
    cross_heading_max: float = 0.6  # [rad]
    arm: tuple[float, float, float] = (8.0, 2.0, 1.5)
    derivative_filter: float = 0.02  # time constant of the derivative filter [s]
    integral_limit: float = 5.0  # |integral state| bound [error unit * s]

    def __post_init__(self):
        for name in ("along", "heading", "arm"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        check_gains(self, {"along": 3, "heading": 3, "arm": 3}, positive=("cross_heading_max", "integral_limit"))


class PidController(Controller):
    """Independent PID loops (see module docstring)."""

    name = "pid"
    period: float = 0.05

    def __init__(self, robot, gains: PidGains = PidGains(), period: float = 0.05):
        super().__init__(robot)
        self.gains = gains
        self.period = period
        self.reset()

    def reset(self) -> None:
        n = 2 + self.robot.n_arm
        self._integral = np.zeros(n)
        self._deriv = np.zeros(n)
        self._prev_err = None
        self.restart_clock()

    def step(self, t, measurement, reference) -> Command:
        with self.stepping(t, measurement):
            g, r = self.gains, self.robot
            ref = reference.sample([t])
            e = tracking_errors(r, measurement.q, measurement.v, ref)
            heading_err = e["yaw"][0] + np.clip(
                g.cross_to_heading * e["cross"][0], -g.cross_heading_max, g.cross_heading_max
            )
            err = np.concatenate([[heading_err, e["along"][0]], e["arm"]])
            rate = np.concatenate([[e["w"][0], e["v"][0]], e["arm_v"]])
            a = self.period / (g.derivative_filter + self.period)
            self._deriv = (1 - a) * self._deriv + a * rate
            kp = np.array([g.heading[0], g.along[0]] + [g.arm[0]] * r.n_arm)
            ki = np.array([g.heading[1], g.along[1]] + [g.arm[1]] * r.n_arm)
            kd = np.array([g.heading[2], g.along[2]] + [g.arm[2]] * r.n_arm)
            q_ref = r.with_arm(measurement.q, ref["arm"][0])
            ff = np.zeros(r.nu)
            ff[0] = r.damping[r.joint("base_yaw").idx_v] * ref["w"][0]
            ff[1] = r.damping[r.joint("base_x").idx_v] * ref["v"][0]
            ff[2:] = r.gravity(q_ref)[r.arm_idx_v]
            u_free = ff + kp * err + ki * self._integral + kd * self._deriv
            u = self.saturate(u_free)
            # Conditional integration: integrate only the channels that are not saturated.
            free = np.abs(u_free) < self.u_max
            self._integral = np.clip(self._integral + free * err * self.period, -g.integral_limit, g.integral_limit)
            return Command(u_n=u, u_c=np.zeros_like(u), u=u, stats=StepStats())
