"""Identify the prediction model's parameters from logged runs (``ssmm-pin identify``).

The logs are run folders (:class:`~ssmm_pin.experiments.result.Result`; the format is in
``docs/identification.md``): what is read of one is ``timeseries.npz``'s ``t`` [s], ``q``
(Pinocchio layout), ``v`` [m/s, rad/s] and ``u`` (the applied input) at each control instant, the
input held over the period to the next instant.

**The fit.** The parameters (:data:`KNOBS`; ``--params`` picks a subset) map to the prediction
model's ``theta`` (:class:`~ssmm_pin.dynamics.prediction.NominalModel`) by CasADi expressions.
From every ``stride``-th logged state the model is rolled out ``steps`` periods under the logged
inputs, and the residuals are the rolled-out configuration's difference from the logged one
(Pinocchio's ``difference``) over ``sigma_q`` and the velocity's over ``sigma_v``, at every step
of the rollout. The default ``steps`` = 20 periods (1 s at 50 ms) is the NMPC's horizon: the fit
minimizes the error of the predictions the controller plans with. One-step errors alone
(``steps`` = 1) weigh a parameter by its effect on one step's acceleration, so a turning
resistance wrong by a factor of two but masked by the velocity's one-step persistence fits
poorly, while over a second its effect on the heading and the path accumulates.

The objective adds a Gaussian prior toward the nominal values (``prior`` per parameter, in its
units): ``1/2 |r|^2 / s2 + 1/2 sum ((s - s_nominal) / prior)^2``, with ``s2`` the residuals' mean
square at the current estimate (the data counts for as much as it fits: a noise-free log is
fitted exactly, a world the model cannot reproduce leans on the prior). It is minimized by a
Levenberg-Marquardt Gauss-Newton on CasADi's Jacobians of the rollouts (compiled once per
parameter set), each step clipped to the parameters' physical bounds, until the fit's RMS or the
parameters settle (relative change below ``tol``). The standard errors are the square roots of
the diagonal of ``(J^T J / s2 + P)^-1`` at the optimum (``P`` the prior's precision); a
rollout's residuals are correlated, so they are a lower bound of the true uncertainty.

**Bad logs** raise named errors: :class:`~ssmm_pin.errors.LogTooShortError` (fewer samples than
one rollout needs), :class:`~ssmm_pin.errors.LogNotFiniteError` (a NaN or inf: which array, which
row), :class:`~ssmm_pin.errors.NotExcitedError` (a parameter about which the logs say less than
its prior: which, and what input excites it).
"""

from __future__ import annotations

import dataclasses
import math
import time
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ssmm_pin.dynamics.prediction import NominalModel, NominalModelParams
from ssmm_pin.errors import (
    IdentificationError,
    LogNotFiniteError,
    LogTooShortError,
    NotExcitedError,
    ResultError,
    ScenarioError,
)
from ssmm_pin.files import write_text_atomic

#: Rollout length of the fit [periods] (the NMPC's horizon at 50 ms: 1 s).
STEPS = 20
#: Residual scales: configuration [m, rad] and velocity [m/s, rad/s] (their ratio weighs them).
SIGMA_Q, SIGMA_V = 0.01, 0.05
#: Least mean square of the scaled residuals (a noise-free log's fit stays finite).
S2_FLOOR = 1e-10


@dataclass(frozen=True)
class Knob:
    """One identifiable parameter.

    Attributes:
        name: its name (``--params``).
        unit: its unit.
        doc: what it is.
        excited_by: which input excites it (for :class:`~ssmm_pin.errors.NotExcitedError`).
    """

    name: str
    unit: str
    doc: str
    excited_by: str


