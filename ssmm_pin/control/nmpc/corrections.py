"""Second-order corrections of the condensed RTI's active passivity rows.

Row k's linear model along the step is ``l_k(du) = pp_k + C_k du`` (``pp_k = eps - hi_k``); at
the new plan the row is ``p_k``, so its model is off by ``e_k = p_k - l_k(du)``. The QP is
re-solved with ``l_k(du') + e_k <= eps`` for the active rows (only bounds change), until the
shifts settle (``SOC_TOL``) or ``params.passivity_soc`` corrections (e.g. Nocedal and Wright,
Numerical Optimization, sec. 15.6). From the second correction of a row on, its bound moves by a
secant step (the row's response to its bound measured by the last two corrections) instead of
slope 1. The shift is zero at a converged plan, so the problem solved is unchanged.

When the passivity rows are the QP's only active constraints (the usual case), the re-solve keeps
that active set and solves its equality-constrained QP directly (:class:`ActiveSetSystem`: ``H``'s
factor reused, one system per active set; a row whose multiplier turns negative leaves the set);
the result is checked against every bound and row. Whenever the check fails or another constraint
is active, the QP is solved again as the step's first QP is (:func:`solve_qp`: its last active
set, else ProxQP). See docs/design/rti.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ssmm_pin.control.nmpc.active_set import ActiveSetSystem, solve_qp
from ssmm_pin.control.nmpc.deadline import NONE, TIME_LIMIT, passed
from ssmm_pin.control.nmpc.params import PASSIVITY_EPS
from ssmm_pin.control.nmpc.proxqp import DenseProxQp
from ssmm_pin.control.nmpc.qp import ACTIVE_TOL, DenseQp, working_set
from ssmm_pin.errors import ControllerError

if TYPE_CHECKING:
    from ssmm_pin.control.nmpc.ocp import Ocp
    from ssmm_pin.dynamics.codegen import BufferedFunction

#: The passivity corrections stop when no row's shift changes by more than this [J].
SOC_TOL = 1e-7
#: Range of measured slopes (row against its bound) the secant corrections trust; else slope 1.
SECANT_SLOPES = (0.05, 20.0)


@dataclass(frozen=True)
class SocResult:
    """What the corrections of one QP step did.

    Attributes:
        du: the corrected step (when a re-solve has no feasible step: of the steps so far, the one
            whose active rows exceed eps least).
        corrections: the corrections made.
        found: a step was found: always, since the QP's own step stands when a correction fails.
        settled: the shifts settled (or no passivity row was active) within the corrections allowed.
        time_limited: the corrections stopped at the step's deadline (``du`` the last corrected step).
    """

    du: np.ndarray
    corrections: int
    found: bool
    settled: bool
    time_limited: bool = False


class StepRows:
    """The nonlinear passivity rows at the plan of a condensed step from the plan ``w0``.

    Args:
        ocp: the :class:`~ssmm_pin.control.nmpc.ocp.Ocp`.
        passivity_stage: one stage's energy row ``(x, u, theta) -> p`` (buffered), or ``None``.
        error_stage: the error row ``(x, u, ref, theta) -> p`` (buffered), or ``None``.
        w0, p: the plan linearized at and the parameters.
    """

    def __init__(
        self,
        ocp: Ocp,
        passivity_stage: BufferedFunction | None,
        error_stage: BufferedFunction | None,
        w0: np.ndarray,
        p: np.ndarray,
    ):
        self.ocp, self.passivity_stage, self.error_stage = ocp, passivity_stage, error_stage
        self.w0, self.p = w0, p
        self.theta = ocp.theta(p)
        self.ref = p[ocp.nx : ocp.nx + ocp.nref]  # the error row's reference
        if error_stage is None and passivity_stage is not None:
            passivity_stage.set_inputs(2, self.theta)  # theta is the step's: copied in once

    def stage(self, k: int, du: np.ndarray, dx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(x_k, u_k)`` of the plan of the step ``du`` whose states move by ``dx``."""
        nx, nu, nz = self.ocp.nx, self.ocp.nu, self.ocp.nz
        w0, p = self.w0, self.p
        u = w0[k * nz + nx : (k + 1) * nz] + du[k * nu : (k + 1) * nu]
        if k == 0:
            return p[:nx], u
        return w0[k * nz : k * nz + nx] + dx[(k - 1) * nx : k * nx], u

    def __call__(self, k: int, du: np.ndarray, dx: np.ndarray) -> float:
        """Passivity row ``k`` (the energy row of stage k, or the error row) [J]."""
        x, u = self.stage(k, du, dx)
        if self.error_stage is None:
            if self.passivity_stage is None:
                raise ControllerError("PassivityCorrections: the OCP has no passivity row to correct")
            self.passivity_stage.set_inputs(0, x, u)
            return float(self.passivity_stage.evaluate()[0][0])
        return float(self.error_stage(x, u, self.ref, self.theta)[0][0])


