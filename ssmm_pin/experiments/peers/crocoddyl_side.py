"""The peers' side of ``scripts/bench_peers.py``: our OCP in Crocoddyl, solved by its FDDP and
BoxFDDP and by mim-solvers' CSQP.

This file runs in the peers' own virtual environment (:mod:`ssmm_pin.experiments.peers` makes it:
crocoddyl 3.2.1 next to pin 4.1.0 drops gravity from its forward dynamics, so the peers run on
pin 4.0.0), as ``python crocoddyl_side.py``: it imports only NumPy, CasADi, Pinocchio, Crocoddyl
and mim-solvers, never ``ssmm_pin``. It reads requests from stdin and answers on stdout (pickled
dicts, each behind its 8-byte length; see :func:`read_message`).

The model (one Crocoddyl action model per shooting interval, :class:`ShootingInterval`): the
robot from the same URDF (Pinocchio 4.0.0, the same gravity and armature); the forward dynamics
``a = ABA(q, v, B(q) u - r(q, v))`` with Pinocchio's ABA and its analytical derivatives, the
skid-steer input map ``B(q)`` (tau_b about the yaw axis, F_b along the heading, the arm torques on
their joints) as the actuation, and ``r`` our prediction model's resistance (viscous friction,
lateral grip, the smoothed wheel-ground resistance; a CasADi function of ours, exported to a file,
with its Jacobian); ``substeps`` RK4 steps per interval of ``dt``; the stage cost our residuals
(Table 2, exported the same way) at the interval's first state, input residual on ``u - u_ref``.
"""

from __future__ import annotations

import sys
import time
import traceback
from importlib import metadata

import casadi as ca
import crocoddyl
import mim_solvers
import numpy as np
import pinocchio as pin
from protocol import ALGORITHMS, SOLVERS, read_message, write_message  # next to this file

#: Weight of the joint-limit penalty of the solvers without constraints (FDDP, BoxFDDP) [1/rad^2].
LIMIT_PENALTY = 1e4


class Buffered:
    """A compiled CasADi function called on preallocated NumPy buffers (``Function.buffer``):
    a plain call converts every argument and output to a ``DM`` (~80 us here, more than
    Pinocchio's ABA). Returns views of its outputs (dense, column-major), overwritten by the next
    call."""

    def __init__(self, name: str, library: str):
        fn = ca.external(name, library)
        self._buf, self._trigger = fn.buffer()
        self._in = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._out = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buf.set_res(i, memoryview(a))
        self._views = [
            a.reshape(fn.size_out(i), order="F") if fn.size2_out(i) > 1 else a for i, a in enumerate(self._out)
        ]

    def __call__(self, *args):
        for dst, src in zip(self._in, args):
            dst[:] = src
        self._trigger()
        return self._views

    @property
    def outputs(self):
        """The outputs of the last call (views)."""
        return self._views