#: The parameters ``identify`` can fit (names for ``--params``; groups in :data:`GROUPS`).
KNOBS = {
    k.name: k
    for k in (
        Knob("mu", "-", "friction coefficient of the wheels' lateral friction (the turning resistance)", "tau_b turns"),
        Knob("rolling_resistance", "-", "rolling resistance, force per normal load", "F_b driving"),
        Knob("v_eps", "m/s", "smoothing speed of the wheel-ground law", "slow turns and starts"),
        Knob("lateral_damping", "N s/m", "the wheels' lateral grip as a viscous force", "turning while driving"),
        Knob("b1", "N m s/rad", "viscous friction of the base yaw", "tau_b turns"),
        Knob("b2", "N s/m", "viscous friction of the base translation", "F_b driving"),
        Knob("base_mass", "kg", "the base's mass (its centre of mass kept)", "F_b steps"),
        Knob("base_inertia", "kg m^2", "the base's yaw inertia about its joint", "tau_b steps"),
        Knob("base_com_x", "m", "the base's centre of mass, forward of the base frame", "turning, F_b"),
        Knob("base_com_y", "m", "the base's centre of mass, left of the base frame", "turning, F_b"),
        Knob("arm_mass", "kg", "the arm links' mass (all scaled, centres of mass kept)", "arm motion"),
        Knob("payload_mass", "kg", "a point mass at the last link's centre of mass", "arm motion against gravity"),
        Knob("payload_com_x", "m", "the payload's position in the last link's frame, x", "arm motion with a payload"),
        Knob("payload_com_y", "m", "the payload's position in the last link's frame, y", "arm motion with a payload"),
        Knob("payload_com_z", "m", "the payload's position in the last link's frame, z", "arm motion with a payload"),
    )
}
#: Names ``--params`` also accepts for several parameters.
GROUPS = {
    "ground": ("mu", "rolling_resistance", "v_eps", "lateral_damping"),
    "friction": ("b1", "b2"),  # and b3.. per arm joint, added per robot ("arm_friction": those alone)
    "base": ("base_mass", "base_inertia"),
    "base_com": ("base_com_x", "base_com_y"),
    "arm": ("arm_mass", "payload_mass"),
}
#: What ``identify`` fits without ``--params`` (b2, on the base's translation, is left out: at
#: 0.07 N s/m it is a twentieth of the rolling resistance at 1 m/s, which no log tells apart).
DEFAULT_PARAMS = ("ground", "b1", "arm_friction", "base_mass", "base_inertia", "arm_mass", "payload_mass")


