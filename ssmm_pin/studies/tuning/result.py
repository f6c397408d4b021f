"""What a tune found (:class:`TuneResult`) and its neighbours' check (:class:`Neighbour`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ssmm_pin.studies.tuning.evaluator import Evaluation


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
    params: dict  # the tuned gain set: scenario section -> its dataclass (knobs.GainSet)
    start: dict
    objective: dict[str, float]
    start_objective: dict[str, float]
    neighbours: list[Neighbour]
    history: list[Evaluation]
    settings: dict
    rows: list[dict] = dataclasses.field(default_factory=list)  # history.csv, one row per evaluation

    def worst_neighbour(self) -> Neighbour:
        """The neighbour that improves most (most negative ``change``)."""
        return min(self.neighbours, key=lambda n: n.change)
