"""Base reference paths (section 6): circle, lemniscate, square.

Each path gives, at time ``t`` [s], the base reference: position (x, y) [m], unwrapped heading
yaw [rad], forward speed v [m/s], yaw rate w [rad/s], and the travelled distance s [m] (the
paper's output ``int v_b``). Speeds and yaw rates come from the path's derivatives ("inverse
kinematics to generate rotational and translational speed").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from ssmm_pin.errors import TrajectoryError


@dataclass(frozen=True)
class BaseReference:
    """Base reference samples (arrays of the same length)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    w: np.ndarray
    s: np.ndarray


@runtime_checkable
class ReferenceLike(Protocol):
    """What a base reference is to the controllers and the runner: ``sample(t)`` at an array of
    instants [s] returns a :class:`BaseReference` of the same length, whose fields are the
    positions ``x, y`` [m], the heading ``yaw`` [rad], the forward speed ``v`` [m/s], the yaw rate
    ``w`` [rad/s] and the travelled distance ``s`` [m]. :class:`Circle`, :class:`Lemniscate`,
    :class:`SquarePath` and :class:`~ssmm_pin.reference.trajectory.Trajectory` are ones; so is
    any object of yours with that method."""

    def sample(self, t: np.ndarray) -> BaseReference:
        """The base reference at the instants ``t`` [s].

        Returns:
            The base reference, one entry per instant.
        """
        ...


@runtime_checkable
class ArmReferenceLike(Protocol):
    """What an arm reference is: ``angles(t)`` at an array of instants [s] returns the joint
    references [rad], shape (len(t), n_arm) (:class:`~ssmm_pin.reference.ArmReference`,
    :class:`~ssmm_pin.reference.trajectory.ArmTrajectory`)."""

    def angles(self, t: ArrayLike) -> np.ndarray:
        """The joint references at the instants ``t`` [s].

        Returns:
            The joint references [rad], shape (len(t), n_arm).
        """
        ...


def _from_derivatives(
    t: np.ndarray, x: np.ndarray, y: np.ndarray, dx: np.ndarray, dy: np.ndarray, ddx: np.ndarray, ddy: np.ndarray
) -> BaseReference:
    v = np.hypot(dx, dy)
    yaw = np.unwrap(np.arctan2(dy, dx))
    w = np.where(v > 1e-9, (dx * ddy - dy * ddx) / np.maximum(v, 1e-9) ** 2, 0.0)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))]) if len(t) > 1 else np.zeros_like(t)
    return BaseReference(t=t, x=x, y=y, yaw=yaw, v=v, w=w, s=s)


@dataclass(frozen=True)
class Circle:
    """Circle of ``radius`` [m] driven counter-clockwise at ``speed`` [m/s], starting at the
    origin heading +x (centre at (0, radius))."""

    radius: float = 15.0
    speed: float = 0.5

    def __post_init__(self) -> None:
        if self.radius <= 0 or self.speed <= 0:
            raise TrajectoryError(f"circle: radius ({self.radius} m) and speed ({self.speed} m/s) must be > 0")

    def sample(self, t: np.ndarray) -> BaseReference:
        """The base reference at the instants ``t`` [s] (:meth:`ReferenceLike.sample`).

        Returns:
            The base reference, one entry per instant.
        """
        t = np.asarray(t, dtype=float)
        w = self.speed / self.radius
        th = w * t
        return BaseReference(
            t=t,
            x=self.radius * np.sin(th),
            y=self.radius * (1 - np.cos(th)),
            yaw=th,
            v=np.full_like(t, self.speed),
            w=np.full_like(t, w),
            s=self.speed * t,
        )


@dataclass(frozen=True)
class Lemniscate:
    """Lemniscate of Gerono ``x = L/2 sin(phi)``, ``y = W/2 sin(2 phi)``: ``length`` [m] along x,
    ``width`` [m] along y, one loop every ``period`` [s], starting at the origin."""

    length: float = 30.0
    width: float = 15.0
    period: float = 190.0

    def __post_init__(self) -> None:
        if min(self.length, self.width, self.period) <= 0:
            raise TrajectoryError("lemniscate: length, width [m] and period [s] must be > 0")

    def sample(self, t: np.ndarray) -> BaseReference:
        """The base reference at the instants ``t`` [s] (:meth:`ReferenceLike.sample`).

        Returns:
            The base reference, one entry per instant.
        """
        t = np.asarray(t, dtype=float)
        a, b, k = self.length / 2, self.width / 2, 2 * np.pi / self.period
        ph = k * t
        x, y = a * np.sin(ph), b * np.sin(2 * ph)
        dx, dy = a * k * np.cos(ph), 2 * b * k * np.cos(2 * ph)
        ddx, ddy = -a * k * k * np.sin(ph), -4 * b * k * k * np.sin(2 * ph)
        return _from_derivatives(t, x, y, dx, dy, ddx, ddy)


@dataclass(frozen=True)
class SquarePath:
    """Square of ``side`` [m] driven counter-clockwise at ``speed`` [m/s]; at each corner the base
    stops and turns in place by 90 deg in ``turn_time`` [s] (smooth cosine profile)."""

    side: float = 20.0
    speed: float = 0.5
    turn_time: float = 6.0

    def __post_init__(self) -> None:
        if min(self.side, self.speed, self.turn_time) <= 0:
            raise TrajectoryError("square: side [m], speed [m/s] and turn_time [s] must be > 0")

    def sample(self, t: np.ndarray) -> BaseReference:
        """The base reference at the instants ``t`` [s] (:meth:`ReferenceLike.sample`).

        Returns:
            The base reference, one entry per instant.
        """
        t = np.asarray(t, dtype=float)
        t_edge = self.side / self.speed
        cycle = t_edge + self.turn_time
        n = np.floor(t / cycle)
        tau = t - n * cycle
        corner = np.mod(n, 4).astype(int)
        dirs = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=float)
        starts = np.cumsum(np.vstack([[0, 0], dirs[:3] * self.side]), axis=0)
        moving = tau < t_edge
        d = np.where(moving, self.speed * tau, self.side)
        x = starts[corner, 0] + dirs[corner, 0] * d
        y = starts[corner, 1] + dirs[corner, 1] * d
        frac = np.clip((tau - t_edge) / self.turn_time, 0, 1)
        yaw = (n + 0.5 * (1 - np.cos(np.pi * frac))) * (np.pi / 2)
        w = np.where(moving, 0.0, (np.pi / 2) * 0.5 * np.pi / self.turn_time * np.sin(np.pi * frac))
        v = np.where(moving, self.speed, 0.0)
        s = self.speed * (n * t_edge + np.minimum(tau, t_edge))
        return BaseReference(t=t, x=x, y=y, yaw=yaw, v=v, w=w, s=s)