class ModelParametrization:
    """The map from the identified parameters to the prediction model's ``theta``.

    Args:
        model: the :class:`~ssmm_pin.dynamics.prediction.NominalModel` (its ``theta_value`` is
            the nominal).
        names: parameter names of :data:`KNOBS` (and ``b3``, ``b4``... per arm joint).

    Attributes:
        names, nominal, lower, upper, prior: per parameter, its name, nominal value, bounds and
            prior standard deviation (its units).
        theta: ``(s) -> theta`` (CasADi).
    """

    def __init__(self, model: NominalModel, names: list[str]):
        self.model = model
        robot = model.robot
        self.available = available_parameters(robot)
        unknown = [n for n in names if n not in self.available]
        if unknown:
            raise IdentificationError(
                f"--params: unknown parameter(s) {unknown} (valid: {', '.join(self.available)}; groups: "
                f"{', '.join(GROUPS)})"
            )
        self.names = list(dict.fromkeys(names))
        th0 = model.theta_value
        idx = {n: i for i, n in enumerate(model.names)}
        self._idx = idx
        s = ca.SX.sym("s", len(self.names))
        value = {n: s[k] for k, n in enumerate(self.names)}
        theta = [ca.SX(float(v)) for v in th0]

        def get(name):  # an entry that is zero in the structure is not in theta
            return float(th0[idx[name]]) if name in idx else 0.0

        def put(name, expr):
            if name in idx:
                theta[idx[name]] = expr

        nominal, lower, upper, prior = {}, {}, {}, {}
        base = "base_yaw"
        m_b = get(f"{base}.m")
        c_b = np.array([get(f"{base}.mc{a}") for a in "xyz"]) / m_b
        ground = dict(zip(("mu", "rolling_resistance", "v_eps", "lateral_damping"), th0[[idx[g] for g in GN]]))
        for k, g in zip(("mu", "rolling_resistance", "v_eps", "lateral_damping"), GN):
            nominal[k] = float(ground[k])
            put(g, value.get(k, nominal[k]))
        # The smoothing speed's floor keeps the prediction's RK4 step (h = dt / substeps) stable on
        # the lateral friction at twice the nominal mu: |lambda h| = 2 mu g h / v_eps < 2.785 (a
        # sharper law fits a Coulomb world's one-step data as well, but makes the NMPC's step and
        # its linearization stiff).
        h = model.params.dt / model.params.substeps
        v_min = max(2.0 * nominal["mu"] * G * h / RK4_LIMIT, 0.005)
        lower.update(mu=0.05, rolling_resistance=0.0, v_eps=v_min, lateral_damping=0.0)
        upper.update(mu=3.0, rolling_resistance=0.3, v_eps=2.0, lateral_damping=5000.0)
        prior.update(
            mu=0.5 * nominal["mu"],
            rolling_resistance=0.02,
            v_eps=0.5 * nominal["v_eps"],
            lateral_damping=0.5 * nominal["lateral_damping"],
        )
        # The viscous friction: b1 on the yaw, b2 on x and y, b3.. on the arm joints.
        for b, dofs in self._damping_dofs(robot).items():
            entries = [f"damping[{i}]" for i in dofs if f"damping[{i}]" in idx]
            nominal[b] = float(get(entries[0])) if entries else 0.0
            lower[b], upper[b], prior[b] = 0.0, max(10.0 * nominal[b], 1.0), max(0.5 * nominal[b], 0.05)
            for e in entries:
                put(e, value.get(b, nominal[b]))
        # The base: mass with its centre of mass kept (unless fitted), yaw inertia.
        nominal.update(base_mass=m_b, base_inertia=get(f"{base}.Izz"), base_com_x=c_b[0], base_com_y=c_b[1])
        lower.update(base_mass=0.2 * m_b, base_inertia=0.05 * nominal["base_inertia"], base_com_x=-0.5, base_com_y=-0.5)
        upper.update(base_mass=5.0 * m_b, base_inertia=20.0 * nominal["base_inertia"], base_com_x=0.5, base_com_y=0.5)
        prior.update(base_mass=0.3 * m_b, base_inertia=0.5 * nominal["base_inertia"], base_com_x=0.05, base_com_y=0.05)
        mb = value.get("base_mass", m_b)
        cb = [value.get("base_com_x", c_b[0]), value.get("base_com_y", c_b[1]), c_b[2]]
        for a, c in zip("xyz", cb):
            put(f"{base}.mc{a}", mb * c)
        put(f"{base}.m", mb)
        put(f"{base}.Izz", value.get("base_inertia", nominal["base_inertia"]))
        # The arm: every link scaled by one factor; a point payload at the last link's CoM.
        links = [robot.model.names[robot.joint(n).id] for n in robot.arm_joint_names]
        arm_m = float(sum(get(f"{j}.m") for j in links if f"{j}.m" in idx))
        nominal["arm_mass"] = arm_m
        lower["arm_mass"], upper["arm_mass"], prior["arm_mass"] = 0.2 * arm_m, 5.0 * arm_m, 0.3 * arm_m
        scale = value.get("arm_mass", arm_m) / arm_m if arm_m > 0 else 1.0
        dyn = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
        for j in links:
            for d in dyn:
                if f"{j}.{d}" in idx:
                    theta[idx[f"{j}.{d}"]] = theta[idx[f"{j}.{d}"]] * scale
        last = links[-1]
        m_l = get(f"{last}.m")
        c_l = np.array([get(f"{last}.mc{a}") for a in "xyz"]) / m_l
        nominal.update(payload_mass=0.0, payload_com_x=c_l[0], payload_com_y=c_l[1], payload_com_z=c_l[2])
        lower.update(payload_mass=0.0, payload_com_x=-1.0, payload_com_y=-1.0, payload_com_z=-1.0)
        upper.update(payload_mass=5.0 * max(arm_m, 1.0), payload_com_x=1.0, payload_com_y=1.0, payload_com_z=1.0)
        prior.update(payload_mass=max(0.5 * arm_m, 0.5), payload_com_x=0.1, payload_com_y=0.1, payload_com_z=0.1)
        pm = value.get("payload_mass", 0.0)
        pc = [value.get(f"payload_com_{a}", c) for a, c in zip("xyz", c_l)]
        # A point mass pm at pc: m += pm, mc += pm pc, I += pm (|pc|^2 1 - pc pc^T) (about the origin).
        r2 = pc[0] * pc[0] + pc[1] * pc[1] + pc[2] * pc[2]
        add = {
            "m": pm,
            "mcx": pm * pc[0],
            "mcy": pm * pc[1],
            "mcz": pm * pc[2],
            "Ixx": pm * (r2 - pc[0] * pc[0]),
            "Iyy": pm * (r2 - pc[1] * pc[1]),
            "Izz": pm * (r2 - pc[2] * pc[2]),
            "Ixy": -pm * pc[0] * pc[1],
            "Ixz": -pm * pc[0] * pc[2],
            "Iyz": -pm * pc[1] * pc[2],
        }
        for d, e in add.items():
            if f"{last}.{d}" in idx:
                theta[idx[f"{last}.{d}"]] = theta[idx[f"{last}.{d}"]] + e
        self.nominal = np.array([float(nominal[n]) for n in self.names])
        self.lower = np.array([float(lower[n]) for n in self.names])
        self.upper = np.array([float(upper[n]) for n in self.names])
        self.prior = np.array([float(prior[n]) for n in self.names])
        expr = ca.vertcat(*theta)
        inert = [n for k, n in enumerate(self.names) if not ca.depends_on(expr, s[k])]
        if inert:
            raise IdentificationError(
                f"--params: {inert} move no entry of this robot's prediction model (the entries they would "
                "set are zero in its structure, e.g. a centre of mass on an axis of symmetry); leave them out"
            )
        self.theta = ca.Function("identified_theta", [s], [expr], ["s"], ["theta"])
        self._touched = [i for i in range(expr.numel()) if ca.depends_on(expr[i], s)]  # what a model file records

    @staticmethod
    def _damping_dofs(robot) -> dict[str, list[int]]:
        ix, iy, iw = (robot.joint(n).idx_v for n in ("base_x", "base_y", "base_yaw"))
        out = {"b1": [iw], "b2": [ix, iy]}
        for k, iv in enumerate(robot.arm_idx_v):
            out[f"b{3 + k}"] = [int(iv)]
        return out

    def values(self, s: np.ndarray) -> dict[str, float]:
        """The ``theta`` entries these parameters set (name -> value): a model file's ``[values]``."""
        th = np.asarray(self.theta(s)).ravel()
        return {self.model.names[i]: float(th[i]) for i in self._touched}


