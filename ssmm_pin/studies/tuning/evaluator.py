"""Gain sets evaluated on the training set (:class:`Evaluator`): memoized, counted against the
budget, recorded in ``history.csv`` as they end and replayed from it on a resumed tune."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ssmm_pin.files import mark_output, read_csv, refuse_foreign, write_csv, write_text_atomic
from ssmm_pin.studies.tuning.knobs import evaluated_by, params_overrides, tunable, values_of
from ssmm_pin.studies.tuning.objective import GROUP_OBJECTIVE, KEPT_METRICS, run_condition, summarize
from ssmm_pin.studies.tuning.training import TrainingSet

if TYPE_CHECKING:
    from collections.abc import Sequence

    from ssmm_pin.studies.pool import Executor
    from ssmm_pin.studies.tuning.knobs import GainSet, Knob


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


#: The settings an earlier tune's evaluations must share to be replayed (what the runs depend on).
REPLAY_KEYS = ("controller", "evaluated_in", "training", "world")
RECORD_COLUMNS = (*KEPT_METRICS, *(f"objective_{g}" for g in GROUP_OBJECTIVE))


def resumes(folder: str | Path, controller: str, training: TrainingSet, world: str) -> bool:
    """Whether a tune of ``controller`` on ``training`` in ``world`` into ``folder`` replays the
    evaluations there: a tune folder whose ``progress.json`` has the same :data:`REPLAY_KEYS`."""
    marker = Path(folder) / "progress.json"
    if not marker.is_file():
        return False
    now = {"controller": controller, "evaluated_in": evaluated_by(controller), "training": training.as_dict()}
    try:
        earlier = json.loads(marker.read_text())
    except (OSError, ValueError):  # unreadable: another tune's, for all we know
        return False
    now = json.loads(json.dumps({**now, "world": world}))
    return isinstance(earlier, dict) and all(earlier.get(k) == now.get(k) for k in REPLAY_KEYS)


class Evaluator:
    """Evaluates gain sets on the training set through an executor, memoized, counted against the
    budget, with a progress bar; with a ``folder``, each evaluation is appended to its
    ``history.csv`` as it ends, and the evaluations of an earlier tune with the same ``settings``
    found there are replayed instead of run (resume)."""

    def __init__(
        self,
        controller: str,
        training: TrainingSet,
        budget: int,
        executor: Executor,
        progress: bool,
        folder: str | Path | None = None,
        settings: dict | None = None,
    ):
        from tqdm import tqdm

        self.controller, self.training, self.budget, self.executor = controller, training, budget, executor
        self.history: list[Evaluation] = []
        self.cache: dict[tuple, dict] = {}
        self.recorded: set[tuple] = set()
        self.rows: list[dict] = []  # history.csv: one row per evaluation
        self.replayed = 0
        self.folder = Path(folder) if folder is not None else None
        self.settings = json.loads(json.dumps(settings or {}))  # as progress.json reads back (lists, not tuples)
        self.names = [k.name for k in tunable(controller)]
        self.stored = self._read_stored() if self.folder is not None else {}
        if self.folder is not None:
            refuse_foreign(self.folder)
            self.folder.mkdir(parents=True, exist_ok=True)
            mark_output(self.folder, "tune")
            write_text_atomic(self.folder / "progress.json", json.dumps(self.settings, indent=2, sort_keys=True))
        self.bar = tqdm(total=budget, desc=f"tune {controller}", unit="eval", disable=not progress)

    def _read_stored(self) -> dict:
        """The evaluations of an earlier tune into the same folder of the same controller on the
        same training set (what a run's metrics depend on; the budget, seed and start may differ:
        a point evaluated there is the same point here)."""
        assert self.folder is not None
        marker, table = self.folder / "progress.json", self.folder / "history.csv"
        if not (marker.is_file() and table.is_file()):
            return {}
        earlier = json.loads(marker.read_text())
        if any(earlier.get(k) != self.settings.get(k) for k in REPLAY_KEYS):
            return {}
        rows = read_csv(table)
        return {
            tuple(np.round([float(r[n]) for n in self.names], 12)): {c: float(r[c]) for c in RECORD_COLUMNS}
            for r in rows
        }

    def close(self) -> None:
        self.bar.close()

    @property
    def used(self) -> int:
        """Evaluations so far, replayed ones included (a memoized point is not counted again)."""
        return len(self.rows)

    def __call__(self, params_list: Sequence[GainSet], group: str, phase: str, knobs: Sequence[Knob]) -> list[dict]:
        keys = [tuple(np.round(values_of(p, tunable(self.controller)), 12)) for p in params_list]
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
            (
                self.controller,
                name,
                (*sets, *params_overrides(self.controller, p)),
                self.training.duration,
                self.training.arm,
            )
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
                values = dict(zip(self.names, values_of(p, tunable(self.controller))))
                self.history.append(Evaluation(len(self.history), group, phase, values, self.cache[key]))
        best = min((e.objective() for e in self.history if e.group == group), default=float("nan"))
        self.bar.set_postfix_str(f"{group}: best {best:.5g}")
        return [self.cache[k] for k in keys]

    def _done(self, key: tuple, record: dict, group: str, phase: str) -> None:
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
    write_csv(path, rows, ["evaluation", "group", "phase", *names, *RECORD_COLUMNS])
