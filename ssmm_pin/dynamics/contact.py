"""Wheel-terrain contact of a four-wheel skid-steer base, as CasADi expressions: the law our plant
integrates, whose side tractions drive the MuJoCo world's wheels, and whose resistance the
prediction model predicts with (:mod:`ssmm_pin.dynamics.prediction`).

Per wheel ``i`` (contact frame ``wheel_<i>_contact`` of the URDF, rigidly on the base):

- normal load ``N_i`` from the static weight distribution of the whole robot, using where the
  robot's centre of mass is (the arm moves it): ``N_i = m g (1/2 + s_x c_x / L) (1/2 + s_y c_y / W)``
  with ``(c_x, c_y)`` the CoM in the base frame, ``L``/``W`` wheelbase/track, ``s = +-1``;
- commanded traction along the wheel: the base command becomes left/right side tractions
  (:func:`side_tractions`), split evenly between a side's wheels;
- rolling resistance ``-c_rr N_i tanh(v_long / v_eps)`` and lateral friction
  ``-mu N_i tanh(v_lat / v_eps)``: smooth through zero velocity, so a robot at rest with no input
  feels no force (no creep). The lateral skidding of the wheels when the base turns is what makes
  turning cost yaw torque, more on grippier ground;
- friction circle: the in-plane force ``f`` is bounded by ``mu N_i`` with the smooth saturation
  ``f * mu N tanh(|f| / (mu N)) / |f|``.

The forces act on the robot as generalized forces ``J_i^T f_i`` through Pinocchio's contact-frame
Jacobians (``frames_jacobian``); nothing here writes the base equations by hand.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ssmm_pin.errors import ScenarioError

if TYPE_CHECKING:
    from ssmm_pin.dynamics.parametric import ParametricDynamics
    from ssmm_pin.dynamics.symbolic import SymbolicDynamics
    from ssmm_pin.model.robot import Robot

WHEELS = ("fl", "fr", "rl", "rr")


@dataclass(frozen=True)
class ContactParams:
    """Parameters of the wheel-terrain contact.

    Attributes:
        rolling_resistance: coefficient ``c_rr`` (dimensionless, force per normal load).
        v_eps: smoothing velocity of the friction laws [m/s].
    """

    rolling_resistance: float = 0.01
    v_eps: float = 0.02

    def __post_init__(self) -> None:
        if not (self.rolling_resistance >= 0):
            raise ScenarioError(f"contact.rolling_resistance must be >= 0, got {self.rolling_resistance}")
        if not (self.v_eps > 0):
            raise ScenarioError(f"contact.v_eps must be > 0 m/s, got {self.v_eps}")


def side_tractions(tau_b: float | ca.SX, F_b: float | ca.SX, track: float) -> tuple:
    """The skid-steer relation: the left and right side tractions [N] of the base command
    ``tau_b`` [N m], ``F_b`` [N] on a base of track ``W`` [m]: ``F_L = F_b/2 - tau_b/W``,
    ``F_R = F_b/2 + tau_b/W`` (floats or CasADi expressions)."""
    return F_b / 2 - tau_b / track, F_b / 2 + tau_b / track


def _smooth_norm(x: ca.SX, y: ca.SX, eps: float = 1e-9) -> ca.SX:
    return ca.sqrt(x * x + y * y + eps * eps)


class WheelContactModel:
    """Builds the contact forces of the four wheels for a :class:`~ssmm_pin.model.Robot`."""

    def __init__(self, robot: Robot, params: ContactParams = ContactParams()):
        self.robot = robot
        self.params = params
        self.frame_ids = [robot.frame_id(f"wheel_{w}_contact") for w in WHEELS]
        q0 = robot.configuration()
        base = robot.frame_position(q0, "base_link")
        pts = np.array([robot.frame_position(q0, f"wheel_{w}_contact") - base for w in WHEELS])
        self.wheel_xy = pts[:, :2]  # in the base frame [m]
        self.wheelbase = float(pts[:, 0].max() - pts[:, 0].min())
        self.track = float(pts[:, 1].max() - pts[:, 1].min())
        self.sign_x = np.sign(pts[:, 0])
        self.sign_y = np.sign(pts[:, 1])

    def normal_loads(self, sym: SymbolicDynamics | ParametricDynamics, q: ca.SX) -> ca.SX:
        """Normal load of each wheel [N] (CasADi, 4 entries) from the CoM position."""
        r = self.robot
        com = sym.center_of_mass(q)
        jx, jy = r.joint("base_x"), r.joint("base_y")
        c, s = r.heading(q)
        dx, dy = com[0] - q[jx.idx_q], com[1] - q[jy.idx_q]
        cx, cy = c * dx + s * dy, -s * dx + c * dy  # CoM in the base frame
        weight = sym.total_mass * float(-r.model.gravity.linear[2])
        loads = []
        for i in range(4):
            fx = 0.5 + self.sign_x[i] * cx / self.wheelbase
            fy = 0.5 + self.sign_y[i] * cy / self.track
            loads.append(weight * ca.fmax(fx, 0.0) * ca.fmax(fy, 0.0))
        return ca.vertcat(*loads)

    def _wheels(self, sym: SymbolicDynamics | ParametricDynamics, q: ca.SX, v: ca.SX) -> tuple:
        """Per wheel (Jacobian rows of its world x, y velocity, v_long, v_lat); the base's heading
        and lateral directions; the normal loads; a zero generalized-force vector of q's type."""
        r = self.robot
        c, s = r.heading(q)
        heading, lateral = ca.vertcat(c, s), ca.vertcat(-s, c)
        J = sym.frames_jacobian(q)
        loads = self.normal_loads(sym, q)
        wheels = []
        for fid in self.frame_ids:
            Ji = J[6 * fid : 6 * fid + 2, :]  # world x, y rows of the linear part
            vc = ca.mtimes(Ji, v)
            wheels.append((Ji, ca.dot(vc, heading), ca.dot(vc, lateral)))
        zero = ca.SX.zeros(r.nv) if isinstance(q, ca.SX) else ca.MX.zeros(r.nv)
        return wheels, heading, lateral, loads, zero

    def resistance_forces(
        self,
        sym: SymbolicDynamics | ParametricDynamics,
        q: ca.SX,
        v: ca.SX,
        mu: float,
        rolling_resistance: float,
        v_eps: float,
    ) -> ca.SX:
        """Generalized resistive forces of the ground alone (nv, CasADi): rolling resistance and
        lateral friction of each wheel with smoothing ``v_eps`` [m/s], no friction circle, one
        friction coefficient ``mu`` for every wheel. What a prediction model can know of the
        contact (see :mod:`ssmm_pin.dynamics.prediction`)."""
        wheels, heading, lateral, loads, tau = self._wheels(sym, q, v)
        for i, (Ji, v_long, v_lat) in enumerate(wheels):
            f = -loads[i] * (
                rolling_resistance * ca.tanh(v_long / v_eps) * heading + mu * ca.tanh(v_lat / v_eps) * lateral
            )
            tau = tau + ca.mtimes(Ji.T, f)
        return tau

    def generalized_forces(
        self, sym: SymbolicDynamics | ParametricDynamics, q: ca.SX, v: ca.SX, u: ca.SX, mu: ca.SX
    ) -> tuple[ca.SX, ca.SX, ca.SX]:
        """Contact forces on the robot.

        Args:
            sym: the robot's :class:`~ssmm_pin.dynamics.SymbolicDynamics`.
            q, v: configuration and velocity relative to the ground (CasADi).
            u: the paper's input ``[tau_b, F_b, ...]`` (CasADi).
            mu: friction coefficient under each wheel (CasADi, 4 entries).

        Returns:
            ``(tau_contact, power_traction, loads)``: generalized contact forces (nv), the power
            the drives deliver through the ground [W], the normal loads [N].
        """
        p = self.params
        wheels, heading, lateral, loads, tau = self._wheels(sym, q, v)
        left, right = side_tractions(u[0], u[1], self.track)
        side = {1.0: left, -1.0: right}
        power_traction = 0
        for i, (Ji, v_long, v_lat) in enumerate(wheels):
            muN = mu[i] * loads[i] + 1e-9
            f_trac = side[float(self.sign_y[i])] / 2
            f_long = f_trac - p.rolling_resistance * loads[i] * ca.tanh(v_long / p.v_eps)
            f_lat = -muN * ca.tanh(v_lat / p.v_eps)
            norm = _smooth_norm(f_long, f_lat)
            scale = muN * ca.tanh(norm / muN) / norm
            f = scale * (f_long * heading + f_lat * lateral)
            tau = tau + ca.mtimes(Ji.T, f)
            power_traction = power_traction + scale * f_trac * v_long
        return tau, power_traction, loads
