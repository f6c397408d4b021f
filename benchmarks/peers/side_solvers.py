"""The peers' side: each peer solver (FDDP, BoxFDDP, CSQP) on its own copy of the problem, with
its warm start; Crocoddyl's all-C++ floor on this robot; our objective at a plan."""

from __future__ import annotations

import time

import crocoddyl
import mim_solvers
import numpy as np
from protocol import ALGORITHMS, SOLVERS  # next to this file
from side_exact import ExactHorizon, ShootingInterval
from side_model import RobotDynamics
from side_native import CrocoddylHorizon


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
        # The last plan (states, inputs), the next warm start's; None before one or after a failure.
        self.xs: list[np.ndarray] | None = None
        self.us: list[np.ndarray] | None = None

    def reset(self) -> None:
        self.xs = self.us = None

    def warm_start(self, x0, urefs):
        """The previous plan shifted by one interval (last input repeated, last state predicted),
        or a rollout of ``u_ref`` clipped to the bounds (as ours)."""
        predict = self.horizon.predict
        if self.xs is not None and self.us is not None:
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
