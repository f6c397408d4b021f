"""One tuning procedure for every controller's free gains (the PID's, the ADRC compensator's in
the R-NMPC), on random disturbed and mismatched training conditions of one world.

**Training set** (:class:`TrainingSet`): ``n`` conditions of the ``training`` split
(:mod:`ssmm_pin.experiments.conditions`: random slip, friction, patches, model mismatch, path
size and speed, rough ground on MuJoCo), on the path kinds of the given scenarios in turn, each
run for ``duration`` seconds, in the world the scenarios (or ``--set plant.engine=...``) name.
The paper's tests are never tuned on: their values are not drawn, and the held-out split that
judges the result has a disjoint seed range.

**Objective**, per channel group (base gains: base terms; arm gains: arm terms; the loops are
separate), per condition ``J = C_track + w C_var``:

- ``C_track = int e^T Q e dt``, the tracking error with Table 2's weights (base: heading 60,
  along- and cross-track 100; arm: 150, 70, 90);
- ``C_var``, the total variation of the group's inputs, ``sum_k sum_i |u_i,k+1 - u_i,k|`` [N m,
  N], weighted by :data:`VARIATION_WEIGHT` (base 0.01, arm 0.001 per N m or N): a guard against
  chattering, not a price on reacting. A 35 N step of F_b that answers a slip step costs 0.35; one
  N m of chatter at every 50 ms step costs 8 in 40 s; a smooth R-NMPC run pays 1-3, against
  tracking terms of 20-90 (base) and 0.5-5 (arm) on the 40 s training runs.

The paper's effort terms are left out. Most of ``C_u`` is the effort that only holds the
reference against the ground (98-105 % of it on the tests), which no gain can change and which
outweighed the tracking term 15 to 38 times; and the effort above it
(:func:`~ssmm_pin.experiments.metrics.excess_effort`, kept in ``history.csv`` as ``C_excess``)
is mostly the answer to the slip steps, which with Table 2's input weights was 50-100 times the
tracking term on the training runs and made the cheapest tune the one that rejects nothing.
The group's objective is the mean of ``J`` over the training set plus the mean of its worst
quarter (:func:`aggregate`), so that one lucky draw cannot carry a gain.

**Search**: the knobs of :data:`KNOBS` in their stated boxes, in log space; per group (base
first, then the arm with the tuned base gains), the start gains and ``n_init`` scrambled-Sobol
points, then scipy's bounded Nelder-Mead from the best, then the ±20 % one-knob neighbours of the
result (:func:`neighbours`): if one is better, Nelder-Mead restarts from it, while the group's
share of the ``budget`` lasts. The runs are deterministic, and so is the result for a seed.

**Scale**: each evaluation's runs go through an :class:`~ssmm_pin.experiments.executor.Executor`
(the local process pool, or Dask); every evaluation is appended to ``history.csv`` as it ends, and
a tune started again into the same folder with the same settings replays it from there instead of
running it again (resume after Ctrl-C).
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import json
import math
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ssmm_pin.control import AdrcParams, OffsetFreeParams, PidGains
from ssmm_pin.errors import RunAborted, RunFailedWarning, ScenarioError
from ssmm_pin.files import write_text_atomic

#: Relative change of each knob in the local-optimality check (:func:`neighbours`).
NEIGHBOUR_STEP = 0.2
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


@dataclass(frozen=True)
class Knob:
    """One free gain: ``field`` of the gains dataclass (entry ``index`` of a tuple field), in the
    channel ``group``, searched in ``[low, high]`` (its ``unit``)."""

    name: str
    field: str
    index: int | None
    group: str
    low: float
    high: float
    unit: str


#: The free gains of each tunable controller and their search boxes.
KNOBS: dict[str, tuple[Knob, ...]] = {
    "pid": (
        Knob("heading.kp", "heading", 0, "base", 3.0, 300.0, "N m/rad"),
        Knob("heading.ki", "heading", 1, "base", 0.1, 100.0, "N m/(rad s)"),
        Knob("heading.kd", "heading", 2, "base", 0.5, 100.0, "N m s/rad"),
        Knob("along.kp", "along", 0, "base", 5.0, 500.0, "N/m"),
        Knob("along.ki", "along", 1, "base", 0.1, 100.0, "N/(m s)"),
        Knob("along.kd", "along", 2, "base", 1.0, 300.0, "N s/m"),
        Knob("cross_to_heading", "cross_to_heading", None, "base", 0.05, 3.0, "rad/m"),
        Knob("arm.kp", "arm", 0, "arm", 1.0, 100.0, "N m/rad"),
        Knob("arm.ki", "arm", 1, "arm", 0.05, 50.0, "N m/(rad s)"),
        Knob("arm.kd", "arm", 2, "arm", 0.1, 20.0, "N m s/rad"),
    ),
    "adrc": (
        Knob("observer_bandwidth.base", "observer_bandwidth", 0, "base", 1.0, 40.0, "rad/s"),
        Knob("controller_bandwidth.base", "controller_bandwidth", 0, "base", 0.3, 20.0, "rad/s"),
        Knob("cross_track_gain", "cross_track_gain", None, "base", 0.05, 5.0, "rad/m"),
        Knob("observer_bandwidth.arm", "observer_bandwidth", 1, "arm", 1.0, 60.0, "rad/s"),
        Knob("controller_bandwidth.arm", "controller_bandwidth", 1, "arm", 0.5, 30.0, "rad/s"),
    ),
}
KNOBS["offset_free"] = (  # the input-disturbance observer of the offset-free NMPC (at most 0.8: its
    # +20 % neighbour stays within the observer's (0, 1])
    Knob("gain.base", "gain", 0, "base", 0.02, 0.8, "-"),
    Knob("gain.arm", "gain", 1, "arm", 0.02, 0.8, "-"),
)
#: The gains dataclass of each tunable controller and the closed loop that evaluates it.
GAINS_CLASS = {"pid": PidGains, "adrc": AdrcParams, "offset_free": OffsetFreeParams}
EVALUATED_BY = {"pid": "pid", "adrc": "rnmpc", "offset_free": "ofnmpc"}


def tunable(controller: str) -> tuple[Knob, ...]:
    """The knobs of ``controller``; a named error for another name."""
    if controller not in KNOBS:
        raise ScenarioError(f"tune: unknown controller '{controller}' (tunable: {', '.join(KNOBS)})")
    return KNOBS[controller]


def values_of(params, knobs) -> np.ndarray:
    """The knobs' current values in ``params``."""
    out = []
    for k in knobs:
        v = getattr(params, k.field)
        out.append(float(v if k.index is None else v[k.index]))
    return np.array(out)