class PassivityCorrections:
    """The correction loop of one QP step (module docstring).

    Args:
        qp: the step's QP; its last ``n_passivity`` rows are the passivity rows.
        proxqp: the solver of the re-solves that change the active set (with :func:`solve_qp`).
        rows: the nonlinear rows at a step's plan (:class:`StepRows`).
        states: ``du -> dx``, the states' steps of a step ``du``.
        n_passivity: the passivity rows (N energy rows, or the one error row).
        n_inputs: ``du``'s entries (a slack follows them when the error row is soft).
        limit: corrections allowed (``params.passivity_soc``).
        deadline: the step's deadline (:mod:`~ssmm_pin.control.nmpc.deadline`): no correction
            starts after it.
    """

    def __init__(
        self,
        qp: DenseQp,
        proxqp: DenseProxQp,
        rows: StepRows,
        states: Callable[[np.ndarray], np.ndarray],
        n_passivity: int,
        n_inputs: int,
        limit: int,
        deadline: float = NONE,
    ):
        self.qp, self.proxqp, self.rows, self.states = qp, proxqp, rows, states
        self.deadline = deadline
        self.n_rows = qp.C.shape[0]
        self.first = self.n_rows - n_passivity  # the passivity rows follow the joint-limit rows
        self.n_inputs, self.limit = n_inputs, limit
        self.hi = qp.hi.copy()  # the shifted upper bounds
        self.history: dict[int, tuple[float, float]] = {}  # row -> (its bound, its excess) one correction ago
        self.systems: dict[tuple, ActiveSetSystem] = {}
        self.corrections = 0
        self.violation = 0.0  # the largest excess of the active rows over eps at the last shift [J]

    def run(self, du: np.ndarray, z: np.ndarray) -> SocResult:
        """The corrected step from the QP's solution ``du`` and multipliers ``z``.

        Returns:
            What the corrections did (the step, how many, and whether they settled).
        """
        active, direct = self.active_rows(z)
        best, least = du, np.inf  # the step whose active rows exceed eps least, and by how much
        while True:
            if active.size == 0:
                return SocResult(du, self.corrections, True, True)
            if self.corrections == self.limit:
                return SocResult(du, self.corrections, True, False)
            if self.shift_bounds(active, du) < SOC_TOL:
                return SocResult(du, self.corrections, True, True)
            if self.violation < least:
                best, least = du, self.violation
            if passed(self.deadline):
                return SocResult(du, self.corrections, True, False, time_limited=True)
            self.corrections += 1
            step = self.direct_step(active) if direct else None
            if step is not None:
                du = step
                continue
            result = solve_qp(self.qp, working_set(z), self.proxqp, self.hi, self.deadline)  # the active set changes
            if result.status == TIME_LIMIT:
                return SocResult(best, self.corrections, True, False, time_limited=True)
            if result.du is None or result.z is None:
                # The corrected bounds leave no feasible step (the rows far from linear, next to
                # other active constraints: the UR10's elbow and wrists at their limits). The
                # corrections, a refinement, stop; the QP's own step (or a better corrected one)
                # is still a solution of the step's QP, so the solve has not failed.
                return SocResult(best, self.corrections, True, False)
            du, z = result.du, result.z
            active, direct = self.active_rows(z)

    def active_rows(self, z: np.ndarray) -> tuple[np.ndarray, bool]:
        """The active passivity rows of the multipliers ``z``, and whether they are the only active
        constraints (then the re-solve is direct); forgets the history of the rows that left.

        Returns:
            The pair ``(rows, only)`` of the active rows' indices among the passivity rows, and whether they
            are the only active constraints.
        """
        first, n_rows = self.first, self.n_rows
        active = first + np.flatnonzero(z[first:n_rows] > ACTIVE_TOL)
        others = np.any(np.abs(z[:first]) > ACTIVE_TOL) or np.any(np.abs(z[n_rows:]) > ACTIVE_TOL)
        if self.history:
            rows = set(active.tolist())
            self.history = {i: h for i, h in self.history.items() if i in rows}
        return active, not others and self.qp.factor is not None

    def shift_bounds(self, active: np.ndarray, du: np.ndarray) -> float:
        """Shift the bounds of the ``active`` rows by their linearization errors at the plan of
        ``du`` (by a secant step where a row has a trusted history); returns the largest shift.

        Returns:
            The largest shift [J].
        """
        C, nU, hi = self.qp.C, self.n_inputs, self.hi
        slack = du.size > nU
        shift, self.violation = 0.0, 0.0
        dx = self.states(du)
        for i in active.tolist():
            # The row's nonlinear value, its slack (if any) as in its linear model.
            row = self.rows(i - self.first, du, dx)
            if slack:
                row += float(C[i, nU:] @ du[nU:])
            excess = row - PASSIVITY_EPS  # the row's distance above eps at this bound (0: settled)
            new = PASSIVITY_EPS - row + float(C[i] @ du)  # the plain correction
            if i in self.history:
                b_old, e_old = self.history[i]
                if abs(hi[i] - b_old) > SOC_TOL:
                    slope = (excess - e_old) / (hi[i] - b_old)
                    if SECANT_SLOPES[0] <= slope <= SECANT_SLOPES[1]:
                        new = hi[i] - excess / slope
            self.history[i] = (hi[i], excess)
            self.violation = max(self.violation, excess)
            shift = max(shift, abs(new - hi[i]))
            hi[i] = new
        return shift

    def direct_step(self, active: np.ndarray) -> np.ndarray | None:
        """The QP's step with the ``active`` rows as equalities at their shifted bounds, if it holds
        every bound and row; else ``None``.

        Returns:
            The step ``du``, or ``None``.
        """
        factor = self.qp.factor
        if factor is None:
            return None
        key = tuple(active.tolist())
        if key not in self.systems:
            self.systems[key] = ActiveSetSystem(factor, self.qp.g, self.qp.C, active)
        step = self.systems[key].step(self.hi[active])
        if step is not None and not self.qp.feasible(step, self.hi):
            return None
        return step
