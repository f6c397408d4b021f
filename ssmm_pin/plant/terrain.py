"""Terrain: a friction map mu(x, y) made of named patches on a uniform ground."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ssmm_pin.errors import ScenarioError

#: Friction coefficients of named surfaces (dimensionless), typical tyre-on-ground values.
SURFACES: dict[str, float] = {
    "asphalt": 0.9,
    "dry_soil": 0.7,
    "gravel": 0.6,
    "wet_grass": 0.4,
    "mud": 0.25,
    "ice": 0.1,
}


@dataclass(frozen=True)
class Patch:
    """A rectangle of ground with its own friction.

    Attributes:
        name: label of the patch (shown in figures and the 3D view).
        surface: a key of :data:`SURFACES`, or ``"custom"`` with ``mu`` given.
        center: (x, y) of the rectangle's centre [m].
        size: (length along x, width along y) [m].
        mu: friction coefficient; taken from ``surface`` unless ``surface == "custom"``.
    """

    name: str
    surface: str
    center: tuple[float, float]
    size: tuple[float, float]
    mu: float = float("nan")

    def __post_init__(self):
        if self.surface == "custom":
            if not (np.isfinite(self.mu) and self.mu > 0):
                raise ScenarioError(f"patch '{self.name}': a custom surface needs mu > 0, got {self.mu}")
        elif self.surface in SURFACES:
            object.__setattr__(self, "mu", SURFACES[self.surface])
        else:
            raise ScenarioError(
                f"patch '{self.name}': unknown surface '{self.surface}' (valid: {sorted(SURFACES) + ['custom']})"
            )
        if len(self.center) != 2 or len(self.size) != 2 or min(self.size) <= 0:
            raise ScenarioError(f"patch '{self.name}': center needs (x, y) and size two lengths > 0 m")
        object.__setattr__(self, "center", tuple(float(c) for c in self.center))
        object.__setattr__(self, "size", tuple(float(s) for s in self.size))

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether the points (x, y) [m] lie on the patch."""
        return (np.abs(np.asarray(x) - self.center[0]) <= self.size[0] / 2) & (
            np.abs(np.asarray(y) - self.center[1]) <= self.size[1] / 2
        )


@dataclass(frozen=True)
class Terrain:
    """Uniform ground of friction ``mu`` with patches on top (a later patch wins where they overlap)."""

    mu: float = SURFACES["dry_soil"]
    patches: tuple[Patch, ...] = field(default_factory=tuple)

    def __post_init__(self):
        if not (np.isfinite(self.mu) and self.mu > 0):
            raise ScenarioError(f"terrain: mu must be > 0, got {self.mu}")

    def mu_at(self, x, y) -> np.ndarray:
        """Friction coefficient at the points (x, y) [m]."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        mu = np.full(np.broadcast(x, y).shape, self.mu)
        for patch in self.patches:
            mu = np.where(patch.contains(x, y), patch.mu, mu)
        return mu