def with_values(params, knobs, values):
    """``params`` with the knobs set to ``values`` (a new frozen dataclass)."""
    changes: dict = {}
    for k, v in zip(knobs, values):
        if k.index is None:
            changes[k.field] = float(v)
        else:
            cur = list(changes.get(k.field, getattr(params, k.field)))
            cur[k.index] = float(v)
            changes[k.field] = tuple(cur)
    return dataclasses.replace(params, **changes)


def aggregate(values) -> float:
    """A group's objective over the training set: the mean of the per-condition values plus the
    mean of their worst :data:`TAIL_SHARE` (at least one condition)."""
    v = np.sort(np.asarray(values, dtype=float))[::-1]
    k = max(1, int(math.ceil(TAIL_SHARE * len(v))))
    return float(np.mean(v) + np.mean(v[:k]))


@dataclass(frozen=True)
class TrainingSet:
    """The conditions a tune runs on: ``n`` seeds of ``split`` from its ``start``-th, on the path
    kinds of ``scenarios`` in turn, each ``duration`` [s] long, with the ``overrides`` (e.g.
    ``plant.engine=mujoco``) on every run."""

    scenarios: tuple[str, ...] = ("circle-disturbance", "lemniscate-disturbance", "square-mismatch")
    n: int = 12
    duration: float = 60.0
    split: str = "training"
    start: int = 0
    overrides: tuple[str, ...] = ()

    def __post_init__(self):
        from ssmm_pin.experiments.conditions import seeds

        if not self.scenarios or self.n < 1 or not self.duration > 0:
            raise ScenarioError(
                f"training set: needs scenarios, n >= 1 and duration > 0 (got {list(self.scenarios)}, "
                f"{self.n}, {self.duration})"
            )
        seeds(self.split, self.n, self.start)  # named error for a split or range that does not exist

    def conditions(self) -> list[tuple[str, list[str]]]:
        """``(scenario, overrides)`` of each condition, in a fixed order."""
        from ssmm_pin.experiments.conditions import seeds

        return [
            (
                self.scenarios[i % len(self.scenarios)],
                [*self.overrides, f"condition.seed={seed}", f'condition.split="{self.split}"'],
            )
            for i, seed in enumerate(seeds(self.split, self.n, self.start))
        ]

    def load(self, gains_overrides=()) -> list:
        """The conditions' scenarios (with the ``gains_overrides`` set)."""
        from ssmm_pin.experiments.scenario import load_scenario

        return [
            load_scenario(name, [*sets, *gains_overrides]).with_duration(self.duration)
            for name, sets in self.conditions()
        ]