#: Gravity [m/s^2] and RK4's stability limit on the negative real axis (|lambda h|).
G, RK4_LIMIT = 9.81, 2.785
GN = ("ground.mu", "ground.rolling_resistance", "ground.v_eps", "ground.lateral_damping")


def available_parameters(robot) -> list[str]:
    """The parameter names of :data:`KNOBS` for ``robot`` (b3, b4... one per arm joint)."""
    arm_b = [f"b{3 + k}" for k in range(robot.n_arm)]
    names = list(KNOBS)
    at = names.index("b2") + 1
    return names[:at] + arm_b + names[at:]


def expand_params(robot, spec: list[str] | None) -> list[str]:
    """``--params`` (names and group names, comma-separated or repeated) as parameter names."""
    items = [p.strip() for s in (spec or DEFAULT_PARAMS) for p in str(s).split(",") if p.strip()]
    arm_b = tuple(f"b{3 + k}" for k in range(robot.n_arm))
    out = []
    for it in items:
        group = GROUPS.get(it)
        if group is not None:
            out += list(group) + (list(arm_b) if it == "friction" else [])
        elif it == "arm_friction":
            out += list(arm_b)
        else:
            out.append(it)
    return list(dict.fromkeys(out))


# ---------------------------------------------------------------------------------------- logs
@dataclass
class Log:
    """One logged run: ``x`` (K, nx) states ``[q, v]``, ``u`` (K, nu) inputs, ``period`` [s]."""

    name: str
    x: np.ndarray
    u: np.ndarray
    period: float

    def part(self, start: int, stop: int | None, suffix: str) -> Log:
        return Log(f"{self.name}{suffix}", self.x[start:stop], self.u[start:stop], self.period)


