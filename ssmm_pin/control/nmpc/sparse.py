"""One RTI step on the sparse stage-structured QP, by a CasADi conic plugin (HPIPM, ...)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ssmm_pin.control.nmpc.deadline import NONE
from ssmm_pin.control.nmpc.linearization import QpFunctions
from ssmm_pin.control.nmpc.proxqp import PROXQP
from ssmm_pin.control.nmpc.qp import usable
from ssmm_pin.control.nmpc.results import Solution, non_finite

if TYPE_CHECKING:
    from ssmm_pin.control.nmpc.ocp import Ocp

#: Iteration limits of the sparse QP's plugins (HPIPM's is its ``iter_max`` below; ProxQP's are
#: :data:`~ssmm_pin.control.nmpc.proxqp.PROXQP`'s): bounded, as every solver of a step is.
OSQP_MAX_ITER, QRQP_MAX_ITER = 4000, 200


class SparseRti:
    """One RTI step on the sparse stage-structured QP, by a CasADi conic plugin (HPIPM, ...).

    The plugin's one call has no deadline to look at (``solve`` takes one, as every step
    solver does, and ignores it); its iterations are bounded.
    """

    def __init__(self, ocp: Ocp, functions: QpFunctions):
        self.ocp, p = ocp, ocp.params
        self.qp_data, self.lbg, self.ubg = functions.qp, functions.lbg, functions.ubg
        N, nx, nu = ocp.N, ocp.nx, ocp.nu
        opts = self.options(p.qp_solver)
        if p.qp_solver == "hpipm":
            ng = 1 if p.passivity == "energy" else 0
            opts.update({"N": N, "nx": [nx] * (N + 1), "nu": [nu] * N + [0], "ng": [ng] * N + [0]})
        fn = functions.qp
        self.qp = ca.conic("nmpc_qp", p.qp_solver, {"h": fn.sparsity_out(0), "a": fn.sparsity_out(2)}, opts)

    @staticmethod
    def options(qp_solver: str) -> dict:
        """Options of the conic plugin ``qp_solver``.

        Returns:
            The options, by name.
        """
        if qp_solver == "proxqp":
            return {"error_on_fail": False, "proxqp": PROXQP.casadi_options()}
        if qp_solver == "hpipm":
            # "inf": HPIPM boxes every state; with CasADi's default 1e8 for the absent bounds it
            # stalled at its iteration limit on every step; 1e4 is far above any state.
            return {"error_on_fail": False, "inf": 1e4, "hpipm": {"mode": "speed", "iter_max": 50}}
        if qp_solver == "osqp":
            return {
                "error_on_fail": False,
                "osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": OSQP_MAX_ITER},
            }
        if qp_solver == "qrqp":
            return {"error_on_fail": False, "print_iter": False, "print_header": False, "max_iter": QRQP_MAX_ITER}
        return {"error_on_fail": False, "print_problem": False}

    def use(self, functions: QpFunctions) -> None:
        """Evaluate ``functions`` from now on (the compiled twins of the ones it has)."""
        self.qp_data = functions.qp

    def reset(self) -> None:
        pass

    def solve(self, w0: np.ndarray, p: np.ndarray, deadline: float = NONE, iteration: int | None = None) -> Solution:
        """One RTI step from the plan ``w0``, the sparse QP by the conic plugin; QP data that are
        not finite are a failed step handed to no solver.

        Returns:
            The step's solution, with its plan, whether it was found, and its counts.
        """
        H, g, A, G = self.qp_data(w0, p)
        Gv = np.asarray(G).ravel()
        if not usable(Gv, np.asarray(g).ravel(), np.asarray(H.nonzeros()), np.asarray(A.nonzeros())):
            return non_finite(w0)
        nx = self.ocp.nx
        lbx, ubx = self.ocp.lbx - w0, self.ocp.ubx - w0
        lbx[:nx] = ubx[:nx] = p[:nx] - w0[:nx]  # x_0 = measurement
        sol = self.qp(h=H, g=g, a=A, lbx=lbx, ubx=ubx, lba=self.lbg - Gv, uba=self.ubg - Gv)
        st = self.qp.stats()
        dw = np.asarray(sol["x"]).ravel()
        found = bool(st.get("success", False)) and bool(np.all(np.isfinite(dw)))
        return Solution(w0 + dw, found, st.get("return_status", ""), 1)