def params_overrides(controller: str, params) -> list[str]:
    """The tunable fields of ``params`` as ``--set`` overrides of the section ``controller``."""
    out = []
    for f in sorted({k.field for k in KNOBS[controller]}):
        v = getattr(params, f)
        out.append(
            f"{controller}.{f}="
            + (f"[{', '.join(repr(float(x)) for x in v)}]" if isinstance(v, tuple) else repr(float(v)))
        )
    return out


_ROBOTS: dict = {}
_HOLDING: dict = {}


def run_condition(task: tuple) -> dict[str, float]:
    """One closed-loop run of the tuner: ``(controller, scenario, overrides, duration)``; its
    :data:`KEPT_METRICS`, or :data:`FAILED_OBJECTIVE` for a run that diverged (its base left the
    reference by :data:`ABORT_ERROR`) or failed (its ``status``: the solver failed too often, or
    the world went unstable). A bad scenario or a bug raises."""
    from ssmm_pin import load_robot
    from ssmm_pin.experiments.compare import controller_robot, scenario_controller
    from ssmm_pin.experiments.effort import holding_inputs
    from ssmm_pin.experiments.metrics import excess_effort
    from ssmm_pin.experiments.runner import run
    from ssmm_pin.experiments.scenario import load_scenario

    controller, name, overrides, duration = task
    scen = load_scenario(name, list(overrides)).with_duration(duration)
    if None not in _ROBOTS:
        _ROBOTS[None] = load_robot()
    robot = _ROBOTS[None]
    failed = dict.fromkeys(KEPT_METRICS, FAILED_OBJECTIVE)
    with tempfile.TemporaryDirectory() as tmp:
        model = controller_robot(scen, robot, Path(tmp))
        ctrl = scenario_controller(scen, EVALUATED_BY[controller], model)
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


@dataclass
class Evaluation:
    """One evaluated gain set: its group, every knob's value, the per-condition metrics' means and
    each group's objective (:func:`aggregate`)."""

    index: int
    group: str
    phase: str  # "start", "sobol", "nelder-mead", "neighbours", or "resumed"
    values: dict[str, float]
    metrics: dict[str, float]

    def objective(self) -> float:
        return self.metrics[f"objective_{self.group}"]


def summarize(per_condition: list[dict]) -> dict[str, float]:
    """An evaluation's record: each kept metric's mean over the conditions, and each group's
    objective (``objective_base``, ``objective_arm``)."""
    out = {k: float(np.mean([m[k] for m in per_condition])) for k in KEPT_METRICS}
    for group, metric in GROUP_OBJECTIVE.items():
        out[f"objective_{group}"] = aggregate([m[metric] for m in per_condition])
    return out


#: The settings an earlier tune's evaluations must share to be replayed (what the runs depend on).
REPLAY_KEYS = ("controller", "evaluated_in", "training", "world")
RECORD_COLUMNS = (*KEPT_METRICS, *(f"objective_{g}" for g in GROUP_OBJECTIVE))


