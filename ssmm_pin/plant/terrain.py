"""Terrain: a friction map mu(x, y) made of named patches on a uniform ground, and its heights.

The ground is flat unless ``rough_amplitude > 0``: then its height is a smooth random field
(a sum of plane waves, seeded), which only the MuJoCo world simulates (the Pinocchio plant's
wheel law is planar and refuses it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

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

    def __post_init__(self) -> None:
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
        """Whether the points (x, y) [m] lie on the patch.

        Returns:
            A boolean array, of the points' shape.
        """
        return (np.abs(np.asarray(x) - self.center[0]) <= self.size[0] / 2) & (
            np.abs(np.asarray(y) - self.center[1]) <= self.size[1] / 2
        )


#: Plane waves summed into the rough terrain's height field.
ROUGH_WAVES = 24


@dataclass(frozen=True)
class Terrain:
    """Uniform ground of friction ``mu`` with patches on top (a later patch wins where they overlap).

    Attributes:
        mu: friction coefficient of the ground outside the patches.
        patches: the friction patches.
        rough_amplitude: RMS height of the rough terrain [m]; 0 is flat ground (default).
        rough_wavelength: the bumps' typical wavelength [m] (each wave's is drawn in 0.6-1.4x it).
        rough_seed: seed of the waves' directions, wavelengths and phases.
    """

    mu: float = SURFACES["dry_soil"]
    patches: tuple[Patch, ...] = field(default_factory=tuple)
    rough_amplitude: float = 0.0
    rough_wavelength: float = 2.0
    rough_seed: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mu) and self.mu > 0):
            raise ScenarioError(f"terrain.mu: must be a finite number > 0, got {self.mu}")
        if not (0.0 <= self.rough_amplitude <= 0.1):
            raise ScenarioError(
                f"terrain.rough_amplitude: needs 0 (flat) to 0.1 m RMS (the wheel radius is 0.1 m), "
                f"got {self.rough_amplitude}"
            )
        if not (0.3 <= self.rough_wavelength <= 50.0):
            raise ScenarioError(f"terrain.rough_wavelength: needs 0.3 to 50 m, got {self.rough_wavelength}")

    @property
    def rough_cell(self) -> float:
        """Grid spacing of the sampled heights [m], a tenth of the wavelength within 5-25 cm."""
        return float(np.clip(self.rough_wavelength / 10, 0.05, 0.25))

    def height(self, x: ArrayLike, y: ArrayLike) -> np.ndarray:
        """Ground height at the points (x, y) [m]: 0 on flat ground; else ``rough_amplitude``
        times a sum of :data:`ROUGH_WAVES` unit plane waves scaled to unit RMS.

        Returns:
            The heights [m], of the points' shape.
        """
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        h = np.zeros(np.broadcast(x, y).shape)
        if self.rough_amplitude == 0:
            return h
        rng = np.random.default_rng(self.rough_seed)
        angle = rng.uniform(0, 2 * np.pi, ROUGH_WAVES)
        k = 2 * np.pi / (self.rough_wavelength * rng.uniform(0.6, 1.4, ROUGH_WAVES))
        phase = rng.uniform(0, 2 * np.pi, ROUGH_WAVES)
        for a, kk, ph in zip(angle, k, phase):
            h += np.sin(kk * (np.cos(a) * x + np.sin(a) * y) + ph)
        return self.rough_amplitude * np.sqrt(2.0 / ROUGH_WAVES) * h

    def mu_at(self, x: ArrayLike, y: ArrayLike) -> np.ndarray:
        """Friction coefficient at the points (x, y) [m].

        Returns:
            The coefficients [-], of the points' shape (the last patch that holds a point, else
            ``mu``).
        """
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        mu = np.full(np.broadcast(x, y).shape, self.mu)
        for patch in self.patches:
            mu = np.where(patch.contains(x, y), patch.mu, mu)
        return mu
