"""One RTI step on the condensed QP: a predicted active set, else proxsuite's dense ProxQP, with
second-order corrections of the active passivity rows."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ssmm_pin.control.nmpc.active_set import solve_qp
from ssmm_pin.control.nmpc.condensing import INFINITY, QpData
from ssmm_pin.control.nmpc.corrections import PassivityCorrections, StepRows
from ssmm_pin.control.nmpc.deadline import NONE, TIME_LIMIT
from ssmm_pin.control.nmpc.linearization import QpFunctions
from ssmm_pin.control.nmpc.params import CONDENSED
from ssmm_pin.control.nmpc.proxqp import PROXQP, DenseProxQp
from ssmm_pin.control.nmpc.qp import DenseQp, WorkingSet, usable, working_set
from ssmm_pin.control.nmpc.results import Solution, non_finite, out_of_time
from ssmm_pin.dynamics.codegen import BufferedFunction
from ssmm_pin.errors import ControllerError

if TYPE_CHECKING:
    from ssmm_pin.control.nmpc.ocp import Ocp

#: Hessian of the soft error row's slack [1/J^2] (keeps the QP's Hessian positive definite; the
#: slack's cost is its L1 penalty).
SLACK_HESSIAN = 1e-3


class CondensedRti:
    """One RTI step on the condensed QP: a predicted active set, else proxsuite's dense ProxQP.

    The QP is first solved on the active set of the previous step's QP (then on no active
    constraint): one Cholesky factorization of ``H`` (LAPACK) and the equality-constrained QP of
    that set (:func:`~ssmm_pin.control.nmpc.active_set.solve_qp`). Its solution is taken only if it
    is the QP's KKT point: every bound and row holds (``FEAS_TOL``) and every multiplier has the
    sign of its side. Otherwise ProxQP (warm-started) solves the QP. On this OCP the active set
    rarely changes from one control step to the next, so ProxQP runs in few of the steps
    (:attr:`Solution.qp_iterations` is 0 for a predicted one); both give the same solution, to
    ProxQP's tolerance (tested).

    With ``passivity="error"`` the QP's last row is the first input's error row; when soft
    (``error_penalty`` finite), the QP gains a slack ``s >= 0`` on it (``row - s <= eps``) with
    the cost ``error_penalty s + SLACK_HESSIAN s^2 / 2`` (an exact penalty: the hard row's
    solution whenever its multiplier is below the penalty); :attr:`Solution.error_slack` [J] is
    the slack of the step.

    After a step in which a passivity row is active, that row's bound is shifted by its
    linearization error at the new plan and the QP re-solved with the same Hessian and rows, up to
    ``params.passivity_soc`` times (:mod:`~ssmm_pin.control.nmpc.corrections`): without it the step
    chatters under disturbance (the rows are concave in u: their tangent cuts off the optimum).

    Attributes:
        proxqp: the :class:`~ssmm_pin.control.nmpc.proxqp.DenseProxQp` of the QPs not solved on
            their predicted active set (kept from step to step).
        working: the active set of the last QP.
    """

    def __init__(self, ocp: Ocp, functions: QpFunctions):
        self.ocp, self.params = ocp, ocp.params
        if functions.states is None:
            raise ControllerError(f"CondensedRti: needs the condensed QP's functions (qp_solver='{CONDENSED}')")
        self.qp_data = BufferedFunction(functions.qp)
        self.states = BufferedFunction(functions.states)
        self.passivity_stage = (
            BufferedFunction(functions.passivity_stage) if functions.passivity_stage is not None else None
        )
        self.error_stage = BufferedFunction(functions.error_stage) if functions.error_stage is not None else None
        #: Passivity rows at the end of the QP's rows: N energy rows, or the one error row.
        rows: dict[bool | str, int] = {"energy": ocp.N, "error": 1}
        self.n_passivity = rows.get(self.params.passivity, 0)
        self.soft = self.error_stage is not None and np.isfinite(self.params.error_penalty)
        self.proxqp = DenseProxQp(PROXQP)
        self.reset()

    def use(self, functions: QpFunctions) -> None:
        """Evaluate ``functions`` from now on (the compiled twins of the ones it has: the QP's
        warm start and active set are kept)."""
        self.qp_data.rebind(functions.qp)
        self.states.rebind(functions.states)
        for buffered, fn in (
            (self.passivity_stage, functions.passivity_stage),
            (self.error_stage, functions.error_stage),
        ):
            if buffered is not None and fn is not None:
                buffered.rebind(fn)

    def reset(self) -> None:
        self.proxqp.reset()
        #: The active set of the last QP: ((constraint, side), ...), constraints numbered as
        #: ProxQP's multipliers ``z`` (rows, then the box on ``du``), side +1 upper, -1 lower.
        self.working: WorkingSet = ()
        #: The active set of the last QP of each SQP iteration of a control step (1, 2, ...).
        self.working_at: dict[int, WorkingSet] = {}

    def linearize(self, w0: np.ndarray, p: np.ndarray) -> QpData:
        """The condensed QP's data at the plan ``w0`` (views of buffers the next call overwrites).

        Returns:
            The QP's data (views of this solver's buffers).
        """
        return QpData(*self.qp_data(w0, p))

    def plan_of_step(self, w0: np.ndarray, p: np.ndarray, du: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """The plan ``w0 + dw`` of a condensed QP step ``du`` whose states move by ``dx``
        (:attr:`states`).

        Returns:
            The new plan ``w``.
        """
        N, nx, nu, nz = self.ocp.N, self.ocp.nx, self.ocp.nu, self.ocp.nz
        w = w0.copy()
        Zw = w[: N * nz].reshape(N, nz)
        Zw[:, nx:] += du[: N * nu].reshape(N, nu)
        Zw[1:, :nx] += dx[: (N - 1) * nx].reshape(N - 1, nx)
        w[-nx:] += dx[-nx:]
        w[:nx] = p[:nx]
        return w

    def solve(self, w0: np.ndarray, p: np.ndarray, deadline: float = NONE, iteration: int | None = None) -> Solution:
        """One RTI step from the plan ``w0``; the QP data that are not finite, or larger than
        :data:`~ssmm_pin.control.nmpc.qp.QP_DATA_LIMIT`, are a failed step handed to no solver.
        After the ``deadline`` (:mod:`~ssmm_pin.control.nmpc.deadline`) neither ProxQP nor a
        passivity correction starts: the step returns the QP step it has, or ``w0``. The QP
        starts from the active set of the last QP, or, given the SQP ``iteration`` of the control
        step (1, 2, ...), from the one that iteration ended with in the last control step: under a
        slip the first and the second iteration of a step meet different active sets.

        Returns:
            The step's solution, with its plan, whether it was found, and its counts.
        """
        data = self.linearize(w0, p)
        nU = self.ocp.N * self.ocp.nu
        # The states' steps of a step du: the sensitivities and the free response are copied in
        # once, du at each call (the corrections call it a few times per step).
        self.states.set_inputs(0, data.A, data.B, data.c)

        def dx_of(du: np.ndarray) -> np.ndarray:
            self.states.set_inputs(3, du[:nU])
            return self.states.evaluate()[0]

        if not usable(data.H, data.g, data.C_T, data.lo, data.hi, data.lb, data.ub):
            return non_finite(w0)
        qp = self.dense_qp(data)
        guess = self.working if iteration is None else self.working_at.get(iteration, self.working)
        first = solve_qp(qp, guess, self.proxqp, deadline=deadline)
        if first.status == TIME_LIMIT:
            return out_of_time(w0, 1)
        socs, settled, limited = 0, True, False
        if first.du is None or first.z is None:
            du, found = np.zeros_like(qp.g), False
        else:
            du, found = first.du, True
            self.working = working_set(first.z)
            if iteration is not None:
                self.working_at[iteration] = self.working
            if self.n_passivity and self.params.passivity_soc:
                rows = StepRows(self.ocp, self.passivity_stage, self.error_stage, w0, p)
                soc = PassivityCorrections(
                    qp, self.proxqp, rows, dx_of, self.n_passivity, nU, self.params.passivity_soc, deadline
                ).run(du, first.z)
                du, socs, found, settled, limited = soc.du, soc.corrections, soc.found, soc.settled, soc.time_limited
        return Solution(
            self.plan_of_step(w0, p, du, dx_of(du)),
            found,
            first.status,
            1,
            qp_iterations=first.iterations,
            socs=socs,
            settled=settled,
            error_slack=float(du[nU]) if self.soft else 0.0,
            time_limited=limited,
        )

    def dense_qp(self, data: QpData) -> DenseQp:
        """The QP of ``data`` in ProxQP's row-major layout, with the error row's slack when soft.

        Returns:
            The dense QP (its last variable the slack when the error row is soft).
        """
        # Row-major views, as ProxQP stores its matrices (H is symmetric: H.T is H).
        H, g, C, lb, ub = data.H.T, data.g, data.C_T.T, data.lb, data.ub
        if self.soft:
            H, g, C, lb, ub = self.with_slack(H, g, C, lb, ub, self.params.error_penalty)
        return DenseQp(H, g, C, data.lo, data.hi, lb, ub)

    @staticmethod
    def with_slack(
        H: np.ndarray, g: np.ndarray, C: np.ndarray, lb: np.ndarray, ub: np.ndarray, penalty: float
    ) -> tuple:
        """The QP with a slack ``s >= 0`` on its last row (``C_last du - s``), of cost ``penalty s
        + SLACK_HESSIAN s^2 / 2``: ``(H, g, C, lb, ub)`` of the variables ``[du, s]``.

        Returns:
            ``(H, g, C, lb, ub)`` of the QP in ``[du, s]``.
        """
        n, m = H.shape[0], C.shape[0]
        Hs = np.zeros((n + 1, n + 1))
        Hs[:n, :n] = H
        Hs[n, n] = SLACK_HESSIAN
        Cs = np.zeros((m, n + 1))
        Cs[:, :n] = C
        Cs[m - 1, n] = -1.0
        return Hs, np.append(g, penalty), Cs, np.append(lb, 0.0), np.append(ub, INFINITY)
