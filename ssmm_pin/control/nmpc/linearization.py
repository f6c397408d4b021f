"""The RTI's QP: per-stage linearization of the OCP, as generated C.

Per stage k (all ``map``'ed over the horizon): the prediction step ``F_k`` with its sensitivities
``A_k, B_k`` (:func:`dynamics_linearization`), the Gauss-Newton cost ``J_r^T J_r``, ``J_r^T r``
and the passivity row with its gradient (:func:`stage_linearization`), the OCP's weights and the
model's parameters inputs of them (data: one library per robot structure and horizon). The sparse
stage-structured QP (HPIPM's layout, :func:`sparse_qp`) or, by default, the same QP with the
states eliminated (:func:`~ssmm_pin.control.nmpc.condensing.condensed_qp`). :func:`qp_functions`
compiles them with the prediction step and the passivity rows into one library.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ssmm_pin.control.nmpc.condensing import SX_OPTS, StageLinearization, condensed_qp, condensed_states
from ssmm_pin.control.nmpc.kernels import condensing_backward, condensing_columns
from ssmm_pin.control.nmpc.ocp import broadcast_map
from ssmm_pin.control.nmpc.params import CONDENSED, PASSIVITY_EPS
from ssmm_pin.dynamics.background import Build, compiled_later
from ssmm_pin.errors import CompilationError

if TYPE_CHECKING:
    from ssmm_pin.control.nmpc.ocp import Ocp

#: Flags of the small per-stage functions of the RTI (compiled in seconds, so -O3 pays).
FAST_CFLAGS = ("-O3", "-fPIC", "-shared", "-march=native")


def rk4_transfer(J: ca.SX, Bc: ca.SX, h: float, substeps: int) -> tuple[ca.SX, ca.SX]:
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


def dynamics_linearization(ocp: Ocp) -> ca.Function:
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
        Jx, Ju = ca.jacobian(f, x), ca.jacobian(f, u)
        Jxs, Jus = ca.SX.sym("Jx", Jx.sparsity()), ca.SX.sym("Ju", Ju.sparsity())
        A, B = rk4_transfer(Jxs, Jus, p.dt / p.substeps, p.substeps)
        # A continuous joint (the yaw, and any such arm joint) as (cos, sin): only its tangent
        # direction moves the robot (the exact step renormalizes); project the radial one out, or
        # the linearization sees ABA with a scaled rotation and the RTI diverges.
        if r.continuous_idx_q:
            Pi = ca.SX.eye(nx)
            for i in r.continuous_idx_q:
                t = ca.vertcat(-q[i + 1], q[i])
                Pi[i : i + 2, i : i + 2] = ca.mtimes(t, t.T) / ca.dot(t, t)
            A = ca.mtimes(A, Pi)
        # The step as calls of the ODE (m.step is an MX function), beside two SX functions of the
        # sensitivities: inlined, the step's ODE evaluations would lengthen the stage's code
        # several times (docs/design/rti.md). The ODE's Jacobians and their RK4 transfer matrices
        # are two functions of about equal size, so that their generated C compiles as two units
        # in parallel (docs/design/codegen.md).
        jac = ca.Function("nmpc_ode_jac", [x, u, th], [Jx, Ju], SX_OPTS)
        transfer = ca.Function("nmpc_transfer", [Jxs, Jus, x], [A, B], SX_OPTS)
        X, U, TH = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("theta", th.numel())
        fn = ca.Function("nmpc_dyn", [X, U, TH], [m.step(X, U, TH), *transfer(*jac(X, U, TH), X)])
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
            (:attr:`~ssmm_pin.control.nmpc.ocp.Ocp.error_row`), or ``None``.
        passivity_rows: ``(w, p) -> rows``: the NLP's passivity rows at a plan, or ``None``.
        lbg, ubg: bounds of the sparse QP's rows (gaps, then passivity rows, per stage).
        codegen: whether they are compiled C (else CasADi's virtual machine).
        build: the background build of their library while they run interpreted
            (:mod:`~ssmm_pin.dynamics.background`), else None; :meth:`compiled` swaps them.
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
    build: Build | None = None

    def compiled(self) -> QpFunctions | None:
        """These functions loaded from their library once its background build is done (None while
        it runs; without a build, after one that failed, with a RuntimeWarning). They are the same
        functions, so a plan does not change with the switch, only its time."""
        if self.build is None or not self.build.done():
            return None
        try:
            lib = self.build.functions()
        except CompilationError as exc:
            warnings.warn(f"NMPC runs its QP data interpreted (slower): {exc}", RuntimeWarning, stacklevel=2)
            return replace(self, build=None)
        twin = lambda f: None if f is None else lib[f.name()]  # noqa: E731
        return replace(
            self,
            qp=lib[self.qp.name()],
            states=twin(self.states),
            dynamics=lib[self.dynamics.name()],
            step=lib[self.step.name()],
            passivity_stage=twin(self.passivity_stage),
            error_stage=twin(self.error_stage),
            passivity_rows=twin(self.passivity_rows),
            codegen=True,
            build=None,
        )


def qp_functions(ocp: Ocp) -> QpFunctions:
    """The RTI's QP of ``ocp`` (an :class:`~ssmm_pin.control.nmpc.ocp.Ocp`) from per-stage functions:
    the condensed QP (default) or the sparse one (:func:`sparse_qp`), with the prediction step
    and the passivity rows, compiled into one generated C library when ``params.codegen``."""
    p = ocp.params
    N, nx, nu = p.horizon, ocp.nx, ocp.nu
    dyn = dynamics_linearization(ocp)
    lin = stage_linearization(ocp, dyn)
    energy, error = p.passivity == "energy", p.passivity == "error"
    sources, states = (), None
    if p.qp_solver == CONDENSED:
        states = condensed_states(ocp)
        kernels, sources = condensing_kernels(N, nx, nu) if p.codegen and N >= 2 else (None, ())
        fn = condensed_qp(ocp, lin, kernels=kernels)
    else:
        fn = sparse_qp(lin, N, nx, nu)
    funs = [fn, dyn, ocp.model.step]  # the warm start's rollout needs the step alone
    if states is not None:
        funs.append(states)
    if energy:
        # One stage's passivity row at (x, u, F(x, u)): the nonlinear value the second-order
        # correction compares with the QP's linear model of it; and the plan's N rows.
        funs += [ocp.passivity_stage, ocp.passivity_rows]
    if error:
        funs += [ocp.error_stage, ocp.passivity_rows]
    funs, codegen, build = (
        compile_functions(funs, f"nmpc_{fn.name()}", sources, f"the NMPC of {ocp.robot.urdf_path.stem.split('-')[0]}")
        if p.codegen
        else (funs, False, None)
    )
    named = {f.name(): f for f in funs}
    lbg, ubg = sparse_bounds(N, nx, energy)
    return QpFunctions(
        qp=funs[0],
        states=named.get("nmpc_cond_states"),
        dynamics=funs[1],
        step=funs[2],
        passivity_stage=named.get("nmpc_passivity_stage"),
        error_stage=named.get("nmpc_error_row"),
        passivity_rows=named.get("nmpc_passivity"),
        lbg=lbg,
        ubg=ubg,
        codegen=codegen,
        build=build,
    )


def cost_linearization(ocp: Ocp, x: ca.SX, u: ca.SX, ref: ca.SX) -> tuple[ca.Function, ca.Function]:
    """``nmpc_stage_cost(x, u, ref, weights, theta) -> (J_r^T J_r, J_r^T r)`` in ``z = (x, u)``
    and ``nmpc_terminal_cost(x, ref, weights)`` likewise in ``x``: the Gauss-Newton cost of one
    stage (on the stage's SX symbols ``x, u, ref``), the residuals' square-root weights an input
    (data: another weight set is the same code)."""
    th, wts = ocp.model.theta, ca.SX.sym("weights", ocp.nweights)
    z = ca.vertcat(x, u)
    res = ca.vertcat(ocp.stage_residual(x, ref, wts), ocp.input_residual(u, ocp.uref(ref, th), wts))
    Jr = ca.jacobian(res, z)
    stage_cost = ca.Function(
        "nmpc_stage_cost", [x, u, ref, wts, th], [ca.densify(ca.mtimes(Jr.T, Jr)), ca.mtimes(Jr.T, res)], SX_OPTS
    )
    rN = ocp.terminal_residual(x, ref, wts)
    JN = ca.jacobian(rN, x)
    term_cost = ca.Function(
        "nmpc_terminal_cost", [x, ref, wts], [ca.densify(ca.mtimes(JN.T, JN)), ca.mtimes(JN.T, rN)], SX_OPTS
    )
    return stage_cost, term_cost


def energy_linearization(ocp: Ocp, dyn: ca.Function, x: ca.SX, u: ca.SX, xn: ca.SX) -> ca.Function:
    """``nmpc_passivity_lin(x, u, xn, A, B, theta) -> (p, dp/dz)``: one stage's energy row and its
    gradient in ``z = (x, u)`` through ``xn = F(x, u)`` (``dxn/dz = [A, B]``; on the stage's SX
    symbols)."""
    th = ocp.model.theta
    Asym, Bsym = ca.SX.sym("A", dyn.sparsity_out(1)), ca.SX.sym("B", ocp.nx, ocp.nu)
    pv = ocp.passivity_row(x, u, xn, th)
    dpn = ca.jacobian(pv, xn)
    dpx = ca.jacobian(pv, x) + ca.mtimes(dpn, Asym)
    dpu = ca.jacobian(pv, u) + ca.mtimes(dpn, Bsym)
    return ca.Function(
        "nmpc_passivity_lin", [x, u, xn, Asym, Bsym, th], [pv, ca.densify(ca.horzcat(dpx, dpu))], SX_OPTS
    )


def error_linearization(ocp: Ocp, x: ca.SX, u: ca.SX, ref: ca.SX) -> ca.Function:
    """``nmpc_error_lin(x, u, ref, theta) -> (v, dv/du)``: the error row and its gradient in
    ``u`` (the row is affine in ``u``: the linearization is exact; on the stage's SX symbols)."""
    th = ocp.model.theta
    ev = ocp.error_row(x, u, ref, th)
    return ca.Function("nmpc_error_lin", [x, u, ref, th], [ev, ca.densify(ca.jacobian(ev, u))], SX_OPTS)


def stage_linearization(ocp: Ocp, dyn: ca.Function) -> StageLinearization:
    """The horizon's per-stage linearization at a symbolic plan ``w`` with parameters ``p``: the
    dynamics ``dyn`` (:func:`dynamics_linearization`), the costs and the passivity rows of every
    stage, each ``map``'ed over the horizon."""
    p = ocp.params
    N, nx = p.horizon, ocp.nx
    nz = nx + ocp.nu
    # One set of SX symbols for every stage function (the generated library's cache key is of
    # the functions' serialization, which shares them).
    x, u, xn, ref = ca.SX.sym("x", nx), ca.SX.sym("u", ocp.nu), ca.SX.sym("xn", nx), ca.SX.sym("ref", ocp.nref)
    stage_cost, term_cost = cost_linearization(ocp, x, u, ref)
    passivity_lin = energy_linearization(ocp, dyn, x, u, xn) if p.passivity == "energy" else None
    W, P = ca.MX.sym("w", N * nz + nx), ca.MX.sym("p", ocp.nparameters)
    Z = ca.reshape(W[: N * nz], nz, N)
    Xs, Us = Z[:nx, :], Z[nx:, :]
    XN = W[N * nz :]
    X1 = ca.horzcat(Xs[:, 1:], XN)
    head = nx + (N + 1) * ocp.nref
    R = ca.reshape(P[nx:head], ocp.nref, N + 1)
    WT, TH = P[head : head + ocp.nweights], P[head + ocp.nweights :]
    Fs, As, Bs = broadcast_map(dyn, N)(Xs, Us, TH)
    Hs, gs = broadcast_map(stage_cost, N, shared=2)(Xs, Us, R[:, :N], WT, TH)
    HN, gN = term_cost(XN, R[:, N], WT)
    energy = tuple(broadcast_map(passivity_lin, N)(Xs, Us, Fs, As, Bs, TH)) if passivity_lin is not None else None
    # The error row: at the measurement x_0 = p[:nx], affine in u_0 (exact linearization).
    error = (
        tuple(error_linearization(ocp, x, u, ref)(P[:nx], Us[:, 0], R[:, 0], TH)) if p.passivity == "error" else None
    )
    return StageLinearization(W, P, Xs, Us, X1, Fs, As, Bs, Hs, gs, HN, gN, energy, error)


def sparse_bounds(N: int, nx: int, energy: bool) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the sparse QP's rows, per stage: the gaps (= 0), then the energy row (<= eps)."""
    lbg, ubg = [], []
    for _ in range(N):
        lbg += [0.0] * nx + ([-np.inf] if energy else [])
        ubg += [0.0] * nx + ([PASSIVITY_EPS] if energy else [])
    return np.array(lbg), np.array(ubg)


def sparse_qp(lin: StageLinearization, N: int, nx: int, nu: int) -> ca.Function:
    """``nmpc_qp_data(w, p) -> H, g, A, G``: the sparse QP in the stage layout HPIPM expects (rows
    ``A dw + G`` within :func:`sparse_bounds`): per stage k the linearized gap ``-A_k dx_k - B_k
    du_k + dx_{k+1} = F_k - x_{k+1}``, then the energy row with ``x_{k+1}`` replaced by ``F(x_k,
    u_k)`` (so that it involves stage k only; equal at a closed gap); ``x_0`` is fixed by its
    bounds."""
    nz = nx + nu
    energy = lin.energy
    ng = 1 if energy is not None else 0
    Hs, As, Bs = lin.hessians, lin.A, lin.B
    H = ca.diagcat(*[Hs[:, k * nz : (k + 1) * nz] for k in range(N)], lin.terminal_hessian)
    gvec = ca.vertcat(ca.vec(lin.gradients), lin.terminal_gradient)
    rows, values = [], []
    eye = ca.MX(ca.DM.eye(nx))
    for k in range(N):
        left, right = k * nz, N * nz + nx - (k + 1) * nz - nx
        blk = ca.horzcat(-As[:, k * nx : (k + 1) * nx], -Bs[:, k * nu : (k + 1) * nu], eye)
        if energy is not None:
            blk = ca.vertcat(blk, ca.horzcat(energy[1][:, k * nz : (k + 1) * nz], ca.MX(1, nx)))
        rows.append(ca.horzcat(ca.MX(nx + ng, left), blk, ca.MX(nx + ng, right)))
        values.append(lin.x_next[:, k] - lin.steps[:, k])
        if energy is not None:
            values.append(energy[0][k])
    return ca.Function(
        "nmpc_qp_data",
        [lin.w, lin.p],
        [H, gvec, ca.vertcat(*rows), ca.vertcat(*values)],
        ["w", "p"],
        ["H", "g", "A", "G"],
    )


def condensing_kernels(N: int, nx: int, nu: int) -> tuple[tuple | None, tuple]:
    """The compiled condensing kernels ``(columns, backward)`` and their sources, or ``(None, ())``
    with a RuntimeWarning when they cannot be compiled (then the SX sweeps run)."""
    try:
        (columns, src_columns), (backward, src_backward) = (
            condensing_columns(N, nx, nu),
            condensing_backward(N, nx, nu),
        )
    except CompilationError as exc:
        warnings.warn(f"NMPC condenses with generated code only (slower): {exc}", RuntimeWarning, stacklevel=3)
        return None, ()
    return (columns, backward), (src_columns, src_backward)


def compile_functions(funs: list, name: str, sources: tuple, label: str = "") -> tuple[list, bool, Build | None]:
    """``funs`` compiled into the library ``name`` (with the kernels' ``sources``): ``(compiled,
    True, None)`` when the library is in the cache, else ``(funs, False, build)``: the functions
    as they are, interpreted, while ``build`` compiles them in the background
    (:func:`~ssmm_pin.dynamics.background.compiled_later`; ``label`` names it); ``(funs, False,
    None)`` with a RuntimeWarning when that fails at once."""
    try:
        build = compiled_later(funs, name, FAST_CFLAGS, sources, label)
        if not build.done():
            return funs, False, build
        lib = build.functions()
    except CompilationError as exc:
        warnings.warn(f"NMPC runs its QP data interpreted (slower): {exc}", RuntimeWarning, stacklevel=3)
        return funs, False, None
    return [lib[f.name()] for f in funs], True, None