class Evaluator:
    """Evaluates gain sets on the training set through an executor, memoized, counted against the
    budget, with a progress bar; with a ``folder``, each evaluation is appended to its
    ``history.csv`` as it ends, and the evaluations of an earlier tune with the same ``settings``
    found there are replayed instead of run (resume)."""

    def __init__(self, controller, training: TrainingSet, budget, executor, progress, folder=None, settings=None):
        from tqdm import tqdm

        self.controller, self.training, self.budget, self.executor = controller, training, budget, executor
        self.history: list[Evaluation] = []
        self.cache: dict[tuple, dict] = {}
        self.recorded: set[tuple] = set()
        self.rows: list[dict] = []  # history.csv: one row per evaluation
        self.replayed = 0
        self.folder = Path(folder) if folder is not None else None
        self.settings = json.loads(json.dumps(settings or {}))  # as progress.json reads back (lists, not tuples)
        self.names = [k.name for k in KNOBS[controller]]
        self.stored = self._read_stored() if self.folder is not None else {}
        if self.folder is not None:
            write_text_atomic(self.folder / "progress.json", json.dumps(self.settings, indent=2, sort_keys=True))
        self.bar = tqdm(total=budget, desc=f"tune {controller}", unit="eval", disable=not progress)

    def _read_stored(self) -> dict:
        """The evaluations of an earlier tune into the same folder of the same controller on the
        same training set (what a run's metrics depend on; the budget, seed and start may differ:
        a point evaluated there is the same point here)."""
        marker, table = self.folder / "progress.json", self.folder / "history.csv"
        if not (marker.is_file() and table.is_file()):
            return {}
        earlier = json.loads(marker.read_text())
        if any(earlier.get(k) != self.settings.get(k) for k in REPLAY_KEYS):
            return {}
        with table.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
        return {
            tuple(np.round([float(r[n]) for n in self.names], 12)): {c: float(r[c]) for c in RECORD_COLUMNS}
            for r in rows
        }

    def close(self):
        self.bar.close()

    @property
    def used(self) -> int:
        """Evaluations so far, replayed ones included (a memoized point is not counted again)."""
        return len(self.rows)

    def __call__(self, params_list, group: str, phase: str, knobs) -> list[dict]:
        keys = [tuple(np.round(values_of(p, KNOBS[self.controller]), 12)) for p in params_list]
        todo = []
        for k, p in dict(zip(keys, params_list)).items():
            if k in self.cache:
                continue
            if k in self.stored:
                self.replayed += 1
                self._done(k, self.stored[k], group, phase)
            else:
                todo.append((k, p))
        conditions = self.training.conditions()
        tasks = [
            (self.controller, name, (*sets, *params_overrides(self.controller, p)), self.training.duration)
            for _, p in todo
            for name, sets in conditions
        ]
        results: dict[int, list] = {}
        for i, metrics in self.executor.map(run_condition, tasks):
            j = i // len(conditions)
            results.setdefault(j, []).append(metrics)
            if len(results[j]) == len(conditions):  # the bar and the table move with each evaluation
                self._done(todo[j][0], summarize(results[j]), group, phase)
        for key, p in zip(keys, params_list):  # a point the other group evaluated is recorded for this one too
            if (key, group) not in self.recorded:
                self.recorded.add((key, group))
                values = dict(zip(self.names, values_of(p, KNOBS[self.controller])))
                self.history.append(Evaluation(len(self.history), group, phase, values, self.cache[key]))
        best = min((e.objective() for e in self.history if e.group == group), default=float("nan"))
        self.bar.set_postfix_str(f"{group}: best {best:.5g}")
        return [self.cache[k] for k in keys]

    def _done(self, key, record: dict, group: str, phase: str) -> None:
        self.cache[key] = record
        self.rows.append(
            {"evaluation": len(self.rows), "group": group, "phase": phase, **dict(zip(self.names, key)), **record}
        )
        self.bar.update(1)
        if self.folder is not None:  # with the earlier tune's rows not replayed (yet), so none is lost
            seen = {tuple(r[n] for n in self.names) for r in self.rows}
            rest = [
                {"evaluation": "", "group": "", "phase": "earlier", **dict(zip(self.names, k)), **v}
                for k, v in self.stored.items()
                if k not in seen
            ]
            write_history(self.rows + rest, self.names, self.folder / "history.csv")


