"""What a sweep runs: its :class:`SweepSpec` and the points it makes (a grid of ``--vary``
ranges, or random draws in them), each with a stable run id."""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass, field

import numpy as np

from ssmm_pin.errors import ScenarioError


def parse_vary(text: str) -> tuple[str, tuple[float, float, int]]:
    """``KEY=LO:HI:N`` -> (key, (lo, hi, n)).

    Raises:
        ScenarioError: a malformed range.
    """
    try:
        key, rng = text.split("=", 1)
        lo, hi, n = rng.split(":")
        lo_f, hi_f, n_i = float(lo), float(hi), int(n)
    except ValueError:
        raise ScenarioError(
            f"--vary {text!r}: expected KEY=LO:HI:N, e.g. disturbance.angular_amplitude=0:0.3:4"
        ) from None
    if n_i < 1:
        raise ScenarioError(f"--vary {text!r}: N must be >= 1")
    return key.strip(), (lo_f, hi_f, n_i)


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep.

    Attributes:
        scenario: a shipped scenario name or a TOML path.
        controllers: controller names.
        vary: key -> (lo, hi, n).
        samples: random draws per controller instead of the grid (None: grid).
        seed: seed of the random draws.
        duration: run length [s] (None: the scenario's).
        overrides: fixed ``KEY=VALUE`` overrides applied to every run.
        arm: the arm every run mounts (a name or URDF path, as ``load_robot(arm=...)``; None:
            the paper's 3R arm).
    """

    scenario: str
    controllers: tuple[str, ...]
    vary: dict = field(default_factory=dict)
    samples: int | None = None
    seed: int = 0
    duration: float | None = None
    overrides: tuple[str, ...] = ()
    arm: str | None = None

    def __post_init__(self):
        if self.samples is not None and self.samples < 1:
            raise ScenarioError(f"sweep: --samples needs >= 1 draws, got {self.samples}")
        if not self.controllers:
            raise ScenarioError("sweep: give at least one controller")

    def _combinations(self, keys: list[str]) -> list[tuple[float, ...]]:
        """The varied values of each point, per controller: the grid, or the random draws."""
        if self.samples is None:
            axes = [np.linspace(lo, hi, n) if n > 1 else np.array([lo]) for lo, hi, n in (self.vary[k] for k in keys)]
            # to 15 significant digits: linspace's round-off (0.6000000000000001) is no value of its own
            return [tuple(float(f"{v:.15g}") for v in c) for c in itertools.product(*axes)]
        rng = np.random.default_rng(self.seed)
        return [tuple(float(rng.uniform(*self.vary[k][:2])) for k in keys) for _ in range(self.samples)]

    def points(self) -> list[dict]:
        """Every point of the sweep, in a fixed order, each with a stable ``run_id``."""
        keys = sorted(self.vary)
        combos = self._combinations(keys)
        pts = []
        for ctrl in self.controllers:
            for combo in combos:
                values = dict(zip(keys, combo))
                ident_parts = [ctrl, values, self.scenario, self.duration, list(self.overrides)]
                if self.arm is not None:  # the paper's arm keeps the run ids it always had
                    ident_parts.append(self.arm)
                ident = json.dumps(ident_parts, sort_keys=True)
                pts.append(
                    {"run_id": hashlib.sha256(ident.encode()).hexdigest()[:12], "controller": ctrl, "values": values}
                )
        return pts

    def as_dict(self) -> dict:
        """The spec as ``sweep.json`` records it."""
        return {
            "scenario": self.scenario,
            "controllers": list(self.controllers),
            "vary": self.vary,
            "samples": self.samples,
            "seed": self.seed,
            "duration": self.duration,
            "overrides": list(self.overrides),
            **({"arm": self.arm} if self.arm is not None else {}),  # the paper's arm: as sweeps always recorded it
        }
