"""The nominal model: what a controller believes about the SSMM.

Eq. 7 of the paper on Pinocchio's symbolic ABA, with the viscous friction ``b1..b5`` of the URDF
and the wheel-terrain interaction the controller can know (section 4: "integrated into the
prediction model"): the plant's contact law (:meth:`~ssmm_pin.plant.contact.WheelContactModel.
resistance_forces`: rolling resistance and the lateral friction that resists turning) on the
nominal ground ``ground_mu``, smoothed over ``friction_v_eps`` (the plant's 0.02 m/s would make
the prediction too stiff for RK4 at 25 ms), without the friction circle; plus the wheels'
lateral grip as a viscous force ``-c_lat v_lat`` at the base (the skid-steer's "no side slip").
Unknown to it: patches of other ground, slip disturbances, the friction limit.

State ``x = [q, v]`` (size nq + nv); ``step`` advances it by ``dt`` with ``substeps`` RK4 steps
on the configuration manifold (Pinocchio's ``integrate``).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ssmm_pin.errors import SsmmError

#: Lateral damping of the idealised contact [N s/m].
DEFAULT_LATERAL_DAMPING = 200.0


@dataclass(frozen=True)
class NominalModelParams:
    """``dt`` [s] of one prediction step, RK4 ``substeps`` per step, ``lateral_damping`` [N s/m];
    the nominal ground: ``ground_mu`` (friction coefficient, None: no wheel-terrain resistance),
    ``rolling_resistance`` (force per normal load), ``friction_v_eps`` [m/s]."""

    dt: float = 0.05
    substeps: int = 2
    lateral_damping: float = DEFAULT_LATERAL_DAMPING
    ground_mu: float | None = 0.7
    rolling_resistance: float = 0.01
    friction_v_eps: float = 0.5

    def __post_init__(self):
        if self.ground_mu is not None and not (
            self.ground_mu > 0 and self.friction_v_eps > 0 and self.rolling_resistance >= 0
        ):
            raise SsmmError(
                f"nominal model: need ground_mu > 0, friction_v_eps > 0 m/s, rolling_resistance >= 0; got {self}"
            )
        if not (self.dt > 0 and self.substeps >= 1 and self.lateral_damping >= 0):
            raise SsmmError(f"nominal model: need dt > 0 s, substeps >= 1, lateral_damping >= 0; got {self}")


class NominalModel:
    """Symbolic and numeric prediction model of one robot (see module docstring)."""

    def __init__(self, robot, params: NominalModelParams = NominalModelParams()):
        self.robot = robot
        self.params = params
        sym = robot.symbolic()
        self.sym = sym
        nq, nv, nu = robot.nq, robot.nv, robot.nu
        self.nx = nq + nv
        x, u = ca.SX.sym("x", self.nx), ca.SX.sym("u", nu)
        q, v = x[:nq], x[nq:]
        jyaw = robot.joint("base_yaw")
        c, s = q[jyaw.idx_q], q[jyaw.idx_q + 1]
        ix, iy = robot.joint("base_x").idx_v, robot.joint("base_y").idx_v
        v_lat = -s * v[ix] + c * v[iy]
        passive = -ca.mtimes(ca.diag(ca.DM(robot.damping)), v)
        passive[ix] -= params.lateral_damping * v_lat * (-s)
        passive[iy] -= params.lateral_damping * v_lat * c
        if params.ground_mu is not None:
            from ssmm_pin.plant.contact import WheelContactModel  # the plant's law, nominal ground

            passive += WheelContactModel(robot).resistance_forces(
                sym, q, v, params.ground_mu, params.rolling_resistance, params.friction_v_eps
            )
        #: ``resistance(x) -> tau``: the generalized forces friction and ground oppose to the motion.
        self.resistance = ca.Function("nominal_resistance", [x], [-passive], ["x"], ["tau"])
        # The nominal ground is flat and uniform: the dynamics do not depend on where the base is.
        # Evaluated at the base's (x, y) = 0, the graph loses that (numerically null) dependence:
        # 12 % fewer operations in the ODE, 24 % in its Jacobian, whose zero columns become
        # structural (measured with casadi's n_instructions).
        q0 = ca.vertcat(q)
        q0[robot.joint("base_x").idx_q], q0[robot.joint("base_y").idx_q] = 0, 0
        passive0 = ca.substitute(passive, q, q0)
        tau = ca.mtimes(sym.input_map(q0), u) + passive0
        a = sym.aba(q0, v, tau)
        self.ode = ca.Function("nominal_ode", [x, u], [ca.vertcat(v, a)], ["x", "u"], ["xdot"])

        # The step calls the ODE (MX calls of the SX function) instead of inlining it 4 x substeps
        # times: generated code and its Jacobian then hold one copy of the dynamics.
        h = params.dt / params.substeps
        X, U = ca.MX.sym("x", self.nx), ca.MX.sym("u", nu)
        xk = X
        for _ in range(params.substeps):
            xk = self._rk4(xk, U, h)
        self.step = ca.Function("nominal_step", [X, U], [xk], ["x", "u"], ["x_next"])
        V = sym.kinetic_energy(q, v) + sym.potential_energy(q)
        self.storage = ca.Function("storage", [x], [V], ["x"], ["V"])
        self.supply = ca.Function("supply", [x, u], [ca.dot(v, ca.mtimes(sym.input_map(q), u))], ["x", "u"], ["power"])

    def _rk4(self, x, u, h):
        nq = self.robot.nq
        integ = self.sym.integrate

        def moved(xx, d, scale):
            return ca.vertcat(integ(xx[:nq], scale * d[: self.robot.nv]), xx[nq:] + scale * d[self.robot.nv :])

        k1 = self.ode(x, u)
        k2 = self.ode(moved(x, k1, h / 2), u)
        k3 = self.ode(moved(x, k2, h / 2), u)
        k4 = self.ode(moved(x, k3, h), u)
        return moved(x, (k1 + 2 * k2 + 2 * k3 + k4) / 6, h)

    def state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``x = [q, v]``."""
        return np.concatenate([q, v])

    def simulate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One numeric step of ``dt``."""
        return np.asarray(self.step(x, u)).ravel()
