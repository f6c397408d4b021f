"""Solvers of the OCP: each ``solve(w0, p) -> Solution`` from a warm start ``w0``.

- :class:`CondensedRti`: one Gauss-Newton SQP step on the condensed QP (on its predicted active
  set, else proxsuite's dense ProxQP), with second-order corrections of the active passivity rows;
- :class:`SparseRti`: the same step on the stage-structured QP by a CasADi conic plugin;
- :class:`Sqp`: an RTI step iterated until it is below ``sqp_tol`` (scaled);
- :class:`NlpSolver`: ``casadi.nlpsol`` (IPOPT, FATROP, sqpmethod) on the whole NLP.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import proxsuite
from scipy.linalg.lapack import get_lapack_funcs

from ssmm_pin.control.nmpc.linearization import QpFunctions
from ssmm_pin.control.nmpc.params import PASSIVITY_EPS
from ssmm_pin.dynamics.codegen import BufferedFunction

#: A constraint of the QP is active when its ProxQP multiplier exceeds this.
ACTIVE_TOL = 1e-10
#: The passivity corrections stop when no row's shift changes by more than this [J].
SOC_TOL = 1e-7
#: Feasibility tolerance of the corrected steps (in the rows' and bounds' units).
FEAS_TOL = 1e-7
#: Range of measured slopes (row against its bound) the secant corrections trust; else slope 1.
SECANT_SLOPES = (0.05, 20.0)
#: Changes of a start's active set (one constraint in or out) before ProxQP solves the QP.
ACTIVE_SET_CHANGES = 4
#: Status of a QP solved on its predicted active set (not by ProxQP).
PREDICTED = "PREDICTED_ACTIVE_SET"
#: Hessian of the soft error row's slack [1/J^2] (keeps the QP's Hessian positive definite; the
#: slack's cost is its L1 penalty).
SLACK_HESSIAN = 1e-3
#: "No bound" of the dense QP's rows and box (as linearization.INFINITY).
_FREE = 1e20


@dataclass
class Solution:
    """What a solver found.

    Attributes:
        w: the plan (the warm start itself when nothing usable was found).
        found: the solver succeeded (QP solved, NLP converged) and ``w`` is finite.
        status: the solver's own status text.
        iterations: SQP iterations (1 for an RTI step).
        extras: solver details: ``qp_iterations``, ``socs`` (passivity corrections), ``step``...
    """

    w: np.ndarray
    found: bool
    status: str = ""
    iterations: int = 0
    extras: dict = field(default_factory=dict)


def _non_finite(w0: np.ndarray) -> Solution:
    return Solution(w0, False, "non-finite linearization", 0)


# LAPACK's Cholesky factorization and solve, called directly (scipy.linalg's checking wrappers
# cost as much as the factorization of z1's 160 x 160 Hessian).
_POTRF, _POTRS = get_lapack_funcs(("potrf", "potrs"), dtype=np.float64)


def cho_factor(H: np.ndarray):
    """The upper Cholesky factor of the symmetric ``H`` as ``(factor, lower=False)`` (the layout of
    ``scipy.linalg.cho_factor``), or ``None`` if ``H`` is not numerically positive definite."""
    c, info = _POTRF(H, lower=False, clean=False)
    return (c, False) if info == 0 else None


def cho_solve(factor, b: np.ndarray) -> np.ndarray:
    """``H^-1 b`` from ``cho_factor(H)`` (or ``scipy.linalg.cho_factor``'s)."""
    x, info = _POTRS(factor[0], b, lower=factor[1])
    if info != 0:
        raise np.linalg.LinAlgError(f"potrs: argument {-info} is invalid")
    return x


def constraint_excess(du, C, lo, hi, lb, ub) -> np.ndarray:
    """How far ``du`` is past each bound, numbered as ProxQP's multipliers (rows, then the box)
    for the upper bounds, then again for the lower ones: ``[C du - hi, du - ub, lo - C du,
    lb - du]`` (<= 0 where it holds)."""
    Cdu = C @ du
    return np.concatenate([Cdu - hi, du - ub, lo - Cdu, lb - du])


def working_set(z: np.ndarray) -> tuple:
    """The active set of a QP's multipliers ``z`` (ProxQP's: rows, then the box; positive at an
    upper bound): ``((constraint, side), ...)``, side +1 upper, -1 lower."""
    return tuple((int(j), 1 if z[j] > 0 else -1) for j in np.flatnonzero(np.abs(z) > ACTIVE_TOL))


class _Qp:
    """The condensed QP of one SQP iteration (views of the QP data) and its two solvers: the
    equality-constrained QP of a predicted active set on ``H``'s Cholesky factor (made once, when
    first needed), and ProxQP. Rows ``lo <= C du <= hi``, box ``lb <= du <= ub``."""

    def __init__(self, rti, H, g, C, lo, hi, lb, ub):
        self.rti, self.H, self.g, self.C, self.lo, self.hi, self.lb, self.ub = rti, H, g, C, lo, hi, lb, ub
        self.iterations = 0  # ProxQP's, over this QP's solves
        self._factor, self._factored, self._loaded = None, False, False

    @property
    def factor(self):
        """``cho_factor(H)``, or ``None`` when ``H`` is not numerically positive definite."""
        if not self._factored:
            self._factored = True
            self._factor = cho_factor(self.H.T)  # H.T: H's own column-major array, no copy to Fortran order
        return self._factor

    def solve(self, guess: tuple, hi: np.ndarray | None = None):
        """The QP (upper row bounds ``hi``, else its own) from the active set ``guess``, then from
        no active constraint: each start is amended up to ``ACTIVE_SET_CHANGES`` times (the most
        violated constraint joins, or the constraint with the most wrongly signed multiplier
        leaves) until it is the QP's KKT point; else ProxQP. Returns (du, z, status); du is
        ``None`` if it failed."""
        hi = self.hi if hi is None else hi
        if self.factor is not None:
            tried = set()
            for ws in dict.fromkeys((guess, ())):
                for _ in range(ACTIVE_SET_CHANGES + 1):
                    if ws in tried:
                        break
                    tried.add(ws)
                    solution, ws = self.on_working_set(ws, hi)
                    if solution is not None:
                        return (*solution, PREDICTED)
        return self.by_proxqp(hi)

    def on_working_set(self, ws: tuple, hi: np.ndarray) -> tuple:
        """The equality-constrained QP of the active set ``ws``: ``((du, z), ws)`` if it is the QP's
        KKT point (feasible within ``FEAS_TOL``, multipliers of their sides' sign), else ``(None,
        amended)`` with the amended active set: without the constraint of the most wrongly signed
        multiplier, or with the most violated constraint."""
        C, g = self.C, self.g
        m, n = C.shape
        if ws:
            idx = np.array([j for j, _ in ws])
            side = np.array([s for _, s in ws], dtype=float)
            rows = idx < m
            CW = np.zeros((idx.size, n))
            CW[rows] = C[idx[rows]]
            CW[~rows, idx[~rows] - m] = 1.0
            b = np.where(side > 0, np.concatenate([hi, self.ub])[idx], np.concatenate([self.lo, self.lb])[idx])
            X = cho_solve(self.factor, np.column_stack([g, CW.T]))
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
            du = -cho_solve(self.factor, g)
        if not np.isfinite(du.sum()):
            return None, ()
        excess = constraint_excess(du, C, self.lo, hi, self.lb, self.ub)
        worst = int(np.argmax(excess))
        if excess[worst] > FEAS_TOL:
            j = worst % (m + n)
            return None, tuple(sorted((*ws, (j, 1 if worst < m + n else -1))))
        z = np.zeros(m + n)
        if ws:
            z[idx] = zW
        return (du, z), ws

    def by_proxqp(self, hi: np.ndarray):
        """The QP by ProxQP: loaded with this QP on the first call, then only its bounds move."""
        if self._loaded:
            qp = self.rti.qp
            qp.update(l=self.lo, u=hi, l_box=self.lb, u_box=self.ub)  # same H and rows: no new factorization
            qp.solve()
        else:
            qp = self.rti.proxqp(self.H, self.g, self.C, self.lo, hi, self.lb, self.ub)
            self._loaded = True
        res = qp.results
        self.iterations += res.info.iter
        if res.info.status != proxsuite.proxqp.PROXQP_SOLVED or not np.isfinite(res.x.sum()):
            return None, None, res.info.status.name
        return res.x.copy(), res.z.copy(), res.info.status.name


class CondensedRti:
    """One RTI step on the condensed QP: a predicted active set, else proxsuite's dense ProxQP.

    The QP is first solved on the active set of the previous step's QP (then on no active
    constraint): one Cholesky factorization of ``H`` (LAPACK) and the equality-constrained QP of
    that set. Its solution is taken only if it is the QP's KKT point: every bound and row holds
    (``FEAS_TOL``) and every multiplier has the sign of its side. Otherwise ProxQP (warm-started)
    solves the QP. On this OCP the active set rarely changes from one control step to the next, so
    ProxQP runs in a few percent of the steps (``extras["qp_iterations"]`` is 0 for a predicted
    one); both give the same solution, to ProxQP's tolerance (tested).

    With ``passivity="error"`` the QP's last row is the first input's error row; when soft
    (``error_penalty`` finite), the QP gains a slack ``s >= 0`` on it (``row - s <= eps``) with
    the cost ``error_penalty s + SLACK_HESSIAN s^2 / 2`` (an exact penalty: the hard row's
    solution whenever its multiplier is below the penalty); ``extras["error_slack"]`` [J] is the
    slack of the step.

    After a step in which a passivity row is active, that row's bound is shifted by its
    linearization error at the new plan (the nonlinear row minus its linear model along the step)
    and the QP re-solved with the same Hessian and rows, up to ``params.passivity_soc`` times
    (second-order corrections, e.g. Nocedal and Wright, Numerical Optimization, sec. 15.6). The
    shift is zero at a converged plan, so the problem solved is unchanged; without it the step
    chatters under disturbance (the rows are concave in u: their tangent cuts off the optimum).
    """

    def __init__(self, ocp, functions: QpFunctions):
        self.ocp, self.params = ocp, ocp.params
        self.qp_data = BufferedFunction(functions.qp)
        self.states = BufferedFunction(functions.states)
        self.passivity_stage = (
            BufferedFunction(functions.passivity_stage) if functions.passivity_stage is not None else None
        )
        self.error_stage = BufferedFunction(functions.error_stage) if functions.error_stage is not None else None
        #: Passivity rows at the end of the QP's rows: N energy rows, or the one error row.
        self.n_passivity = {"energy": ocp.N, "error": 1}.get(self.params.passivity, 0)
        self.soft = self.error_stage is not None and np.isfinite(self.params.error_penalty)
        self.reset()

    def reset(self) -> None:
        self.qp = None
        #: The active set of the last QP: ((constraint, side), ...), constraints numbered as
        #: ProxQP's multipliers ``z`` (rows, then the box on ``du``), side +1 upper, -1 lower.
        self.working = ()

    def plan_of_step(self, w0: np.ndarray, pvec: np.ndarray, du: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """The plan ``w0 + dw`` of a condensed QP step ``du`` whose states move by ``dx``
        (:attr:`states`)."""
        N, nx, nu, nz = self.ocp.N, self.ocp.nx, self.ocp.nu, self.ocp.nz
        w = w0.copy()
        Zw = w[: N * nz].reshape(N, nz)
        Zw[:, nx:] += du[: N * nu].reshape(N, nu)
        Zw[1:, :nx] += dx[: (N - 1) * nx].reshape(N - 1, nx)
        w[-nx:] += dx[-nx:]
        w[:nx] = pvec[:nx]
        return w

    def solve(self, w0: np.ndarray, pvec: np.ndarray) -> Solution:
        H, g, C_T, lo, hi, lb, ub, A, B, c = self.qp_data(w0, pvec)
        nU = self.ocp.N * self.ocp.nu
        dx_of = lambda du: self.states(A, B, c, du[:nU])[0]  # noqa: E731
        # Row-major views, as ProxQP stores its matrices (H is symmetric: H.T is H).
        H, C = H.T, C_T.T
        if not np.isfinite(H.sum() + C_T.sum() + g.sum()):  # any NaN or inf makes the sum one
            return _non_finite(w0)
        if self.soft:
            H, g, C, lb, ub = self.with_slack(H, g, C, lb, ub, self.params.error_penalty)
        qp = _Qp(self, H, g, C, lo, hi, lb, ub)
        du, z, status = qp.solve(self.working)
        found = du is not None
        qp_iterations = qp.iterations
        socs, settled = 0, True
        if found:
            self.working = working_set(z)
            if self.n_passivity and self.params.passivity_soc:
                du, socs, found, settled = self._passivity_corrections(w0, pvec, qp, du, z, dx_of)
        else:
            du = np.zeros_like(g)
        extras = {"qp_iterations": qp_iterations, "socs": socs, "settled": settled}
        if self.soft:
            extras["error_slack"] = float(du[nU])
        return Solution(self.plan_of_step(w0, pvec, du, dx_of(du)), found, status, 1, extras)

    @staticmethod
    def with_slack(H, g, C, lb, ub, penalty: float) -> tuple:
        """The QP with a slack ``s >= 0`` on its last row (``C_last du - s``), of cost ``penalty s
        + SLACK_HESSIAN s^2 / 2``: ``(H, g, C, lb, ub)`` of the variables ``[du, s]``."""
        n, m = H.shape[0], C.shape[0]
        Hs = np.zeros((n + 1, n + 1))
        Hs[:n, :n] = H
        Hs[n, n] = SLACK_HESSIAN
        Cs = np.zeros((m, n + 1))
        Cs[:, :n] = C
        Cs[m - 1, n] = -1.0
        return Hs, np.append(g, penalty), Cs, np.append(lb, 0.0), np.append(ub, _FREE)

    def _row_value(self, k: int, x: np.ndarray, u: np.ndarray, pvec: np.ndarray) -> float:
        """Passivity row ``k`` (the energy row of stage k, or the error row) at ``(x_k, u_k)``."""
        theta = self.ocp.theta(pvec)
        if self.error_stage is None:
            return float(self.passivity_stage(x, u, theta)[0][0])
        nx, nref = self.ocp.nx, self.ocp.nref
        return float(self.error_stage(x, u, pvec[nx : nx + nref], theta)[0][0])

    def proxqp(self, H, g, C, lo, hi, lb, ub):
        """ProxQP (made on the first call, then updated) on the QP; returns it solved."""
        qp = self.qp
        if qp is None:
            n = H.shape[0]
            qp = self.qp = proxsuite.proxqp.dense.QP(n, 0, C.shape[0], True)
            qp.settings.eps_abs = 1e-6
            qp.settings.max_iter = 200
            qp.settings.verbose = False
            qp.init(H, g, None, None, C, lo, hi, lb, ub)
        else:
            qp.update(H, g, None, None, C, lo, hi, lb, ub)
        qp.solve()
        return qp

    def _passivity_corrections(self, w0, pvec, qp: _Qp, du, z, dx_of):
        """Row k's linear model along the step is ``l_k(du) = pp_k + C_k du`` (``pp_k = eps -
        hi_k``); at the new plan the row is ``p_k``, so its model is off by ``e_k = p_k - l_k(du)``.
        The QP is re-solved with ``l_k(du') + e_k <= eps`` for the active rows (only bounds
        change), until the shifts settle (``SOC_TOL``) or ``params.passivity_soc`` corrections.
        From the second correction of a row on, its bound moves by a secant step (the row's
        response to its bound measured by the last two corrections) instead of slope 1.

        When the passivity rows are the QP's only active constraints (the usual case), the
        re-solve keeps that active set and solves its equality-constrained QP directly (``H``'s
        factor reused, one system per active set; a row whose multiplier turns negative leaves the
        set); the result is checked against every bound and row. Whenever the check fails or
        another constraint is active, the QP is solved again as in :meth:`solve` (its last active
        set, else ProxQP). Returns (the corrected step ``du``, corrections, found, settled); on a
        failed re-solve, the last good step. ``du, z``: the QP's solution and multipliers."""
        C = qp.C
        n_rows = C.shape[0]
        first = n_rows - self.n_passivity  # the passivity rows follow the joint-limit rows
        nU = self.ocp.N * self.ocp.nu  # du's entries (a slack follows them when the error row is soft)
        hi_soc = qp.hi.copy()
        history: dict[int, tuple[float, float]] = {}  # row -> (its bound, its excess) one correction ago
        solved: dict[tuple, tuple] = {}  # active set -> its system (active_set_system)
        n = 0
        while True:
            active = first + np.flatnonzero(z[first:n_rows] > ACTIVE_TOL)
            direct = not (np.any(np.abs(z[:first]) > ACTIVE_TOL) or np.any(np.abs(z[n_rows:]) > ACTIVE_TOL))
            history = {i: h for i, h in history.items() if i in active}
            while True:
                if active.size == 0:
                    return du, n, True, True
                if n == self.params.passivity_soc:
                    return du, n, True, False
                shift = 0.0
                dx = dx_of(du)
                for i in active:
                    k = i - first
                    # The row's nonlinear value, its slack (if any) as in its linear model.
                    row = self._row_value(k, *self._stage(k, w0, pvec, du, dx), pvec) + float(C[i, nU:] @ du[nU:])
                    excess = row - PASSIVITY_EPS  # the row's distance above eps at this bound (0: settled)
                    new = PASSIVITY_EPS - row + float(C[i] @ du)  # the plain correction
                    if i in history:
                        b_old, e_old = history[i]
                        if abs(hi_soc[i] - b_old) > SOC_TOL:
                            slope = (excess - e_old) / (hi_soc[i] - b_old)
                            if SECANT_SLOPES[0] <= slope <= SECANT_SLOPES[1]:
                                new = hi_soc[i] - excess / slope
                    history[i] = (hi_soc[i], excess)
                    shift = max(shift, abs(new - hi_soc[i]))
                    hi_soc[i] = new
                if shift < SOC_TOL:
                    return du, n, True, True
                n += 1
                step = None
                if direct:
                    key = tuple(active)
                    if key not in solved:
                        solved[key] = self.active_set_system(qp.factor, qp.g, C, active)
                    step = self._equality_step(solved[key], hi_soc[active])
                    if step is not None and not self._feasible(step, C, qp.lo, hi_soc, qp.lb, qp.ub):
                        step = None
                if step is None:
                    break  # the active set changes
                du = step
            new, z, _ = qp.solve(working_set(z), hi_soc)
            if new is None:
                return du, n, False, False
            du = new

    def _stage(self, k, w0, pvec, du, dx) -> tuple[np.ndarray, np.ndarray]:
        """``(x_k, u_k)`` of the plan of the step ``du`` whose states move by ``dx``."""
        nx, nu, nz = self.ocp.nx, self.ocp.nu, self.ocp.nz
        u = w0[k * nz + nx : (k + 1) * nz] + du[k * nu : (k + 1) * nu]
        if k == 0:
            return pvec[:nx], u
        return w0[k * nz : k * nz + nx] + dx[(k - 1) * nx : k * nx], u

    @staticmethod
    def active_set_system(factor, g, C, active) -> tuple:
        """What the corrections' direct solves on the rows ``active`` need, computed once per active
        set from ``H``'s Cholesky factor (:func:`cho_factor`): ``H^-1 g``, ``Y = H^-1
        C_A^T``, ``S = C_A Y`` and ``C_A H^-1 g``, and a cache of inverses of ``S``'s principal
        blocks."""
        X = cho_solve(factor, np.column_stack([g, C[active].T]))
        Hg, Y = X[:, 0], X[:, 1:]
        CA = C[active]
        return Hg, Y, CA @ Y, CA @ Hg, {}

    @staticmethod
    def _equality_step(system, b_active):
        """``argmin 1/2 du^T H du + g^T du`` with the active rows as equalities ``C_A du = b_A``
        (``system`` from :meth:`active_set_system`); while a multiplier is negative, the row with
        the most negative one leaves. ``None`` if a block of ``S`` is singular."""
        Hg, Y, S, CAHg, inverses = system
        keep = np.arange(len(b_active))
        while keep.size:
            key = tuple(keep)
            if key not in inverses:
                try:
                    inverses[key] = np.linalg.inv(S[np.ix_(keep, keep)])
                except np.linalg.LinAlgError:
                    return None
            # multipliers of C_A du <= b_A (>= 0 when the row holds the step back)
            lam = inverses[key] @ -(b_active[keep] + CAHg[keep])
            if np.all(lam >= 0.0):
                return -Hg - Y[:, keep] @ lam
            keep = np.delete(keep, int(np.argmin(lam)))
        return -Hg

    @staticmethod
    def _feasible(du, C, lo, hi, lb, ub) -> bool:
        """``du`` within its box and every row within its bounds (up to ``FEAS_TOL``)."""
        return bool(constraint_excess(du, C, lo, hi, lb, ub).max() <= FEAS_TOL)


class SparseRti:
    """One RTI step on the sparse stage-structured QP, by a CasADi conic plugin (HPIPM, ...)."""

    def __init__(self, ocp, functions: QpFunctions):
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
        """Options of the conic plugin ``qp_solver``."""
        if qp_solver == "proxqp":
            return {"error_on_fail": False, "proxqp": {"eps_abs": 1e-6, "max_iter": 200, "verbose": False}}
        if qp_solver == "hpipm":
            # "inf": HPIPM boxes every state; CasADi's default 1e8 for the absent bounds made it
            # stall at its iteration limit on every step (measured); 1e4 is far above any state.
            return {"error_on_fail": False, "inf": 1e4, "hpipm": {"mode": "speed", "iter_max": 50}}
        if qp_solver == "osqp":
            return {"error_on_fail": False, "osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6}}
        if qp_solver == "qrqp":
            return {"error_on_fail": False, "print_iter": False, "print_header": False}
        return {"error_on_fail": False, "print_problem": False}

    def reset(self) -> None:
        pass

    def solve(self, w0: np.ndarray, pvec: np.ndarray) -> Solution:
        H, g, A, G = self.qp_data(w0, pvec)
        Gv = np.asarray(G).ravel()
        if not (np.all(np.isfinite(Gv)) and np.all(np.isfinite(np.asarray(g)))):
            return _non_finite(w0)
        nx = self.ocp.nx
        lbx, ubx = self.ocp.lbx - w0, self.ocp.ubx - w0
        lbx[:nx] = ubx[:nx] = pvec[:nx] - w0[:nx]  # x_0 = measurement
        sol = self.qp(h=H, g=g, a=A, lbx=lbx, ubx=ubx, lba=self.lbg - Gv, uba=self.ubg - Gv)
        st = self.qp.stats()
        dw = np.asarray(sol["x"]).ravel()
        found = bool(st.get("success", False)) and bool(np.all(np.isfinite(dw)))
        return Solution(w0 + dw, found, st.get("return_status", ""), 1)


def step_size(ocp, w_new: np.ndarray, w_old: np.ndarray) -> float:
    """The largest change of the plan, scaled by ``ocp.w_scale`` (states as they are, inputs by
    their bounds): what "rti" and "sqp" compare with ``rti_step_tol`` and ``sqp_tol``."""
    return float(np.max(np.abs(w_new - w_old) / ocp.w_scale))


class EarlyStoppedRti:
    """The real-time iteration: one SQP step (``step.solve``) per control step, and another, up to
    ``params.rti_max_iter`` in all, only while the last one did not converge enough: its passivity
    corrections did not settle, or its step (scaled by ``ocp.w_scale``) was larger than
    ``params.rti_step_tol`` (an SQP with an early stop; on the paper's disturbances a further
    iteration runs in the ~20-40 % of the steps where the slip the model does not know moves the
    plan most, which brings the closed loop within 8 % of the converged OCP's instead of 12 %)."""

    def __init__(self, ocp, step):
        self.ocp, self.step = ocp, step

    def reset(self) -> None:
        self.step.reset()

    def solve(self, w: np.ndarray, pvec: np.ndarray) -> Solution:
        p = self.ocp.params
        sol, socs, it = self.step.solve(w, pvec), 0, 1
        while True:
            socs += sol.extras.get("socs", 0)
            if not sol.found or it >= p.rti_max_iter:
                break
            size = step_size(self.ocp, sol.w, w)
            if sol.extras.get("settled", True) and size <= p.rti_step_tol:
                break
            w = sol.w
            sol = self.step.solve(w, pvec)
            it += 1
        return Solution(sol.w, sol.found, sol.status, it, {**sol.extras, "socs": socs})


class Sqp:
    """Gauss-Newton SQP: an RTI step (``step.solve``) repeated until the step, scaled by
    ``ocp.w_scale``, is below ``params.sqp_tol``, at most ``params.max_iter`` times."""

    def __init__(self, ocp, step):
        self.ocp, self.step = ocp, step

    def reset(self) -> None:
        self.step.reset()

    def solve(self, w: np.ndarray, pvec: np.ndarray) -> Solution:
        p = self.ocp.params
        sol, size = None, float("inf")
        for it in range(1, p.max_iter + 1):
            sol = self.step.solve(w, pvec)
            if not sol.found:
                return Solution(w, False, sol.status, it, sol.extras)
            size = step_size(self.ocp, sol.w, w)
            w = sol.w
            if size < p.sqp_tol:
                return Solution(w, True, sol.status, it, {**sol.extras, "step": size})
        return Solution(w, False, "iteration limit", p.max_iter, {**sol.extras, "step": size})


class NlpSolver:
    """The whole NLP by ``casadi.nlpsol`` (``params.solver``: ipopt, fatrop, sqpmethod), with the
    constraint multipliers of the last success as the next warm start."""

    def __init__(self, ocp):
        self.ocp = ocp
        self.nlp = ca.nlpsol("nmpc_nlp", ocp.params.solver, ocp.nlp, self.options(ocp))
        self.lam_g = None

    @staticmethod
    def options(ocp) -> dict:
        p = ocp.params
        if p.solver == "ipopt":
            return {
                "expand": True,
                "print_time": False,
                "error_on_fail": False,
                "ipopt": {
                    "print_level": 0,
                    "max_iter": p.max_iter,
                    "tol": 1e-6,
                    "sb": "yes",
                    "warm_start_init_point": "yes",
                    "mu_init": 1e-3,
                },
            }
        if p.solver == "fatrop":
            return {
                "expand": True,
                "print_time": False,
                "error_on_fail": False,
                "structure_detection": "auto",
                "equality": [bool(lo == hi) for lo, hi in zip(ocp.lbg, ocp.ubg)],
                "fatrop": {"print_level": 0, "max_iter": p.max_iter},
            }
        return {
            "expand": True,
            "print_time": False,
            "error_on_fail": False,
            "qpsol": "proxqp",
            "max_iter": p.max_iter,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "qpsol_options": {"error_on_fail": False, "proxqp": {"eps_abs": 1e-6}},
            "convexify_strategy": "regularize",
        }

    def reset(self) -> None:
        self.lam_g = None

    def solve(self, w0: np.ndarray, pvec: np.ndarray) -> Solution:
        o = self.ocp
        sol = self.nlp(
            x0=w0,
            p=pvec,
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
