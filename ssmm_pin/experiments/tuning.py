"""One tuning procedure for the baselines' free gains: the PID's and the ADRC compensator's.

**Objective.** The paper's total cost with Table 2's weights (:mod:`ssmm_pin.experiments.metrics`),
per channel group: the base gains minimise ``C_tot_b``, the arm gains ``C_tot_a`` (the loops are
separate, and a sum would be ~300 parts base to 1 part arm), each summed over the **nominal**
versions of the given scenarios: the test's path, arm square, terrain and duration, with the
disturbance and the mismatch off (:func:`nominal_scenario`). The tests themselves are never
tuned on. The NMPC's weights are the paper's (Table 2) and not tuned.

**Search space.** The knobs of :data:`KNOBS`, each in its stated box, searched in log space.

**Optimiser**, per group (base first, then the arm with the tuned base gains): the start gains
and ``n_init`` scrambled-Sobol points of the box (``seed``), then scipy's bounded Nelder-Mead
from the best of them; then the ±20 % neighbours of the result, one knob at a time
(:func:`neighbours`): if one is better, Nelder-Mead restarts from it, while the group's share of
the ``budget`` (closed-loop evaluations) lasts. The runs are deterministic, so is the result
for a given seed.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ssmm_pin.control import AdrcParams, PidGains
from ssmm_pin.errors import ScenarioError

#: Relative change of each knob in the local-optimality check (:func:`neighbours`).
NEIGHBOUR_STEP = 0.2
#: Group -> the metric its knobs minimise.
GROUP_OBJECTIVE = {"base": "C_tot_b", "arm": "C_tot_a"}
#: Metrics summed over the nominal scenarios and kept per evaluation.
KEPT_METRICS = ("C_tot_b", "C_tot_a", "C_zeta_b", "C_u_b", "C_zeta_a", "C_u_a", "solver_failures")
#: Objective of a run that fails or goes non-finite (larger than any real run's).
FAILED_OBJECTIVE = 1e12
#: A run whose base leaves the reference by more than this is stopped and counts as failed [m]
#: (a diverging loop would otherwise cost minutes of failed solves; the shipped controllers stay
#: within 0.3 m on the nominal tests).
ABORT_ERROR = 2.0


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
#: The gains dataclass of each tunable controller and the closed loop that evaluates it.
GAINS_CLASS = {"pid": PidGains, "adrc": AdrcParams}
EVALUATED_BY = {"pid": "pid", "adrc": "rnmpc"}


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


def nominal_scenario(scenario):
    """The nominal case of a test: same path, arm square, terrain, timing and duration; no
    disturbance, no model mismatch."""
    return dataclasses.replace(
        scenario,
        name=f"{scenario.name}-nominal",
        description=f"nominal case of {scenario.name} (no disturbance, no mismatch)",
        disturbance=dataclasses.replace(scenario.disturbance, enabled=False),
        mismatch=dataclasses.replace(scenario.mismatch, enabled=False),
    )


_ROBOT = None


def evaluate(controller: str, params, scenarios) -> dict[str, float]:
    """Closed-loop runs of ``controller`` with the gains ``params`` on each scenario (as given:
    pass nominal ones), their :data:`KEPT_METRICS` summed; a failed run counts
    :data:`FAILED_OBJECTIVE`."""
    global _ROBOT
    from ssmm_pin import load_robot
    from ssmm_pin.experiments.compare import scenario_controller
    from ssmm_pin.experiments.runner import run

    if _ROBOT is None:
        _ROBOT = load_robot()
    total = dict.fromkeys(KEPT_METRICS, 0.0)
    for scen in scenarios:
        scen = dataclasses.replace(scen, **{controller: params})
        try:
            ctrl = scenario_controller(scen, EVALUATED_BY[controller], _ROBOT)
            metrics = run(scen, ctrl, _ROBOT, progress=False, abort_error=ABORT_ERROR).metrics
        except Exception:  # a diverging closed loop (e.g. an unstable gain) is a bad point, not an error  # noqa: BLE001
            metrics = {}
        for key in KEPT_METRICS:
            value = float(metrics.get(key, FAILED_OBJECTIVE))
            total[key] += value if math.isfinite(value) else FAILED_OBJECTIVE
    return total


@dataclass
class Evaluation:
    """One evaluated gain set: its group, the group's knob values and the summed metrics."""

    index: int
    group: str
    phase: str  # "start", "sobol", "nelder-mead", "neighbours"
    values: dict[str, float]
    metrics: dict[str, float]

    def objective(self) -> float:
        return self.metrics[GROUP_OBJECTIVE[self.group]]


