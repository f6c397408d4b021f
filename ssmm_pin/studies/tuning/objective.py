"""The tuner's objective: one closed-loop run of a condition scored per channel group
(:func:`run_condition`), and an evaluation's record over the training set (:func:`summarize`,
:func:`aggregate`). See :mod:`ssmm_pin.studies.tuning` for the objective's terms."""

from __future__ import annotations

import math
import warnings

import numpy as np

from ssmm_pin.errors import RunAborted, RunFailedWarning
from ssmm_pin.interrupts import temporary_directory
from ssmm_pin.studies.tuning.knobs import evaluated_by, tunable

#: Group -> the per-condition metric its knobs minimise (aggregated by :func:`aggregate`).
GROUP_OBJECTIVE = {"base": "J_b", "arm": "J_a"}
#: Per-condition metrics kept with each evaluation (means over the training set).
KEPT_METRICS = (
    "J_b", "J_a", "C_track_b", "C_var_b", "C_excess_b", "C_track_a", "C_var_a", "C_excess_a", "C_zeta_b", "C_zeta_a", "solver_failures",
)  # fmt: skip
#: Weight of the inputs' total variation in the objective, per group [1/(N m) or 1/N].
VARIATION_WEIGHT = {"base": 0.01, "arm": 0.001}
#: Objective of a run that fails or goes non-finite (larger than any real run's).
FAILED_OBJECTIVE = 1e6
#: A run whose base leaves the reference by more than this is stopped and counts as failed [m]
#: (a diverging loop would otherwise cost minutes of failed solves).
ABORT_ERROR = 3.0
#: Share of the worst conditions whose mean is added to the mean (the tail measure).
TAIL_SHARE = 0.25


def aggregate(values) -> float:
    """A group's objective over the training set: the mean of the per-condition values plus the
    mean of their worst :data:`TAIL_SHARE` (at least one condition)."""
    v = np.sort(np.asarray(values, dtype=float))[::-1]
    k = max(1, int(math.ceil(TAIL_SHARE * len(v))))
    return float(np.mean(v) + np.mean(v[:k]))


def summarize(per_condition: list[dict]) -> dict[str, float]:
    """An evaluation's record: each kept metric's mean over the conditions, and each group's
    objective (``objective_base``, ``objective_arm``)."""
    out = {k: float(np.mean([m[k] for m in per_condition])) for k in KEPT_METRICS}
    for group, metric in GROUP_OBJECTIVE.items():
        out[f"objective_{group}"] = aggregate([m[metric] for m in per_condition])
    return out


_ROBOTS: dict = {}
_HOLDING: dict = {}


def run_condition(task: tuple) -> dict[str, float]:
    """One closed-loop run of the tuner: ``(controller, scenario, overrides, duration[, arm])``
    (``arm``: as ``load_robot(arm=...)``, default the paper's); its
    :data:`KEPT_METRICS`, or :data:`FAILED_OBJECTIVE` for a run that diverged (its base left the
    reference by :data:`ABORT_ERROR`) or failed (its ``status``: the solver failed too often, or
    the world went unstable). A bad scenario or a bug raises."""
    # imported here: the tuner's workers import this module before their first task
    from ssmm_pin.closed_loop.controllers import controller_robot, scenario_controller
    from ssmm_pin.closed_loop.effort import holding_inputs
    from ssmm_pin.closed_loop.metrics import excess_effort
    from ssmm_pin.closed_loop.runner import run
    from ssmm_pin.model import load_robot
    from ssmm_pin.scenarios.scenario import load_scenario

    controller, name, overrides, duration, *rest = task
    arm = rest[0] if rest else None
    tunable(controller)  # a controller from outside resolved first: the overrides set its table
    scen = load_scenario(name, list(overrides)).with_duration(duration)
    if arm not in _ROBOTS:
        _ROBOTS[arm] = load_robot(arm=arm)
    robot = _ROBOTS[arm]
    failed = dict.fromkeys(KEPT_METRICS, FAILED_OBJECTIVE)
    with temporary_directory(prefix="ssmm-tune-") as tmp:
        model = controller_robot(scen, robot, tmp)
        ctrl = scenario_controller(scen, evaluated_by(controller), model)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RunFailedWarning)  # a failed run is a bad point, scored below
                result = run(scen, ctrl, robot, progress=False, abort_error=ABORT_ERROR)
        except RunAborted:
            return failed
    if result.metrics["status"] != "ok":  # the solver failed too often, or the world went unstable
        return failed
    key = scen.to_toml()  # the holding inputs depend on the condition, not on the gains
    if key not in _HOLDING:
        if len(_HOLDING) > 256:
            _HOLDING.clear()
        _HOLDING[key] = holding_inputs(robot, scen, result["t"])
    metrics = {**result.metrics, **excess_effort(result["u"], _HOLDING[key], scen.timing.control_period)}
    metrics["J_b"] = metrics["C_track_b"] + VARIATION_WEIGHT["base"] * metrics["C_var_b"]
    metrics["J_a"] = metrics["C_track_a"] + VARIATION_WEIGHT["arm"] * metrics["C_var_a"]
    out = {}
    for key in KEPT_METRICS:
        value = float(metrics.get(key, FAILED_OBJECTIVE))
        out[key] = value if math.isfinite(value) else FAILED_OBJECTIVE
    return out
