"""The conditions a tune runs on (:class:`TrainingSet`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ssmm_pin.errors import ScenarioError


@dataclass(frozen=True)
class TrainingSet:
    """The conditions a tune runs on: ``n`` seeds of ``split`` from its ``start``-th, on the path
    kinds of ``scenarios`` in turn, each ``duration`` [s] long, with the ``overrides`` (e.g.
    ``plant.engine=mujoco``) on every run, on the robot with ``arm`` (a name or URDF path as
    ``load_robot(arm=...)`` takes; None: the paper's 3R arm)."""

    scenarios: tuple[str, ...] = ("circle-disturbance", "lemniscate-disturbance", "square-mismatch")
    n: int = 12
    duration: float = 60.0
    split: str = "training"
    start: int = 0
    overrides: tuple[str, ...] = ()
    arm: str | None = None

    def __post_init__(self):
        from ssmm_pin.scenarios.conditions import seeds

        if not self.scenarios or self.n < 1 or not self.duration > 0:
            raise ScenarioError(
                f"training set: needs scenarios, n >= 1 and duration > 0 (got {list(self.scenarios)}, "
                f"{self.n}, {self.duration})"
            )
        seeds(self.split, self.n, self.start)  # named error for a split or range that does not exist

    def as_dict(self) -> dict:
        """The training set as a tune records it (``progress.json``, the gains file): TOML has no
        null, so the paper's arm is a record without ``arm``, as earlier tunes wrote it."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    def conditions(self) -> list[tuple[str, list[str]]]:
        """``(scenario, overrides)`` of each condition, in a fixed order."""
        from ssmm_pin.scenarios.conditions import seeds

        return [
            (
                self.scenarios[i % len(self.scenarios)],
                [*self.overrides, f"condition.seed={seed}", f'condition.split="{self.split}"'],
            )
            for i, seed in enumerate(seeds(self.split, self.n, self.start))
        ]

    def load(self, gains_overrides=()) -> list:
        """The conditions' scenarios (with the ``gains_overrides`` set)."""
        from ssmm_pin.scenarios.scenario import load_scenario

        return [
            load_scenario(name, [*sets, *gains_overrides]).with_duration(self.duration)
            for name, sets in self.conditions()
        ]
