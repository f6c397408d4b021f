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
on the configuration manifold (Pinocchio's ``integrate``). The model's parameters (masses, centres
of mass, inertias, joint placements, armature, b1..b5) are an input ``theta`` of every function,
so that one generated code serves every mismatched or sampled model of a structure.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ssmm_pin.dynamics.parametric import ParametricDynamics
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
    """Symbolic and numeric prediction model of one robot (see module docstring).

    Its functions take the model's parameters ``theta`` as their last input
    (:class:`~ssmm_pin.dynamics.parametric.ParametricDynamics`): they, and the code generated
    from them, depend on the robot's structure only. A mismatched robot of the same structure
    gives the same functions and another :attr:`theta_value`.

    Attributes:
        sym: the :class:`~ssmm_pin.dynamics.parametric.ParametricDynamics` of the structure.
        theta: the parameters' SX symbol; theta_value: the robot's values of it.
        nx: state size (nq + nv).
        ode: ``(x, u, theta) -> xdot``; step: ``(x, u, theta) -> x_next`` (``dt``);
        resistance: ``(x, theta) -> tau``: the generalized forces friction and ground oppose;
        storage: ``(x, theta) -> V`` [J] (kinetic plus potential energy);
        supply: ``(x, u) -> v^T B(q) u`` [W].
    """

    def __init__(self, robot, params: NominalModelParams = NominalModelParams()):
        self.robot = robot
        self.params = params
        sym = ParametricDynamics.for_robot(robot)
        self.sym, self.theta = sym, sym.theta
        self.theta_value = sym.values(robot)
        th = self.theta
        nq, nv, nu = robot.nq, robot.nv, robot.nu
        self.nx = nq + nv
        x, u = ca.SX.sym("x", self.nx), ca.SX.sym("u", nu)
        q, v = x[:nq], x[nq:]
        c, s = robot.heading(q)
        ix, iy = robot.joint("base_x").idx_v, robot.joint("base_y").idx_v
        v_lat = -s * v[ix] + c * v[iy]
        passive = -sym.damping * v
        passive[ix] -= params.lateral_damping * v_lat * (-s)
        passive[iy] -= params.lateral_damping * v_lat * c
        if params.ground_mu is not None:
            from ssmm_pin.plant.contact import WheelContactModel  # the plant's law, nominal ground

            passive += WheelContactModel(robot).resistance_forces(
                sym, q, v, params.ground_mu, params.rolling_resistance, params.friction_v_eps
            )
        self.resistance = ca.Function("nominal_resistance", [x, th], [-passive], ["x", "theta"], ["tau"])
        # The nominal ground is flat and uniform: the dynamics do not depend on where the base is.
        # Evaluated at the base's (x, y) = 0, the graph loses that (numerically null) dependence:
        # 12 % fewer operations in the ODE, 24 % in its Jacobian, whose zero columns become
        # structural (measured with casadi's n_instructions).
        q0 = ca.vertcat(q)
        q0[robot.joint("base_x").idx_q], q0[robot.joint("base_y").idx_q] = 0, 0
        passive0 = ca.substitute(passive, q, q0)
        tau = ca.mtimes(sym.input_map(q0), u) + passive0
        a = sym.aba(q0, v, tau)
        self.ode = ca.Function("nominal_ode", [x, u, th], [ca.vertcat(v, a)], ["x", "u", "theta"], ["xdot"])

        # The step calls the ODE (MX calls of the SX function) instead of inlining it 4 x substeps
        # times: generated code and its Jacobian then hold one copy of the dynamics.
        h = params.dt / params.substeps
        X, U, TH = ca.MX.sym("x", self.nx), ca.MX.sym("u", nu), ca.MX.sym("theta", th.numel())
        xk = X
        for _ in range(params.substeps):
            xk = self._rk4(xk, U, TH, h)
        self.step = ca.Function("nominal_step", [X, U, TH], [xk], ["x", "u", "theta"], ["x_next"])
        V = sym.kinetic_energy(q, v) + sym.potential_energy(q)
        self.storage = ca.Function("storage", [x, th], [V], ["x", "theta"], ["V"])
        self.supply = ca.Function("supply", [x, u], [ca.dot(v, ca.mtimes(sym.input_map(q), u))], ["x", "u"], ["power"])

    def _rk4(self, x, u, th, h):
        nq = self.robot.nq
        integ = self.sym.integrate

        def moved(xx, d, scale):
            return ca.vertcat(integ(xx[:nq], scale * d[: self.robot.nv]), xx[nq:] + scale * d[self.robot.nv :])

        k1 = self.ode(x, u, th)
        k2 = self.ode(moved(x, k1, h / 2), u, th)
        k3 = self.ode(moved(x, k2, h / 2), u, th)
        k4 = self.ode(moved(x, k3, h), u, th)
        return moved(x, (k1 + 2 * k2 + 2 * k3 + k4) / 6, h)

    def state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``x = [q, v]``."""
        return np.concatenate([q, v])

    def simulate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One numeric step of ``dt`` at the robot's parameters."""
        return np.asarray(self.step(x, u, self.theta_value)).ravel()

    def resistance_at(self, x: np.ndarray) -> np.ndarray:
        """The resistance at the robot's parameters [N, N m] (numeric)."""
        return np.asarray(self.resistance(x, self.theta_value)).ravel()
