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

    Both iteration limits are the project's, not proxsuite's defaults (10 000 outer, 1 500 inner
    per outer: on a QP of non-finite or overflowing data, about 300 000 iterations, 6 s, were
    measured). The QPs the condensed RTI hands over take at most 6 inner iterations in all
    (MuJoCo's and our plant's square, the lemniscate), so a solve is bounded at ``max_iter *
    (max_iter_in + 1)`` = 1 050 iterations, about 40 ms on the paper's robot.

    Attributes:
        eps_abs: absolute tolerance of the primal and dual residuals.
        max_iter: outer (proximal) iteration limit of a solve.
        max_iter_in: inner (semi-smooth Newton) iteration limit of each outer iteration
            (proxsuite's dense solver only: CasADi's ``proxqp`` plugin does not take it).
        verbose: print ProxQP's iterations.
    """

    eps_abs: float = 1e-6
    max_iter: int = 50
    max_iter_in: int = 20
    verbose: bool = False

    def apply(self, settings: object) -> None:
        """Write these into a proxsuite ``QP``'s ``settings``."""
        for name, value in asdict(self).items():
            setattr(settings, name, value)

    def casadi_options(self) -> dict:
        """These as the options of CasADi's ``proxqp`` conic plugin (its ``"proxqp"`` entry): all
        but ``max_iter_in``, which the plugin does not take (its inner limit is proxsuite's).

        Returns:
            The options, by name.
        """
        options = asdict(self)
        del options["max_iter_in"]
        return options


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
        """Make ``qp`` (with the upper row bounds ``hi``) the QP ProxQP holds; returns ProxQP.

        Returns:
            proxsuite's dense ``QP``, set up with ``qp``.
        """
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
        """``qp`` with the upper row bounds ``hi`` (else its own) by ProxQP.

        Returns:
            The result, with ``du`` and ``z`` (``None`` when ProxQP did not solve it), its status and
            iterations.
        """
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
