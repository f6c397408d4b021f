"""The fit: a Levenberg-Marquardt Gauss-Newton on the rollouts' residuals with a Gaussian prior
toward the nominal values, the excitation check before it and the standard errors after it."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ssmm_pin.dynamics.prediction import NominalModel, NominalModelParams
from ssmm_pin.errors import IdentificationError, NotExcitedError
from ssmm_pin.identification.knobs import STEPS, excited_by, expand_params
from ssmm_pin.identification.logs import Log
from ssmm_pin.identification.parametrization import ModelParametrization
from ssmm_pin.identification.rollouts import Rollouts

#: Least mean square of the scaled residuals (a noise-free log's fit stays finite).
S2_FLOOR = 1e-10
#: Levenberg-Marquardt: the damping's start, its floor, and the tries per iteration.
LAMBDA_START, LAMBDA_FLOOR, LM_TRIES = 1e-3, 1e-7, 12
#: The RK4 stability margin an identified model keeps
#: (:meth:`~ssmm_pin.dynamics.prediction.NominalModel.rk4_margin` at the NMPC's step): its
#: stiffest mode at rest resolved by the step, ``h |lambda| <= 2.785 / 2.5 = 1.1``, not only
#: stable. Below 1 the NMPC's predictions and QP data grow over its horizon (MuJoCo's model at
#: 0.94: 28 % failed steps, QP data to 1e112). Just above it the law is so sharp that the energy
#: rows, linearized at a plan, cut each other and the arm's limits off under the late slip: at
#: 1.15, 1149 of 3800 steps of MuJoCo's circle-disturbance failed on infeasible QPs from 126 s on;
#: at 2.3 none did.
IDENTIFIED_RK4_MARGIN = 2.5
#: Raises of ``v_eps`` that :func:`stable` tries before it rejects a step.
STABLE_TRIES = 4


@dataclass
class FitResult:
    """The identified parameters.

    Attributes:
        names, value, standard_error, nominal: per parameter.
        values: the ``theta`` entries they set (a model file's ``[values]``).
        rms_before, rms_after: the fitted logs' residual RMS (in units of the residual scales
            ``SIGMA_Q``, ``SIGMA_V``) at the nominal and at the optimum.
        iterations: Gauss-Newton iterations; steps: the rollout length [periods].
        errors: prediction errors on the held-out logs, ``{"nominal": {...}, "identified": {...}}``.
    """

    names: list[str]
    value: np.ndarray
    standard_error: np.ndarray
    nominal: np.ndarray
    values: dict[str, float]
    rms_before: float
    rms_after: float
    iterations: int
    steps: int
    logs: list[str]
    holdout: list[str]
    errors: dict = dataclasses.field(default_factory=dict)
    information: np.ndarray | None = None
    trace: list = dataclasses.field(default_factory=list)


def _noise(r: np.ndarray) -> float:
    """The residuals' mean square: how much the data is trusted against the prior."""
    return max(float(r @ r) / r.size, S2_FLOOR)


def _objective(par: ModelParametrization, r: np.ndarray, s: np.ndarray, s2: float) -> float:
    return 0.5 * float(r @ r) / s2 + 0.5 * float(np.sum(((s - par.nominal) / par.prior) ** 2))


def _check_excitation(par: ModelParametrization, J: np.ndarray, s2: float) -> None:
    """Raises :class:`~ssmm_pin.errors.NotExcitedError` for each parameter the data determines
    less than its prior does (information below 1 in prior units)."""
    info = np.sum((J * par.prior) ** 2, axis=0) / s2  # the data's information on s, in prior units
    weak = [(n, float(i)) for n, i in zip(par.names, info) if not i >= 1.0]
    if weak:
        detail = "; ".join(f"{n} (information {i:.3g} < 1, excited by {excited_by(n)})" for n, i in weak)
        raise NotExcitedError(
            f"identify: the logs do not excite {detail}: they determine it less than its prior does. "
            "Log a run that exercises it (ssmm-pin identify --excite), or leave it out with --params"
        )


def target_margin(par: ModelParametrization) -> float:
    """The RK4 margin the fit keeps: :data:`IDENTIFIED_RK4_MARGIN`, or the nominal model's when
    that is smaller (a heavy arm's, e.g. ur10's 1.5: the fit never asks for a smoother law than
    the model it starts from)."""
    nominal = par.model.rk4_margin(np.asarray(par.theta(par.nominal)).ravel())[0]
    return min(IDENTIFIED_RK4_MARGIN, nominal)


def stable(par: ModelParametrization, s: np.ndarray, target: float = IDENTIFIED_RK4_MARGIN) -> np.ndarray | None:
    """The parameters ``s`` with a prediction model that keeps the RK4 margin ``target``
    (:func:`target_margin`): ``s`` itself, or ``s`` with its smoothing speed ``v_eps`` raised until
    it does (the friction modes at rest scale as ``1 / v_eps``); ``None`` when that is not
    possible (``v_eps`` not fitted, or at its upper bound)."""
    k = par.names.index("v_eps") if "v_eps" in par.names else None
    for _ in range(STABLE_TRIES):
        margin = par.model.rk4_margin(np.asarray(par.theta(s)).ravel())[0]
        if margin >= target:
            return s
        if k is None or s[k] >= par.upper[k]:
            return None
        s = s.copy()
        s[k] = min(s[k] * 1.01 * target / margin, par.upper[k])
    return None