def load_log(folder: str | Path, robot, min_samples: int = STEPS + 1) -> Log:
    """A run folder as a :class:`Log`.

    Raises:
        ResultError: not a readable run folder, or arrays missing or of the wrong shape.
        LogNotFiniteError: a NaN or inf in ``t``, ``q``, ``v`` or ``u`` (which, at which row).
        LogTooShortError: fewer than ``min_samples`` control instants.
    """
    from ssmm_pin.experiments.runner import Result

    res = Result.load(folder)
    series = res.series
    missing = [k for k in ("t", "q", "v", "u") if k not in series]
    if missing:
        raise ResultError(f"{folder}: timeseries.npz has no {missing} (a run folder needs t, q, v, u)")
    t, q, v, u = (np.asarray(series[k], dtype=float) for k in ("t", "q", "v", "u"))
    shapes = {"q": (robot.nq,), "v": (robot.nv,), "u": (robot.nu,)}
    for k, arr in (("q", q), ("v", v), ("u", u)):
        if arr.ndim != 2 or arr.shape[1:] != shapes[k] or arr.shape[0] != t.shape[0]:
            raise ResultError(
                f"{folder}: timeseries.npz's {k} has shape {arr.shape}; this robot needs ({t.shape[0]}, "
                f"{shapes[k][0]}) (is the log of another robot? --arm)"
            )
    for k, arr in (("t", t), ("q", q), ("v", v), ("u", u)):
        bad = ~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1)
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise LogNotFiniteError(
                f"{folder}: timeseries.npz's {k} is not finite at row {row} (t = {t[row] if np.isfinite(t[row]) else '?'} "
                f"s) and {int(bad.sum()) - 1} more; cut the log before it or rerun"
            )
    if t.size < min_samples:
        raise LogTooShortError(
            f"{folder}: {t.size} control instants; a fit needs at least {min_samples} (one rollout of "
            f"{min_samples - 1} periods and its start): log a longer run"
        )
    dt = np.diff(t)
    period = float(np.median(dt))
    if not np.allclose(dt, period, rtol=1e-6, atol=1e-9):
        raise ResultError(
            f"{folder}: the control instants are not evenly spaced (steps {dt.min():.4g}..{dt.max():.4g} s)"
        )
    return Log(Path(folder).name, np.hstack([q, v]), u, period)


# ---------------------------------------------------------------------------------- rollouts
class Rollouts:
    """Residuals of ``steps``-period rollouts from logged states, and their Jacobian in ``s``."""

    def __init__(self, model: NominalModel, par: ModelParametrization, steps: int, codegen: bool = True):
        r = model.robot
        nq, nx, nu = r.nq, model.nx, r.nu
        self.steps, self.nq, self.nx = steps, nq, nx
        X0, U, XL = ca.MX.sym("x0", nx), ca.MX.sym("u", nu, steps), ca.MX.sym("xl", nx, steps)
        S = ca.MX.sym("s", len(par.names))
        th = par.theta(S)
        x, res, preds = X0, [], []
        for k in range(steps):
            x = model.step(x, U[:, k], th)
            preds.append(x)
            dq = model.sym.difference(XL[:nq, k], x[:nq])
            res.append(ca.vertcat(dq / SIGMA_Q, (x[nq:] - XL[nq:, k]) / SIGMA_V))
        R = ca.vertcat(*res)
        self.residual = ca.Function("id_res", [X0, U, XL, S], [R])
        self.jacobian = ca.Function("id_jac", [X0, U, XL, S], [R, ca.jacobian(R, S)])
        self.codegen = False
        if codegen:  # 20x faster than CasADi's virtual machine (a minute's compile, once per set)
            from ssmm_pin.dynamics.codegen import compiled
            from ssmm_pin.errors import CompilationError

            try:
                lib = compiled([self.jacobian, self.residual], "identify_rollouts")
                self.jacobian, self.residual, self.codegen = lib["id_jac"], lib["id_res"], True
            except CompilationError as exc:
                warnings.warn(f"identify runs its rollouts interpreted (slower): {exc}", RuntimeWarning, stacklevel=2)

    def segments(self, logs: list[Log], stride: int):
        """(x0 (nx, S), U (nu, steps S), XL (nx, steps S)) of every ``stride``-th start."""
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
        x0, U, XL, count = segs
        fn = self.jacobian if jac else self.residual
        mapped = fn.map(count, "serial")
        out = mapped(x0, U, XL, s)
        if jac:
            r, J = out
            return np.asarray(r).T.ravel(), np.vstack(np.hsplit(np.asarray(J), count)) if count > 1 else np.asarray(J)
        return np.asarray(out).T.ravel()


