"""The condensed QP of one SQP iteration, as data, and what a solve of it returns.

``min 1/2 du^T H du + g^T du`` subject to the rows ``lo <= C du <= hi`` and the box ``lb <= du <=
ub``. Constraints are numbered as ProxQP numbers its multipliers ``z``: the rows, then the box;
a multiplier is positive at an upper bound, negative at a lower one.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ssmm_pin.control.nmpc.cholesky import Factor, cho_factor

#: A constraint of the QP is active when its multiplier exceeds this.
ACTIVE_TOL = 1e-10
#: Feasibility tolerance of a step (in the rows' and bounds' units).
FEAS_TOL = 1e-7
#: Status of a QP solved on its predicted active set (not by ProxQP).
PREDICTED = "PREDICTED_ACTIVE_SET"
#: Largest norm of each of a QP's data (Hessian, gradient, rows, bounds) handed to a solver. The
#: paper's robot's condensed Hessian is about 1e2; data near 1e150 overflow in the solvers'
#: products (a prediction that diverged over the horizon: an RK4 step too long for the model).
#: "No bound" is :data:`~ssmm_pin.control.nmpc.condensing.INFINITY` = 1e20, below it.
QP_DATA_LIMIT = 1e30

#: An active set ``((constraint, side), ...)``, with side +1 upper and -1 lower.
WorkingSet = tuple[tuple[int, int], ...]


@dataclass(eq=False)
class DenseQp:
    """One dense QP (row-major views of the QP data, as ProxQP stores its matrices).

    Attributes:
        H: the Hessian (n x n, symmetric positive semidefinite).
        g: the gradient (n).
        C: the rows (m x n).
        lo, hi: the rows' bounds (m); "no bound" is a large finite value.
        lb, ub: the box on ``du`` (n).
    """

    H: np.ndarray
    g: np.ndarray
    C: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    @cached_property
    def factor(self) -> Factor | None:
        """``cho_factor(H)`` (made once, when first needed), or ``None`` when ``H`` is not
        numerically positive definite."""
        return cho_factor(self.H.T)  # H.T: H's own column-major array, no copy to Fortran order

    def excess(self, du: np.ndarray, hi: np.ndarray | None = None) -> np.ndarray:
        """How far ``du`` is past each bound (upper row bounds ``hi``, else the QP's own):
        :func:`constraint_excess`.

        Returns:
            How far past each bound ``du`` is, for the rows' upper bounds, the box's upper, the rows' lower, the
            box's lower (negative within), shape (2 (m + n),).
        """
        return constraint_excess(du, self.C, self.lo, self.hi if hi is None else hi, self.lb, self.ub)

    def feasible(self, du: np.ndarray, hi: np.ndarray | None = None) -> bool:
        """``du`` within its box and every row within its bounds (up to ``FEAS_TOL``).

        Returns:
            Whether ``du`` is feasible.
        """
        return bool(self.excess(du, hi).max() <= FEAS_TOL)


@dataclass(frozen=True)
class QpResult:
    """A solve of a :class:`DenseQp`.

    Attributes:
        du: the solution, or ``None`` if the solve failed.
        z: its multipliers (rows, then the box), or ``None``.
        status: :data:`PREDICTED`, or ProxQP's status name.
        iterations: ProxQP's iterations (0 when solved on a predicted active set).
    """

    du: np.ndarray | None
    z: np.ndarray | None
    status: str
    iterations: int = 0

    @property
    def found(self) -> bool:
        return self.du is not None


def usable(*arrays: np.ndarray) -> bool:
    """Every one of ``arrays`` is finite with a Euclidean norm of at most :data:`QP_DATA_LIMIT`
    (a QP with other data is a failed step at once, never handed to a solver). One BLAS dot
    product per array: a quarter of the time of its largest and smallest entries."""
    limit = QP_DATA_LIMIT * QP_DATA_LIMIT
    for a in arrays:
        v = a.ravel(order="K")  # a view of any contiguous array, as the QP's are
        if not float(np.dot(v, v)) <= limit:  # NaN compares False, inf and overflow exceed it
            return False
    return True


def constraint_excess(
    du: np.ndarray, C: np.ndarray, lo: np.ndarray, hi: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> np.ndarray:
    """How far ``du`` is past each bound, numbered as ProxQP's multipliers (rows, then the box)
    for the upper bounds, then again for the lower ones: ``[C du - hi, du - ub, lo - C du,
    lb - du]`` (<= 0 where it holds)."""
    Cdu = C @ du
    return np.concatenate([Cdu - hi, du - ub, lo - Cdu, lb - du])


def working_set(z: np.ndarray) -> WorkingSet:
    """The active set of a QP's multipliers ``z`` (ProxQP's: rows, then the box; positive at an
    upper bound): ``((constraint, side), ...)``, side +1 upper, -1 lower.

    Returns:
        The active set, as ``(constraint index, side)`` pairs, in the order of ``z``.
    """
    return tuple((int(j), 1 if z[j] > 0 else -1) for j in np.flatnonzero(np.abs(z) > ACTIVE_TOL))
