"""The RTI's QP with the states eliminated: ``nmpc_qp_condensed(w, p)`` from the horizon's
per-stage linearization (:class:`StageLinearization`), and its outputs as :class:`QpData`.

With ``A_k, B_k`` the sensitivities, ``d_k = F_k - x_{k+1}`` the gaps and the stage Hessians
``[[Q_k, S_k^T], [S_k, R_k]]``: ``c_0 = dx_0``, ``c_{k+1} = A_k c_k + d_k`` (the states' free
response); backwards ``P_N = Q_N``, ``P_k = Q_k + A_k^T P_{k+1} A_k``, ``lam_k = q_k + Q_k c_k +
A_k^T lam_{k+1}``; the condensed Hessian has the diagonal blocks ``R_i + B_i^T P_{i+1} B_i`` and
below them ``(S_j + B_j^T P_{j+1} A_j) Gam_{j,i}``; the gradient is ``r_i + S_i c_i + B_i^T
lam_{i+1}``. ``Gam_{j,i}`` (``i < j``) is built forwards one input column at a time, only its
nonzero blocks (N(N-1)/2 products ``A_j Gam_{j,i}``), by one small dense function ``mapaccum``'ed
over the stages (compact loops in the generated code); the blocks land in the dense outputs by
one constant gather each (:class:`_Pool`). With ``kernels``
(:func:`~ssmm_pin.control.nmpc.kernels.condensing_columns` and ``condensing_backward``), the two
sweeps are one call of hand-written C each instead (the same products, vectorized by the
compiler; dense, so without the sparsity of ``A`` and the symmetry of ``P``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, NamedTuple

import casadi as ca
import numpy as np

from ssmm_pin.control.nmpc.params import PASSIVITY_EPS

if TYPE_CHECKING:
    from ssmm_pin.control.nmpc.ocp import Ocp

#: "No bound" for the dense QP (ProxQP takes large finite values).
INFINITY = 1e20
#: Options of the RTI's SX functions, with common subexpressions eliminated (e.g. the RK4 step and the
#: Jacobian share the ODE at the stage).
SX_OPTS = {"cse": True}


@dataclass(frozen=True)
class StageLinearization:
    """The horizon's per-stage linearization at a plan (MX expressions of the plan ``w`` and the
    parameters ``p``): what the condensed and the sparse QP are built from.

    Attributes:
        w, p: the symbols of the plan and the parameters.
        xs, us: the plan's states ``x_0..x_{N-1}`` and inputs (nx x N, nu x N).
        x_next: ``x_1..x_N`` (nx x N).
        steps: the prediction steps ``F_k`` (nx x N).
        A, B: the sensitivities ``A_k``, ``B_k`` side by side (nx x N nx, nx x N nu).
        hessians, gradients: the stages' Gauss-Newton Hessians and gradients in ``(x_k, u_k)``
            (nz x N nz, nz x N).
        terminal_hessian, terminal_gradient: the terminal cost's, in ``x_N``.
        energy: ``(rows, gradients)``: the energy rows ``p_k`` (N) and their gradients in ``(x_k,
            u_k)`` (1 x N nz), or ``None``.
        error: ``(row, gradient)``: the error row at the measurement and its gradient in ``u_0``,
            or ``None``.
    """

    w: ca.MX
    p: ca.MX
    xs: ca.MX
    us: ca.MX
    x_next: ca.MX
    steps: ca.MX
    A: ca.MX
    B: ca.MX
    hessians: ca.MX
    gradients: ca.MX
    terminal_hessian: ca.MX
    terminal_gradient: ca.MX
    energy: tuple | None = None
    error: tuple | None = None


@dataclass(frozen=True)
class QpData:
    """The outputs of ``nmpc_qp_condensed(w, p)`` (NumPy arrays, column-major as CasADi stores
    them): the condensed QP in the inputs' steps ``du``, ``min 1/2 du^T H du + g^T du`` with ``lo
    <= C du <= hi`` (``C_T``: C transposed, so that ``C_T.T`` is row-major as ProxQP stores it) and
    ``lb <= du <= ub`` (:data:`~ssmm_pin.control.nmpc.condensing.INFINITY` where there is no
    bound, never inf); the stages' sensitivities ``A``, ``B`` and the states' free response ``c``
    (the states' steps of a ``du``: ``nmpc_cond_states(A, B, c, du)``)."""

    H: np.ndarray
    g: np.ndarray
    C_T: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    A: np.ndarray
    B: np.ndarray
    c: np.ndarray

    def finite(self) -> bool:
        """No NaN or inf in the QP's matrices and gradient.

        Returns:
            Whether every entry is finite.
        """
        return bool(np.isfinite(self.H.sum() + self.C_T.sum() + self.g.sum()))  # any NaN or inf makes the sum one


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

    def add(self, block: ca.MX) -> _Piece:
        piece = _Piece(self._offset, block.shape)
        self._blocks.append(block)
        self._offset += block.numel()
        return piece

    def split(self, block: ca.MX, width: int) -> list[_Piece]:
        whole = self.add(block)
        rows, cols = whole.shape
        return [_Piece(whole.base + m * width * rows, (rows, width)) for m in range(cols // width)]

    @staticmethod
    def index(piece: _Piece) -> np.ndarray:
        rows, cols = piece.shape
        return piece.base + np.arange(rows * cols).reshape(cols, rows).T

    def vector(self) -> ca.MX:
        return ca.vertcat(ca.MX.zeros(1), *[ca.vec(b) for b in self._blocks])

    @staticmethod
    def gather(src: ca.MX, idx: np.ndarray) -> ca.MX:
        rows, cols = idx.shape
        return ca.reshape(src[idx.ravel(order="F").tolist()], rows, cols)


def symmetric_congruence(a: ca.SX, P: ca.SX) -> ca.SX:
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


def condensed_states(ocp: Ocp) -> ca.Function:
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


def condensed_qp(ocp: Ocp, lin: StageLinearization, kernels: tuple | None = None) -> ca.Function:
    """``nmpc_qp_condensed(w, p) -> QpData``: the RTI's QP with the states eliminated (``dx = Gam
    du + c``; module docstring). ``kernels``: the compiled ``(condensing_columns,
    condensing_backward)``, or ``None`` for the SX sweeps. The rows: the arm's joint limits on
    ``x_1..x_N``, then the energy rows, or the error row ``dv/du_0 du_0 <= eps - v`` last.

    Returns:
        The ``casadi.Function`` ``nmpc_qp_condensed``.
    """
    N, nx, nu = ocp.params.horizon, ocp.nx, ocp.nu
    c = free_response(lin, N, nx)
    C = ca.horzcat(*c)
    Ks, Rbar, gbar = backward_sweep(lin, C, N, nx, nu, kernels)
    pool = _Pool()
    gam_at, y_at, d_at = column_sweep(pool, lin, Ks, N, nx, nu, kernels)
    hc = hessian_index(pool, Rbar, y_at, N, nu)
    gam_idx = np.zeros((N * nx, N * nu), dtype=np.int64)  # index 0: the pool's zero
    for (j, i), piece in gam_at.items():
        gam_idx[(j - 1) * nx : j * nx, i * nu : (i + 1) * nu] = pool.index(piece)
    gc = ca.vec(gbar)
    cs = ca.vec(C[:, 1:])
    cm, lo, hi = inequality_rows(ocp, lin, pool, gam_idx, cs, c, d_at)
    src = pool.vector()
    # C transposed: its NumPy view ``C_T.T`` is then row-major, as ProxQP stores it (no copy).
    Hc, CmT = pool.gather(src, hc), pool.gather(src, cm.T)
    u0 = ca.vec(lin.us)
    # An input without an effort limit (a URDF joint without one: Pinocchio's inf) is unbounded
    # as the QP's rows are, by INFINITY: QP data that are not finite are a failed step (qp.usable).
    umax = ca.DM(np.tile(np.minimum(ocp.u_max, INFINITY), N))
    outs = [Hc, gc, CmT, lo, hi, -umax - u0, umax - u0, ca.densify(lin.A), lin.B, cs]
    names = [f.name for f in fields(QpData)]
    return ca.Function("nmpc_qp_condensed", [lin.w, lin.p], outs, ["w", "p"], names)


def free_response(lin: StageLinearization, N: int, nx: int) -> list:
    """``c_0..c_N``: the states' steps with ``du = 0`` (the measurement's and the gaps' response)."""
    c = [lin.p[:nx] - lin.w[:nx]]
    for k in range(N):
        c.append(ca.mtimes(lin.A[:, k * nx : (k + 1) * nx], c[k]) + lin.steps[:, k] - lin.x_next[:, k])
    return c


def backward_sweep(
    lin: StageLinearization, C: ca.MX, N: int, nx: int, nu: int, kernels: tuple[ca.Function, ca.Function] | None
) -> tuple:
    """The backward sweep: ``P_k``, ``lam_k``; per stage ``K_k = S_k + B_k^T P_{k+1} A_k``, ``Rbar_k
    = R_k + B_k^T P_{k+1} B_k`` and ``gbar_k``, side by side: ``(Ks, Rbar, gbar)``."""
    As, Bs, Hs, gs = lin.A, lin.B, lin.hessians, lin.gradients
    nz = nx + nu
    HN, gN = lin.terminal_hessian, lin.terminal_gradient
    PN, lamN = HN, gN + ca.mtimes(HN, C[:, N])
    if kernels is not None:  # the same sweep in hand-written C (kernels.condensing_backward)
        return kernels[1](*map(ca.densify, (PN, lamN, As, Bs, Hs, gs, C[:, :N])))
    Pk, lk = ca.SX.sym("P", nx, nx), ca.SX.sym("lam", nx)
    # A_k with the sparsity of the sensitivities (the base position's identity columns).
    a = ca.SX.sym("A", As[:, :nx].sparsity())
    b, h, g, ck = ca.SX.sym("B", nx, nu), ca.SX.sym("H", nz, nz), ca.SX.sym("g", nz), ca.SX.sym("c", nx)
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
    return rev(Ks, nx), rev(Rbar, nu), rev(gbar, 1)


def column_sweep(
    pool: _Pool,
    lin: StageLinearization,
    Ks: ca.MX,
    N: int,
    nx: int,
    nu: int,
    kernels: tuple[ca.Function, ca.Function] | None,
) -> tuple[dict, dict, dict]:
    """The forward sweep, per input i (exact lower-triangular work): ``Gam_{i+1,i} = B_i``,
    ``Gam_{j+1,i} = A_j Gam_{j,i}``, with ``K_j Gam_{j,i}`` (condensed Hessian) and ``dpx_j
    Gam_{j,i}`` (energy rows) on the way; one small body, mapaccum'ed over j = i+1..N-1 for each
    i. Returns the pool's pieces ``(j, i) ->`` of ``Gam_{j,i}``, of ``K_j Gam_{j,i}`` and of ``dpx_j
    Gam_{j,i}``."""
    As, Bs, nz = lin.A, lin.B, nx + nu
    if lin.energy is not None:
        dps = lin.energy[1]
        dpxs = ca.horzcat(*[dps[:, k * nz : k * nz + nx] for k in range(N)])
    else:
        dpxs = ca.MX.zeros(1, N * nx)
    gam_at, y_at, d_at = {}, {}, {}
    for i, piece in enumerate(pool.split(Bs, nu)):
        gam_at[i + 1, i] = piece
    if kernels is not None:
        # The same sweep in one hand-written C call (kernels.condensing_columns), pairs (i, j) in order.
        G_, Y_, D_ = kernels[0](ca.densify(As), ca.densify(Bs), ca.densify(Ks), ca.densify(dpxs))
        pairs = [(i, j) for i in range(N - 1) for j in range(i + 1, N)]
        for (i, j), g_, y_, d_ in zip(pairs, pool.split(G_, nu), pool.split(Y_, nu), pool.split(D_, nu)):
            gam_at[j + 1, i], y_at[j, i], d_at[j, i] = g_, y_, d_
        return gam_at, y_at, d_at
    a = ca.SX.sym("A", As[:, :nx].sparsity())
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
    return gam_at, y_at, d_at


def hessian_index(pool: _Pool, Rbar: ca.MX, y_at: dict, N: int, nu: int) -> np.ndarray:
    """The condensed Hessian's entries as pool indices: the diagonal blocks ``R_i + B_i^T P_{i+1}
    B_i``, below them ``K_j Gam_{j,i}``, above them the transpose."""
    rbar = pool.split(Rbar, nu)
    hc = np.zeros((N * nu, N * nu), dtype=np.int64)
    for i in range(N):
        hc[i * nu : (i + 1) * nu, i * nu : (i + 1) * nu] = pool.index(rbar[i])
        for j in range(i + 1, N):
            blk = pool.index(y_at[j, i])
            hc[j * nu : (j + 1) * nu, i * nu : (i + 1) * nu] = blk
            hc[i * nu : (i + 1) * nu, j * nu : (j + 1) * nu] = blk.T
    return hc


def inequality_rows(
    ocp: Ocp, lin: StageLinearization, pool: _Pool, gam_idx: np.ndarray, cs: ca.MX, c: list, d_at: dict
) -> tuple:
    """The QP's rows ``lo <= C du <= hi``: the arm's joint limits on ``x_1..x_N`` (the joints that
    have limits), then the energy rows or the error row. Returns ``(C as pool indices, lo, hi)``."""
    N, nx, nu = ocp.params.horizon, ocp.nx, ocp.nu
    nz, nU, W = nx + nu, N * nu, lin.w
    r = ocp.robot
    arm = np.asarray(r.limited_arm_idx_q)
    lim = np.concatenate([k * nx + arm for k in range(N)])
    xs = ca.vertcat(*[W[k * nz : k * nz + nx] for k in range(1, N)], W[N * nz :])
    base = xs[lim.tolist()] + cs[lim.tolist()]
    cm = gam_idx[lim]
    lo = ca.DM(np.tile(r.model.lowerPositionLimit[arm], N)) - base
    hi = ca.DM(np.tile(r.model.upperPositionLimit[arm], N)) - base
    if lin.energy is not None:
        ps, dps = lin.energy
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
    if lin.error is not None:
        ev, dev = lin.error
        erow = np.zeros((1, nU), dtype=np.int64)
        erow[0, :nu] = pool.index(pool.add(dev))
        cm = np.vstack([cm, erow])
        lo = ca.vertcat(lo, -INFINITY)
        hi = ca.vertcat(hi, PASSIVITY_EPS - ev)
    return cm, lo, hi