class Evaluator:
    """Evaluates gain sets (in a process pool when ``workers > 1``), memoized, recorded, counted
    against the budget, with a progress bar."""

    def __init__(self, controller, scenarios, budget, workers, progress):
        from tqdm import tqdm

        self.controller, self.scenarios, self.budget = controller, list(scenarios), budget
        self.pool = ProcessPoolExecutor(workers) if workers > 1 else None
        self.history: list[Evaluation] = []
        self.cache: dict[tuple, dict] = {}
        self.recorded: set[tuple] = set()
        self.evaluations = 0
        self.bar = tqdm(total=budget, desc=f"tune {controller}", unit="eval", disable=not progress)

    def close(self):
        self.bar.close()
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)

    @property
    def used(self) -> int:
        """Closed-loop evaluations so far (a memoized point is not evaluated again)."""
        return self.evaluations

    def __call__(self, params_list, group: str, phase: str, knobs) -> list[dict]:
        keys = [tuple(np.round(values_of(p, KNOBS[self.controller]), 12)) for p in params_list]  # every knob
        todo = [(k, p) for k, p in dict(zip(keys, params_list)).items() if k not in self.cache]
        if self.pool is None or len(todo) < 2:
            results = (evaluate(self.controller, p, self.scenarios) for _, p in todo)
        else:
            results = (
                f.result() for f in [self.pool.submit(evaluate, self.controller, p, self.scenarios) for _, p in todo]
            )
        for (key, _), metrics in zip(todo, results):  # the bar moves with each evaluation
            self.cache[key] = metrics
            self.evaluations += 1
            self.bar.update(1)
        for key, p in zip(keys, params_list):  # a point the other group evaluated is recorded for this one too
            if (key, group) not in self.recorded:
                self.recorded.add((key, group))
                values = dict(zip([k.name for k in knobs], values_of(p, knobs)))
                self.history.append(Evaluation(len(self.history), group, phase, values, self.cache[key]))
        best = min((e.objective() for e in self.history if e.group == group), default=float("nan"))
        self.bar.set_postfix_str(f"{group}: best {GROUP_OBJECTIVE[group]} {best:.5g}")
        return [self.cache[k] for k in keys]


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
    obj = GROUP_OBJECTIVE[group]
    f0 = res[0][obj]
    return f0, [Neighbour(name, factor, r[obj], r[obj] / f0 - 1.0) for (name, factor), r in zip(labels, res[1:])]