def write_history(rows: list[dict], names: list[str], path: Path) -> None:
    """``history.csv``: one row per evaluation (its index, the group and phase that asked for it,
    every knob, the metrics' means over the training set and both groups' objectives)."""
    import io

    buf = io.StringIO()
    w = csv.writer(buf)
    cols = ["evaluation", "group", "phase", *names, *RECORD_COLUMNS]
    w.writerow(cols)
    for r in rows:
        w.writerow([r[c] for c in cols])
    write_text_atomic(path, buf.getvalue())


@dataclass
class Neighbour:
    """A ±20 % neighbour of the tuned gains: one knob changed by ``factor``."""

    knob: str
    factor: float
    objective: float
    change: float  # relative change of the group's objective against the tuned gains [-]


@dataclass
class TuneResult:
    """What :func:`tune` found: the gains, per group the objective at the start and at the end,
    the neighbours' check, every evaluation, and how the search was set."""

    controller: str
    params: object
    start: object
    objective: dict[str, float]
    start_objective: dict[str, float]
    neighbours: list[Neighbour]
    history: list[Evaluation]
    settings: dict
    rows: list[dict] = dataclasses.field(default_factory=list)  # history.csv, one row per evaluation

    def worst_neighbour(self) -> Neighbour:
        """The neighbour that improves most (most negative ``change``)."""
        return min(self.neighbours, key=lambda n: n.change)


def neighbours(controller, params, knobs, group, evaluator, step=NEIGHBOUR_STEP) -> tuple[float, list[Neighbour]]:
    """The group objective at ``params`` and at each of its ±``step`` one-knob neighbours."""
    x = values_of(params, knobs)
    cands = [params]
    labels = []
    for i, k in enumerate(knobs):
        for factor in (1 - step, 1 + step):
            xi = x.copy()
            xi[i] *= factor
            cands.append(with_values(params, knobs, xi))
            labels.append((k.name, factor))
    res = evaluator(cands, group, "neighbours", knobs)
    obj = f"objective_{group}"
    f0 = res[0][obj]
    return f0, [Neighbour(name, factor, r[obj], r[obj] / f0 - 1.0) for (name, factor), r in zip(labels, res[1:])]


