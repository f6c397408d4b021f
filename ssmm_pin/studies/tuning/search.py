"""The search (see :mod:`ssmm_pin.studies.tuning`): per channel group, the start gains and
scrambled-Sobol points, bounded Nelder-Mead from the best, then the ±20 % one-knob neighbours of
the result; if one is better, Nelder-Mead restarts from it, while the group's budget lasts."""

from __future__ import annotations

import datetime
import math
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ssmm_pin.errors import ScenarioError
from ssmm_pin.studies.pool import Executor
from ssmm_pin.studies.tuning.evaluator import Evaluation, Evaluator
from ssmm_pin.studies.tuning.knobs import (
    default_budget,
    evaluated_by,
    params_overrides,
    sections,
    start_gains,
    tunable,
    values_of,
    with_values,
)
from ssmm_pin.studies.tuning.objective import GROUP_OBJECTIVE, TAIL_SHARE
from ssmm_pin.studies.tuning.result import Neighbour, TuneResult
from ssmm_pin.studies.tuning.training import TrainingSet

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from ssmm_pin.studies.tuning.knobs import GainSet, Knob

#: Relative change of each knob in the local-optimality check (:func:`neighbours`).
NEIGHBOUR_STEP = 0.2


def neighbours(
    controller: str,
    params: GainSet,
    knobs: Sequence[Knob],
    group: str,
    evaluator: Evaluator,
    step: float = NEIGHBOUR_STEP,
) -> tuple[float, list[Neighbour]]:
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
    budget: int | None = None,
    seed: int = 0,
    n_init: int = 8,
    workers: int = 1,
    scheduler: str | None = None,
    dask_local: bool = False,
    start: GainSet | object | None = None,
    folder: str | Path | None = None,
    progress: bool = True,
) -> TuneResult:
    """Tune ``controller``'s free gains (see :mod:`ssmm_pin.studies.tuning`) on the
    ``training`` conditions with at most about ``budget`` evaluations (each: one run per condition).

    Args:
        controller: "pid", "adrc" (evaluated in the R-NMPC), "offset_free" (the observer of the
            offset-free NMPC, evaluated in it), or an MPC, "nmpc", "rnmpc" (with the ADRC's
            gains) or "ofnmpc" (with the observer's): its weights (:data:`KNOBS`).
        training: the conditions (:class:`TrainingSet`).
        budget: evaluations in all, shared by the groups in proportion to their knobs (the
            neighbours' check of the result is counted too); default
            :func:`~ssmm_pin.studies.tuning.knobs.default_budget` (200, or 20 per knob).
        seed: seed of the Sobol points.
        n_init: Sobol points per group before Nelder-Mead.
        workers: processes running the evaluations' runs (local pool, or Dask workers).
        scheduler, dask_local: run on Dask (a scheduler's address, or a LocalCluster).
        start: the gain set to start from (section -> dataclass, or the one dataclass of a
            controller whose knobs are in one section; default: the training scenarios' own).
        folder: where ``history.csv`` grows during the tune; a tune of the same controller on the
            same training set into the same folder replays the evaluations found there (resume
            after an interrupt, or a larger budget).

    Returns:
        The tune's result, with the gains, the objectives at the start and the end per group, the
        neighbours' check and the history of evaluations.

    Raises:
        ScenarioError: a budget, ``n_init`` or ``workers`` out of range, or a ``start`` that is not
            a gain set of the controller's sections.
    """
    knobs_all = tunable(controller)
    budget = default_budget(controller) if budget is None else budget
    if budget < 1 or n_init < 0 or workers < 1:
        raise ScenarioError(f"tune: need budget >= 1, n_init >= 0, workers >= 1 (got {budget}, {n_init}, {workers})")
    if training.arm is not None:  # a bad arm is an error before any run; its URDF is composed once, here
        from ssmm_pin.model import load_robot

        load_robot(arm=training.arm)
    first = training.load()[0]
    if start is None:
        start = start_gains(controller, first)
    elif not isinstance(start, dict):
        names = sections(knobs_all)
        if len(names) != 1:
            raise ScenarioError(f"tune {controller}: start needs a gain set of the sections {names}, got {start!r}")
        start = {names[0]: start}
    settings = _settings(controller, training, first.plant.engine, budget, seed, n_init, start)
    executor = Executor(workers, scheduler, dask_local)
    evaluator = Evaluator(controller, training, budget, executor, progress, folder, settings)
    params, start_objective, objective, checks = start, {}, {}, []
    groups = [g for g in GROUP_OBJECTIVE if any(k.group == g for k in knobs_all)]
    try:
        for gi, group in enumerate(groups):
            knobs = tuple(k for k in knobs_all if k.group == group)
            share = _group_share(budget - evaluator.used, knobs, knobs_all, groups, gi)
            stop_at = evaluator.used + share - 2 * len(knobs)  # keep the final neighbours' check within budget
            params, start_objective[group], objective[group], near = _tune_group(
                controller, params, knobs, group, evaluator, stop_at, seed + gi, n_init
            )
            checks += near
    except BaseException:  # an interrupt (or an error) stops the workers at once: no run is waited for
        executor.stop()
        raise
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