class _GaussNewton:
    """The iterations, in prior units ``z = s / prior``:
    ``(J^T J / s2 + 1 + lam D) dz = -(J^T r / s2 + z - z0)``, each step clipped to the bounds and
    kept stable for the NMPC's RK4 step (:func:`stable`, at :func:`target_margin`)."""

    def __init__(self, par: ModelParametrization, roll: Rollouts, segs, s: np.ndarray):
        self.par, self.roll, self.segs = par, roll, segs
        self.s = s
        self.r, self.J = roll.evaluate(segs, s)
        self.s2 = _noise(self.r)
        self.lam = LAMBDA_START
        self.margin = target_margin(par)

    def _try_step(self, cost: float) -> np.ndarray | None:
        """A step that lowers the cost (the damping raised until one does), or None."""
        par, scale = self.par, self.par.prior
        Js = self.J * scale
        z, z0 = self.s / scale, par.nominal / scale
        H = Js.T @ Js / self.s2 + np.eye(len(self.s))
        g = Js.T @ self.r / self.s2 + (z - z0)
        for _ in range(LM_TRIES):
            dz = np.linalg.solve(H + self.lam * np.diag(np.diag(H)), -g)
            s_new = stable(par, np.clip((z + dz) * scale, par.lower, par.upper), self.margin)
            if s_new is None:
                self.lam *= 10.0
                continue
            r_new = self.roll.evaluate(self.segs, s_new, jac=False)
            cost_new = _objective(par, r_new, s_new, self.s2) if np.all(np.isfinite(r_new)) else math.inf
            if cost_new < cost:
                return s_new
            self.lam *= 10.0
        return None

    def run(self, max_iter: int, tol: float, bar) -> tuple[int, list]:
        """Iterate until no step improves, the fit's RMS or the parameters settle, or ``max_iter``."""
        iterations, trace = 0, []
        while iterations < max_iter:
            iterations += 1
            cost = _objective(self.par, self.r, self.s, self.s2)
            s_new = self._try_step(cost)
            bar.update(1)
            bar.set_postfix(cost=f"{cost:.4g}", rms=f"{math.sqrt(self.s2):.3g}")
            trace.append((cost, math.sqrt(self.s2), self.lam))
            if s_new is None:
                break
            step = np.max(np.abs(s_new - self.s) / self.par.prior)
            self.s = s_new
            self.lam = max(self.lam / 3.0, LAMBDA_FLOOR)
            self.r, self.J = self.roll.evaluate(self.segs, self.s)
            s2_old, self.s2 = self.s2, _noise(self.r)
            if abs(s2_old - self.s2) < tol * s2_old or step < tol:  # the fit's RMS or the parameters settled
                break
        return iterations, trace


def _model_of(logs: list[Log], robot, substeps: int) -> NominalModel:
    """The prediction model at the logs' control period.

    Raises:
        IdentificationError: no log, or logs of different periods.
    """
    if not logs:
        raise IdentificationError("identify: no log to fit")
    periods = {round(lg.period, 9) for lg in logs}
    if len(periods) != 1:
        raise IdentificationError(f"identify: the logs have different control periods {sorted(periods)} s")
    return NominalModel(robot, NominalModelParams(dt=logs[0].period, substeps=substeps))


def fit(
    logs: list[Log],
    robot,
    params: list[str] | None = None,
    steps: int = STEPS,
    stride: int = 5,
    max_iter: int = 30,
    tol: float = 1e-4,
    progress: bool = True,
    check_excitation: bool = True,
    substeps: int = 2,
    codegen: bool = True,
) -> tuple[FitResult, NominalModel, ModelParametrization]:
    """Fit the parameters ``params`` (names or groups, :func:`expand_params`) to ``logs``.

    Raises:
        IdentificationError: no log, or logs of different periods.
        NotExcitedError: a parameter the logs say less about than its prior (and which input
            excites it), when ``check_excitation``.
    """
    from tqdm import tqdm

    model = _model_of(logs, robot, substeps)
    par = ModelParametrization(model, expand_params(robot, params))
    roll = Rollouts(model, par, steps, codegen=codegen)
    gn = _GaussNewton(par, roll, roll.segments(logs, stride), par.nominal.copy())
    rms0 = math.sqrt(gn.s2)
    if check_excitation:
        _check_excitation(par, gn.J, gn.s2)
    bar = tqdm(total=max_iter, desc="identify", unit="it", disable=not progress, leave=False)
    iterations, trace = gn.run(max_iter, tol, bar)
    bar.close()
    s, s2 = gn.s, gn.s2
    Js = gn.J * par.prior
    cov = np.linalg.inv(Js.T @ Js / s2 + np.eye(len(s)))
    result = FitResult(
        names=par.names,
        value=s,
        standard_error=np.sqrt(np.diag(cov)) * par.prior,
        nominal=par.nominal,
        values=par.values(s),
        rms_before=rms0,
        rms_after=math.sqrt(s2),
        iterations=iterations,
        steps=steps,
        logs=[lg.name for lg in logs],
        holdout=[],
        information=np.sum(Js**2, axis=0) / s2,
        trace=trace,
    )
    return result, model, par
