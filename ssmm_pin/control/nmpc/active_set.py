"""The condensed QP solved on a predicted active set: equality-constrained QPs on ``H``'s
Cholesky factor, checked against the QP's KKT conditions, with ProxQP as the fallback.

:func:`solve_qp` is the QP solve of the condensed RTI; :class:`ActiveSetSystem` is the direct
solve its passivity corrections repeat on a fixed set of active rows.
"""

from __future__ import annotations

import numpy as np

from ssmm_pin.control.nmpc.cholesky import Factor, cho_solve
from ssmm_pin.control.nmpc.deadline import NONE, TIME_LIMIT, passed
from ssmm_pin.control.nmpc.proxqp import DenseProxQp
from ssmm_pin.control.nmpc.qp import ACTIVE_TOL, FEAS_TOL, PREDICTED, DenseQp, QpResult, WorkingSet

#: Changes of a start's active set (one constraint in or out) before ProxQP solves the QP.
ACTIVE_SET_CHANGES = 4


def solve_qp(
    qp: DenseQp, guess: WorkingSet, proxqp: DenseProxQp, hi: np.ndarray | None = None, deadline: float = NONE
) -> QpResult:
    """``qp`` (upper row bounds ``hi``, else its own) from the active set ``guess``, then from no
    active constraint: each start is amended up to ``ACTIVE_SET_CHANGES`` times (the most violated
    constraint joins, or the constraint with the most wrongly signed multiplier leaves) until it is
    the QP's KKT point; else by ``proxqp``, unless the ``deadline`` (:mod:`.deadline`) has passed:
    then unsolved, with the status :data:`~ssmm_pin.control.nmpc.deadline.TIME_LIMIT`.

    Returns:
        The result (:class:`~ssmm_pin.control.nmpc.qp.QpResult`), with the step ``du`` and its
        multipliers ``z`` (``None`` when unsolved), the status
        (:data:`~ssmm_pin.control.nmpc.qp.PREDICTED` on an amended active set, else ProxQP's) and
        ProxQP's iterations.
    """
    hi = qp.hi if hi is None else hi
    if qp.factor is not None:
        tried = set()
        for ws in dict.fromkeys((guess, ())):
            for _ in range(ACTIVE_SET_CHANGES + 1):
                if ws in tried:
                    break
                tried.add(ws)
                result, ws = on_working_set(qp, ws, hi)
                if result is not None:
                    return result
    if passed(deadline):
        return QpResult(None, None, TIME_LIMIT)
    return proxqp.solve(qp, hi)


def on_working_set(qp: DenseQp, ws: WorkingSet, hi: np.ndarray) -> tuple[QpResult | None, WorkingSet]:
    """The equality-constrained QP of the active set ``ws``: ``(result, ws)`` if it is the QP's KKT
    point (feasible within ``FEAS_TOL``, multipliers of their sides' sign), else ``(None,
    amended)`` with the amended active set: without the constraint of the most wrongly signed
    multiplier, or with the most violated constraint."""
    C, g, factor = qp.C, qp.g, qp.factor
    if factor is None:  # no equality-constrained QP without H's factor
        return None, ()
    m, n = C.shape
    if ws:
        idx = np.array([j for j, _ in ws])
        side = np.array([s for _, s in ws], dtype=float)
        if max(ws)[0] < m:  # rows only: the usual set, of passivity rows
            CW = C[idx]
        else:
            rows = idx < m
            CW = np.zeros((idx.size, n))
            CW[rows] = C[idx[rows]]
            CW[~rows, idx[~rows] - m] = 1.0
        b = np.array([bound(qp, hi, j, s) for j, s in ws])
        RHS = np.empty((n, idx.size + 1), order="F")  # [g, CW^T], in LAPACK's layout
        RHS[:, 0] = g
        RHS[:, 1:] = CW.T
        X = cho_solve(factor, RHS, overwrite=True)
        Hg, Y = X[:, 0], X[:, 1:]
        try:
            zW = np.linalg.solve(CW @ Y, -(b + CW @ Hg))
        except np.linalg.LinAlgError:  # dependent constraints
            return None, ()
        signed = side * zW
        if np.any(signed < -ACTIVE_TOL):
            drop = int(np.argmin(signed))
            return None, ws[:drop] + ws[drop + 1 :]
        du = -Hg - Y @ zW
    else:
        du = -cho_solve(factor, g)
    if not np.isfinite(du.sum()):
        return None, ()
    excess = qp.excess(du, hi)
    worst = int(np.argmax(excess))
    if excess[worst] > FEAS_TOL:
        j = worst % (m + n)
        return None, tuple(sorted((*ws, (j, 1 if worst < m + n else -1))))
    z = np.zeros(m + n)
    if ws:
        z[idx] = zW
    return QpResult(du, z, PREDICTED), ws


def bound(qp: DenseQp, hi: np.ndarray, j: int, side: int) -> float:
    """The bound of constraint ``j`` (numbered as ProxQP's multipliers) on its ``side`` (+1 upper,
    -1 lower), with the upper row bounds ``hi``."""
    m = hi.size
    if side > 0:
        return float(hi[j]) if j < m else float(qp.ub[j - m])
    return float(qp.lo[j]) if j < m else float(qp.lb[j - m])


class ActiveSetSystem:
    """The QP's rows ``active`` as equalities, ready for repeated solves with moving bounds.

    Computed once per active set from ``H``'s Cholesky factor: ``H^-1 g``, ``Y = H^-1 C_A^T``,
    ``S = C_A Y`` and ``C_A H^-1 g``; the inverses of ``S``'s principal blocks are cached as they
    are needed.
    """

    def __init__(self, factor: Factor, g: np.ndarray, C: np.ndarray, active: np.ndarray):
        X = cho_solve(factor, np.column_stack([g, C[active].T]))
        self.Hg, self.Y = X[:, 0], X[:, 1:]
        CA = C[active]
        self.S, self.CAHg = CA @ self.Y, CA @ self.Hg
        self._minus_Hg = -self.Hg
        self._all = tuple(range(len(active)))
        #: Per subset of the rows: the inverse of its block of S, and its columns of Y.
        self._inverses: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def step(self, b_active: np.ndarray) -> np.ndarray | None:
        """``argmin 1/2 du^T H du + g^T du`` with the active rows as equalities ``C_A du = b_A``;
        while a multiplier is negative, the row with the most negative one leaves. ``None`` if a
        block of ``S`` is singular.

        Returns:
            The step ``du``, or ``None``.
        """
        keep = np.arange(len(b_active))
        key = self._all
        while key:
            if key not in self._inverses:
                try:
                    block = self.S if key is self._all else self.S[np.ix_(keep, keep)]
                    self._inverses[key] = (np.linalg.inv(block), self.Y[:, keep])
                except np.linalg.LinAlgError:
                    return None
            inverse, Yk = self._inverses[key]
            # multipliers of C_A du <= b_A (>= 0 when the row holds the step back)
            if key is self._all:
                lam = inverse @ -(b_active + self.CAHg)
            else:
                lam = inverse @ -(b_active[keep] + self.CAHg[keep])
            if lam.min() >= 0.0:
                return self._minus_Hg - Yk @ lam
            keep = np.delete(keep, int(np.argmin(lam)))
            key = tuple(keep.tolist())
        return -self.Hg