def _settings(
    controller: str, training: TrainingSet, world: str, budget: int, seed: int, n_init: int, start: GainSet
) -> dict:
    """How the tune is set (recorded in ``progress.json`` and the gains file)."""
    return {
        "controller": controller,
        "evaluated_in": evaluated_by(controller),
        "training": training.as_dict(),
        "world": world,
        "budget": budget,
        "seed": seed,
        "n_init": n_init,
        "start": params_overrides(controller, start),
        "objective": {g: f"mean + worst-{TAIL_SHARE:.0%} mean of {m}" for g, m in GROUP_OBJECTIVE.items()},
        "neighbour_step": NEIGHBOUR_STEP,
    }


def _group_share(left: int, knobs: Sequence[Knob], knobs_all: Sequence[Knob], groups: list[str], gi: int) -> int:
    """The evaluations of group ``gi`` out of the ``left`` ones: in proportion to its knobs among
    those of the groups still to tune; the last group takes the rest."""
    if gi == len(groups) - 1:
        return left
    return int(round(left * len(knobs) / sum(1 for k in knobs_all if k.group in groups[gi:])))


def _tune_group(
    controller: str,
    params: GainSet,
    knobs: Sequence[Knob],
    group: str,
    evaluator: Evaluator,
    stop_at: int,
    sobol_seed: int,
    n_init: int,
):
    """Search the knobs of one ``group`` from ``params`` (the other groups' gains stay as they are
    there) until the neighbours' check passes or ``stop_at`` evaluations are used. Returns the
    gains, the group's objective at the start and at the end, and the neighbours' check."""
    from scipy.stats import qmc

    lo = np.log([k.low for k in knobs])
    hi = np.log([k.high for k in knobs])
    x_start = np.clip(np.log(values_of(params, knobs)), lo, hi)
    obj = f"objective_{group}"
    base = params  # Nelder-Mead moves this group's knobs of the gains it started from

    def f(x: np.ndarray) -> float:
        if evaluator.used >= stop_at:
            raise _BudgetSpent
        return evaluator([with_values(base, knobs, np.exp(x))], group, "nelder-mead", knobs)[0][obj]

    points = [x_start]
    if n_init:
        with warnings.catch_warnings():  # scipy's note that only 2^m points keep Sobol's balance:
            # these are start points of a local search, any number of them is a valid choice
            warnings.filterwarnings("ignore", message="The balance properties of Sobol", category=UserWarning)
            sobol = qmc.Sobol(len(knobs), scramble=True, seed=sobol_seed).random(n_init)
        points += list(lo + sobol * (hi - lo))
    first = evaluator([with_values(params, knobs, np.exp(x_start))], group, "start", knobs)
    res = first + evaluator([with_values(params, knobs, np.exp(x)) for x in points[1:]], group, "sobol", knobs)
    start_objective = res[0][obj]
    best_x = points[int(np.argmin([r[obj] for r in res]))]
    while True:
        _nelder_mead(f, best_x, lo, hi)
        best_ev = min((e for e in evaluator.history if e.group == group), key=Evaluation.objective)
        best_x = np.log([best_ev.values[k.name] for k in knobs])
        params = with_values(params, knobs, np.exp(best_x))
        f0, near = neighbours(controller, params, knobs, group, evaluator)
        better = [n for n in near if n.objective < f0 * (1 - 1e-3)]
        if not better or evaluator.used >= stop_at:
            return params, start_objective, f0, near
        n_best = min(better, key=lambda n: n.objective)
        i = [k.name for k in knobs].index(n_best.knob)
        best_x = best_x.copy()
        best_x[i] += math.log(n_best.factor)


def _nelder_mead(f: Callable[[np.ndarray], float], x0: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """scipy's bounded Nelder-Mead on ``f`` from ``x0`` (a simplex of +30 % steps), until it
    converges or the group's budget is spent (the evaluator keeps every point it tried)."""
    from scipy.optimize import minimize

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


class _BudgetSpent(Exception):
    """The group's share of the evaluations is used up (ends its Nelder-Mead)."""
