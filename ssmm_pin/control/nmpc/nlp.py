"""The whole NLP by ``casadi.nlpsol`` (IPOPT, FATROP, sqpmethod)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ssmm_pin.control.nmpc.deadline import NONE
from ssmm_pin.control.nmpc.proxqp import PROXQP
from ssmm_pin.control.nmpc.results import Solution

if TYPE_CHECKING:
    from ssmm_pin.control.nmpc.ocp import Ocp


class NlpSolver:
    """The whole NLP by ``casadi.nlpsol`` (``params.solver``: ipopt, fatrop, sqpmethod), with the
    constraint multipliers of the last success as the next warm start. Its iterations are bounded
    by ``params.max_iter``; a finite ``params.time_limit`` is IPOPT's ``max_wall_time`` (the others
    cannot be stopped in a call: the controller flags their late steps)."""

    def __init__(self, ocp: Ocp):
        self.ocp = ocp
        self.nlp = ca.nlpsol("nmpc_nlp", ocp.params.solver, ocp.nlp, self.options(ocp))
        self.lam_g: np.ndarray | None = None  # the last success's constraint multipliers

    @staticmethod
    def options(ocp: Ocp) -> dict:
        """Options of ``nlpsol`` for ``ocp.params.solver``.

        Returns:
            The options, by name.
        """
        p = ocp.params
        common = {"expand": True, "print_time": False, "error_on_fail": False}
        if p.solver == "ipopt":
            return {
                **common,
                "ipopt": {
                    "print_level": 0,
                    "max_iter": p.max_iter,
                    "tol": 1e-6,
                    "sb": "yes",
                    "warm_start_init_point": "yes",
                    "mu_init": 1e-3,
                    **({"max_wall_time": p.time_limit} if np.isfinite(p.time_limit) else {}),
                },
            }
        if p.solver == "fatrop":
            return {
                **common,
                "structure_detection": "auto",
                "equality": [bool(lo == hi) for lo, hi in zip(ocp.lbg, ocp.ubg)],
                "fatrop": {"print_level": 0, "max_iter": p.max_iter},
            }
        return {
            **common,
            "qpsol": "proxqp",
            "max_iter": p.max_iter,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "qpsol_options": {"error_on_fail": False, "proxqp": PROXQP.casadi_options()},
            "convexify_strategy": "regularize",
        }

    def reset(self) -> None:
        self.lam_g = None

    def solve(self, w0: np.ndarray, p: np.ndarray, deadline: float = NONE) -> Solution:
        """The NLP from the plan ``w0``, warm-started with the last success's multipliers.

        Returns:
            The solution, with the solver's plan, found when it converged to a finite plan.
        """
        o = self.ocp
        sol = self.nlp(
            x0=w0,
            p=p,
            lbx=o.lbx,
            ubx=o.ubx,
            lbg=o.lbg,
            ubg=o.ubg,
            **({} if self.lam_g is None else {"lam_g0": self.lam_g}),
        )
        st = self.nlp.stats()
        w = np.asarray(sol["x"]).ravel()
        found = bool(st.get("success", False)) and bool(np.isfinite(w.sum()))
        if found:
            self.lam_g = np.asarray(sol["lam_g"]).ravel()
        return Solution(w, found, st.get("return_status", ""), int(st.get("iter_count", -1)))
