"""The optimal control problem of eq. 9: layout, residuals, input reference, passivity rows, bounds.

Decision variables, interleaved stage by stage: ``w = [x_0, u_0, x_1, u_1, ..., x_N]`` with
``x = [q, v]`` (nq + nv) and ``u`` the paper's input; parameters ``p = [x_meas, ref_0, ...,
ref_N, weights, theta]`` with reference rows ``[x, y, yaw, v, w, arm...]``, ``weights`` the
residuals' square-root weights (:meth:`Ocp.residual_weights` of the
:class:`~ssmm_pin.control.nmpc.params.NmpcWeights`) and ``theta`` the prediction model's
parameters (:attr:`~ssmm_pin.dynamics.prediction.NominalModel.theta`: masses, inertias, lengths,
friction). Both are data, so that a mismatched model or another weight set needs no new code
(the generated library is the same). Everything a solver needs of the
problem is here as named ``casadi.Function`` s and arrays; the solvers (:mod:`.solvers`) and the
stage linearization (:mod:`.linearization`) only read it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ssmm_pin.control.nmpc.params import PASSIVITY_EPS, NmpcParams, NmpcWeights, arm_weights

if TYPE_CHECKING:
    from collections.abc import Callable

    from ssmm_pin.dynamics.prediction import NominalModel
    from ssmm_pin.model.robot import Robot
    from ssmm_pin.reference import Reference


def broadcast_map(fn: ca.Function, n: int, shared: int = 1) -> ca.Function:
    """``fn`` mapped over ``n`` stages, its last ``shared`` inputs (the model parameters, and the
    weights before them) shared by all."""
    return fn.map(f"{fn.name()}_map", "serial", n, list(range(fn.n_in() - shared, fn.n_in())), [])


class Ocp:
    """The OCP of eq. 9 on a nominal model.

    Args:
        robot: the robot the model was built from (joint names, limits, input bounds).
        model: the :class:`~ssmm_pin.dynamics.prediction.NominalModel` predicted with.
        params: :class:`~ssmm_pin.control.nmpc.NmpcParams`.

    Attributes:
        N, nx, nu, nz, nref, nweights, ntheta: horizon, state, input, stage (nx + nu),
            reference-row, weight and model-parameter sizes.
        nw, nparameters: sizes of the decision vector ``w`` and the parameter vector ``p``.
        u_max: input bounds (section 6.1) [N m, N, N m...].
        weights_value: the residuals' square-root weights the parameter vector carries
            (:meth:`residual_weights` of ``params``; ``NmpcController.set_weights`` changes them).
        stage_residual, terminal_residual: ``(x, ref, weights) -> r`` (the output errors, each
            times its square-root weight).
        input_residual: ``(u, u_ref, weights) -> sqrt(Q_u) (u - u_ref)`` (``Q_u`` over ``u_max^2``
            when ``params.input_scaling``).
        uref: ``(ref, theta) -> u_ref``: what the nominal model needs to hold the reference motion.
        passivity_row: ``(x, u, xn, theta) -> V(xn) - V(x) - dt/2 (v + vn)^T B(q) u`` [J] (eq. 10-14,
            trapezoidal supplied energy); constrained ``<= PASSIVITY_EPS`` with ``xn = F(x, u)``.
        passivity_stage: ``(x, u, theta) -> passivity_row(x, u, F(x, u), theta)``: one stage's row
            of the NLP (``None`` unless ``params.passivity == "energy"``).
        error_storage: ``(x, ref, theta) -> V_e = 1/2 s^T M(q) s`` [J]: the storage of the tracking
            error, ``s = (v_ref - v) + error_lambda e`` (``e``: the reference configuration minus
            ``q`` on the manifold, its heading error plus ``error_lateral`` times the cross-track
            error; ``v_ref``: the reference velocity).
        error_feedback: ``(x, ref, theta) -> u_p``: the passivity-based feedback ``u_ref +
            error_gain B^T M s``, within the input bounds.
        error_row: ``(x, u, ref, theta) -> dV_e/dt(x, u) - dV_e/dt(x, u_p)`` [W]: constrained ``<=
            PASSIVITY_EPS`` at the measurement ``x_0`` for the first input ``u_0`` (affine in
            ``u_0``: its linearization is exact); ``u_p`` satisfies it, so it is always feasible.
        error_stage: ``error_row`` (``None`` unless ``params.passivity == "error"``).
        passivity_rows: ``(w, p) -> rows``: the NLP's passivity rows at a plan: N energy rows, or
            the one error row (``None`` without passivity).
        objective: ``(w, p) -> 1/2 ||residual||^2``.
        residuals: ``(w, p) -> residual``: every stage's, the inputs', the terminal one.
        lbx, ubx, lbg, ubg: bounds of ``w`` and of the NLP's constraints ``g``.
        w_scale: per-entry scale of ``w`` (1 for states, ``u_max`` for inputs).
        nlp: the NLP as a dict for ``casadi.nlpsol`` (``x``, ``p``, ``f``, ``g``).
        W, P, G: the NLP's symbols and constraint expression (MX).
    """

    def __init__(self, robot: Robot, model: NominalModel, params: NmpcParams):
        self.robot, self.model, self.params = robot, model, params
        self.N, self.nx, self.nu = params.horizon, model.nx, robot.nu
        self.nz = self.nx + self.nu
        self.nref = 5 + robot.n_arm  # x, y, yaw, v, w, arm...
        self.ntheta = model.theta.numel()
        self.theta_value = model.theta_value
        self.u_max = robot.input_limits.copy()
        self.weights_value = self.residual_weights(params)
        self.nweights = self.weights_value.size
        self._residuals()
        self._input_reference()
        self._passivity()
        self._error_storage()
        self._nlp()

    # ------------------------------------------------------------------ pieces
    def residual_weights(self, weights: NmpcWeights | NmpcParams) -> np.ndarray:
        """The square-root weights of the residuals, one per residual entry: stage position and
        velocity errors (nv each), inputs (nu; over ``u_max`` when ``params.input_scaling``),
        terminal position and velocity errors (nv each), from ``weights`` (an
        :class:`~ssmm_pin.control.nmpc.params.NmpcWeights`, or NmpcParams: its weight fields) in
        the 3R layout (:func:`~ssmm_pin.paper.arm_weights` extends it to the arm)."""
        na = self.robot.n_arm
        w = NmpcWeights.of(weights)
        per_dof = lambda v: np.sqrt([v[0], v[1], v[1]] + arm_weights(v, na))  # noqa: E731
        wu = np.sqrt([w.q_u[0], w.q_u[1]] + arm_weights(w.q_u, na))
        if self.params.input_scaling:
            wu = wu / self.u_max
        return np.concatenate([per_dof(w.q_pos), per_dof(w.q_vel), wu, per_dof(w.p_n), per_dof(w.p_n_vel)])

    def _residuals(self) -> None:
        r = self.robot
        nv, nu = r.nv, self.nu
        ix, iy, iw = r.base_idx_v
        weights = ca.SX.sym("weights", self.nweights)
        w_pos, w_vel, w_u = weights[:nv], weights[nv : 2 * nv], weights[2 * nv : 2 * nv + nu]
        w_pos_n, w_vel_n = weights[2 * nv + nu : 3 * nv + nu], weights[3 * nv + nu :]
        x, ref = ca.SX.sym("x", self.nx), ca.SX.sym("ref", self.nref)
        u, u_ref = ca.SX.sym("u", nu), ca.SX.sym("u_ref", nu)
        q, v = x[: r.nq], x[r.nq :]
        c, s = r.heading(q)
        rc, rs = ca.cos(ref[2]), ca.sin(ref[2])
        # Reference minus state on the configuration manifold (Pinocchio's difference): the
        # heading error wrapped, continuous arm joints the short way round; the state's (cos, sin)
        # pairs normalized (see Robot.normalized).
        dq = self.model.sym.difference(r.normalized(q), self.reference_configuration(ref))
        dx, dy = dq[ix], dq[iy]
        pos_err = ca.vertcat(dq[iw], rc * dx + rs * dy, -rs * dx + rc * dy, dq[list(r.arm_idx_v)])
        fwd, lat = c * v[ix] + s * v[iy], -s * v[ix] + c * v[iy]
        vel_err = ca.vertcat(ref[4] - v[iw], ref[3] - fwd, -lat, -v[list(r.arm_idx_v)])
        names = ["x", "ref", "weights"]
        self.stage_residual = ca.Function(
            "stage_residual", [x, ref, weights], [ca.vertcat(w_pos * pos_err, w_vel * vel_err)], names, ["r"]
        )
        self.terminal_residual = ca.Function(
            "terminal_residual", [x, ref, weights], [ca.vertcat(w_pos_n * pos_err, w_vel_n * vel_err)], names, ["r"]
        )
        self.input_residual = ca.Function(
            "input_residual", [u, u_ref, weights], [w_u * (u - u_ref)], ["u", "u_ref", "weights"], ["r"]
        )

    @property
    def input_weights(self) -> np.ndarray:
        """``sqrt(Q_u)`` per input of :attr:`weights_value` (over ``u_max`` when
        ``params.input_scaling``)."""
        nv = self.robot.nv
        return self.weights_value[2 * nv : 2 * nv + self.nu]

    def reference_configuration(self, ref: ca.SX) -> ca.SX:
        """The configuration (SX) of a reference row ``[x, y, yaw, v, w, arm...]``: the neutral
        configuration moved by the row's positions (Pinocchio's integrate)."""
        r = self.robot
        c = ca.SX.zeros(r.nv)
        c[r.base_idx_v] = ref[:3]
        c[list(r.arm_idx_v)] = ref[5:]
        return self.model.sym.integrate(ca.DM(r.configuration()), c)

    def _input_reference(self) -> None:
        """``u_ref`` along the reference: the nominal model's friction and ground resistance at the
        reference speeds and gravity on the arm (inertial terms left out)."""
        r, nu = self.robot, self.nu
        ix, iy, iw = r.base_idx_v
        ref = ca.SX.sym("ref", self.nref)
        q_ref = self.reference_configuration(ref)
        v_ref = ca.SX.zeros(r.nv)
        v_ref[ix], v_ref[iy], v_ref[iw] = ref[3] * ca.cos(ref[2]), ref[3] * ca.sin(ref[2]), ref[4]
        theta = self.model.theta
        need = self.model.resistance(ca.vertcat(q_ref, v_ref), theta) + self.model.sym.gravity(q_ref)
        uref = ca.SX.zeros(nu)
        uref[0] = need[iw]
        uref[1] = ca.cos(ref[2]) * need[ix] + ca.sin(ref[2]) * need[iy]
        uref[2:] = need[list(r.arm_idx_v)]
        self.uref = ca.Function("nmpc_uref", [ref, theta], [uref], ["ref", "theta"], ["u_ref"])
        #: ``(refs (nref x N), theta) -> u_refs (nu x N)``.
        self.uref_map = self.uref.map("nmpc_uref_map", "serial", self.N, [1], [])

    def _passivity(self) -> None:
        nq, nu = self.robot.nq, self.nu
        x, xn, u = ca.SX.sym("x", self.nx), ca.SX.sym("xn", self.nx), ca.SX.sym("u", nu)
        # The model is driven by u + d (d: the input offset in theta, zero unless estimated): the
        # energy it is supplied includes the offset's.
        u_model = u + self.model.input_offset
        supplied = self.params.dt / 2 * ca.dot(x[nq:] + xn[nq:], ca.mtimes(self.model.sym.input_map(x[:nq]), u_model))
        V, theta = self.model.storage, self.model.theta
        self.passivity_row = ca.Function(
            "nmpc_passivity_row",
            [x, u, xn, theta],
            [V(xn, theta) - V(x, theta) - supplied],
            ["x", "u", "xn", "theta"],
            ["p"],
        )

    def _error_storage(self) -> None:
        """``error_storage``, ``error_feedback`` and ``error_row`` (see the class docstring): the
        storage of the tracking error of Slotine and Li's passivity-based tracking, the feedback
        that dissipates it, and the first input's constraint of Raff, Ebenbauer and Allgower
        (2007): dissipate the storage at least as fast as that feedback would."""
        r, params, m = self.robot, self.params, self.model
        nq, nv = r.nq, r.nv
        ix, iy, iw = r.base_idx_v
        x, u, ref, theta = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu), ca.SX.sym("ref", self.nref), m.theta
        q, v = x[:nq], x[nq:]
        e = m.sym.difference(r.normalized(q), self.reference_configuration(ref))
        v_ref = ca.SX.zeros(nv)
        v_ref[ix], v_ref[iy], v_ref[iw] = ref[3] * ca.cos(ref[2]), ref[3] * ca.sin(ref[2]), ref[4]
        # A skid-steer corrects a lateral error by turning: the heading error includes
        # error_lateral times the cross-track error (in the reference's frame).
        e_lat = -ca.sin(ref[2]) * e[ix] + ca.cos(ref[2]) * e[iy]
        e[iw] = e[iw] + params.error_lateral * e_lat
        s = v_ref - v + params.error_lambda * e  # the composite error (the "sliding variable")
        storage = m.sym.kinetic_energy(q, s)
        B = m.sym.input_map(q)
        feedback = self.uref(ref, theta) + params.error_gain * ca.mtimes(B.T, ca.mtimes(m.sym.crba(q), s))
        feedback = ca.fmin(ca.fmax(feedback, -self.u_max), self.u_max)
        # The part of dV/dt that the input moves: dV/dv . a(x, u) (affine in u: ABA is).
        dV_dv = ca.jacobian(storage, v)
        power = ca.Function("nmpc_error_power", [x, u, ref, theta], [ca.mtimes(dV_dv, m.ode(x, u, theta)[nv:])])
        self.error_storage = ca.Function("nmpc_error_storage", [x, ref, theta], [storage], ["x", "ref", "theta"], ["V"])
        self.error_feedback = ca.Function(
            "nmpc_error_feedback", [x, ref, theta], [feedback], ["x", "ref", "theta"], ["u_p"]
        )
        self.error_row = ca.Function(
            "nmpc_error_row",
            [x, u, ref, theta],
            [power(x, u, ref, theta) - power(x, feedback, ref, theta)],
            ["x", "u", "ref", "theta"],
            ["p"],
        )

    def _nlp(self) -> None:
        """The whole OCP as one NLP (IPOPT, sqpmethod, FATROP; also the reference of the RTI)."""
        r, params = self.robot, self.params
        N, nx, nz = self.N, self.nx, self.nz
        W = ca.MX.sym("w", N * nz + nx)
        weights_at = nx + (N + 1) * self.nref
        P = ca.MX.sym("p", weights_at + self.nweights + self.ntheta)
        p_weights, p_theta = P[weights_at : weights_at + self.nweights], P[weights_at + self.nweights :]
        xs = [W[k * nz : k * nz + nx] for k in range(N + 1)]
        us = [W[k * nz + nx : (k + 1) * nz] for k in range(N)]
        refs = [P[nx + k * self.nref : nx + (k + 1) * self.nref] for k in range(N + 1)]
        res: list = [self.stage_residual(xs[k], refs[k], p_weights) for k in range(N)]
        res += [self.input_residual(us[k], self.uref(refs[k], p_theta), p_weights) for k in range(N)]
        res.append(self.terminal_residual(xs[N], refs[N], p_weights))
        residual = ca.vertcat(*res)
        g, lbg, ubg = [xs[0] - P[:nx]], [0.0] * nx, [0.0] * nx
        step, passivity_row = self.model.step, self.passivity_row
        for k in range(N):
            x_next = step(xs[k], us[k], p_theta)
            g.append(xs[k + 1] - x_next)  # gap first, as FATROP expects
            lbg += [0.0] * nx
            ubg += [0.0] * nx
            if params.passivity == "error" and k == 0:
                g.append(self.error_row(xs[0], us[0], refs[0], p_theta))
                lbg.append(-ca.inf)
                ubg.append(PASSIVITY_EPS)
            if params.passivity == "energy":
                # With x_{k+1} = F(x_k, u_k) (equal at a closed gap): the row then involves stage k
                # only, the structure FATROP (and the RTI's stage QP) need.
                g.append(passivity_row(xs[k], us[k], x_next, p_theta))
                lbg.append(-ca.inf)
                ubg.append(PASSIVITY_EPS)
        self.G = ca.vertcat(*g)
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        qlo, qhi = np.full(nx, -np.inf), np.full(nx, np.inf)
        limited = r.limited_arm_idx_q  # continuous joints have no position bound
        qlo[limited] = r.model.lowerPositionLimit[limited]
        qhi[limited] = r.model.upperPositionLimit[limited]
        free = np.full(nx, np.inf)
        lbx, ubx = [], []
        for k in range(N):
            # x_0 is fixed to the measurement by a constraint: bounding it too could only make the
            # problem infeasible when the robot sits (numerically) on or past a joint limit.
            lbx += [*(-free if k == 0 else qlo), *(-self.u_max)]
            ubx += [*(free if k == 0 else qhi), *self.u_max]
        self.lbx, self.ubx = np.array(lbx + list(qlo)), np.array(ubx + list(qhi))
        self.w_scale = np.concatenate([*([np.ones(nx), self.u_max] * N), np.ones(nx)])
        self.W, self.P = W, P
        self.nw, self.nparameters = W.shape[0], P.shape[0]
        self.objective = ca.Function("objective", [W, P], [0.5 * ca.sumsqr(residual)], ["w", "p"], ["f"])
        self.residuals = ca.Function("residuals", [W, P], [residual], ["w", "p"], ["r"])
        self.constraints = ca.Function("constraints", [W, P], [self.G], ["w", "p"], ["g"])
        # The NLP's passivity rows at a plan (x_{k+1} = F(x_k, u_k): the energy balance of the
        # plan's inputs on the nominal model): what the stats report.
        # Both call the step (MX) rather than inline it: expanded, the N rows were a large share of
        # the NMPC's generated C and of its compile time (docs/design/rti.md).
        self.passivity_stage = self.passivity_rows = self.error_stage = None
        if params.passivity == "error":
            self.error_stage = self.error_row
            rows = self.error_row(xs[0], us[0], refs[0], p_theta)
            self.passivity_rows = ca.Function("nmpc_passivity", [W, P], [rows], ["w", "p"], ["rows"])
        if params.passivity == "energy":
            x_stage, u_stage, theta_stage = ca.MX.sym("x", nx), ca.MX.sym("u", self.nu), ca.MX.sym("theta", self.ntheta)
            self.passivity_stage = ca.Function(
                "nmpc_passivity_stage",
                [x_stage, u_stage, theta_stage],
                [passivity_row(x_stage, u_stage, step(x_stage, u_stage, theta_stage), theta_stage)],
                ["x", "u", "theta"],
                ["p"],
            )
            Xs = ca.horzcat(*xs[:N])
            Us = ca.horzcat(*us)
            rows = broadcast_map(self.passivity_stage, N)(Xs, Us, p_theta)
            self.passivity_rows = ca.Function("nmpc_passivity", [W, P], [rows.T], ["w", "p"], ["rows"])
        self.nlp = {"x": W, "p": P, "f": 0.5 * ca.sumsqr(residual), "g": self.G}

    # ------------------------------------------------------------------ layout
    def parameters(self, t: float, x0: np.ndarray, reference: Reference) -> tuple[np.ndarray, np.ndarray]:
        """The parameter vector (measured state ``x0``, the reference rows ``[x, y, yaw, v, w,
        arm]`` at ``t + k dt`` [s], k = 0..N, then :attr:`weights_value` and the model's
        ``theta``) and those rows as an (N + 1, nref) array."""
        ref = reference.sample(t + self.params.dt * np.arange(self.N + 1))
        rows = np.column_stack([ref.x, ref.y, ref.yaw, ref.v, ref.w, ref.arm])
        return self.parameter_vector(x0, rows), rows

    def parameter_vector(self, x0: np.ndarray, rows: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        """``p`` of the measured state ``x0`` and the reference ``rows`` ((N + 1, nref)), with the
        current weights and ``theta`` (default: :attr:`theta_value`)."""
        theta = self.theta_value if theta is None else theta
        return np.concatenate([x0, np.ravel(rows), self.weights_value, theta])

    def theta(self, p: np.ndarray) -> np.ndarray:
        """The model parameters ``theta`` of the parameter vector ``p``."""
        return p[p.size - self.ntheta :]

    def weights(self, p: np.ndarray) -> np.ndarray:
        """The residuals' square-root weights of the parameter vector ``p``."""
        weights_at = self.nx + (self.N + 1) * self.nref
        return p[weights_at : weights_at + self.nweights]

    def first_input(self, w: np.ndarray) -> np.ndarray:
        """u_0 of the plan ``w``."""
        return w[self.nx : self.nz]

    def shifted(
        self, w: np.ndarray, x0: np.ndarray, predict: Callable[[np.ndarray, np.ndarray], np.ndarray]
    ) -> np.ndarray:
        """The plan ``w`` moved on by one interval (the last input repeated, the last state
        predicted by ``predict(x, u)``), starting at the measurement ``x0``."""
        nx, nz = self.nx, self.nz
        out = np.concatenate([w[nz:], w[-(nx + self.nu) : -nx], w[-nx:]])
        out[-nx:] = predict(out[-(nx + nz) : -nz], out[-nz:-nx])
        out[:nx] = x0
        return out
