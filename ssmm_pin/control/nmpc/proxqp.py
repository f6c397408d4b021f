"""proxsuite's ProxQP: the one settings object of every QP the NMPC hands it, and the dense
solver of the condensed QP.

:data:`PROXQP` configures the condensed RTI's fallback (:class:`DenseProxQp`), the sparse RTI's
``proxqp`` conic plugin and CasADi's ``sqpmethod``'s QPs.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import proxsuite

from ssmm_pin.control.nmpc.qp import DenseQp, QpResult


@dataclass(frozen=True)
class ProxQpSettings:
    """ProxQP's settings.

    Attributes:
        eps_abs: absolute tolerance of the primal and dual residuals.
        max_iter: iteration limit of a solve.
        verbose: print ProxQP's iterations.
    """

    eps_abs: float = 1e-6
    max_iter: int = 200
    verbose: bool = False

    def apply(self, settings) -> None:
        """Write these into a proxsuite ``QP``'s ``settings``."""
        for name, value in asdict(self).items():
            setattr(settings, name, value)

    def casadi_options(self) -> dict:
        """These as the options of CasADi's ``proxqp`` conic plugin (its ``"proxqp"`` entry)."""
        return asdict(self)


#: The NMPC's ProxQP settings.
PROXQP = ProxQpSettings()


class DenseProxQp:
    """proxsuite's dense ProxQP with a box, made on the first solve and updated after.

    It keeps its state (factorizations, the last solution) from one QP to the next, as ProxQP does;
    re-solving the QP it holds with other row bounds moves only the bounds (same ``H`` and rows:
    no new factorization).
    """

    def __init__(self, settings: ProxQpSettings = PROXQP):
        self.settings = settings
        self.reset()

    def reset(self) -> None:
        self.qp: proxsuite.proxqp.dense.QP | None = None
        self._held: DenseQp | None = None

    def load(self, qp: DenseQp, hi: np.ndarray) -> proxsuite.proxqp.dense.QP:
        """Make ``qp`` (with the upper row bounds ``hi``) the QP ProxQP holds; returns ProxQP."""
        solver = self.qp
        if solver is None:
            solver = self.qp = proxsuite.proxqp.dense.QP(qp.H.shape[0], 0, qp.C.shape[0], True)
            self.settings.apply(solver.settings)
            solver.init(qp.H, qp.g, None, None, qp.C, qp.lo, hi, qp.lb, qp.ub)
        else:
            solver.update(qp.H, qp.g, None, None, qp.C, qp.lo, hi, qp.lb, qp.ub)
        self._held = qp
        return solver

    def solve(self, qp: DenseQp, hi: np.ndarray | None = None) -> QpResult:
        """``qp`` with the upper row bounds ``hi`` (else its own) by ProxQP."""
        hi = qp.hi if hi is None else hi
        solver = self.qp
        if solver is not None and self._held is qp:
            solver.update(l=qp.lo, u=hi, l_box=qp.lb, u_box=qp.ub)
        else:
            solver = self.load(qp, hi)
        solver.solve()
        res = solver.results
        status = res.info.status.name
        if res.info.status != proxsuite.proxqp.PROXQP_SOLVED or not np.isfinite(res.x.sum()):
            return QpResult(None, None, status, res.info.iter)
        return QpResult(res.x.copy(), res.z.copy(), status, res.info.iter)