class RobotDynamics:
    """Pinocchio's model of the robot and the prediction model's forward dynamics on it.

    Args:
        spec: the setup message (``urdf``, ``gravity``, ``armature``, ``indices``, the compiled ``library``).
    """

    def __init__(self, spec: dict):
        model = pin.buildModelFromUrdf(spec["urdf"])
        model.gravity.linear = np.asarray(spec["gravity"], dtype=float)
        model.armature[:] = np.asarray(spec["armature"], dtype=float)
        # Our prediction model has the viscous friction in r(q, v) (its resistance function).
        model.damping[:] = 0.0
        self.model, self.data = model, model.createData()
        self.nq, self.nv = model.nq, model.nv
        idx = spec["indices"]
        self.iyaw_q, self.ix, self.iy, self.iw = idx["yaw_q"], idx["x_v"], idx["y_v"], idx["yaw_v"]
        self.arm_v = np.asarray(idx["arm_v"], dtype=int)
        self.nu = 2 + self.arm_v.size
        self._B = np.zeros((self.nv, self.nu))
        self._B[self.iw, 0] = 1.0
        self._B[self.arm_v, 2 + np.arange(self.arm_v.size)] = 1.0
        self.resistance = Buffered("peer_resistance", spec["library"])  # x -> (r, dr/d[dq, v])
        self.model_time = 0.0  # [s] spent in this class (the Python model), reset by the caller

    def input_map(self, q: np.ndarray) -> np.ndarray:
        """``B(q)`` (nv x nu): tau_b on the yaw, F_b along the heading, the arm torques on their joints."""
        B = self._B.copy()
        B[self.ix, 1], B[self.iy, 1] = q[self.iyaw_q], q[self.iyaw_q + 1]
        return B

    def forces(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``tau = B(q) u - r(q, v)`` [N, N m] (written out: no matrix made, as this runs 8 times
        per interval)."""
        c, s = x[self.iyaw_q], x[self.iyaw_q + 1]
        tau = -self.resistance(x)[0]
        tau[self.iw] += u[0]
        tau[self.ix] += c * u[1]
        tau[self.iy] += s * u[1]
        tau[self.arm_v] += u[2:]
        return tau

    def acceleration(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``ABA(q, v, B(q) u - r(q, v))`` [m/s^2, rad/s^2]."""
        return pin.aba(self.model, self.data, x[: self.nq], x[self.nq :], self.forces(x, u)).copy()

    def forces_derivatives(self, x: np.ndarray, u: np.ndarray):
        """``(tau, dtau/d[dq, v], dtau/du = B(q))`` of ``tau = B(q) u - r(q, v)``."""
        q = x[: self.nq]
        tau = self.forces(x, u)
        dtau = -self.resistance.outputs[1]
        dtau[self.ix, self.iw] -= q[self.iyaw_q + 1] * u[1]  # d(B u)/d yaw: F_b (-sin, cos)
        dtau[self.iy, self.iw] += q[self.iyaw_q] * u[1]
        return tau, dtau, self.input_map(q)

    def acceleration_derivatives(self, x: np.ndarray, u: np.ndarray):
        """``(a, da/d[dq, v], da/du)``: Pinocchio's analytical ABA derivatives plus ``M^-1`` times
        the input map's and the resistance's derivatives."""
        tau, dtau, B = self.forces_derivatives(x, u)
        q, v = x[: self.nq], x[self.nq :]
        da_dq, da_dv, minv = pin.computeABADerivatives(self.model, self.data, q, v, tau)  # minv: full (pin 4)
        Ja = np.hstack([da_dq, da_dv]) + minv @ dtau
        return self.data.ddq.copy(), Ja, minv @ B

    def moved(self, x: np.ndarray, k: np.ndarray, h: float) -> np.ndarray:
        """``x`` moved by ``h k`` (k = [velocity, acceleration]) on the configuration manifold."""
        nq, nv = self.nq, self.nv
        return np.concatenate([pin.integrate(self.model, x[:nq], h * k[:nv]), x[nq:] + h * k[nv:]])


class Rk4:
    """``substeps`` RK4 steps of ``h`` [s] with the input held, and their tangent Jacobians. The
    configuration space (planar base: two prismatic joints and a rotation; one-DoF arm joints) is
    commutative, so moving a state along a tangent step has identity Jacobians."""

    def __init__(self, dyn: RobotDynamics, h: float, substeps: int):
        self.dyn, self.h, self.substeps = dyn, h, substeps

    def stage_points(self, x: np.ndarray, u: np.ndarray):
        """(x_next, the 4 * substeps points the ODE was evaluated at)."""
        dyn, h = self.dyn, self.h
        points = []
        for _ in range(self.substeps):
            ks = []
            for c, base in ((0.0, None), (0.5, 0), (0.5, 1), (1.0, 2)):
                y = x if base is None else dyn.moved(x, ks[base], c * h)
                points.append(y)
                ks.append(np.concatenate([y[dyn.nq :], dyn.acceleration(y, u)]))
            x = dyn.moved(x, (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3]) / 6, h)
        return x, points

    def jacobians(self, points, u: np.ndarray):
        """``(Fx, Fu)`` of the step from the stored ``points`` (tangent coordinates)."""
        dyn, h, nv = self.dyn, self.h, self.dyn.nv
        n = 2 * nv
        eye = np.eye(n)
        Fx, Fu = eye, np.zeros((n, dyn.nu))
        for s in range(self.substeps):
            dks = []  # (dk/dX, dk/du) of each stage
            for i, c in enumerate((0.0, 0.5, 0.5, 1.0)):
                _, Ja, Jau = dyn.acceleration_derivatives(points[4 * s + i], u)
                Jf = np.zeros((n, n))
                Jf[:nv, nv:] = np.eye(nv)
                Jf[nv:] = Ja
                if i == 0:
                    dy_dx, dy_du = eye, np.zeros((n, dyn.nu))
                else:
                    dy_dx, dy_du = eye + c * h * dks[-1][0], c * h * dks[-1][1]
                dk_du = Jf @ dy_du
                dk_du[nv:] += Jau
                dks.append((Jf @ dy_dx, dk_du))
            Ax = eye + h / 6 * (dks[0][0] + 2 * dks[1][0] + 2 * dks[2][0] + dks[3][0])
            Au = h / 6 * (dks[0][1] + 2 * dks[1][1] + 2 * dks[2][1] + dks[3][1])
            Fx, Fu = Ax @ Fx, Ax @ Fu + Au
        return Fx, Fu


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


