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

    The infeasibility tolerances are the project's too. ProxQP declares a QP primal infeasible
    when a step ``dz`` of its multipliers has ``|C^T dz| <= eps_primal_inf |dz|`` (and a negative
    bound term). The condensed QP's energy rows are small: their gradient in the inputs is ``dt /
    2 (v_k + v_k+1)^T B``, so it shrinks with the velocities: 1e-4 to 1e-2 J/(N m) for the active
    rows of MuJoCo's runs (1e-4 while the base turns in place at a corner of the square), against
    the box's unit rows. At proxsuite's default of 1e-4, a multiplier step on such a row passes
    for a certificate: ProxQP calls feasible QPs (a linear program finds a point within every row
    and bound) primal infeasible after 2 iterations, and the step fails
    (``tests/data/proxqp_feasible_qp.npz``). The dual test ``|H dx| <= eps_dual_inf |dx|``
    compares with ``H``'s smallest eigenvalue (about 1e-5 on Table 2's weights): ``H`` is
    positive definite, so no certificate of that test is genuine. Both tolerances are 1e-9, below
    either scale. They decide only when ProxQP stops on a certificate, never its iterates: a QP it
    solved at 1e-4 it solves to the same bits.

    Attributes:
        eps_abs: absolute tolerance of the primal and dual residuals.
        eps_primal_inf, eps_dual_inf: tolerances of ProxQP's primal and dual infeasibility
            certificates (proxsuite's dense solver only: CasADi's ``proxqp`` plugin takes
            neither).
        max_iter: outer (proximal) iteration limit of a solve.
        max_iter_in: inner (semi-smooth Newton) iteration limit of each outer iteration
            (proxsuite's dense solver only: CasADi's ``proxqp`` plugin does not take it).
        verbose: print ProxQP's iterations.
    """

    eps_abs: float = 1e-6
    eps_primal_inf: float = 1e-9
    eps_dual_inf: float = 1e-9
    max_iter: int = 50
    max_iter_in: int = 20
    verbose: bool = False

    def apply(self, settings: object) -> None:
        """Write these into a proxsuite ``QP``'s ``settings``."""
        for name, value in asdict(self).items():
            setattr(settings, name, value)

    def casadi_options(self) -> dict:
        """These as the options of CasADi's ``proxqp`` conic plugin (its ``"proxqp"`` entry): all
        but :data:`DENSE_ONLY`, which the plugin does not take (there they are proxsuite's).

        Returns:
            The options, by name.
        """
        return {k: v for k, v in asdict(self).items() if k not in DENSE_ONLY}


#: The settings of :class:`ProxQpSettings` that only proxsuite's own dense solver takes (CasADi's
#: ``proxqp`` plugin refuses them: "User-specified option ... not recognized").
DENSE_ONLY = ("max_iter_in", "eps_primal_inf", "eps_dual_inf")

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
