"""The peers' side: exactly our OCP as Crocoddyl action models in Python (our RK4 substeps, the
stage cost at the interval's first state), one per shooting interval."""

from __future__ import annotations

import time

import crocoddyl
import numpy as np
from side_model import LIMIT_PENALTY, Buffered, Rk4, RobotDynamics  # next to this file


class IntervalData(crocoddyl.ActionDataAbstract):
    def __init__(self, model):
        super().__init__(model)
        self.points = None  # the ODE's evaluation points of the last calc, at (x, u) = self.at
        self.at = None


class ShootingInterval(crocoddyl.ActionModelAbstract):
    """One shooting interval of our OCP (or, ``terminal``, the terminal cost) as a Crocoddyl
    action model: the RK4 step of the prediction model, the Gauss-Newton stage cost, the input
    bounds (``u_lb``, ``u_ub``) and, with ``constrained``, the input bounds and the arm's joint
    limits at the interval's first state as inequality constraints ``g`` (CSQP); without, those
    limits as a quadratic penalty (``LIMIT_PENALTY``; zero within them). ``limits``: whether this
    node's state is bounded (every node but the first, whose state is the measurement)."""

    def __init__(self, dyn: RobotDynamics, spec: dict, terminal: bool, constrained: bool, limits: bool):
        self.dyn, self.terminal, self.constrained, self.limits = dyn, terminal, constrained, limits
        lim = spec["limits"]
        self.lim_q, self.lim_v = np.asarray(lim["idx_q"], dtype=int), np.asarray(lim["idx_v"], dtype=int)
        self.q_lo, self.q_hi = np.asarray(lim["lower"], dtype=float), np.asarray(lim["upper"], dtype=float)
        nl = self.lim_q.size if limits else 0
        nu = dyn.nu
        ng = (0 if terminal else nu) + nl if constrained else 0
        state = crocoddyl.StateMultibody(dyn.model)
        if terminal:
            super().__init__(state, nu, 1, 0, 0, ng, 0)
        else:
            super().__init__(state, nu, 1, ng, 0, 0, 0)
        self.u_max = np.asarray(spec["u_max"], dtype=float)
        self.u_lb, self.u_ub = -self.u_max, self.u_max
        if constrained:
            lo = np.concatenate([[] if terminal else -self.u_max, self.q_lo if limits else []])
            hi = np.concatenate([[] if terminal else self.u_max, self.q_hi if limits else []])
            self.g_lb, self.g_ub = lo, hi
        self.wu = np.asarray(spec["input_weights"], dtype=float)
        self.residual = Buffered("peer_terminal" if terminal else "peer_stage", spec["library"])  # (x, ref) -> (r, J)
        self.rk4 = Rk4(dyn, spec["dt"] / spec["substeps"], spec["substeps"])
        self.ref = np.zeros(spec["nref"])
        self.uref = np.zeros(nu)

    def createData(self):
        return IntervalData(self)

    def _cost(self, data, x, u, derivatives: bool):
        r, J = self.residual(x, self.ref)
        cost = 0.5 * r @ r
        if derivatives:
            data.Lx[:] = J.T @ r
            data.Lxx[:, :] = J.T @ J
        if self.limits and not self.constrained:
            qa = x[self.lim_q]
            over = np.maximum(qa - self.q_hi, 0.0) - np.maximum(self.q_lo - qa, 0.0)
            cost += 0.5 * LIMIT_PENALTY * over @ over
            if derivatives:
                data.Lx[self.lim_v] += LIMIT_PENALTY * over
                data.Lxx[self.lim_v, self.lim_v] += LIMIT_PENALTY * (over != 0)
        if u is not None:
            e = self.wu * (u - self.uref)
            cost += 0.5 * e @ e
            if derivatives:
                data.Lu[:] = self.wu * e
                data.Luu[:, :] = np.diag(self.wu**2)
        return cost

    def _constraints(self, data, x, u, derivatives: bool):
        if not self.constrained:
            return
        parts = [] if self.terminal else [u]
        if self.limits:
            parts.append(x[self.lim_q])
        data.g[:] = np.concatenate(parts)
        if derivatives:
            data.Gx[:, :] = 0.0
            row = 0
            if not self.terminal:
                data.Gu[:, :] = 0.0
                data.Gu[: self.dyn.nu, :] = np.eye(self.dyn.nu)
                row = self.dyn.nu
            if self.limits:
                data.Gx[row + np.arange(self.lim_v.size), self.lim_v] = 1.0

    def calc(self, data, x, u=None):
        start = time.perf_counter()
        if self.terminal or u is None:
            data.cost = self._cost(data, x, None, False)
            data.xnext[:] = x
            if self.terminal:
                self._constraints(data, x, None, False)
        else:
            data.xnext[:], data.points = self.rk4.stage_points(x, u)
            data.at = (x.copy(), u.copy())
            data.cost = self._cost(data, x, u, False)
            self._constraints(data, x, u, False)
        self.dyn.model_time += time.perf_counter() - start

    def calcDiff(self, data, x, u=None):
        start = time.perf_counter()
        if self.terminal or u is None:
            self._cost(data, x, None, True)
            if self.terminal:
                self._constraints(data, x, None, True)
        else:
            if data.points is None or not (np.array_equal(data.at[0], x) and np.array_equal(data.at[1], u)):
                data.xnext[:], data.points = self.rk4.stage_points(x, u)
                data.at = (x.copy(), u.copy())
            data.Fx[:, :], data.Fu[:, :] = self.rk4.jacobians(data.points, u)
            self._cost(data, x, u, True)
            self._constraints(data, x, u, True)
        self.dyn.model_time += time.perf_counter() - start


class ExactHorizon:
    """The OCP on :class:`ShootingInterval` s: exactly ours (our RK4 substeps, the stage cost at
    the interval's first state), every model evaluation in Python."""

    def __init__(self, dyn: RobotDynamics, spec: dict, constrained: bool):
        self.N = spec["horizon"]
        running = [ShootingInterval(dyn, spec, False, constrained, k > 0) for k in range(self.N)]
        terminal = ShootingInterval(dyn, spec, True, constrained, True)
        self.problem = crocoddyl.ShootingProblem(np.zeros(dyn.nq + dyn.nv), running, terminal)
        self.rk4 = running[0].rk4

    def set_references(self, x0, rows, urefs) -> None:
        self.problem.x0 = x0
        for k, m in enumerate(self.problem.runningModels):
            m.ref, m.uref = rows[k], urefs[k]
        self.problem.terminalModel.ref = rows[self.N]

    def predict(self, x, u):
        return self.rk4.stage_points(x, u)[0]