class SkidSteerActuation(crocoddyl.ActuationModelAbstract):
    """The skid-steer input map with our resistance: ``tau = B(q) u - r(q, v)`` and its
    derivatives (:meth:`RobotDynamics.forces_derivatives`), as Crocoddyl's actuation."""

    def __init__(self, state, dyn: RobotDynamics):
        super().__init__(state, dyn.nu)
        self.dyn = dyn

    def calc(self, data, x, u=None):
        start = time.perf_counter()
        if u is not None:
            data.tau[:] = self.dyn.forces(x, u)
        self.dyn.model_time += time.perf_counter() - start

    def calcDiff(self, data, x, u=None):
        start = time.perf_counter()
        if u is not None:
            _, data.dtau_dx[:, :], data.dtau_du[:, :] = self.dyn.forces_derivatives(x, u)
        self.dyn.model_time += time.perf_counter() - start

    def commands(self, data, x, tau):
        r, _ = self.dyn.resistance(x)
        data.u[:] = np.linalg.lstsq(self.dyn.input_map(x[: self.dyn.nq]), tau + r, rcond=None)[0]

    def torqueTransform(self, data, x, u):
        data.Mtau[:, :] = np.linalg.pinv(self.dyn.input_map(x[: self.dyn.nq]))


class OurResidual(crocoddyl.ResidualModelAbstract):
    """One of our residual functions (``peer_stage`` or ``peer_terminal``: Table 2's weighted
    errors against the reference row ``ref``) times ``scale``, as a Crocoddyl residual."""

    def __init__(self, state, nu: int, dyn: RobotDynamics, fn: Buffered, nr: int, nref: int, scale: float):
        super().__init__(state, nr, nu, True, True, False)
        self.dyn, self.fn, self.scale = dyn, fn, scale
        self.ref = np.zeros(nref)

    def calc(self, data, x, u=None):
        start = time.perf_counter()
        data.r[:] = self.scale * self.fn(x, self.ref)[0]
        self.dyn.model_time += time.perf_counter() - start

    def calcDiff(self, data, x, u=None):
        start = time.perf_counter()
        data.Rx[:, :] = self.scale * self.fn(x, self.ref)[1]
        self.dyn.model_time += time.perf_counter() - start


class JointPositions(crocoddyl.ResidualModelAbstract):
    """The positions of the arm's joints that have limits (``idx_q``, tangent ``idx_v``)."""

    def __init__(self, state, nu: int, idx_q, idx_v):
        super().__init__(state, len(idx_q), nu, True, False, False)
        self.idx_q, self.idx_v = np.asarray(idx_q, dtype=int), np.asarray(idx_v, dtype=int)

    def calc(self, data, x, u=None):
        data.r[:] = x[self.idx_q]

    def calcDiff(self, data, x, u=None):
        data.Rx[:, :] = 0.0
        data.Rx[np.arange(self.idx_q.size), self.idx_v] = 1.0


