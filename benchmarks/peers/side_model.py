"""The peers' side: the robot's model (Pinocchio 4.0.0 from our URDF), the prediction model's
forward dynamics on it with its analytical derivatives, and our RK4 step with its tangent
Jacobians. Runs in the peers' environment (see :mod:`crocoddyl_side`): NumPy, CasADi and
Pinocchio only."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

#: Weight of the joint-limit penalty of the solvers without constraints (FDDP, BoxFDDP) [1/rad^2].
LIMIT_PENALTY = 1e4


class Buffered:
    """A compiled CasADi function called on preallocated NumPy buffers (``Function.buffer``):
    a plain call converts every argument and output to a ``DM``, which costs more than
    Pinocchio's ABA (docs/peers.md). Returns views of its outputs (dense, column-major),
    overwritten by the next call."""

    def __init__(self, name: str, library: str):
        fn = ca.external(name, library)
        self._buf, self._trigger = fn.buffer()
        self._in = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._out = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, a.data)
        for i, a in enumerate(self._out):
            self._buf.set_res(i, a.data)
        self._views = [
            a.reshape(fn.size_out(i), order="F") if fn.size2_out(i) > 1 else a for i, a in enumerate(self._out)
        ]

    def __call__(self, *args):
        for dst, src in zip(self._in, args):
            dst[:] = src
        self._trigger()
        return self._views

    @property
    def outputs(self):
        """The outputs of the last call (views)."""
        return self._views


class RobotDynamics:
    """Pinocchio's model of the robot and the prediction model's forward dynamics on it.

    Args:
        spec: the setup message (``urdf``, ``gravity``, ``armature``, ``indices``, the compiled ``library``).
    """

    def __init__(self, spec: dict):
        model = pin.buildModelFromUrdf(spec["urdf"])
        model.gravity.linear = np.asarray(spec["gravity"], dtype=float)
        model.armature[:] = np.asarray(spec["armature"], dtype=float)
        # Our prediction model has the viscous friction in r(q, v) (its resistance function).
        model.damping[:] = 0.0
        self.model, self.data = model, model.createData()
        self.nq, self.nv = model.nq, model.nv
        idx = spec["indices"]
        self.iyaw_q, self.ix, self.iy, self.iw = idx["yaw_q"], idx["x_v"], idx["y_v"], idx["yaw_v"]
        self.arm_v = np.asarray(idx["arm_v"], dtype=int)
        self.nu = 2 + self.arm_v.size
        self._B = np.zeros((self.nv, self.nu))
        self._B[self.iw, 0] = 1.0
        self._B[self.arm_v, 2 + np.arange(self.arm_v.size)] = 1.0
        self.resistance = Buffered("peer_resistance", spec["library"])  # x -> (r, dr/d[dq, v])
        self.model_time = 0.0  # [s] spent in this class (the Python model), reset by the caller

    def input_map(self, q: np.ndarray) -> np.ndarray:
        """``B(q)`` (nv x nu): tau_b on the yaw, F_b along the heading, the arm torques on their joints."""
        B = self._B.copy()
        B[self.ix, 1], B[self.iy, 1] = q[self.iyaw_q], q[self.iyaw_q + 1]
        return B

    def forces(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``tau = B(q) u - r(q, v)`` [N, N m] (written out: no matrix made, as this runs 8 times
        per interval)."""
        c, s = x[self.iyaw_q], x[self.iyaw_q + 1]
        tau = -self.resistance(x)[0]
        tau[self.iw] += u[0]
        tau[self.ix] += c * u[1]
        tau[self.iy] += s * u[1]
        tau[self.arm_v] += u[2:]
        return tau

    def acceleration(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``ABA(q, v, B(q) u - r(q, v))`` [m/s^2, rad/s^2]."""
        return pin.aba(self.model, self.data, x[: self.nq], x[self.nq :], self.forces(x, u)).copy()

    def forces_derivatives(self, x: np.ndarray, u: np.ndarray):
        """``(tau, dtau/d[dq, v], dtau/du = B(q))`` of ``tau = B(q) u - r(q, v)``."""
        q = x[: self.nq]
        tau = self.forces(x, u)
        dtau = -self.resistance.outputs[1]
        dtau[self.ix, self.iw] -= q[self.iyaw_q + 1] * u[1]  # d(B u)/d yaw: F_b (-sin, cos)
        dtau[self.iy, self.iw] += q[self.iyaw_q] * u[1]
        return tau, dtau, self.input_map(q)

    def acceleration_derivatives(self, x: np.ndarray, u: np.ndarray):
        """``(a, da/d[dq, v], da/du)``: Pinocchio's analytical ABA derivatives plus ``M^-1`` times
        the input map's and the resistance's derivatives."""
        tau, dtau, B = self.forces_derivatives(x, u)
        q, v = x[: self.nq], x[self.nq :]
        da_dq, da_dv, minv = pin.computeABADerivatives(self.model, self.data, q, v, tau)  # minv: full (pin 4)
        Ja = np.hstack([da_dq, da_dv]) + minv @ dtau
        return self.data.ddq.copy(), Ja, minv @ B

    def moved(self, x: np.ndarray, k: np.ndarray, h: float) -> np.ndarray:
        """``x`` moved by ``h k`` (k = [velocity, acceleration]) on the configuration manifold."""
        nq, nv = self.nq, self.nv
        return np.concatenate([pin.integrate(self.model, x[:nq], h * k[:nv]), x[nq:] + h * k[nv:]])


class Rk4:
    """``substeps`` RK4 steps of ``h`` [s] with the input held, and their tangent Jacobians. The
    configuration space (planar base: two prismatic joints and a rotation; one-DoF arm joints) is
    commutative, so moving a state along a tangent step has identity Jacobians."""

    def __init__(self, dyn: RobotDynamics, h: float, substeps: int):
        self.dyn, self.h, self.substeps = dyn, h, substeps

    def stage_points(self, x: np.ndarray, u: np.ndarray):
        """(x_next, the 4 * substeps points the ODE was evaluated at)."""
        dyn, h = self.dyn, self.h
        points = []
        for _ in range(self.substeps):
            ks: list[np.ndarray] = []
            for c, base in ((0.0, None), (0.5, 0), (0.5, 1), (1.0, 2)):
                y = x if base is None else dyn.moved(x, ks[base], c * h)
                points.append(y)
                ks.append(np.concatenate([y[dyn.nq :], dyn.acceleration(y, u)]))
            x = dyn.moved(x, (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3]) / 6, h)
        return x, points

    def jacobians(self, points, u: np.ndarray):
        """``(Fx, Fu)`` of the step from the stored ``points`` (tangent coordinates)."""
        dyn, h, nv = self.dyn, self.h, self.dyn.nv
        n = 2 * nv
        eye = np.eye(n)
        Fx, Fu = eye, np.zeros((n, dyn.nu))
        for s in range(self.substeps):
            dks: list[tuple[np.ndarray, np.ndarray]] = []  # (dk/dX, dk/du) of each stage
            for i, c in enumerate((0.0, 0.5, 0.5, 1.0)):
                _, Ja, Jau = dyn.acceleration_derivatives(points[4 * s + i], u)
                Jf = np.zeros((n, n))
                Jf[:nv, nv:] = np.eye(nv)
                Jf[nv:] = Ja
                if i == 0:
                    dy_dx, dy_du = eye, np.zeros((n, dyn.nu))
                else:
                    dy_dx, dy_du = eye + c * h * dks[-1][0], c * h * dks[-1][1]
                dk_du = Jf @ dy_du
                dk_du[nv:] += Jau
                dks.append((Jf @ dy_dx, dk_du))
            Ax = eye + h / 6 * (dks[0][0] + 2 * dks[1][0] + 2 * dks[2][0] + dks[3][0])
            Au = h / 6 * (dks[0][1] + 2 * dks[1][1] + 2 * dks[2][1] + dks[3][1])
            Fx, Fu = Ax @ Fx, Ax @ Fu + Au
        return Fx, Fu