# -------------------------------------------------------------------------------------- fit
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

    if not logs:
        raise IdentificationError("identify: no log to fit")
    periods = {round(lg.period, 9) for lg in logs}
    if len(periods) != 1:
        raise IdentificationError(f"identify: the logs have different control periods {sorted(periods)} s")
    model = NominalModel(robot, NominalModelParams(dt=logs[0].period, substeps=substeps))
    par = ModelParametrization(model, expand_params(robot, params))
    roll = Rollouts(model, par, steps, codegen=codegen)
    segs = roll.segments(logs, stride)
    s = par.nominal.copy()
    scale = par.prior

    def objective(r, s, s2):
        return 0.5 * float(r @ r) / s2 + 0.5 * float(np.sum(((s - par.nominal) / par.prior) ** 2))

    def noise(r):  # the residuals' mean square: how much the data is trusted against the prior
        return max(float(r @ r) / r.size, S2_FLOOR)

    r, J = roll.evaluate(segs, s)
    s2 = noise(r)
    rms0 = math.sqrt(s2)
    if check_excitation:
        info = np.sum((J * scale) ** 2, axis=0) / s2  # the data's information on s, in prior units
        weak = [(n, float(i)) for n, i in zip(par.names, info) if not i >= 1.0]
        if weak:
            detail = "; ".join(f"{n} (information {i:.3g} < 1, excited by {_excited_by(n)})" for n, i in weak)
            raise NotExcitedError(
                f"identify: the logs do not excite {detail}: they determine it less than its prior does. "
                "Log a run that exercises it (ssmm-pin identify --excite), or leave it out with --params"
            )
    lam = 1e-3
    bar = tqdm(total=max_iter, desc="identify", unit="it", disable=not progress, leave=False)
    iterations, trace = 0, []
    while iterations < max_iter:
        iterations += 1
        # Gauss-Newton in prior units z = s / prior: (J^T J / s2 + 1 + lam D) dz = -(J^T r / s2 + z - z0)
        cost = objective(r, s, s2)
        Js = J * scale
        z, z0 = s / scale, par.nominal / scale
        H = Js.T @ Js / s2 + np.eye(len(s))
        g = Js.T @ r / s2 + (z - z0)
        improved = False
        for _ in range(12):
            dz = np.linalg.solve(H + lam * np.diag(np.diag(H)), -g)
            s_new = np.clip((z + dz) * scale, par.lower, par.upper)
            r_new = roll.evaluate(segs, s_new, jac=False)
            cost_new = objective(r_new, s_new, s2) if np.all(np.isfinite(r_new)) else math.inf
            if cost_new < cost:
                improved = True
                break
            lam *= 10.0
        bar.update(1)
        bar.set_postfix(cost=f"{cost:.4g}", rms=f"{math.sqrt(s2):.3g}")
        trace.append((cost, math.sqrt(s2), lam))
        if not improved:
            break
        step = np.max(np.abs(s_new - s) / scale)
        s = s_new
        lam = max(lam / 3.0, 1e-7)
        r, J = roll.evaluate(segs, s)
        s2_old, s2 = s2, noise(r)
        if abs(s2_old - s2) < tol * s2_old or step < tol:  # the fit's RMS or the parameters settled
            break
    bar.close()
    Js = J * scale
    cov = np.linalg.inv(Js.T @ Js / s2 + np.eye(len(s)))
    se = np.sqrt(np.diag(cov)) * scale
    result = FitResult(
        names=par.names,
        value=s,
        standard_error=se,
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


def _excited_by(name: str) -> str:
    if name in KNOBS:
        return KNOBS[name].excited_by
    return "arm motion" if name.startswith("b") else "?"


# ------------------------------------------------------------------------------- validation
def prediction_errors(model: NominalModel, theta: np.ndarray, logs: list[Log], horizons=(1, STEPS), stride: int = 5):
    """Prediction errors of the model at ``theta`` on ``logs``, per horizon [periods]: RMS over
    the starts of the base position error [m], the heading error [rad], the arm joints' error
    [rad] and the velocity error (all DoF, RMS) [m/s, rad/s] after that many periods under the
    logged inputs."""
    r = model.robot
    nq = r.nq
    H = max(horizons)
    step = model.step.map(1)
    out = {}
    preds = {h: [] for h in horizons}
    truth = {h: [] for h in horizons}
    for log in logs:
        starts = range(0, log.x.shape[0] - H, stride)
        for k in starts:
            x = log.x[k]
            for h in range(1, H + 1):
                x = np.asarray(step(x, log.u[k + h - 1], theta)).ravel()
                if h in preds:
                    preds[h].append(x)
                    truth[h].append(log.x[k + h])
    for h in horizons:
        P, T = np.array(preds[h]), np.array(truth[h])
        if P.size == 0:
            raise LogTooShortError(f"held-out logs: none has the {H + 1} samples of a {H}-period prediction")
        pos = np.array([np.hypot(*(r.base_pose(p)[:2] - r.base_pose(t)[:2])) for p, t in zip(P[:, :nq], T[:, :nq])])
        dq = np.array([r.difference(t, p) for p, t in zip(P[:, :nq], T[:, :nq])])
        iw = r.joint("base_yaw").idx_v
        out[f"{h}"] = {
            "horizon_s": h * logs[0].period,
            "base_position_m": float(np.sqrt(np.mean(pos**2))),
            "heading_rad": float(np.sqrt(np.mean(dq[:, iw] ** 2))),
            "arm_rad": float(np.sqrt(np.mean(dq[:, list(r.arm_idx_v)] ** 2))) if r.n_arm else 0.0,
            "velocity": float(np.sqrt(np.mean((P[:, nq:] - T[:, nq:]) ** 2))),
        }
    return out


def predictions(model: NominalModel, theta: np.ndarray, log: Log, horizon: int) -> np.ndarray:
    """The state predicted ``horizon`` periods earlier for each instant of ``log`` (NaN where
    there is none): (K, nx)."""
    out = np.full_like(log.x, np.nan)
    for k in range(log.x.shape[0] - horizon):
        x = log.x[k]
        for h in range(horizon):
            x = np.asarray(model.step(x, log.u[k + h], theta)).ravel()
        out[k + horizon] = x
    return out


def prediction_figure(model: NominalModel, nominal: np.ndarray, identified: np.ndarray, log: Log, path: Path, horizon):
    """Logged states against the ``horizon``-period predictions of the nominal and the identified
    model on ``log``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ssmm_pin.viz.figures import save_figure

    r = model.robot
    nq = r.nq
    t = np.arange(log.x.shape[0]) * log.period
    P = {
        "nominal": predictions(model, nominal, log, horizon),
        "identified": predictions(model, identified, log, horizon),
    }
    iw, ix, iy = (r.joint(n).idx_v for n in ("base_yaw", "base_x", "base_y"))

    def pose(X):
        return np.array([r.base_pose(q) if np.all(np.isfinite(q)) else np.full(3, np.nan) for q in X[:, :nq]])

    logged = pose(log.x)
    panels = [("x [m]", lambda X, p: p[:, 0]), ("y [m]", lambda X, p: p[:, 1])]
    panels.append(("yaw rate [rad/s]", lambda X, p: X[:, nq + iw]))
    panels.append(
        ("forward speed [m/s]", lambda X, p: np.cos(p[:, 2]) * X[:, nq + ix] + np.sin(p[:, 2]) * X[:, nq + iy])
    )
    for k, iv in enumerate(r.arm_idx_v[:3]):
        panels.append((f"arm joint {k + 1} speed [rad/s]", lambda X, p, iv=iv: X[:, nq + iv]))
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 1.9 * len(panels)), sharex=True)
    for ax, (label, fn) in zip(axes, panels):
        ax.plot(t, fn(log.x, logged), "k", lw=1.2, label="logged")
        for name, color in (("nominal", "tab:red"), ("identified", "tab:blue")):
            ax.plot(
                t, fn(P[name], pose(P[name])), color=color, lw=0.9, label=f"{name}, {horizon * log.period:g} s ahead"
            )
        ax.set_ylabel(label, fontsize=8)
    axes[0].legend(fontsize=7, ncol=3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{log.name}: logged states and the models' predictions")
    save_figure(fig, path)


# -------------------------------------------------------------------------------- model file
def model_file_text(result: FitResult) -> str:
    """The model file (TOML): ``[values]`` (what ``model.file`` reads), ``[parameters.<name>]``
    (value, standard error, nominal) and ``[fit]``."""
    import tomli_w

    data = {
        "values": result.values,
        "parameters": {
            n: {"value": float(v), "standard_error": float(e), "nominal": float(m), "unit": _unit(n)}
            for n, v, e, m in zip(result.names, result.value, result.standard_error, result.nominal)
        },
        "fit": {
            "logs": result.logs,
            "holdout": result.holdout,
            "rollout_steps": result.steps,
            "iterations": result.iterations,
            "residual_rms_before": result.rms_before,
            "residual_rms_after": result.rms_after,
            "errors": result.errors,
        },
    }
    return "# ssmm-pin identify: the prediction model's parameters fitted to logged runs\n" + tomli_w.dumps(data)


def _unit(name: str) -> str:
    return KNOBS[name].unit if name in KNOBS else "N m s/rad"


def read_model_file(path: str | Path) -> dict[str, float]:
    """The ``[values]`` of a model file (``ssmm-pin identify --out``): theta entry -> value.

    Raises:
        ScenarioError: missing, unreadable, or without a ``[values]`` table of numbers.
    """
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"model.file {path}: no such file (write one with `ssmm-pin identify ... --out {path}`)")
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"model.file {path}: not a readable TOML file ({exc})") from exc
    values = data.get("values")
    if not isinstance(values, dict) or not values:
        raise ScenarioError(f"model.file {path}: no [values] table (name = value), as `ssmm-pin identify` writes")
    for k, v in values.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ScenarioError(f"model.file {path}: [values] {k} = {v!r} is not a number")
    return {k: float(v) for k, v in values.items()}


def identify(
    folders: list[str | Path],
    robot,
    out: str | Path,
    params: list[str] | None = None,
    holdout: list[str | Path] = (),
    holdout_fraction: float = 0.25,
    steps: int = STEPS,
    stride: int = 5,
    progress: bool = True,
    figure: str | Path | None = None,
) -> FitResult:
    """Fit the logs of ``folders`` and write the model file ``out`` (and the figure).

    Held out: the logs of ``holdout`` or, without any, the last ``holdout_fraction`` of each log
    (not fitted). The errors before and after are on those.
    """
    logs = [load_log(f, robot) for f in folders]
    if holdout:
        held = [load_log(f, robot) for f in holdout]
        fitted = logs
    else:
        fitted, held = [], []
        for lg in logs:
            cut = int(round(lg.x.shape[0] * (1 - holdout_fraction)))
            if cut < steps + 1 or lg.x.shape[0] - cut < steps + 1:
                raise LogTooShortError(
                    f"{lg.name}: {lg.x.shape[0]} samples cannot be split into a fitted part and a held-out "
                    f"{holdout_fraction:.0%} of {steps + 1} samples each; give --holdout logs or a longer log"
                )
            fitted.append(lg.part(0, cut, ""))
            held.append(lg.part(cut, None, " (held-out end)"))
    start = time.perf_counter()
    result, model, par = fit(fitted, robot, params, steps=steps, stride=stride, progress=progress)
    theta_id = np.asarray(par.theta(result.value)).ravel()
    result.holdout = [lg.name for lg in held]
    result.errors = {
        "nominal": prediction_errors(model, model.theta_value, held, stride=stride),
        "identified": prediction_errors(model, theta_id, held, stride=stride),
        "fit_wall_time_s": time.perf_counter() - start,
    }
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, model_file_text(result))
    if figure is not False:
        fig_path = Path(figure) if figure else out.with_suffix(".png")
        prediction_figure(model, model.theta_value, theta_id, held[0], fig_path, steps)
    return result


def summary_markdown(result: FitResult) -> str:
    """The fit as Markdown tables (values with standard errors; errors before and after)."""
    lines = ["| parameter | nominal | identified | standard error | unit |", "|---|---|---|---|---|"]
    for n, m, v, e in zip(result.names, result.nominal, result.value, result.standard_error):
        lines.append(f"| {n} | {m:.4g} | {v:.4g} | {e:.2g} | {_unit(n)} |")
    lines += ["", "| held-out prediction error | nominal | identified | ratio |", "|---|---|---|---|"]
    for h, before in result.errors.get("nominal", {}).items():
        after = result.errors["identified"][h]
        for key, unit in (("base_position_m", "m"), ("heading_rad", "rad"), ("arm_rad", "rad"), ("velocity", "SI")):
            ratio = after[key] / before[key] if before[key] else float("nan")
            lines.append(
                f"| {before['horizon_s']:g} s ahead: {key} [{unit}] | {before[key]:.4g} | {after[key]:.4g} | {ratio:.2f} |"
            )
    return "\n".join(lines)