class CrocoddylHorizon:
    """The OCP as one writes it in Crocoddyl: ``DifferentialActionModelFreeFwdDynamics`` (Pinocchio's
    ABA and derivatives, C++) with :class:`SkidSteerActuation`, integrated by Crocoddyl's RK4, one
    step of ``dt`` per interval (ours: ``substeps``); the costs in the differential model,
    integrated by the RK4 over the interval (ours: at its first state), so their weights are over
    ``dt``; input residual ``u - u_ref`` (``ResidualModelControl``); joint limits as a quadratic
    barrier (FDDP, BoxFDDP) or, ``constrained``, with the input bounds, as constraints (CSQP)."""

    def __init__(self, dyn: RobotDynamics, spec: dict, constrained: bool):
        self.N, dt, nu = spec["horizon"], spec["dt"], dyn.nu
        self.dyn = dyn
        state = crocoddyl.StateMultibody(dyn.model)
        lim = spec["limits"]
        lo, hi = np.asarray(lim["lower"], dtype=float), np.asarray(lim["upper"], dtype=float)
        u_max = np.asarray(spec["u_max"], dtype=float)
        wu2 = np.asarray(spec["input_weights"], dtype=float) ** 2
        self.tracking, self.inputs = [], []

        def interval(k: int, terminal: bool):
            scale = 1.0 if terminal else 1.0 / np.sqrt(dt)
            costs = crocoddyl.CostModelSum(state, nu)
            fn = Buffered("peer_terminal" if terminal else "peer_stage", spec["library"])
            track = OurResidual(
                state, nu, dyn, fn, spec["nr_terminal" if terminal else "nr_stage"], spec["nref"], scale
            )
            costs.addCost("track", crocoddyl.CostModelResidual(state, track), 1.0)
            self.tracking.append(track)
            if not terminal:
                ures = crocoddyl.ResidualModelControl(state, np.zeros(nu))
                act = crocoddyl.ActivationModelWeightedQuad(wu2 / dt)
                costs.addCost("u", crocoddyl.CostModelResidual(state, act, ures), 1.0)
                self.inputs.append(ures)
            constraints = crocoddyl.ConstraintModelManager(state, nu)
            joints = JointPositions(state, nu, lim["idx_q"], lim["idx_v"])
            if k > 0 and len(lim["idx_q"]):
                if constrained:
                    constraints.addConstraint("limits", crocoddyl.ConstraintModelResidual(state, joints, lo, hi))
                else:
                    bar = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(lo, hi))
                    costs.addCost(
                        "limits",
                        crocoddyl.CostModelResidual(state, bar, joints),
                        LIMIT_PENALTY * (1 if terminal else 1 / dt),
                    )
            if constrained and not terminal:
                ctrl = crocoddyl.ResidualModelControl(state, nu)
                constraints.addConstraint("u", crocoddyl.ConstraintModelResidual(state, ctrl, -u_max, u_max, False))
            dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
                state, SkidSteerActuation(state, dyn), costs, constraints
            )
            model = crocoddyl.IntegratedActionModelRK(dam, crocoddyl.RKType.four, 0.0 if terminal else dt)
            model.u_lb, model.u_ub = -u_max, u_max
            return model

        running = [interval(k, False) for k in range(self.N)]
        self.problem = crocoddyl.ShootingProblem(np.zeros(dyn.nq + dyn.nv), running, interval(self.N, True))
        self._model, self._data = running[0], running[0].createData()

    def set_references(self, x0, rows, urefs) -> None:
        self.problem.x0 = x0
        for k, track in enumerate(self.tracking):
            track.ref[:] = rows[k]
        for k, ures in enumerate(self.inputs):
            ures.reference = urefs[k]

    def predict(self, x, u):
        self._model.calc(self._data, x, u)
        return np.array(self._data.xnext)


