"""The fit's residuals: ``steps``-period rollouts of the prediction model from logged states
under the logged inputs, against the logged states, and their Jacobian in the parameters."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np

from ssmm_pin.dynamics.prediction import NominalModel
from ssmm_pin.errors import LogTooShortError
from ssmm_pin.identification.logs import Log
from ssmm_pin.identification.parametrization import ModelParametrization

#: Residual scales: configuration [m, rad] and velocity [m/s, rad/s] (their ratio weighs them).
SIGMA_Q, SIGMA_V = 0.01, 0.05


class Rollouts:
    """Residuals of ``steps``-period rollouts from logged states, and their Jacobian in ``s``.

    With ``codegen`` the functions are compiled once per parameter set (docs/identification.md:
    how long, and how much faster); a failed compilation warns and runs them interpreted."""

    def __init__(self, model: NominalModel, par: ModelParametrization, steps: int, codegen: bool = True):
        r = model.robot
        nq, nx, nu = r.nq, model.nx, r.nu
        self.steps, self.nq, self.nx = steps, nq, nx
        X0, U, XL = ca.MX.sym("x0", nx), ca.MX.sym("u", nu, steps), ca.MX.sym("xl", nx, steps)
        S = ca.MX.sym("s", len(par.names))
        th = par.theta(S)
        x, res = X0, []
        for k in range(steps):
            x = model.step(x, U[:, k], th)
            dq = model.sym.difference(XL[:nq, k], x[:nq])
            res.append(ca.vertcat(dq / SIGMA_Q, (x[nq:] - XL[nq:, k]) / SIGMA_V))
        R = ca.vertcat(*res)
        self.residual = ca.Function("id_res", [X0, U, XL, S], [R])
        self.jacobian = ca.Function("id_jac", [X0, U, XL, S], [R, ca.jacobian(R, S)])
        self.codegen = False
        if codegen:
            self._compile()

    def _compile(self) -> None:
        from ssmm_pin.dynamics.codegen import compiled
        from ssmm_pin.errors import CompilationError

        try:
            lib = compiled([self.jacobian, self.residual], "identify_rollouts")
            self.jacobian, self.residual, self.codegen = lib["id_jac"], lib["id_res"], True
        except CompilationError as exc:
            warnings.warn(f"identify runs its rollouts interpreted (slower): {exc}", RuntimeWarning, stacklevel=3)

    def segments(self, logs: list[Log], stride: int):
        """(x0 (nx, S), U (nu, steps S), XL (nx, steps S), S) of every ``stride``-th start.

        Raises:
            LogTooShortError: no log has the samples of one rollout.
        """
        x0s, us, xls = [], [], []
        n = self.steps
        for log in logs:
            for k in range(0, log.x.shape[0] - n, stride):
                x0s.append(log.x[k])
                us.append(log.u[k : k + n].T)
                xls.append(log.x[k + 1 : k + 1 + n].T)
        if not x0s:
            raise LogTooShortError(f"no log has the {n + 1} samples of one rollout")
        return np.array(x0s).T, np.hstack(us), np.hstack(xls), len(x0s)

    def evaluate(self, segs, s: np.ndarray, jac: bool = True):
        """The residuals of every segment at ``s`` (stacked), and with ``jac`` their Jacobian."""
        x0, U, XL, count = segs
        fn = self.jacobian if jac else self.residual
        mapped = fn.map(count, "serial")
        out = mapped(x0, U, XL, s)
        if jac:
            r, J = out
            return np.asarray(r).T.ravel(), np.vstack(np.hsplit(np.asarray(J), count)) if count > 1 else np.asarray(J)
        return np.asarray(out).T.ravel()
