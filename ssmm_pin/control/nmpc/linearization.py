"""The RTI's QP: per-stage linearization of the OCP and its condensing, as generated C.

Per stage k (all ``map``'ed over the horizon): the prediction step ``F_k`` with its sensitivities
``A_k, B_k`` (:func:`dynamics_linearization`), the Gauss-Newton cost ``J_r^T J_r``, ``J_r^T r``
and the passivity row with its gradient. The sparse stage-structured QP (HPIPM's layout) or, by
default, the same QP with the states eliminated (:func:`condensed_qp`). :func:`qp_functions`
compiles them with the prediction step and the passivity rows into one library.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from ssmm_pin.control.nmpc.kernels import condensing_backward, condensing_columns
from ssmm_pin.control.nmpc.ocp import broadcast_map
from ssmm_pin.control.nmpc.params import CONDENSED, PASSIVITY_EPS
from ssmm_pin.dynamics.codegen import compiled
from ssmm_pin.errors import CompilationError

#: "No bound" for the dense QP (ProxQP takes large finite values).
INFINITY = 1e20
#: Flags of the small per-stage functions of the RTI (compiled in seconds, so -O3 pays).
FAST_CFLAGS = ("-O3", "-fPIC", "-shared", "-march=native")
#: Options of the RTI's SX functions: common subexpressions eliminated (e.g. the RK4 step and the
#: Jacobian share the ODE at the stage: 7 % fewer operations in ``nmpc_dyn``).
SX_OPTS = {"cse": True}


def rk4_transfer(J, Bc, h: float, substeps: int):
    """Transfer matrices of ``substeps`` RK4 steps of length ``h`` [s] on the linear system
    ``dx/dt = J x + Bc u`` (J, Bc frozen): ``Phi = sum_{i<=4} (hJ)^i / i!`` and
    ``Gamma = h sum_{i<=3} (hJ)^i / (i+1)! Bc``, composed ``substeps`` times."""
    n = J.shape[0]
    hJ = h * J
    powers = [ca.SX.eye(n)]
    for _ in range(4):
        powers.append(ca.mtimes(powers[-1], hJ))
    fact = (1.0, 1.0, 2.0, 6.0, 24.0, 120.0)
    Phi = sum(powers[i] / fact[i] for i in range(5))
    Gam = h * ca.mtimes(sum(powers[i] / fact[i + 1] for i in range(4)), Bc)
    A, B = Phi, Gam
    for _ in range(substeps - 1):
        A, B = ca.mtimes(Phi, A), ca.mtimes(Phi, B) + Gam
    return A, B


class _Piece(NamedTuple):
    """A block registered in a :class:`_Pool`: its first index in the pool and its shape."""

    base: int
    shape: tuple


class _Pool:
    """Dense matrices assembled from MX blocks by one constant gather each (CasADi MX).

    ``add`` registers a block, ``split`` a block cut into column slices; both return
    :class:`_Piece` s whose ``index`` gives the positions of their entries (column-major) in
    ``vector()``, the concatenation of every block after a leading zero (index 0: the structural
    zeros of the assembled matrices); ``gather(src, idx)`` is the matrix ``src[idx]``.
    """

    def __init__(self):
        self._blocks, self._offset = [], 1

    def add(self, block) -> _Piece:
        piece = _Piece(self._offset, block.shape)
        self._blocks.append(block)
        self._offset += block.numel()
        return piece

    def split(self, block, width: int) -> list[_Piece]:
        whole = self.add(block)
        rows, cols = whole.shape
        return [_Piece(whole.base + m * width * rows, (rows, width)) for m in range(cols // width)]

    @staticmethod
    def index(piece: _Piece) -> np.ndarray:
        rows, cols = piece.shape
        return piece.base + np.arange(rows * cols).reshape(cols, rows).T

    def vector(self):
        return ca.vertcat(ca.MX.zeros(1), *[ca.vec(b) for b in self._blocks])

    @staticmethod
    def gather(src, idx: np.ndarray):
        rows, cols = idx.shape
        return ca.reshape(src[idx.ravel(order="F").tolist()], rows, cols)


def dynamics_linearization(ocp) -> ca.Function:
    """``nmpc_dyn(x, u, theta) -> (F, A, B)``: the prediction step and its sensitivities (see
    ``NmpcParams.sensitivities``) at the model parameters ``theta``."""
    r, p, m = ocp.robot, ocp.params, ocp.model
    nq, nv, nx, nu = r.nq, r.nv, m.nx, r.nu
    if p.sensitivities == "exact":
        X, U, TH = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("theta", ocp.ntheta)
        F = m.step(X, U, TH)
        fn = ca.Function("nmpc_dyn", [X, U, TH], [F, ca.jacobian(F, X), ca.jacobian(F, U)])
    else:
        x, u, h, th = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("h"), m.theta
        q, v = x[:nq], x[nq:]
        # d/dt of the configuration in its own coordinates (e.g. cos/sin of the yaw).
        qdot = ca.substitute(ca.jacobian(m.sym.integrate(q, h * v), h), h, 0)
        f = ca.vertcat(qdot, m.ode(x, u, th)[nv:])
        A, B = rk4_transfer(ca.jacobian(f, x), ca.jacobian(f, u), p.dt / p.substeps, p.substeps)
        # A continuous joint (the yaw, and any such arm joint) as (cos, sin): only its tangent
        # direction moves the robot (the exact step renormalizes); project the radial one out, or
        # the linearization sees ABA with a scaled rotation and the RTI diverges.
        if r.continuous_idx_q:
            Pi = ca.SX.eye(nx)
            for i in r.continuous_idx_q:
                t = ca.vertcat(-q[i + 1], q[i])
                Pi[i : i + 2, i : i + 2] = ca.mtimes(t, t.T) / ca.dot(t, t)
            A = ca.mtimes(A, Pi)
        # The step as calls of the ODE (m.step is an MX function), beside one SX function of the
        # sensitivities: inlined, the step's 8 ODE evaluations made the stage's code 3x longer.
        sens = ca.Function("nmpc_sens", [x, u, th], [A, B], SX_OPTS)
        X, U, TH = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("theta", th.numel())
        fn = ca.Function("nmpc_dyn", [X, U, TH], [m.step(X, U, TH), *sens(X, U, TH)])
    return fn


@dataclass(frozen=True)
class QpFunctions:
    """The RTI's functions of one OCP (compiled together when possible).

    Attributes:
        qp: ``nmpc_qp_condensed(w, p) -> H, g, C_T, lo, hi, lb, ub, A, B, c`` (the condensed QP
            in the inputs' steps ``du``, the stages' sensitivities and the states' free response
            ``c``) or, for a sparse QP solver, ``nmpc_qp_data(w, p) -> H, g, A, G`` (rows
            ``A dw + G`` within ``lbg, ubg``).
        states: ``nmpc_cond_states(A, B, c, du) -> dx``: the states' steps of a condensed QP step
            ``du`` (:func:`condensed_states`; ``None`` for a sparse QP).
        dynamics: ``nmpc_dyn(x, u, theta) -> F, A, B``.
        step: the prediction step ``F(x, u, theta)`` alone (the warm start's rollout).
        passivity_stage: ``(x, u, theta) -> p(x, u, F(x, u))``, one stage's passivity row, or
            ``None``.
        error_stage: ``(x, u, ref, theta) -> ``, the error row at the measurement
            (:attr:`~ssmm_pin.control.nmpc.Ocp.error_row`), or ``None``.
        passivity_rows: ``(w, p) -> rows``: the NLP's passivity rows at a plan, or ``None``.
        lbg, ubg: bounds of the sparse QP's rows (gaps, then passivity rows, per stage).
        codegen: whether they are compiled C (else CasADi's virtual machine).
    """

    qp: ca.Function
    states: ca.Function | None
    dynamics: ca.Function
    step: ca.Function
    passivity_stage: ca.Function | None
    error_stage: ca.Function | None
    passivity_rows: ca.Function | None
    lbg: np.ndarray
    ubg: np.ndarray
    codegen: bool


def qp_functions(ocp) -> QpFunctions:
    """The RTI's QP of ``ocp`` (an :class:`~ssmm_pin.control.nmpc.Ocp`) from per-stage functions.

    The sparse QP in the stage layout HPIPM expects: per stage k the linearized gap
    ``-A_k dx_k - B_k du_k + dx_{k+1} = F_k - x_{k+1}``, then the passivity row with
    ``x_{k+1}`` replaced by ``F(x_k, u_k)`` (so that it involves stage k only; equal at a
    closed gap); ``x_0`` is fixed by its bounds. Or (default) the same QP condensed
    (:func:`condensed_qp`). Dynamics, costs and the condensing are one generated C library.
    """
    p = ocp.params
    N, nx, nu = p.horizon, ocp.nx, ocp.nu
    nz = nx + nu
    dyn = dynamics_linearization(ocp)
    x, u, xn, ref = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("xn", nx), ca.SX.sym("ref", ocp.nref)
    th = ocp.model.theta
    z = ca.vertcat(x, u)
    res = ca.vertcat(ocp.stage_residual(x, ref), ocp.input_weights * (u - ocp.uref(ref, th)))
    Jr = ca.jacobian(res, z)
    stage_cost = ca.Function(
        "nmpc_stage_cost", [x, u, ref, th], [ca.densify(ca.mtimes(Jr.T, Jr)), ca.mtimes(Jr.T, res)], SX_OPTS
    )
    rN = ocp.terminal_residual(x, ref)
    JN = ca.jacobian(rN, x)
    term_cost = ca.Function(
        "nmpc_terminal_cost", [x, ref], [ca.densify(ca.mtimes(JN.T, JN)), ca.mtimes(JN.T, rN)], SX_OPTS
    )
    energy, error = p.passivity == "energy", p.passivity == "error"
    Asym, Bsym = ca.SX.sym("A", dyn.sparsity_out(1)), ca.SX.sym("B", nx, nu)
    if energy:
        pv = ocp.passivity_row(x, u, xn, th)
        dpn = ca.jacobian(pv, xn)
        dpx = ca.jacobian(pv, x) + ca.mtimes(dpn, Asym)
        dpu = ca.jacobian(pv, u) + ca.mtimes(dpn, Bsym)
        passivity_lin = ca.Function(
            "nmpc_passivity_lin", [x, u, xn, Asym, Bsym, th], [pv, ca.densify(ca.horzcat(dpx, dpu))], SX_OPTS
        )

    W, P = ca.MX.sym("w", N * nz + nx), ca.MX.sym("p", ocp.np_)
    Z = ca.reshape(W[: N * nz], nz, N)
    Xs, Us = Z[:nx, :], Z[nx:, :]
    XN = W[N * nz :]
    X1 = ca.horzcat(Xs[:, 1:], XN)
    R = ca.reshape(P[nx : nx + (N + 1) * ocp.nref], ocp.nref, N + 1)
    TH = P[nx + (N + 1) * ocp.nref :]
    Fs, As, Bs = broadcast_map(dyn, N)(Xs, Us, TH)
    Hs, gs = broadcast_map(stage_cost, N)(Xs, Us, R[:, :N], TH)
    HN, gN = term_cost(XN, R[:, N])
    ng = 1 if energy else 0
    if energy:
        ps, dps = broadcast_map(passivity_lin, N)(Xs, Us, Fs, As, Bs, TH)
    err = None
    if error:
        # The error row: at the measurement x_0 = p[:nx], affine in u_0 (exact linearization).
        ev = ocp.error_row(x, u, ref, th)
        error_lin = ca.Function("nmpc_error_lin", [x, u, ref, th], [ev, ca.densify(ca.jacobian(ev, u))], SX_OPTS)
        err = error_lin(P[:nx], Us[:, 0], R[:, 0], TH)
    lbg, ubg = [], []
    for _ in range(N):
        lbg += [0.0] * nx + ([-np.inf] if energy else [])
        ubg += [0.0] * nx + ([PASSIVITY_EPS] if energy else [])
    sources, states = (), None
    if p.qp_solver == CONDENSED:
        states = condensed_states(ocp)
        kernels = None
        if p.codegen and N >= 2:
            try:
                (columns, src_columns), (backward, src_backward) = (
                    condensing_columns(N, nx, nu),
                    condensing_backward(N, nx, nu),
                )
                kernels, sources = (columns, backward), (src_columns, src_backward)
            except CompilationError as exc:
                warnings.warn(f"NMPC condenses with generated code only (slower): {exc}", RuntimeWarning, stacklevel=2)
        pas = (ps, dps) if energy else (None, None)
        fn = condensed_qp(ocp, W, P, Xs, Us, X1, Fs, As, Bs, Hs, gs, HN, gN, *pas, kernels=kernels, error=err)
    else:
        H = ca.diagcat(*[Hs[:, k * nz : (k + 1) * nz] for k in range(N)], HN)
        gvec = ca.vertcat(ca.vec(gs), gN)
        rows, values = [], []
        eye = ca.MX(ca.DM.eye(nx))
        for k in range(N):
            left, right = k * nz, N * nz + nx - (k + 1) * nz - nx
            blk = ca.horzcat(-As[:, k * nx : (k + 1) * nx], -Bs[:, k * nu : (k + 1) * nu], eye)
            if energy:
                blk = ca.vertcat(blk, ca.horzcat(dps[:, k * nz : (k + 1) * nz], ca.MX(1, nx)))
            rows.append(ca.horzcat(ca.MX(nx + ng, left), blk, ca.MX(nx + ng, right)))
            values.append(X1[:, k] - Fs[:, k])
            if energy:
                values.append(ps[k])
        fn = ca.Function(
            "nmpc_qp_data", [W, P], [H, gvec, ca.vertcat(*rows), ca.vertcat(*values)], ["w", "p"], ["H", "g", "A", "G"]
        )
    funs = [fn, dyn, ocp.model.step]  # the warm start's rollout needs the step alone
    if states is not None:
        funs.append(states)
    if energy:
        # One stage's passivity row at (x, u, F(x, u)): the nonlinear value the second-order
        # correction compares with the QP's linear model of it; and the plan's N rows.
        funs += [ocp.passivity_stage, ocp.passivity_rows]
    if error:
        funs += [ocp.error_stage, ocp.passivity_rows]
    codegen = False
    if p.codegen:
        try:
            lib = compiled(funs, f"nmpc_{fn.name()}", FAST_CFLAGS, sources)
            funs = [lib[f.name()] for f in funs]
            codegen = True
        except CompilationError as exc:
            warnings.warn(f"NMPC runs its QP data interpreted (slower): {exc}", RuntimeWarning, stacklevel=2)
    named = {f.name(): f for f in funs}
    return QpFunctions(
        qp=funs[0],
        states=named.get("nmpc_cond_states"),
        dynamics=funs[1],
        step=funs[2],
        passivity_stage=named.get("nmpc_passivity_stage"),
        error_stage=named.get("nmpc_error_row"),
        passivity_rows=named.get("nmpc_passivity"),
        lbg=np.array(lbg),
        ubg=np.array(ubg),
        codegen=codegen,
    )


def symmetric_congruence(a, P):
    """``a^T P a`` for a symmetric ``P`` (SX), each entry below the diagonal computed once and
    mirrored: ``P a`` and half of ``a^T (P a)``, 3/4 of the products of the plain
    ``mtimes([a.T, P, a])`` (which cannot know that ``P`` is symmetric)."""
    n = a.shape[1]
    M = ca.mtimes(P, a)
    out = ca.SX(n, n)
    for j in range(n):
        for i in range(j, n):
            out[i, j] = out[j, i] = ca.dot(a[:, i], M[:, j])
    return out


def condensed_states(ocp) -> ca.Function:
    """``nmpc_cond_states(A, B, c, du) -> dx``: the states' steps ``dx_1..dx_N`` (stacked) of a
    condensed QP step ``du``: ``c`` (the free response) plus ``e_{k+1} = A_k e_k + B_k du_k`` from
    ``e_0 = 0``, i.e. ``Gam du + c`` without forming ``Gam`` (N nx x N nu, the largest output
    the QP data had: gathering it cost more than this recursion)."""
    N, nx, nu = ocp.params.horizon, ocp.nx, ocp.nu
    e, a, b, u = ca.SX.sym("e", nx), ca.SX.sym("A", nx, nx), ca.SX.sym("B", nx, nu), ca.SX.sym("du", nu)
    stage = ca.Function("nmpc_cond_state", [e, a, b, u], [ca.mtimes(a, e) + ca.mtimes(b, u)], SX_OPTS)
    A, B, c, du = (
        ca.MX.sym("A", nx, N * nx),
        ca.MX.sym("B", nx, N * nu),
        ca.MX.sym("c", N * nx),
        ca.MX.sym("du", N * nu),
    )
    es = stage.mapaccum("nmpc_cond_states_acc", N)(ca.MX.zeros(nx), A, B, ca.reshape(du, nu, N))
    return ca.Function("nmpc_cond_states", [A, B, c, du], [ca.vec(es) + c], ["A", "B", "c", "du"], ["dx"])


def condensed_qp(
    ocp, W, P, Xs, Us, X1, Fs, As, Bs, Hs, gs, HN, gN, ps=None, dps=None, kernels=None, error=None
) -> ca.Function:
    """``nmpc_qp_condensed(w, p)``: the RTI's QP with the states eliminated (``dx = Gam du + c``).

    With ``A_k, B_k`` the sensitivities, ``d_k = F_k - x_{k+1}`` the gaps and the stage Hessians
    ``[[Q_k, S_k^T], [S_k, R_k]]``: ``c_0 = dx_0``, ``c_{k+1} = A_k c_k + d_k``; backwards
    ``P_N = Q_N``, ``P_k = Q_k + A_k^T P_{k+1} A_k``, ``lam_k = q_k + Q_k c_k + A_k^T lam_{k+1}``;
    the condensed Hessian has the diagonal blocks ``R_i + B_i^T P_{i+1} B_i`` and below them
    ``(S_j + B_j^T P_{j+1} A_j) Gam_{j,i}``; the gradient is ``r_i + S_i c_i + B_i^T lam_{i+1}``.
    ``Gam_{j,i}`` (``i < j``) is built forwards one input column at a time, only its nonzero
    blocks (N(N-1)/2 products ``A_j Gam_{j,i}``; measured: half the time of a fixed-width
    shift register that multiplies its zero blocks too), by one small dense function
    ``mapaccum``'ed over the stages (compact loops in the generated code); the blocks land in
    the dense outputs by one constant gather each (:class:`_Pool`). With ``kernels``
    (:func:`~ssmm_pin.control.nmpc.kernels.condensing_columns` and ``condensing_backward``), the
    two sweeps are one call of hand-written C each instead (the same products, vectorized by the
    compiler; dense, so without the sparsity of ``A`` and the symmetry of ``P``).
    ``error``: the error row at the measurement and its gradient in ``u_0``, its row ``dv/du_0
    du_0 <= eps - v`` last.
    """
    p, nx, nu = ocp.params, ocp.nx, ocp.nu
    N, nz, nU = p.horizon, nx + nu, p.horizon * nu
    # c: forward.
    c = [P[:nx] - W[:nx]]
    for k in range(N):
        c.append(ca.mtimes(As[:, k * nx : (k + 1) * nx], c[k]) + Fs[:, k] - X1[:, k])
    C = ca.horzcat(*c)
    # Backward sweep: P_k, lam_k; per stage K_k, Rbar_k, gbar_k.
    Pk, lk = ca.SX.sym("P", nx, nx), ca.SX.sym("lam", nx)
    # A_k with the sparsity of the sensitivities (the base position's identity columns).
    a = ca.SX.sym("A", As[:, :nx].sparsity())
    b, h, g, ck = ca.SX.sym("B", nx, nu), ca.SX.sym("H", nz, nz), ca.SX.sym("g", nz), ca.SX.sym("c", nx)
    PN, lamN = HN, gN + ca.mtimes(HN, C[:, N])
    if kernels is not None:  # the same sweep in hand-written C (kernels.condensing_backward)
        Ks, Rbar, gbar = kernels[1](*map(ca.densify, (PN, lamN, As, Bs, Hs, gs, C[:, :N])))
    else:
        Qk, Sk, Rk, qk, rk = h[:nx, :nx], h[nx:, :nx], h[nx:, nx:], g[:nx], g[nx:]
        BP = ca.mtimes(b.T, Pk)
        back = ca.Function(
            "nmpc_cond_back",
            [Pk, lk, a, b, h, g, ck],
            [
                Qk + symmetric_congruence(a, Pk),
                qk + ca.mtimes(Qk, ck) + ca.mtimes(a.T, lk),
                Sk + ca.mtimes(BP, a),
                Rk + ca.mtimes(BP, b),
                rk + ca.mtimes(Sk, ck) + ca.mtimes(b.T, lk),
            ],
            SX_OPTS,
        )
        rev = lambda M, w: ca.horzcat(*[M[:, k * w : (k + 1) * w] for k in range(N - 1, -1, -1)])  # noqa: E731
        _, _, Ks, Rbar, gbar = back.mapaccum("nmpc_cond_backward", N, 2)(
            PN, lamN, rev(As, nx), rev(Bs, nu), rev(Hs, nz), rev(gs, 1), rev(C[:, :N], 1)
        )
        Ks, Rbar, gbar = rev(Ks, nx), rev(Rbar, nu), rev(gbar, 1)
    # Forward, per input i (exact lower-triangular work): Gam_{i+1,i} = B_i, Gam_{j+1,i} =
    # A_j Gam_{j,i}, with K_j Gam_{j,i} (condensed Hessian) and dpx_j Gam_{j,i} (passivity rows)
    # on the way; one small body, mapaccum'ed over j = i+1..N-1 for each i.
    dpxs = ca.horzcat(*[dps[:, k * nz : k * nz + nx] for k in range(N)]) if ps is not None else ca.MX.zeros(1, N * nx)
    pool = _Pool()
    gam_at, y_at, d_at = {}, {}, {}  # (j, i) -> piece of Gam_{j,i}, K_j Gam_{j,i}, dpx_j Gam_{j,i}
    for i, piece in enumerate(pool.split(Bs, nu)):
        gam_at[i + 1, i] = piece
    if kernels is not None:
        # The same sweep in one hand-written C call (kernels.condensing_columns), pairs (i, j) in order.
        G_, Y_, D_ = kernels[0](ca.densify(As), ca.densify(Bs), ca.densify(Ks), ca.densify(dpxs))
        pairs = [(i, j) for i in range(N - 1) for j in range(i + 1, N)]
        for (i, j), g_, y_, d_ in zip(pairs, pool.split(G_, nu), pool.split(Y_, nu), pool.split(D_, nu)):
            gam_at[j + 1, i], y_at[j, i], d_at[j, i] = g_, y_, d_
    else:
        gam, kk, dpx = ca.SX.sym("Gam", nx, nu), ca.SX.sym("K", nu, nx), ca.SX.sym("dpx", 1, nx)
        col = ca.Function(
            "nmpc_cond_col", [gam, a, kk, dpx], [ca.mtimes(a, gam), ca.mtimes(kk, gam), ca.mtimes(dpx, gam)], SX_OPTS
        )
        for i in range(N):
            L = N - 1 - i
            if L == 0:
                continue
            sl = slice((i + 1) * nx, N * nx)
            G_, Y_, D_ = col.mapaccum(f"nmpc_cond_col{L}", L, 1)(
                Bs[:, i * nu : (i + 1) * nu], As[:, sl], Ks[:, sl], dpxs[:, sl]
            )
            for m, piece in enumerate(pool.split(G_, nu)):
                gam_at[i + 2 + m, i] = piece
            for m, piece in enumerate(pool.split(Y_, nu)):
                y_at[i + 1 + m, i] = piece
            for m, piece in enumerate(pool.split(D_, nu)):
                d_at[i + 1 + m, i] = piece
    rbar = pool.split(Rbar, nu)
    # Condensed Hessian: diagonal R_i + B_i^T P_{i+1} B_i, below it K_j Gam_{j,i}, above the transpose.
    hc = np.zeros((nU, nU), dtype=np.int64)
    for i in range(N):
        hc[i * nu : (i + 1) * nu, i * nu : (i + 1) * nu] = pool.index(rbar[i])
        for j in range(i + 1, N):
            blk = pool.index(y_at[j, i])
            hc[j * nu : (j + 1) * nu, i * nu : (i + 1) * nu] = blk
            hc[i * nu : (i + 1) * nu, j * nu : (j + 1) * nu] = blk.T
    gam_idx = np.zeros((N * nx, nU), dtype=np.int64)  # index 0: the pool's zero
    for (j, i), piece in gam_at.items():
        gam_idx[(j - 1) * nx : j * nx, i * nu : (i + 1) * nu] = pool.index(piece)
    gc = ca.vec(gbar)
    cs = ca.vec(C[:, 1:])
    # Inequalities: arm joint limits on x_1..x_N (joints that have limits), then the passivity
    # rows; box on du.
    r = ocp.robot
    arm = np.asarray(r.limited_arm_idx_q)
    lim = np.concatenate([k * nx + arm for k in range(N)])
    xs = ca.vertcat(*[W[k * nz : k * nz + nx] for k in range(1, N)], W[N * nz :])
    base = xs[lim.tolist()] + cs[lim.tolist()]
    cm = gam_idx[lim]
    lo = ca.DM(np.tile(r.model.lowerPositionLimit[arm], N)) - base
    hi = ca.DM(np.tile(r.model.upperPositionLimit[arm], N)) - base
    if ps is not None:
        # Row k: dpx_k dx_k + dpu_k du_k with dx_k = sum_{i<k} Gam_{k,i} du_i + c_k.
        dpu = [pool.add(dps[:, k * nz + nx : (k + 1) * nz]) for k in range(N)]
        prow = np.zeros((N, nU), dtype=np.int64)
        for k in range(N):
            prow[k, k * nu : (k + 1) * nu] = pool.index(dpu[k])
            for i in range(k):
                prow[k, i * nu : (i + 1) * nu] = pool.index(d_at[k, i])
        cm = np.vstack([cm, prow])
        pp = ca.vertcat(*[ps[k] + ca.mtimes(dps[:, k * nz : k * nz + nx], c[k]) for k in range(N)])
        lo = ca.vertcat(lo, -INFINITY * ca.DM.ones(N))
        hi = ca.vertcat(hi, PASSIVITY_EPS - pp)
    if error is not None:
        ev, dev = error
        erow = np.zeros((1, nU), dtype=np.int64)
        erow[0, :nu] = pool.index(pool.add(dev))
        cm = np.vstack([cm, erow])
        lo = ca.vertcat(lo, -INFINITY)
        hi = ca.vertcat(hi, PASSIVITY_EPS - ev)
    src = pool.vector()
    # C transposed: its NumPy view ``C_T.T`` is then row-major, as ProxQP stores it (no copy).
    Hc, CmT = pool.gather(src, hc), pool.gather(src, cm.T)
    u0 = ca.vec(Us)
    umax = ca.DM(np.tile(ocp.u_max, N))
    outs = [Hc, gc, CmT, lo, hi, -umax - u0, umax - u0, ca.densify(As), Bs, cs]
    names = ["H", "g", "C_T", "lo", "hi", "lb", "ub", "A", "B", "c"]
    return ca.Function("nmpc_qp_condensed", [W, P], outs, ["w", "p"], names)
