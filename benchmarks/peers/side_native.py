"""The peers' side: our OCP as one writes it in Crocoddyl, on its C++ forward dynamics and RK4
with our skid-steer actuation and our tracking residuals in Python."""

from __future__ import annotations

import time

import crocoddyl
import numpy as np
from side_model import LIMIT_PENALTY, Buffered, RobotDynamics  # next to this file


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
        self.N, self.dt = spec["horizon"], spec["dt"]
        self.dyn, self.spec, self.constrained = dyn, spec, constrained
        self.state = crocoddyl.StateMultibody(dyn.model)
        lim = spec["limits"]
        self.lo, self.hi = np.asarray(lim["lower"], dtype=float), np.asarray(lim["upper"], dtype=float)
        self.u_max = np.asarray(spec["u_max"], dtype=float)
        self.wu2 = np.asarray(spec["input_weights"], dtype=float) ** 2
        self.tracking: list[OurResidual] = []
        self.inputs: list = []  # Crocoddyl's ResidualModelControl of each running interval
        running = [self._interval(k, False) for k in range(self.N)]
        self.problem = crocoddyl.ShootingProblem(np.zeros(dyn.nq + dyn.nv), running, self._interval(self.N, True))
        self._model, self._data = running[0], running[0].createData()

    def _tracking_cost(self, costs, terminal: bool) -> None:
        """Our tracking residual (over ``sqrt(dt)`` on a running interval: the RK4 integrates it)."""
        spec, state, nu = self.spec, self.state, self.dyn.nu
        scale = 1.0 if terminal else 1.0 / np.sqrt(self.dt)
        fn = Buffered("peer_terminal" if terminal else "peer_stage", spec["library"])
        track = OurResidual(
            state, nu, self.dyn, fn, spec["nr_terminal" if terminal else "nr_stage"], spec["nref"], scale
        )
        costs.addCost("track", crocoddyl.CostModelResidual(state, track), 1.0)
        self.tracking.append(track)

    def _input_cost(self, costs) -> None:
        """The input residual ``u - u_ref``, weighted over ``dt``."""
        state, nu = self.state, self.dyn.nu
        ures = crocoddyl.ResidualModelControl(state, np.zeros(nu))
        act = crocoddyl.ActivationModelWeightedQuad(self.wu2 / self.dt)
        costs.addCost("u", crocoddyl.CostModelResidual(state, act, ures), 1.0)
        self.inputs.append(ures)

    def _joint_limits(self, costs, constraints, terminal: bool) -> None:
        """The arm's joint limits: constraints (``constrained``) or a quadratic barrier cost."""
        lim, state, nu = self.spec["limits"], self.state, self.dyn.nu
        joints = JointPositions(state, nu, lim["idx_q"], lim["idx_v"])
        if self.constrained:
            constraints.addConstraint("limits", crocoddyl.ConstraintModelResidual(state, joints, self.lo, self.hi))
        else:
            bar = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(self.lo, self.hi))
            costs.addCost(
                "limits",
                crocoddyl.CostModelResidual(state, bar, joints),
                LIMIT_PENALTY * (1 if terminal else 1 / self.dt),
            )

    def _interval(self, k: int, terminal: bool):
        """Interval ``k``'s action model (``terminal``: the terminal cost, no step)."""
        state, nu, u_max = self.state, self.dyn.nu, self.u_max
        costs = crocoddyl.CostModelSum(state, nu)
        self._tracking_cost(costs, terminal)
        if not terminal:
            self._input_cost(costs)
        constraints = crocoddyl.ConstraintModelManager(state, nu)
        if k > 0 and len(self.spec["limits"]["idx_q"]):
            self._joint_limits(costs, constraints, terminal)
        if self.constrained and not terminal:
            ctrl = crocoddyl.ResidualModelControl(state, nu)
            constraints.addConstraint("u", crocoddyl.ConstraintModelResidual(state, ctrl, -u_max, u_max, False))
        dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
            state, SkidSteerActuation(state, self.dyn), costs, constraints
        )
        model = crocoddyl.IntegratedActionModelRK(dam, crocoddyl.RKType.four, 0.0 if terminal else self.dt)
        model.u_lb, model.u_ub = -u_max, u_max
        return model

    def set_references(self, x0, rows, urefs) -> None:
        self.problem.x0 = x0
        for k, track in enumerate(self.tracking):
            track.ref[:] = rows[k]
        for k, ures in enumerate(self.inputs):
            ures.reference = urefs[k]

    def predict(self, x, u):
        self._model.calc(self._data, x, u)
        return np.array(self._data.xnext)