class PeerController:
    """One peer solver on its own copy of the problem, warm-started by its shifted plan."""

    def __init__(self, name: str, dyn: RobotDynamics, spec: dict):
        model, algorithm = SOLVERS[name]
        kind, constrained, self.max_iter = ALGORITHMS[algorithm]
        self.dyn, self.N, self.nu = dyn, spec["horizon"], dyn.nu
        self.horizon = (ExactHorizon if model == "exact" else CrocoddylHorizon)(dyn, spec, constrained)
        self.problem = self.horizon.problem
        if kind == "fddp":
            self.solver = crocoddyl.SolverFDDP(self.problem)
        elif kind == "boxfddp":
            self.solver = crocoddyl.SolverBoxFDDP(self.problem)
        else:
            self.solver = mim_solvers.SolverCSQP(self.problem)
            self.solver.with_callbacks = False
            self.solver.termination_tolerance = 1e-4
        self.u_max = np.asarray(spec["u_max"], dtype=float)
        self.xs = self.us = None

    def reset(self) -> None:
        self.xs = self.us = None

    def warm_start(self, x0, urefs):
        """The previous plan shifted by one interval (last input repeated, last state predicted),
        or a rollout of ``u_ref`` clipped to the bounds (as ours)."""
        predict = self.horizon.predict
        if self.xs is not None:
            xs = [x0, *self.xs[2:], predict(self.xs[-1], self.us[-1])]
            us = [*self.us[1:], self.us[-1]]
            if np.all(np.isfinite(np.concatenate(xs + us))):
                return xs, us
        xs, us, x = [x0], [], x0
        for k in range(self.N):
            u = np.clip(urefs[k], -self.u_max, self.u_max)
            x = predict(x, u)
            us.append(u)
            xs.append(x)
        return xs, us

    def step(self, x0, rows, urefs) -> dict:
        start, cpu = time.perf_counter(), time.process_time()
        self.dyn.model_time = 0.0
        self.horizon.set_references(x0, rows, urefs)
        xs, us = self.warm_start(x0, urefs)
        converged = bool(self.solver.solve(xs, us, self.max_iter, False))
        xs, us = [np.array(x) for x in self.solver.xs], [np.array(u) for u in self.solver.us]
        elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
        ok = bool(np.all(np.isfinite(np.concatenate(xs + us))))
        if ok:
            self.xs, self.us = xs, us
        else:
            self.xs = self.us = None
        return {
            "u": us[0] if ok else np.full(self.nu, np.nan),
            "time": elapsed,
            "cpu_time": cpu,
            "model_time": self.dyn.model_time,
            # Linearizations: a converged solve's last one finds the step below the tolerance.
            "iterations": int(self.solver.iter) + (0 if self.max_iter == 1 else 1),
            "converged": converged,
            "failed": not ok,
            "cost": float(self.solver.cost),
        }


def cpp_floor(dyn: RobotDynamics, spec: dict, x0: np.ndarray, repeats: int = 100) -> dict:
    """What Crocoddyl needs at least on this robot, all in C++ [ms]: the horizon of
    ``DifferentialActionModelFreeFwdDynamics`` with ``ActuationModelFull`` (a torque on every
    joint: no skid-steer map, no resistance) and a state cost, Crocoddyl's RK4 with ``dt``;
    medians (CPU time) of one linearization (``problem.calc`` + ``problem.calcDiff``) and of one
    FDDP iteration from a rollout at ``x0``."""
    state = crocoddyl.StateMultibody(dyn.model)

    def node(dt):
        costs = crocoddyl.CostModelSum(state, dyn.nv)
        costs.addCost("x", crocoddyl.CostModelResidual(state, crocoddyl.ResidualModelState(state, x0, dyn.nv)), 1.0)
        costs.addCost("u", crocoddyl.CostModelResidual(state, crocoddyl.ResidualModelControl(state, dyn.nv)), 1e-3)
        dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, crocoddyl.ActuationModelFull(state), costs)
        return crocoddyl.IntegratedActionModelRK(dam, crocoddyl.RKType.four, dt)

    N = spec["horizon"]
    problem = crocoddyl.ShootingProblem(x0, [node(spec["dt"]) for _ in range(N)], node(0.0))
    us = [np.zeros(dyn.nv)] * N
    xs = problem.rollout(us)
    solver = crocoddyl.SolverFDDP(problem)

    def timed(fn):
        fn()
        times = []
        for _ in range(repeats):
            start = time.process_time()
            fn()
            times.append(time.process_time() - start)
        return 1e3 * float(np.median(times))

    return {
        "linearization": timed(lambda: (problem.calc(xs, us), problem.calcDiff(xs, us))),
        "fddp_iteration": timed(lambda: solver.solve(xs, us, 1, False)),
    }


