"""NMPC of eq. 9: multiple shooting on the nominal model (Pinocchio's symbolic ABA).

Decision variables, interleaved stage by stage: ``w = [x_0, u_0, x_1, u_1, ..., x_N]`` with
``x = [q, v]`` (nq + nv) and ``u`` the paper's input. Constraints: ``x_0 = x_meas``; the gaps
``x_{k+1} - F(x_k, u_k) = 0`` (F: ``substeps`` RK4 steps of the nominal model over ``dt``);
``|u| <= u_max`` (section 6.1); arm joints within their URDF limits; optionally the discrete
passivity constraint (eq. 10-14)

    V(x_{k+1}) - V(x_k) <= dt/2 (v_k + v_{k+1})^T B(q_k) u_k + eps,

with the storage ``V = 1/2 v^T M v + P`` from Pinocchio's symbolic energies and the supplied
energy by the trapezoidal rule (``eps`` = 1e-3 J absorbs its discretization error).

Cost (Table 2): the paper's outputs ``[theta_b, s, theta_1..3]`` map to our state as the heading
error, the along-track error (for s) and a cross-track error (weighted as s: the paper has no
lateral coordinate); velocities as yaw-rate, forward-speed, lateral-speed (weighted as forward)
and joint-speed errors. ``Q_zeta = diag(60, 100, 150, 70, 90, 0.1, 1, 1, 0.1, 0.1)``,
``Q_u = diag(0.1, 1, 1, 0.1, 0.1)`` on ``(u - u_ref) / u_max`` (inputs normalized by their
bounds; ``u_ref``: what the nominal model needs along the reference: friction, ground resistance,
gravity), ``P_N = diag(60, 100, 150, 70, 90)`` on the terminal positions.

Solvers (``solver=``): ``"rti"`` (default: one Gauss-Newton SQP iteration per control step; per
stage the RK4 step, its sensitivities and the cost and passivity linearizations, the states
condensed out, all in one CasADi-generated C library; the dense QP by proxsuite's ProxQP, or the
sparse stage-structured QP by a CasADi conic plugin, see ``NmpcParams.qp_solver``),
``"sqp"`` (the RTI's Gauss-Newton step iterated to convergence: an SQP on proxsuite's ProxQP,
full steps from the shifted plan, stopped when the scaled step is below ``NmpcParams.sqp_tol``),
``"ipopt"`` (converged reference, exact Hessian), ``"fatrop"`` (exact Hessian, the passivity row
written with ``x_{k+1} = F(x_k, u_k)`` so that it is stage-wise, as FATROP's structure needs),
``"sqpmethod"`` (CasADi's SQP, exact Hessian, QPs by proxqp).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np
import proxsuite


from ssmm_pin.control.base import Command, Controller
from ssmm_pin.dynamics.codegen import BufferedFunction, compiled
from ssmm_pin.dynamics.prediction import NominalModel, NominalModelParams
from ssmm_pin.errors import CompilationError, ControllerError

Q_POS_3R = (60.0, 100.0, 150.0, 70.0, 90.0)
Q_VEL_3R = (0.1, 1.0, 1.0, 0.1, 0.1)
Q_U_3R = (0.1, 1.0, 1.0, 0.1, 0.1)
SOLVERS = ("rti", "sqp", "ipopt", "fatrop", "sqpmethod")
#: Solvers built on the RTI's stage functions and QP (the others build one NLP for ``nlpsol``).
QP_SOLVERS = ("rti", "sqp")
SENSITIVITIES = ("frozen", "exact")
#: ``qp_solver`` value of the condensed QP solved by proxsuite's dense ProxQP (the default).
CONDENSED = "proxqp-dense"
#: Slack of the discrete passivity constraint [J] (absorbs the trapezoidal rule's error).
PASSIVITY_EPS = 1e-3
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


def _arm_weights(values: tuple, n_arm: int) -> list[float]:
    arm = list(values[2:])
    return [arm[min(i, len(arm) - 1)] for i in range(n_arm)]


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


@dataclass(frozen=True)
class NmpcParams:
    """NMPC settings.

    Attributes:
        horizon: number of shooting intervals N.
        dt: interval length [s] (= the control period).
        substeps: RK4 steps per interval of the prediction model.
        solver: one of :data:`SOLVERS`.
        qp_solver: QP of "rti" and "sqp": ``"proxqp-dense"`` (default: states condensed out, the dense QP
            of N nu inputs solved by proxsuite's ProxQP, warm-started) or a CasADi conic plugin on
            the sparse stage-structured QP: "hpipm" (Riccati interior point), "proxqp", "osqp",
            "qrqp"...
        sensitivities: "frozen" (default): the RTI's A_k, B_k are the RK4 transfer matrices of the
            dynamics linearized at (x_k, u_k) (an inexact-Jacobian SQP: the gaps use the exact
            step, so a converged plan is still dynamically exact); "exact": the Jacobians of the
            RK4 step (about 4x slower to evaluate, 10x slower to compile).
        passivity: add the discrete passivity constraint.
        q_pos, q_vel, q_u, p_n: Table 2 weights, 3R layout (first two: base; then arm joints,
            the last value repeats for longer arms). ``p_n_vel``: terminal weights on the
            velocity errors (Table 2 has none: zeros).
        lateral_damping: the nominal model's lateral grip [N s/m].
        friction_v_eps: smoothing of the nominal model's wheel-terrain friction [m/s].
        input_scaling: weigh ``q_u`` on inputs normalized by their bounds (default; Table 2's
            values in N and N m would outweigh metre-scale tracking errors).
        max_iter: iteration limit of the converging solvers.
        sqp_tol: "sqp" has converged when its step is below this, states as they are [m, rad,
            m/s, rad/s], inputs over their bounds.
        codegen: compile the generated C code (else CasADi's VM; slower).
    """

    horizon: int = 20
    dt: float = 0.05
    substeps: int = 2
    solver: str = "rti"
    qp_solver: str = CONDENSED
    sensitivities: str = "frozen"
    passivity: bool = True
    q_pos: tuple = Q_POS_3R
    q_vel: tuple = Q_VEL_3R
    q_u: tuple = Q_U_3R
    p_n: tuple = Q_POS_3R
    p_n_vel: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    lateral_damping: float = 200.0
    friction_v_eps: float = 0.5
    input_scaling: bool = True
    max_iter: int = 50
    sqp_tol: float = 1e-6
    codegen: bool = True

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise ControllerError(f"nmpc.solver: unknown solver '{self.solver}' (valid: {', '.join(SOLVERS)})")
        if self.sensitivities not in SENSITIVITIES:
            raise ControllerError(f"nmpc.sensitivities: unknown value '{self.sensitivities}' (valid: {', '.join(SENSITIVITIES)})")
        if self.qp_solver != CONDENSED and not ca.has_conic(self.qp_solver):
            raise ControllerError(f"nmpc.qp_solver: unknown QP solver '{self.qp_solver}' (valid: {CONDENSED}, or a CasADi "
                                  f"conic plugin such as hpipm, proxqp, osqp, qrqp)")
        if self.max_iter < 1 or not self.sqp_tol > 0:
            raise ControllerError(f"nmpc: need max_iter >= 1 and sqp_tol > 0; got max_iter={self.max_iter}, sqp_tol={self.sqp_tol}")
        if self.horizon < 1 or self.dt <= 0 or self.substeps < 1:
            raise ControllerError(f"nmpc: need horizon >= 1, dt > 0 s, substeps >= 1; got {self}")


class NmpcController(Controller):
    """The NMPC of eq. 9 on a nominal model (see module docstring).

    Args:
        robot: the robot whose nominal model the controller predicts with (possibly mismatched).
        params: :class:`NmpcParams`.
    """

    name = "nmpc"

    def __init__(self, robot, params: NmpcParams = NmpcParams()):
        super().__init__(robot)
        self.params = params
        self.model = NominalModel(robot, NominalModelParams(params.dt, params.substeps, params.lateral_damping, friction_v_eps=params.friction_v_eps))
        self._build()
        self.reset()

    # ------------------------------------------------------------------ problem
    def _build(self) -> None:
        r, p = self.robot, self.params
        N, nx, nu, na = p.horizon, self.model.nx, r.nu, r.n_arm
        nq = r.nq
        self.nref = 5 + na  # x, y, yaw, v, w, arm...
        ix, iy, iw = (r.joint(n).idx_v for n in ("base_x", "base_y", "base_yaw"))
        jyaw = r.joint("base_yaw")
        wq = np.sqrt([p.q_pos[0], p.q_pos[1], p.q_pos[1]] + _arm_weights(p.q_pos, na))
        wv = np.sqrt([p.q_vel[0], p.q_vel[1], p.q_vel[1]] + _arm_weights(p.q_vel, na))
        # Q_u on inputs normalized by their bounds (see NmpcParams.input_scaling).
        wu = np.sqrt([p.q_u[0], p.q_u[1]] + _arm_weights(p.q_u, na))
        if p.input_scaling:
            wu = wu / self.u_max
        wn = np.sqrt([p.p_n[0], p.p_n[1], p.p_n[1]] + _arm_weights(p.p_n, na))
        wnv = np.sqrt([p.p_n_vel[0], p.p_n_vel[1], p.p_n_vel[1]] + _arm_weights(p.p_n_vel, na))

        x, ref = ca.SX.sym("x", nx), ca.SX.sym("ref", self.nref)
        q, v = x[:nq], x[nq:]
        c, s = q[jyaw.idx_q], q[jyaw.idx_q + 1]
        rc, rs = ca.cos(ref[2]), ca.sin(ref[2])
        dx, dy = ref[0] - q[r.joint("base_x").idx_q], ref[1] - q[r.joint("base_y").idx_q]
        e_yaw = ca.atan2(c * rs - s * rc, c * rc + s * rs)
        pos_err = ca.vertcat(e_yaw, rc * dx + rs * dy, -rs * dx + rc * dy, ref[5:] - q[list(r.arm_idx_q)])
        fwd, lat = c * v[ix] + s * v[iy], -s * v[ix] + c * v[iy]
        vel_err = ca.vertcat(ref[4] - v[iw], ref[3] - fwd, -lat, -v[list(r.arm_idx_v)])
        stage = ca.Function("stage_residual", [x, ref], [ca.vertcat(wq * pos_err, wv * vel_err)])
        terminal = ca.Function("terminal_residual", [x, ref], [ca.vertcat(wn * pos_err, wnv * vel_err)])

        self._stage_residual, self._terminal_residual, self._wu = stage, terminal, wu
        # Input reference along the reference: what the nominal model needs to hold the reference
        # motion (its friction and ground resistance at the reference speeds, gravity on the arm;
        # inertial terms left out).
        q_ref = ca.SX(r.configuration())
        q_ref[r.joint("base_x").idx_q], q_ref[r.joint("base_y").idx_q] = ref[0], ref[1]
        q_ref[jyaw.idx_q], q_ref[jyaw.idx_q + 1] = ca.cos(ref[2]), ca.sin(ref[2])
        q_ref[list(r.arm_idx_q)] = ref[5:]
        v_ref = ca.SX.zeros(r.nv)
        v_ref[ix], v_ref[iy], v_ref[iw] = ref[3] * ca.cos(ref[2]), ref[3] * ca.sin(ref[2]), ref[4]
        need = self.model.resistance(ca.vertcat(q_ref, v_ref)) + self.model.sym.gravity(q_ref)
        uref = ca.SX.zeros(nu)
        uref[0] = need[iw]
        uref[1] = ca.cos(ref[2]) * need[ix] + ca.sin(ref[2]) * need[iy]
        uref[2:] = need[list(r.arm_idx_v)]
        self._uref = ca.Function("nmpc_uref", [ref], [uref])
        self._uref_map = self._uref.map(N)
        # The discrete passivity row (eq. 10-14): V(x_{k+1}) - V(x_k) - supplied energy
        # (trapezoidal), kept <= PASSIVITY_EPS; called with x_{k+1} = F(x_k, u_k) in the NLP and
        # the QP, with the plan's own x_{k+1} in the stats.
        xn, u = ca.SX.sym("xn", self.model.nx), ca.SX.sym("u", nu)
        supplied = p.dt / 2 * ca.dot(v + xn[nq:], ca.mtimes(self.model.sym.input_map(q), u))
        V = self.model.storage
        self._passivity_row = ca.Function("nmpc_passivity_row", [x, u, xn], [V(xn) - V(x) - supplied])
        self._build_nlp()
        self._step_buf = None
        if p.solver in QP_SOLVERS:
            self._build_rti()  # compiles the passivity residual with the rest
        else:
            self._nlp = ca.nlpsol("nmpc_nlp", p.solver, self._nlp_def, self._nlp_options())
        self._passivity_fun = BufferedFunction(self._passivity_def) if self._passivity_def is not None else None

    def _build_nlp(self) -> None:
        """The whole OCP as one NLP (IPOPT, sqpmethod, FATROP; also the reference of the RTI)."""
        r, p = self.robot, self.params
        N, nx, nu = p.horizon, self.model.nx, r.nu
        stage, terminal, wu = self._stage_residual, self._terminal_residual, self._wu
        # Stage-interleaved decision vector and parameters.
        W = ca.MX.sym("w", N * (nx + nu) + nx)
        P = ca.MX.sym("p", nx + (N + 1) * self.nref)
        xs = [W[k * (nx + nu) : k * (nx + nu) + nx] for k in range(N + 1)]
        us = [W[k * (nx + nu) + nx : (k + 1) * (nx + nu)] for k in range(N)]
        x0 = P[:nx]
        refs = [P[nx + k * self.nref : nx + (k + 1) * self.nref] for k in range(N + 1)]
        res = [stage(xs[k], refs[k]) for k in range(N)]
        res += [wu * (us[k] - self._uref(refs[k])) for k in range(N)]
        res.append(terminal(xs[N], refs[N]))
        residual = ca.vertcat(*res)
        g, lbg, ubg = [xs[0] - x0], [0.0] * nx, [0.0] * nx
        step, prow = self.model.step, self._passivity_row
        for k in range(N):
            Fk = step(xs[k], us[k])
            g.append(xs[k + 1] - Fk)  # gap first, as FATROP expects
            lbg += [0.0] * nx
            ubg += [0.0] * nx
            if p.passivity:
                # With x_{k+1} = F(x_k, u_k) (equal at a closed gap): the row then involves stage k
                # only, the structure FATROP (and the RTI's stage QP) need.
                g.append(prow(xs[k], us[k], Fk))
                lbg.append(-ca.inf)
                ubg.append(PASSIVITY_EPS)
        G = ca.vertcat(*g)
        self._lbg, self._ubg = np.array(lbg), np.array(ubg)
        # Bounds on w.
        lbx, ubx = [], []
        qlo, qhi = np.full(nx, -np.inf), np.full(nx, np.inf)
        qlo[r.arm_idx_q] = r.model.lowerPositionLimit[r.arm_idx_q]
        qhi[r.arm_idx_q] = r.model.upperPositionLimit[r.arm_idx_q]
        free = np.full(nx, np.inf)
        for k in range(N):
            # x_0 is fixed to the measurement by a constraint: bounding it too could only make the
            # problem infeasible when the robot sits (numerically) on or past a joint limit.
            lbx += [*(-free if k == 0 else qlo), *(-self.u_max)]
            ubx += [*(free if k == 0 else qhi), *self.u_max]
        lbx += list(qlo)
        ubx += list(qhi)
        self._lbx, self._ubx = np.array(lbx), np.array(ubx)
        self._w_scale = np.concatenate([*([np.ones(nx), self.u_max] * N), np.ones(nx)])
        self._W, self._P, self._residual, self._G = W, P, residual, G
        self.nw, self.np_ = W.shape[0], P.shape[0]
        self.objective = ca.Function("objective", [W, P], [0.5 * ca.sumsqr(residual)])
        # The plan's own passivity residual (with its x_{k+1}, not F(x_k, u_k)): what the stats report.
        self._passivity_def = None
        if p.passivity:
            rows = [prow(xs[k], us[k], xs[k + 1]) for k in range(N)]
            self._passivity_def = ca.Function("nmpc_passivity", [W, P], [ca.vertcat(*rows)]).expand()
        self._nlp_def = {"x": W, "p": P, "f": 0.5 * ca.sumsqr(residual), "g": G}

    def _dynamics_linearization(self) -> ca.Function:
        """``nmpc_dyn(x, u) -> (F, A, B)``: the prediction step and its sensitivities (see
        ``NmpcParams.sensitivities``)."""
        r, p, m = self.robot, self.params, self.model
        nq, nv, nx, nu = r.nq, r.nv, m.nx, r.nu
        if p.sensitivities == "exact":
            X, U = ca.MX.sym("x", nx), ca.MX.sym("u", nu)
            F = m.step(X, U)
            fn = ca.Function("nmpc_dyn", [X, U], [F, ca.jacobian(F, X), ca.jacobian(F, U)])
        else:
            x, u, h = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("h")
            q, v = x[:nq], x[nq:]
            # d/dt of the configuration in its own coordinates (e.g. cos/sin of the yaw).
            qdot = ca.substitute(ca.jacobian(m.sym.integrate(q, h * v), h), h, 0)
            f = ca.vertcat(qdot, m.ode(x, u)[nv:])
            A, B = rk4_transfer(ca.jacobian(f, x), ca.jacobian(f, u), p.dt / p.substeps, p.substeps)
            # The yaw as (cos, sin): only its tangent direction moves the robot (the exact step
            # renormalizes); project the radial one out, or the linearization sees ABA with a
            # scaled rotation and the RTI diverges.
            yaw = r.joint("base_yaw")
            if yaw.nq == 2:
                i = yaw.idx_q
                t = ca.vertcat(-q[i + 1], q[i])
                Pi = ca.SX.eye(nx)
                Pi[i : i + 2, i : i + 2] = ca.mtimes(t, t.T) / ca.dot(t, t)
                A = ca.mtimes(A, Pi)
            fn = ca.Function("nmpc_dyn", [x, u], [m.step(x, u), A, B], SX_OPTS)
        return fn

    def _build_rti(self) -> None:
        """One Gauss-Newton SQP iteration per step, its QP built from per-stage functions.

        The sparse QP in the stage layout HPIPM expects: per stage k the linearized gap
        ``-A_k dx_k - B_k du_k + dx_{k+1} = F_k - x_{k+1}``, then the passivity row with
        ``x_{k+1}`` replaced by ``F(x_k, u_k)`` (so that it involves stage k only; equal at a
        closed gap); ``x_0`` is fixed by its bounds. Or (default) the same QP condensed
        (:meth:`_condensing`). Dynamics, costs and the condensing are one generated C library.
        """
        r, p = self.robot, self.params
        N, nx, nu, nq = p.horizon, self.model.nx, r.nu, r.nq
        nz = nx + nu
        dyn = self._dynamics_linearization()
        x, u, xn, ref = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("xn", nx), ca.SX.sym("ref", self.nref)
        z = ca.vertcat(x, u)
        res = ca.vertcat(self._stage_residual(x, ref), self._wu * (u - self._uref(ref)))
        Jr = ca.jacobian(res, z)
        stage_cost = ca.Function("nmpc_stage_cost", [x, u, ref], [ca.densify(ca.mtimes(Jr.T, Jr)), ca.mtimes(Jr.T, res)], SX_OPTS)
        rN = self._terminal_residual(x, ref)
        JN = ca.jacobian(rN, x)
        term_cost = ca.Function("nmpc_terminal_cost", [x, ref], [ca.densify(ca.mtimes(JN.T, JN)), ca.mtimes(JN.T, rN)], SX_OPTS)
        if p.passivity:
            Asym, Bsym = ca.SX.sym("A", dyn.sparsity_out(1)), ca.SX.sym("B", nx, nu)
            pv = self._passivity_row(x, u, xn)
            dpn = ca.jacobian(pv, xn)
            dpx = ca.jacobian(pv, x) + ca.mtimes(dpn, Asym)
            dpu = ca.jacobian(pv, u) + ca.mtimes(dpn, Bsym)
            passivity_lin = ca.Function("nmpc_passivity_lin", [x, u, xn, Asym, Bsym], [pv, ca.densify(ca.horzcat(dpx, dpu))], SX_OPTS)

        W, P = ca.MX.sym("w", N * nz + nx), ca.MX.sym("p", nx + (N + 1) * self.nref)
        Z = ca.reshape(W[: N * nz], nz, N)
        Xs, Us = Z[:nx, :], Z[nx:, :]
        XN = W[N * nz :]
        X1 = ca.horzcat(Xs[:, 1:], XN)
        R = ca.reshape(P[nx:], self.nref, N + 1)
        Fs, As, Bs = dyn.map(N)(Xs, Us)
        Hs, gs = stage_cost.map(N)(Xs, Us, R[:, :N])
        HN, gN = term_cost(XN, R[:, N])
        ng = 1 if p.passivity else 0
        if p.passivity:
            ps, dps = passivity_lin.map(N)(Xs, Us, Fs, As, Bs)
        lbg, ubg = [], []
        for _ in range(N):
            lbg += [0.0] * nx + ([-np.inf] if p.passivity else [])
            ubg += [0.0] * nx + ([PASSIVITY_EPS] if p.passivity else [])
        self._rti_lbg, self._rti_ubg = np.array(lbg), np.array(ubg)
        if p.qp_solver == CONDENSED:
            fn = self._condensing(W, P, Xs, Us, X1, Fs, As, Bs, Hs, gs, HN, gN, *((ps, dps) if p.passivity else ()))
        else:
            H = ca.diagcat(*[Hs[:, k * nz : (k + 1) * nz] for k in range(N)], HN)
            gvec = ca.vertcat(ca.vec(gs), gN)
            rows, values = [], []
            eye = ca.MX(ca.DM.eye(nx))
            for k in range(N):
                left, right = k * nz, N * nz + nx - (k + 1) * nz - nx
                blk = ca.horzcat(-As[:, k * nx : (k + 1) * nx], -Bs[:, k * nu : (k + 1) * nu], eye)
                if p.passivity:
                    blk = ca.vertcat(blk, ca.horzcat(dps[:, k * nz : (k + 1) * nz], ca.MX(1, nx)))
                rows.append(ca.horzcat(ca.MX(nx + ng, left), blk, ca.MX(nx + ng, right)))
                values.append(X1[:, k] - Fs[:, k])
                if p.passivity:
                    values.append(ps[k])
            fn = ca.Function("nmpc_qp_data", [W, P], [H, gvec, ca.vertcat(*rows), ca.vertcat(*values)],
                             ["w", "p"], ["H", "g", "A", "G"])
        step = self.model.step  # the warm start's rollout needs the step alone, not its sensitivities
        funs = [fn, dyn, step] + ([self._passivity_def] if self._passivity_def is not None else [])
        self.codegen = False
        if p.codegen:
            try:
                lib = compiled(funs, f"nmpc_{fn.name()}", FAST_CFLAGS)
                funs = [lib[f.name()] for f in funs]
                self.codegen = True
            except CompilationError as exc:
                warnings.warn(f"NMPC runs its QP data interpreted (slower): {exc}", RuntimeWarning, stacklevel=2)
        fn, dyn, step = funs[:3]
        if self._passivity_def is not None:
            self._passivity_def = funs[3]
        self._dyn = dyn
        self._step_buf = BufferedFunction(step)
        if p.qp_solver == CONDENSED:
            self._qp_cond = BufferedFunction(fn)
            self._dense_qp = None
        else:
            self._qp_data = fn
            opts = self._qp_options()
            if p.qp_solver == "hpipm":
                opts.update({"N": N, "nx": [nx] * (N + 1), "nu": [nu] * N + [0], "ng": [ng] * N + [0]})
            self._qp = ca.conic("nmpc_qp", p.qp_solver, {"h": fn.sparsity_out(0), "a": fn.sparsity_out(2)}, opts)

    def _condensing(self, W, P, Xs, Us, X1, Fs, As, Bs, Hs, gs, HN, gN, ps=None, dps=None) -> ca.Function:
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
        the dense outputs by one constant gather each (:class:`_Pool`).
        """
        p, nx, nu = self.params, self.model.nx, self.robot.nu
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
        Qk, Sk, Rk, qk, rk = h[:nx, :nx], h[nx:, :nx], h[nx:, nx:], g[:nx], g[nx:]
        BP = ca.mtimes(b.T, Pk)
        back = ca.Function(
            "nmpc_cond_back", [Pk, lk, a, b, h, g, ck],
            [Qk + ca.mtimes([a.T, Pk, a]), qk + ca.mtimes(Qk, ck) + ca.mtimes(a.T, lk),
             Sk + ca.mtimes(BP, a), Rk + ca.mtimes(BP, b), rk + ca.mtimes(Sk, ck) + ca.mtimes(b.T, lk)], SX_OPTS)
        rev = lambda M, w: ca.horzcat(*[M[:, k * w : (k + 1) * w] for k in range(N - 1, -1, -1)])  # noqa: E731
        PN, lamN = HN, gN + ca.mtimes(HN, C[:, N])
        _, _, Ks, Rbar, gbar = back.mapaccum("nmpc_cond_backward", N, 2)(
            PN, lamN, rev(As, nx), rev(Bs, nu), rev(Hs, nz), rev(gs, 1), rev(C[:, :N], 1))
        Ks, Rbar, gbar = rev(Ks, nx), rev(Rbar, nu), rev(gbar, 1)
        # Forward, per input i (exact lower-triangular work): Gam_{i+1,i} = B_i, Gam_{j+1,i} =
        # A_j Gam_{j,i}, with K_j Gam_{j,i} (condensed Hessian) and dpx_j Gam_{j,i} (passivity rows)
        # on the way; one small body, mapaccum'ed over j = i+1..N-1 for each i.
        dpxs = ca.horzcat(*[dps[:, k * nz : k * nz + nx] for k in range(N)]) if ps is not None else ca.MX.zeros(1, N * nx)
        gam, kk, dpx = ca.SX.sym("Gam", nx, nu), ca.SX.sym("K", nu, nx), ca.SX.sym("dpx", 1, nx)
        col = ca.Function("nmpc_cond_col", [gam, a, kk, dpx], [ca.mtimes(a, gam), ca.mtimes(kk, gam), ca.mtimes(dpx, gam)], SX_OPTS)
        pool = _Pool()
        gam_at, y_at, d_at = {}, {}, {}  # (j, i) -> piece of Gam_{j,i}, K_j Gam_{j,i}, dpx_j Gam_{j,i}
        for i, piece in enumerate(pool.split(Bs, nu)):
            gam_at[i + 1, i] = piece
        for i in range(N):
            L = N - 1 - i
            if L == 0:
                continue
            sl = slice((i + 1) * nx, N * nx)
            G_, Y_, D_ = col.mapaccum(f"nmpc_cond_col{L}", L, 1)(Bs[:, i * nu : (i + 1) * nu], As[:, sl], Ks[:, sl], dpxs[:, sl])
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
        # Inequalities: arm joint limits on x_1..x_N, then the passivity rows; box on du.
        r = self.robot
        arm = np.asarray(r.arm_idx_q)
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
        src = pool.vector()
        # C transposed: its NumPy view ``C_T.T`` is then row-major, as ProxQP stores it (no copy).
        Hc, Gam, CmT = pool.gather(src, hc), pool.gather(src, gam_idx), pool.gather(src, cm.T)
        u0 = ca.vec(Us)
        umax = ca.DM(np.tile(self.u_max, N))
        outs = [Hc, gc, CmT, lo, hi, -umax - u0, umax - u0, Gam, cs]
        names = ["H", "g", "C_T", "lo", "hi", "lb", "ub", "Gam", "c"]
        return ca.Function("nmpc_qp_condensed", [W, P], outs, ["w", "p"], names)

    def _qp_options(self) -> dict:
        if self.params.qp_solver == "proxqp":
            return {"error_on_fail": False, "proxqp": {"eps_abs": 1e-6, "max_iter": 200, "verbose": False}}
        if self.params.qp_solver == "hpipm":
            # "inf": HPIPM boxes every state; CasADi's default 1e8 for the absent bounds made it
            # stall at its iteration limit on every step (measured); 1e4 is far above any state.
            return {"error_on_fail": False, "inf": 1e4, "hpipm": {"mode": "speed", "iter_max": 50}}
        if self.params.qp_solver == "osqp":
            return {"error_on_fail": False, "osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6}}
        return {"error_on_fail": False, "print_problem": False} if self.params.qp_solver != "qrqp" else {"error_on_fail": False, "print_iter": False, "print_header": False}

    def _nlp_options(self) -> dict:
        p = self.params
        if p.solver == "ipopt":
            return {"expand": True, "print_time": False, "error_on_fail": False,
                    "ipopt": {"print_level": 0, "max_iter": p.max_iter, "tol": 1e-6, "sb": "yes",
                              "warm_start_init_point": "yes", "mu_init": 1e-3}}
        if p.solver == "fatrop":
            return {"expand": True, "print_time": False, "error_on_fail": False, "structure_detection": "auto",
                    "equality": [bool(lo == hi) for lo, hi in zip(self._lbg, self._ubg)],
                    "fatrop": {"print_level": 0, "max_iter": p.max_iter}}
        return {"expand": True, "print_time": False, "error_on_fail": False, "qpsol": "proxqp",
                "max_iter": p.max_iter, "print_header": False, "print_iteration": False, "print_status": False,
                "qpsol_options": {"error_on_fail": False, "proxqp": {"eps_abs": 1e-6}}, "convexify_strategy": "regularize"}

    # ------------------------------------------------------------------ contract
    def reset(self) -> None:
        self._w = None
        self._dense_qp = None
        self._lam_g = None
        self.failures = 0
        self.last_plan = None

    def parameters(self, t: float, x0: np.ndarray, reference) -> np.ndarray:
        """The parameter vector: measured state, then the reference rows ``[x, y, yaw, v, w, arm]``
        at ``t + k dt``, k = 0..N."""
        p = self.params
        ref = reference.sample(t + p.dt * np.arange(p.horizon + 1))
        self._ref_rows = np.column_stack([ref["x"], ref["y"], ref["yaw"], ref["v"], ref["w"], ref["arm"]])
        return np.concatenate([x0, self._ref_rows.ravel()])

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One step of ``dt`` of the nominal model from ``x = [q, v]`` under ``u`` (the compiled step
        when the RTI has it)."""
        if self._step_buf is not None:
            return self._step_buf(x, u)[0].copy()
        return self.model.simulate(x, u)

    def _initial_guess(self, x0: np.ndarray) -> np.ndarray:
        p, nx, nu = self.params, self.model.nx, self.robot.nu
        if self._w is None:
            urefs = np.asarray(self._uref_map(self._ref_rows[:-1].T)).T
            w, x = [], x0.copy()
            for k in range(p.horizon):
                u = np.clip(urefs[k], -self.u_max, self.u_max)
                w += [x, u]
                x = self.predict(x, u)
            w.append(x)
            return np.concatenate(w)
        # Shift the previous plan by one interval; repeat the last input.
        old = self._w
        w = np.concatenate([old[nx + nu :], old[-(nx + nu) : -nx], old[-nx:]])
        w[-nx:] = self.predict(w[-(2 * nx + nu) : -(nx + nu)], w[-(nx + nu) : -nx])
        w[:nx] = x0
        if not np.all(np.isfinite(w)):  # a diverged plan: start again from a rollout
            self._w = None
            return self._initial_guess(x0)
        return w

    def _u0(self, w: np.ndarray) -> np.ndarray:
        nx, nu = self.model.nx, self.robot.nu
        return w[nx : nx + nu]

    def plan(self, t: float, x0: np.ndarray, reference) -> tuple[np.ndarray, dict]:
        """Solve the OCP from state ``x0``; returns (u_0, stats). Never returns a NaN."""
        start = time.perf_counter()  # the whole step: parameters, warm start, solve
        pvec = self.parameters(t, x0, reference)
        w0 = self._initial_guess(x0)
        if self.params.solver == "rti":
            w, ok, info = self._rti(w0, pvec)
        elif self.params.solver == "sqp":
            w, ok, info = self._sqp(w0, pvec)
        else:
            sol = self._nlp(x0=w0, p=pvec, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg, ubg=self._ubg,
                            **({} if self._lam_g is None else {"lam_g0": self._lam_g}))
            st = self._nlp.stats()
            w = np.asarray(sol["x"]).ravel()
            ok = bool(st.get("success", False))
            info = {"iterations": int(st.get("iter_count", -1)), "status": st.get("return_status", "")}
            if ok:
                self._lam_g = np.asarray(sol["lam_g"]).ravel()
        elapsed = time.perf_counter() - start
        failed = (not ok) or not np.isfinite(w.sum())
        if failed:
            self.failures += 1
            w = w0  # the shifted previous plan (or the initial rollout)
        if np.isfinite(w.sum()):
            self._w = w
        else:  # nothing finite to shift (e.g. a non-finite measurement): restart from a rollout
            w = np.nan_to_num(w0, nan=0.0, posinf=0.0, neginf=0.0)
            self._w = None
        self.last_plan = w
        u = self.saturate(self._u0(w))
        stats = {"solve_time": elapsed, "failed": failed, **info}
        if self._passivity_fun is not None:
            stats["passivity_max"] = self.passivity_residual(w, pvec)
        return u, stats

    def _rti(self, w0, pvec):
        if self.params.qp_solver == CONDENSED:
            return self._rti_condensed(w0, pvec)
        H, g, A, G = self._qp_data(w0, pvec)
        Gv = np.asarray(G).ravel()
        if not (np.all(np.isfinite(Gv)) and np.all(np.isfinite(np.asarray(g)))):
            return w0, False, {"iterations": 0, "status": "non-finite linearization"}
        nx = self.model.nx
        lbx, ubx = self._lbx - w0, self._ubx - w0
        lbx[:nx] = ubx[:nx] = pvec[:nx] - w0[:nx]  # x_0 = measurement
        sol = self._qp(h=H, g=g, a=A, lbx=lbx, ubx=ubx, lba=self._rti_lbg - Gv, uba=self._rti_ubg - Gv)
        st = self._qp.stats()
        dw = np.asarray(sol["x"]).ravel()
        ok = bool(st.get("success", False)) and np.all(np.isfinite(dw))
        return w0 + dw, ok, {"iterations": 1, "status": st.get("return_status", "")}

    def _sqp(self, w, pvec):
        """Gauss-Newton SQP: the RTI's step repeated until it is below ``sqp_tol`` (scaled)."""
        p = self.params
        for it in range(1, p.max_iter + 1):
            w_new, ok, info = self._rti(w, pvec)
            if not ok:
                return w, False, {**info, "iterations": it}
            step = float(np.max(np.abs(w_new - w) / self._w_scale))
            w = w_new
            if step < p.sqp_tol:
                return w, True, {**info, "iterations": it, "step": step}
        return w, False, {**info, "iterations": p.max_iter, "status": "iteration limit", "step": step}

    def _rti_condensed(self, w0, pvec):
        p, nx, nu = self.params, self.model.nx, self.robot.nu
        N = p.horizon
        H, g, C_T, lo, hi, lb, ub, Gam, c = self._qp_cond(w0, pvec)
        # Row-major views, as ProxQP stores its matrices (H is symmetric: H.T is H).
        H, C = H.T, C_T.T
        if not np.isfinite(H.sum() + C_T.sum() + g.sum()):  # any NaN or inf makes the sum one
            return w0, False, {"iterations": 0, "status": "non-finite linearization"}
        qp = self._dense_qp
        if qp is None:
            qp = self._dense_qp = proxsuite.proxqp.dense.QP(N * nu, 0, C.shape[0], True)
            qp.settings.eps_abs = 1e-6
            qp.settings.max_iter = 200
            qp.settings.verbose = False
            qp.init(H, g, None, None, C, lo, hi, lb, ub)
        else:
            qp.update(H, g, None, None, C, lo, hi, lb, ub)
        qp.solve()
        res = qp.results
        du, status = res.x, res.info.status
        ok = status == proxsuite.proxqp.PROXQP_SOLVED and bool(np.isfinite(du.sum()))
        dx = Gam @ du + c
        w = w0.copy()
        Zw = w[: N * (nx + nu)].reshape(N, nx + nu)
        Zw[:, nx:] += du.reshape(N, nu)
        Zw[1:, :nx] += dx[: (N - 1) * nx].reshape(N - 1, nx)
        w[-nx:] += dx[-nx:]
        w[:nx] = pvec[:nx]
        return w, ok, {"iterations": 1, "status": status.name, "qp_iterations": res.info.iter}

    def passivity_residual(self, w: np.ndarray, pvec: np.ndarray) -> float:
        """max_k of V(x_{k+1}) - V(x_k) - supplied energy, for the plan ``w`` [J]."""
        return float(np.max(self._passivity_fun(w, pvec)[0]))

    def step(self, t, measurement, reference) -> Command:
        x0 = self.model.state(measurement.q, measurement.v)
        u, stats = self.plan(t, x0, reference)
        return Command(u_n=u, u_c=np.zeros_like(u), u=u, stats=stats)