def tune(
    controller: str,
    scenarios,
    *,
    budget: int = 150,
    seed: int = 0,
    n_init: int = 8,
    workers: int = 1,
    start=None,
    progress: bool = True,
) -> TuneResult:
    """Tune ``controller``'s free gains (see the module docstring) on the nominal versions of
    ``scenarios`` with at most about ``budget`` closed-loop evaluations (each: one run per
    scenario).

    Args:
        controller: "pid" or "adrc" (evaluated in the R-NMPC).
        scenarios: the tests whose nominal cases make the objective.
        budget: closed-loop evaluations in all, shared by the groups in proportion to their knobs
            (the neighbours' check of the result is counted too).
        seed: seed of the Sobol points.
        n_init: Sobol points per group before Nelder-Mead.
        workers: processes evaluating the Sobol points and the neighbours in parallel.
        start: the gains to start from (default: the shipped ones).
    """
    from scipy.optimize import minimize
    from scipy.stats import qmc

    knobs_all = tunable(controller)
    if budget < 1 or n_init < 0 or workers < 1:
        raise ScenarioError(f"tune: need budget >= 1, n_init >= 0, workers >= 1 (got {budget}, {n_init}, {workers})")
    scenarios = [nominal_scenario(s) for s in scenarios]
    if not scenarios:
        raise ScenarioError("tune: give at least one scenario")
    start = GAINS_CLASS[controller]() if start is None else start
    params = start
    evaluator = Evaluator(controller, scenarios, budget, workers, progress)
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
            obj = GROUP_OBJECTIVE[group]

            # The other groups' gains are those of ``base`` (tuned already, or the start's).
            def f(x, base=params, group=group, knobs=knobs, obj=obj, stop_at=stop_at):
                if evaluator.used >= stop_at:
                    raise _BudgetSpent
                return evaluator([with_values(base, knobs, np.exp(x))], group, "nelder-mead", knobs)[0][obj]

            points = [x_start]
            if n_init:
                sobol = qmc.Sobol(len(knobs), scramble=True, seed=seed + gi).random(n_init)
                points += list(lo + sobol * (hi - lo))
            res = evaluator([with_values(params, knobs, np.exp(x)) for x in points], group, "sobol", knobs)
            next(e for e in evaluator.history if e.group == group).phase = "start"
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
    settings = {
        "controller": controller,
        "evaluated_in": EVALUATED_BY[controller],
        "scenarios": [s.name for s in scenarios],
        "budget": budget,
        "seed": seed,
        "n_init": n_init,
        "evaluations": evaluator.used,
        "objective": {g: GROUP_OBJECTIVE[g] for g in groups},
        "neighbour_step": NEIGHBOUR_STEP,
        "date": datetime.date.today().isoformat(),
    }
    return TuneResult(controller, params, start, objective, start_objective, checks, evaluator.history, settings)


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
    head = (
        f"# {result.controller} gains from `ssmm-pin tune` ({result.settings['date']}): minimise "
        + ", ".join(f"{v} ({g} gains)" for g, v in result.settings["objective"].items())
        + " summed over the nominal "
        + ", ".join(result.settings["scenarios"])
        + ".\n"
        "# Use them with `--gains FILE` (run, compare, sweep, reproduce_paper.py).\n"
    )
    return head + tomli_w.dumps(
        {result.controller: {k: list(v) if isinstance(v, tuple) else v for k, v in table.items()}, "tune": info}
    )


def write_tune_folder(result: TuneResult, out: Path) -> Path:
    """``gains.toml``, ``history.csv``, ``neighbours.md`` and ``tuning.png`` in ``out``
    (written to a temporary folder, then renamed into place)."""
    import csv

    from ssmm_pin.files import atomic_folder
    from ssmm_pin.viz.figures import tuning_figure

    with atomic_folder(out) as tmp:
        (tmp / "gains.toml").write_text(gains_toml(result))
        names = [k.name for k in KNOBS[result.controller]]
        with (tmp / "history.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["evaluation", "group", "phase", *names, *KEPT_METRICS])
            for e in result.history:
                w.writerow(
                    [
                        e.index,
                        e.group,
                        e.phase,
                        *[e.values.get(n, "") for n in names],
                        *[e.metrics[m] for m in KEPT_METRICS],
                    ]
                )
        (tmp / "neighbours.md").write_text(neighbours_markdown(result))
        tuning_figure(result, tmp / "tuning.png")
    return Path(out)


def neighbours_markdown(result: TuneResult) -> str:
    """The tuned gains and their ±20 % check as a Markdown table."""
    knobs = {k.name: k for k in KNOBS[result.controller]}
    lines = [
        f"# {result.controller}: tuned gains and their ±{NEIGHBOUR_STEP:.0%} neighbours",
        "",
        f"Objective per group on the nominal {', '.join(result.settings['scenarios'])}: "
        + ", ".join(
            f"{g}: {GROUP_OBJECTIVE[g]} {result.start_objective[g]:.5g} (start) -> {result.objective[g]:.5g} (tuned)"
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