def plan_cost(dyn: RobotDynamics, spec: dict, xs, us, rows, urefs) -> float:
    """Our OCP's objective at the plan (xs, us) as the peers' problem computes it."""
    N = spec["horizon"]
    running = [ShootingInterval(dyn, spec, False, False, k > 0) for k in range(N)]
    terminal = ShootingInterval(dyn, spec, True, False, True)
    problem = crocoddyl.ShootingProblem(np.asarray(xs[0]), running, terminal)
    for k, m in enumerate(running):
        m.ref, m.uref = rows[k], urefs[k]
    terminal.ref = rows[N]
    return float(problem.calc(list(xs), list(us)))


class Server:
    """The peers' state between requests: the robot's dynamics, the spec, the solvers."""

    def __init__(self):
        self.dyn, self.spec, self.peers = None, None, {}

    def answer(self, msg: dict) -> dict:
        """The answer to one request: ``versions``, ``setup`` (``spec``, ``solvers``), ``reset``
        (one ``solver`` or all), ``step``, ``aba``, ``rk4`` and ``native_step`` (at ``x``, ``u``), ``free_fwd`` (Crocoddyl's and
        Pinocchio's forward dynamics at ``x``, ``tau``), ``cpp_floor``, ``cost`` (of a plan)."""
        cmd, dyn, spec = msg["cmd"], self.dyn, self.spec
        if cmd == "versions":
            return {name: metadata.version(name) for name in ("pin", "crocoddyl", "mim-solvers", "casadi", "numpy")}
        if cmd == "setup":
            self.spec, self.dyn = msg["spec"], RobotDynamics(msg["spec"])
            self.peers = {name: PeerController(name, self.dyn, self.spec) for name in msg["solvers"]}
            return {"solvers": list(self.peers)}
        if cmd == "reset":
            for name, peer in self.peers.items():
                if msg.get("solver") in (None, name):
                    peer.reset()
            return {}
        if cmd == "step":
            return self.peers[msg["solver"]].step(msg["x0"], msg["rows"], msg["urefs"])
        if cmd == "aba":
            return {"a": dyn.acceleration(msg["x"], msg["u"])}
        if cmd == "rk4":
            m = ShootingInterval(dyn, spec, False, False, False)
            d = m.createData()
            m.calc(d, msg["x"], msg["u"])
            m.calcDiff(d, msg["x"], msg["u"])
            return {"x_next": np.array(d.xnext), "Fx": np.array(d.Fx), "Fu": np.array(d.Fu)}
        if cmd == "native_step":  # Crocoddyl's own RK4 (one step of dt) on the same dynamics
            return {"x_next": CrocoddylHorizon(dyn, spec, False).predict(msg["x"], msg["u"])}
        if cmd == "free_fwd":  # Crocoddyl's own forward dynamics (the gravity pitfall) and Pinocchio's ABA
            state = crocoddyl.StateMultibody(dyn.model)
            dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
                state, crocoddyl.ActuationModelFull(state), crocoddyl.CostModelSum(state, dyn.nv)
            )
            d = dam.createData()
            q, v = msg["x"][: dyn.nq], msg["x"][dyn.nq :]
            dam.calc(d, msg["x"], msg["tau"])
            return {"crocoddyl": np.array(d.xout), "pinocchio": pin.aba(dyn.model, dyn.data, q, v, msg["tau"]).copy()}
        if cmd == "cpp_floor":
            return cpp_floor(dyn, spec, msg["x0"])
        if cmd == "cost":
            return {"cost": plan_cost(dyn, spec, msg["xs"], msg["us"], msg["rows"], msg["urefs"])}
        return {"error": f"unknown request '{cmd}'"}


def serve(stdin, stdout) -> None:
    """Answer requests (:meth:`Server.answer`) until EOF."""
    server = Server()
    while True:
        msg = read_message(stdin)
        if msg is None:
            return
        try:
            out = server.answer(msg)
        except Exception:  # sent back: our side raises it as a PeerSetupError with this traceback
            out = {"error": traceback.format_exc()}
        write_message(stdout, out)


if __name__ == "__main__":
    serve(sys.stdin.buffer, sys.stdout.buffer)