def tune(
    controller: str,
    training: TrainingSet,
    *,
    budget: int = 150,
    seed: int = 0,
    n_init: int = 8,
    workers: int = 1,
    scheduler: str | None = None,
    dask_local: bool = False,
    start=None,
    folder: str | Path | None = None,
    progress: bool = True,
) -> TuneResult:
    """Tune ``controller``'s free gains (see the module docstring) on the ``training`` conditions
    with at most about ``budget`` evaluations (each: one run per condition).

    Args:
        controller: "pid" or "adrc" (evaluated in the R-NMPC).
        training: the conditions (:class:`TrainingSet`).
        budget: evaluations in all, shared by the groups in proportion to their knobs (the
            neighbours' check of the result is counted too).
        seed: seed of the Sobol points.
        n_init: Sobol points per group before Nelder-Mead.
        workers: processes running the evaluations' runs (local pool, or Dask workers).
        scheduler, dask_local: run on Dask (a scheduler's address, or a LocalCluster).
        start: the gains to start from (default: the training scenarios' own).
        folder: where ``history.csv`` grows during the tune; a tune of the same controller on the
            same training set into the same folder replays the evaluations found there (resume
            after an interrupt, or a larger budget).
    """
    from scipy.optimize import minimize
    from scipy.stats import qmc

    from ssmm_pin.experiments.executor import Executor

    knobs_all = tunable(controller)
    if budget < 1 or n_init < 0 or workers < 1:
        raise ScenarioError(f"tune: need budget >= 1, n_init >= 0, workers >= 1 (got {budget}, {n_init}, {workers})")
    first = training.load()[0]
    start = getattr(first, controller) if start is None else start
    params = start
    settings = {
        "controller": controller,
        "evaluated_in": EVALUATED_BY[controller],
        "training": dataclasses.asdict(training),
        "world": first.plant.engine,
        "budget": budget,
        "seed": seed,
        "n_init": n_init,
        "start": params_overrides(controller, start),
        "objective": {g: f"mean + worst-{TAIL_SHARE:.0%} mean of {m}" for g, m in GROUP_OBJECTIVE.items()},
        "neighbour_step": NEIGHBOUR_STEP,
    }
    executor = Executor(workers, scheduler, dask_local)
    evaluator = Evaluator(controller, training, budget, executor, progress, folder, settings)
    start_objective, objective, checks = {}, {}, []
    groups = [g for g in GROUP_OBJECTIVE if any(k.group == g for k in knobs_all)]
    try:
        for gi, group in enumerate(groups):
            knobs = tuple(k for k in knobs_all if k.group == group)
            left = budget - evaluator.used
            share = (
                left
                if gi == len(groups) - 1
                else int(round(left * len(knobs) / sum(1 for k in knobs_all if k.group in groups[gi:])))
            )
            stop_at = evaluator.used + share - 2 * len(knobs)  # keep the final neighbours' check within budget
            lo = np.log([k.low for k in knobs])
            hi = np.log([k.high for k in knobs])
            x_start = np.clip(np.log(values_of(params, knobs)), lo, hi)
            obj = f"objective_{group}"

            # The other groups' gains are those of ``base`` (tuned already, or the start's).
            def f(x, base=params, group=group, knobs=knobs, obj=obj, stop_at=stop_at):
                if evaluator.used >= stop_at:
                    raise _BudgetSpent
                return evaluator([with_values(base, knobs, np.exp(x))], group, "nelder-mead", knobs)[0][obj]

            points = [x_start]
            if n_init:
                sobol = qmc.Sobol(len(knobs), scramble=True, seed=seed + gi).random(n_init)
                points += list(lo + sobol * (hi - lo))
            first = evaluator([with_values(params, knobs, np.exp(x_start))], group, "start", knobs)
            res = first + evaluator([with_values(params, knobs, np.exp(x)) for x in points[1:]], group, "sobol", knobs)
            start_objective[group] = res[0][obj]
            best_x = points[int(np.argmin([r[obj] for r in res]))]
            while True:
                x0 = best_x
                simplex = [x0] + [x0 + np.where(np.arange(len(x0)) == i, np.log(1.3), 0.0) for i in range(len(x0))]
                simplex = np.clip(np.array(simplex), lo, hi)
                try:
                    minimize(
                        f,
                        x0,
                        method="Nelder-Mead",
                        bounds=list(zip(lo, hi)),
                        options={
                            "initial_simplex": simplex,
                            "xatol": 0.01,
                            "fatol": 1e-4 * abs(f(x0)),
                            "maxfev": 10_000,
                        },
                    )
                except _BudgetSpent:
                    pass
                group_hist = [e for e in evaluator.history if e.group == group]
                best_ev = min(group_hist, key=Evaluation.objective)
                best_x = np.log([best_ev.values[k.name] for k in knobs])
                params = with_values(params, knobs, np.exp(best_x))
                f0, near = neighbours(controller, params, knobs, group, evaluator)
                better = [n for n in near if n.objective < f0 * (1 - 1e-3)]
                if not better or evaluator.used >= stop_at:
                    break
                n_best = min(better, key=lambda n: n.objective)
                i = [k.name for k in knobs].index(n_best.knob)
                best_x = best_x.copy()
                best_x[i] += math.log(n_best.factor)
            objective[group] = f0
            checks += near
    finally:
        evaluator.close()
        executor.close()
    settings = {
        **settings,
        "evaluations": evaluator.used,
        "replayed": evaluator.replayed,
        "date": datetime.date.today().isoformat(),
    }
    return TuneResult(
        controller, params, start, objective, start_objective, checks, evaluator.history, settings, evaluator.rows
    )


