"""The NMPC controller: warm start, solve, fallback, statistics (the controller contract)."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from ssmm_pin.control.base import Command, Controller
from ssmm_pin.control.nmpc.condensed import CondensedRti
from ssmm_pin.control.nmpc.deadline import deadline_after
from ssmm_pin.control.nmpc.iterations import EarlyStoppedRti, Sqp
from ssmm_pin.control.nmpc.linearization import qp_functions
from ssmm_pin.control.nmpc.nlp import NlpSolver
from ssmm_pin.control.nmpc.ocp import Ocp
from ssmm_pin.control.nmpc.params import (
    CONDENSED,
    PASSIVITY_EPS,
    QP_SOLVERS,
    NmpcParams,
    NmpcWeights,
    check_problem_size,
)
from ssmm_pin.control.nmpc.results import NmpcStats, Plan, Solution
from ssmm_pin.control.nmpc.sparse import SparseRti
from ssmm_pin.dynamics.codegen import BufferedFunction
from ssmm_pin.dynamics.prediction import NominalModel, NominalModelParams
from ssmm_pin.errors import ControllerError, ModelTooStiffError

#: A passivity row of the plan within this of its bound [J] counts as active (``passivity_active``).
ACTIVE_ROW_TOL = 1e-6


def check_rk4_stable(model: NominalModel) -> None:
    """Refuse a prediction model whose RK4 step (``dt / substeps``) amplifies one of its decaying
    modes at rest (:meth:`~ssmm_pin.dynamics.prediction.NominalModel.rk4_margin` below 1): its
    predictions would oscillate and grow over the horizon, and with them the QP's data.

    Raises:
        ModelTooStiffError: with the mode, the step, and the substeps or the smoothing speed that
            would make it stable.
    """
    margin, mode, _ = model.rk4_margin()
    if margin >= 1.0:
        return
    p = model.params
    h = p.dt / p.substeps
    v_eps = model.theta_value[model.names.index("ground.v_eps")]
    raise ModelTooStiffError(
        f"nmpc: the prediction model is too stiff for its RK4 step of {h:g} s (dt / substeps): its mode of "
        f"{mode.real:.1f} 1/s at rest is amplified by RK4 (stability margin {margin:.2f} < 1), so its predictions "
        f"and the QP's data would grow over the horizon. With the model's values (ground.v_eps = {v_eps:.4g} m/s), "
        f"set control.substeps = {math.ceil(p.substeps / margin)}, or give the model a smoothing speed "
        f"ground.v_eps >= {v_eps / margin:.3g} m/s (ssmm-pin identify fits models that are stable)"
    )


class NmpcController(Controller):
    """The NMPC of eq. 9 on a nominal model (see :mod:`ssmm_pin.control.nmpc`).

    Each step: the parameters (measurement, reference over the horizon), the warm start (the
    previous plan shifted by one interval, or a rollout of ``u_ref``), one solve. A failed solve
    is counted (``failures``) and the warm start is applied instead; a NaN never leaves.

    Args:
        robot: the robot whose nominal model the controller predicts with (possibly mismatched).
        params: :class:`NmpcParams`.
        model_values: entries of the prediction model's ``theta`` to predict with instead of the
            robot's (name -> value, :attr:`~ssmm_pin.dynamics.prediction.NominalModel.names`),
            e.g. an identified model (:mod:`ssmm_pin.identification`); data, no new code.

    Raises:
        ControllerError: a horizon whose construction would not fit in the machine's memory
            (:func:`~ssmm_pin.control.nmpc.params.check_problem_size`), checked before anything
            is built.

    Attributes:
        ocp: the :class:`Ocp`.
        solver: the solver (``solve(w0, p) -> Solution``).
        last_plan: the plan of the last step (what was applied from).
        last_solution: the solver's :class:`Solution` of the last step.
        failures: failed steps since ``reset``.
    """

    name = "nmpc"

    def __init__(self, robot, params: NmpcParams = NmpcParams(), model_values: dict | None = None):
        super().__init__(robot)
        check_problem_size(params, robot.nq + robot.nv, robot.nu)  # before anything is built
        self.params = params
        self.period = params.dt
        self.model = NominalModel(
            robot,
            NominalModelParams(
                params.dt, params.substeps, params.lateral_damping, friction_v_eps=params.friction_v_eps
            ),
            values=model_values,
        )
        check_rk4_stable(self.model)
        self.ocp = Ocp(robot, self.model, params)
        self._step_buf: BufferedFunction | None = None
        self.codegen, self.functions = False, None
        self.rti: CondensedRti | SparseRti | None = None
        self.solver: EarlyStoppedRti | Sqp | NlpSolver
        passivity_rows = self.ocp.passivity_rows
        if params.solver in QP_SOLVERS:
            functions = self.functions = qp_functions(self.ocp)
            self.codegen = functions.codegen
            self._step_buf = BufferedFunction(functions.step)
            passivity_rows = functions.passivity_rows
            rti = CondensedRti(self.ocp, functions) if params.qp_solver == CONDENSED else SparseRti(self.ocp, functions)
            self.rti = rti
            self.solver = EarlyStoppedRti(self.ocp, rti) if params.solver == "rti" else Sqp(self.ocp, rti)
        else:
            self.solver = NlpSolver(self.ocp)
        self._passivity = BufferedFunction(passivity_rows) if passivity_rows is not None else None
        self.reset()

    # ------------------------------------------------------------------ contract
    def reset(self) -> None:
        self._w: np.ndarray | None = None
        self.solver.reset()
        self.failures = 0
        self.last_plan: np.ndarray | None = None
        self.last_solution: Solution | None = None
        self.restart_clock()

    def set_theta(self, theta: np.ndarray) -> None:
        """Predict with the model parameters ``theta`` from the next step on (data: no new code),
        e.g. an estimator's input offset (:class:`~ssmm_pin.control.offset_free.OffsetFreeNmpc`)."""
        theta = np.asarray(theta, dtype=float).ravel()
        if theta.shape != self.model.theta_value.shape or not np.all(np.isfinite(theta)):
            raise ControllerError(
                f"set_theta: needs {self.model.theta_value.size} finite values, got shape {theta.shape}"
            )
        self.model.theta_value = theta.copy()
        self.ocp.theta_value = self.model.theta_value

    def set_weights(self, weights: NmpcWeights) -> None:
        """Plan with the OCP's ``weights`` (:class:`NmpcWeights`) from the next step on: data of
        the compiled OCP, as ``theta`` is (no new code); :attr:`params` records them."""
        if not isinstance(weights, NmpcWeights):
            raise ControllerError(f"set_weights: needs NmpcWeights, got {type(weights).__name__}")
        changes: dict = weights.as_dict()
        self.params = self.ocp.params = replace(self.params, **changes)
        self.ocp.weights_value = self.ocp.residual_weights(weights)

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One step of ``dt`` of the nominal model from ``x = [q, v]`` under ``u`` (the compiled step
        when the RTI has it)."""
        if self._step_buf is not None:
            return self._step_buf(x, u, self.model.theta_value)[0].copy()
        return self.model.simulate(x, u)

    def set_plan(self, w: np.ndarray) -> None:
        """Make ``w`` the plan the next step's warm start shifts (e.g. a plan found by another
        solver of the same :attr:`ocp`); a non-finite ``w`` makes it start from a rollout."""
        w = np.asarray(w, dtype=float).ravel()
        self._w = w.copy() if np.all(np.isfinite(w)) else None
        self.last_plan = w

    def warm_start(self, x0: np.ndarray, ref_rows: np.ndarray) -> np.ndarray:
        """The previous plan shifted by one interval from the measurement ``x0``, or (first step,
        or after a diverged plan) a rollout of ``u_ref`` (clipped to the bounds) along the
        reference rows ``ref_rows``."""
        if self._w is not None:
            w = self.ocp.shifted(self._w, x0, self.predict)
            if np.all(np.isfinite(w)):
                return w
            self._w = None  # a diverged plan: start again from a rollout
        urefs = np.asarray(self.ocp.uref_map(ref_rows[:-1].T, self.model.theta_value)).T
        stages, x = [], x0.copy()
        for k in range(self.ocp.N):
            u = np.clip(urefs[k], -self.u_max, self.u_max)
            stages += [x, u]
            x = self.predict(x, u)
        stages.append(x)
        return np.concatenate(stages)

    def plan(self, t: float, x0: np.ndarray, reference) -> Plan:
        """Solve the OCP from state ``x0`` at time ``t`` [s]: the :class:`Plan` (its ``u`` never
        NaN), with :class:`NmpcStats` (``solve_time``: the whole step, parameters, warm start and
        solve; ``passivity_active`` counts the plan's rows within ``ACTIVE_ROW_TOL`` of their bound
        or past it). A step that reaches ``params.time_limit`` is flagged ``time_limited``: its
        plan is the best the solver had, or the shifted previous plan; it is not a failure."""
        self.switch_when_built()
        start = time.perf_counter()
        deadline = deadline_after(self.params.time_limit)
        pvec, ref_rows = self.ocp.parameters(t, x0, reference)
        w0 = self.warm_start(x0, ref_rows)
        sol: Solution = self.solver.solve(w0, pvec, deadline)
        elapsed = time.perf_counter() - start
        w = sol.w
        limited = sol.time_limited or elapsed > self.params.time_limit
        failed = (not sol.found and not sol.time_limited) or not np.isfinite(w.sum())
        if failed or not sol.found:
            w = w0  # the shifted previous plan (or the initial rollout)
        if failed:
            self.failures += 1
        if np.isfinite(w.sum()):
            self._w = w
        else:  # nothing finite to shift (e.g. a non-finite measurement): restart from a rollout
            w = np.nan_to_num(w0, nan=0.0, posinf=0.0, neginf=0.0)
            self._w = None
        self.last_plan, self.last_solution = w, sol
        u = self.saturate(self.ocp.first_input(w))
        passivity = {}
        if self._passivity is not None:
            rows = self.passivity_rows(w, pvec)
            passivity = {
                "passivity_max": float(np.max(rows)),
                "passivity_active": int(np.count_nonzero(rows >= PASSIVITY_EPS - ACTIVE_ROW_TOL)),
            }
        return Plan(u, w, NmpcStats.of(sol, elapsed, failed, limited, **passivity))

    @property
    def building(self) -> str:
        """What is being built in the background for this controller ("" when nothing is)."""
        build = self.functions.build if self.functions is not None else None
        return build.status() if build is not None and not build.done() else ""

    def wait_for_build(self) -> None:
        self.switch_when_built(wait=True)

    def switch_when_built(self, wait: bool = False) -> bool:
        """Run the compiled QP data from now on if its background build is done (after waiting for
        it when ``wait``): the same functions, so the plans stay the same, only faster. Returns
        whether the controller runs compiled code (:attr:`codegen`)."""
        f = self.functions
        if f is None or f.build is None:
            return self.codegen
        if wait:
            f.build.wait()
        new = f.compiled()
        if new is None:
            return False
        self.functions, self.codegen = new, new.codegen
        if new.codegen:
            if self.rti is not None:
                self.rti.use(new)
            if self._step_buf is not None:
                self._step_buf.rebind(new.step)
            if self._passivity is not None and new.passivity_rows is not None:
                self._passivity.rebind(new.passivity_rows)
        return self.codegen

    def passivity_rows(self, w: np.ndarray, pvec: np.ndarray) -> np.ndarray:
        """The NLP's passivity rows at the plan ``w`` [J] (N energy rows, or the one error row;
        each <= ``PASSIVITY_EPS`` when it holds).

        Raises:
            ControllerError: the OCP has no passivity rows (``params.passivity`` is false).
        """
        if self._passivity is None:
            raise ControllerError("passivity_rows: the OCP has none (nmpc.passivity is false)")
        return np.asarray(self._passivity(w, pvec)[0]).ravel().copy()

    def passivity_residual(self, w: np.ndarray, pvec: np.ndarray) -> float:
        """max_k of the NLP's passivity rows at the plan ``w`` [J] (<= 1e-3 J when it holds)."""
        return float(np.max(self.passivity_rows(w, pvec)))

    def step(self, t, measurement, reference) -> Command:
        with self.stepping(t, measurement):
            x0 = self.model.state(measurement.q, measurement.v)
            plan = self.plan(t, x0, reference)
            return Command(u_n=plan.u, u_c=np.zeros_like(plan.u), u=plan.u, stats=plan.stats)
