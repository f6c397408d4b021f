"""How many SQP steps a control step takes: the real-time iteration with an early stop, and the
SQP iterated to convergence. Each wraps a one-step solver (``step.solve(w, p) -> Solution``:
:class:`~ssmm_pin.control.nmpc.condensed.CondensedRti` or
:class:`~ssmm_pin.control.nmpc.sparse.SparseRti`)."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ssmm_pin.control.nmpc.deadline import NONE, passed
from ssmm_pin.control.nmpc.results import Solution

if TYPE_CHECKING:
    from ssmm_pin.control.nmpc.condensed import CondensedRti
    from ssmm_pin.control.nmpc.ocp import Ocp
    from ssmm_pin.control.nmpc.sparse import SparseRti


def step_size(ocp: Ocp, w_new: np.ndarray, w_old: np.ndarray) -> float:
    """The largest change of the plan, scaled by ``ocp.w_scale`` (states as they are, inputs by
    their bounds): what "rti" and "sqp" compare with ``rti_step_tol`` and ``sqp_tol``."""
    return float(np.max(np.abs(w_new - w_old) / ocp.w_scale))


class _Iterations:
    """SQP steps of the one-step solver ``step`` on ``ocp`` (subclasses say how many)."""

    def __init__(self, ocp: Ocp, step: CondensedRti | SparseRti):
        self.ocp, self.step = ocp, step

    def reset(self) -> None:
        self.step.reset()


class EarlyStoppedRti(_Iterations):
    """The real-time iteration: one SQP step (``step.solve``) per control step, and another, up to
    ``params.rti_max_iter`` in all, only while the last one did not converge enough: its passivity
    corrections did not settle, or its step (scaled by ``ocp.w_scale``) was larger than
    ``params.rti_step_tol`` (an SQP with an early stop: a further iteration runs where the slip the
    model does not know moves the plan most; see docs/design/rti.md). No further iteration starts
    after the ``deadline``; one that reaches it unsolved leaves the last iteration's plan. With
    ``params.per_iteration_active_set`` each iteration tells the step which it is (``iteration``),
    so that its QP starts from that iteration's last active set."""

    def solve(self, w: np.ndarray, p: np.ndarray, deadline: float = NONE) -> Solution:
        """Up to ``params.rti_max_iter`` RTI steps from the plan ``w`` (see the class).

        Returns:
            The last step's solution, with the iterations and corrections over all of them.
        """
        params = self.ocp.params
        each = params.per_iteration_active_set  # each iteration's QP from that iteration's last active set
        sol, socs, it = self.step.solve(w, p, deadline, iteration=1 if each else None), 0, 1
        while True:
            socs += sol.socs
            if not sol.found or it >= params.rti_max_iter:
                break
            size = step_size(self.ocp, sol.w, w)
            if sol.settled and size <= params.rti_step_tol:
                break
            if passed(deadline):  # a further iteration was due: the best plan so far, flagged
                sol = replace(sol, time_limited=True)
                break
            w, last = sol.w, sol
            it += 1
            sol = self.step.solve(w, p, deadline, iteration=it if each else None)
            if sol.time_limited and not sol.found:  # out of time before its QP: the last plan
                sol = replace(last, time_limited=True)
                break
        return replace(sol, iterations=it, socs=socs)


class Sqp(_Iterations):
    """Gauss-Newton SQP: an RTI step (``step.solve``) repeated until the step, scaled by
    ``ocp.w_scale``, is below ``params.sqp_tol``, at most ``params.max_iter`` times, and none
    after the ``deadline``: then the last iterate, flagged ``time_limited``."""

    def solve(self, w: np.ndarray, p: np.ndarray, deadline: float = NONE) -> Solution:
        """RTI steps from the plan ``w`` until the SQP converges (see the class).

        Returns:
            The last iterate's solution, with the iterations and corrections over all of them.
        """
        params = self.ocp.params
        sol = self.step.solve(w, p, deadline)
        for it in range(1, params.max_iter + 1):
            if not sol.found:  # failed, or out of time before its QP (then the last iterate stands)
                found = sol.time_limited and it > 1
                return replace(sol, w=w, found=found, iterations=it - 1 if found else it)
            size = step_size(self.ocp, sol.w, w)
            w = sol.w
            if size < params.sqp_tol:
                return replace(sol, iterations=it, step=size)
            if it == params.max_iter:
                break
            if sol.time_limited or passed(deadline):
                return replace(sol, status="time limit", iterations=it, step=size, time_limited=True)
            sol = self.step.solve(w, p, deadline)
        return replace(sol, w=w, found=False, status="iteration limit", iterations=params.max_iter, step=size)