class _BudgetSpent(Exception):
    """The group's share of the evaluations is used up (ends its Nelder-Mead)."""


def gains_toml(result: TuneResult) -> str:
    """The tuned gains as a gains file (``[pid]`` or ``[adrc]``, and ``[tune]``: how)."""
    import tomli_w

    table = {k.field: getattr(result.params, k.field) for k in KNOBS[result.controller]}
    info = {
        **result.settings,
        "objective_start": result.start_objective,
        "objective_tuned": result.objective,
        "worst_neighbour_change": result.worst_neighbour().change if result.neighbours else 0.0,
    }
    t = result.settings["training"]
    head = (
        f"# {result.controller} gains from `ssmm-pin tune` ({result.settings['date']}) on the {result.settings['world']} "
        f"world: per group, the {result.settings['objective']['base'].split(' of ')[0]} of J = C_track + w C_var over "
        f"{t['n']} random {t['split']} conditions of {t['duration']:g} s (path kinds of {', '.join(t['scenarios'])}).\n"
        "# Use them with `--gains FILE` (run, compare, sweep, reproduce_paper.py).\n"
    )
    return head + tomli_w.dumps(
        {result.controller: {k: list(v) if isinstance(v, tuple) else v for k, v in table.items()}, "tune": info}
    )


def write_tune_folder(result: TuneResult, out: Path) -> Path:
    """``gains.toml``, ``history.csv`` (and the ``progress.json`` it resumes with),
    ``neighbours.md`` and ``tuning.png`` in ``out`` (written to a temporary folder, then renamed
    into place)."""
    from ssmm_pin.files import atomic_folder
    from ssmm_pin.viz.figures import tuning_figure

    settings = {k: v for k, v in result.settings.items() if k not in ("evaluations", "replayed", "date")}
    with atomic_folder(out) as tmp:
        (tmp / "gains.toml").write_text(gains_toml(result))
        write_history(result.rows, [k.name for k in KNOBS[result.controller]], tmp / "history.csv")
        (tmp / "progress.json").write_text(json.dumps(settings, indent=2, sort_keys=True))
        (tmp / "neighbours.md").write_text(neighbours_markdown(result))
        tuning_figure(result, tmp / "tuning.png")
    return Path(out)


def neighbours_markdown(result: TuneResult) -> str:
    """The tuned gains and their ±20 % check as a Markdown table."""
    knobs = {k.name: k for k in KNOBS[result.controller]}
    lines = [
        f"# {result.controller}: tuned gains and their ±{NEIGHBOUR_STEP:.0%} neighbours",
        "",
        f"Objective per group ({result.settings['objective']['base'].split(' of ')[0]} of J over "
        f"{result.settings['training']['n']} {result.settings['training']['split']} conditions, "
        f"{result.settings['world']} world): "
        + ", ".join(
            f"{g}: {result.start_objective[g]:.5g} (start) -> {result.objective[g]:.5g} (tuned)"
            for g in result.objective
        ),
        "",
        "| knob | unit | start | tuned | objective change at -20 % | at +20 % |",
        "|---|---|---|---|---|---|",
    ]
    start = dict(zip(knobs, values_of(result.start, knobs.values())))
    tuned = dict(zip(knobs, values_of(result.params, knobs.values())))
    by = {(n.knob, n.factor < 1): n for n in result.neighbours}
    for name, k in knobs.items():
        lo, hi = by.get((name, True)), by.get((name, False))
        lines.append(
            f"| {name} | {k.unit} | {start[name]:.4g} | {tuned[name]:.4g} | {lo.change:+.2%} | {hi.change:+.2%} |"
            if lo and hi
            else f"| {name} | {k.unit} | {start[name]:.4g} | {tuned[name]:.4g} | - | - |"
        )
    lines.append("")
    return "\n".join(lines)
