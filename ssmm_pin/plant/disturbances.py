"""The paper's speed disturbances (section 6.2), applied to the base as slip.

The ground carries the base by an extra velocity: ``dv`` [m/s] along the heading and ``domega``
[rad/s] about the vertical. Instants are fractions of the run, so they scale with its length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ssmm_pin.errors import ScenarioError


@dataclass(frozen=True)
class SpeedDisturbance:
    """Piecewise-constant slip velocities.

    Attributes:
        enabled: apply the disturbance at all.
        linear_levels: linear slip [m/s]; level k holds from ``linear_times[k]`` of the run
            (the paper: [0, 0.1, 0.25, 0.35, 0.45], a step every 20 %).
        linear_times: fraction of the run where each level starts: 0 first, increasing, below 1;
            empty (default) is the paper's even spacing, level k from ``k / len(levels)``.
        angular_amplitude: angular slip [rad/s] (the paper: 0.3).
        angular_start: fraction of the run where the angular step starts (the paper: 0.6).
        angular_end: fraction of the run where it ends (1.0: held to the end).
    """

    enabled: bool = True
    linear_levels: tuple[float, ...] = (0.0, 0.1, 0.25, 0.35, 0.45)
    linear_times: tuple[float, ...] = ()
    angular_amplitude: float = 0.3
    angular_start: float = 0.6
    angular_end: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "linear_levels", tuple(float(v) for v in self.linear_levels))
        if not self.linear_levels:
            raise ScenarioError("disturbance.linear_levels: needs at least one level [m/s]")
        object.__setattr__(self, "linear_times", tuple(float(v) for v in self.linear_times))
        times = self.linear_times
        if times and (
            len(times) != len(self.linear_levels)
            or times[0] != 0.0
            or any(b <= a for a, b in zip(times, times[1:]))
            or times[-1] >= 1.0
        ):
            raise ScenarioError(
                f"disturbance.linear_times: needs one start per level ({len(self.linear_levels)}), the first 0, "
                f"increasing and below 1 (fractions of the run), got {list(times)}; empty: even spacing"
            )
        if not (0.0 <= self.angular_start <= self.angular_end <= 1.0):
            raise ScenarioError(
                f"disturbance: need 0 <= angular_start ({self.angular_start}) <= angular_end "
                f"({self.angular_end}) <= 1 (fractions of the run)"
            )

    def at(self, t: float, duration: float) -> tuple[float, float]:
        """``(dv [m/s], domega [rad/s])`` at time ``t`` [s] of a run of ``duration`` [s].

        Returns:
            ``(dv, domega)``; zeros when the disturbance is off.
        """
        if not self.enabled:
            return 0.0, 0.0
        frac = t / duration
        if self.linear_times:
            k = int(np.searchsorted(self.linear_times, frac + 1e-9, side="right")) - 1
        else:
            k = min(int(np.floor(frac * len(self.linear_levels) + 1e-9)), len(self.linear_levels) - 1)
        dv = self.linear_levels[max(k, 0)]
        on = frac >= self.angular_start - 1e-12 and (self.angular_end >= 1.0 or frac < self.angular_end - 1e-12)
        return float(dv), float(self.angular_amplitude if on else 0.0)

    def starts(self) -> np.ndarray:
        """Fraction of the run where each linear level starts.

        Returns:
            The fractions [-], one per linear level.
        """
        n = len(self.linear_levels)
        return np.array(self.linear_times) if self.linear_times else np.arange(n) / n

    def step_times(self, duration: float) -> list[float]:
        """Instants [s] where a level changes (for figures).

        Returns:
            The instants [s], increasing; empty when the disturbance is off.
        """
        if not self.enabled:
            return []
        times = [duration * float(f) for f in self.starts()[1:]]
        times.append(duration * self.angular_start)
        if self.angular_end < 1.0:
            times.append(duration * self.angular_end)
        return sorted(set(times))
