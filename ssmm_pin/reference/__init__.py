"""References: base paths (circle, lemniscate, square), trajectories from outside (a CSV file,
waypoints; :mod:`ssmm_pin.reference.trajectory`) and the arm square through Pinocchio IK."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ssmm_pin.reference.arm import ArmReference, ArmSquare, arm_reach, shoulder_position, solve_ik
from ssmm_pin.reference.paths import (
    ArmReferenceLike,
    BaseReference,
    Circle,
    Lemniscate,
    ReferenceLike,
    SquarePath,
)
from ssmm_pin.reference.trajectory import ArmTrajectory, Trajectory, check_feasible, read_csv, waypoints_trajectory


@dataclass(frozen=True)
class ReferenceSamples(BaseReference):
    """The whole-body reference at instants (what :meth:`Reference.sample` returns): the base's
    fields of :class:`~ssmm_pin.reference.paths.BaseReference` (``t`` [s], ``x, y`` [m], ``yaw`` [rad], ``v`` [m/s], ``w``
    [rad/s], ``s`` [m], each of shape (n,)) and the arm's.

    Attributes:
        arm: the arm's joint references [rad], shape (n, n_arm).
    """

    arm: np.ndarray


@dataclass(frozen=True)
class Reference:
    """The whole-body reference of a run: a base path and the arm's joint references.

    ``sample(t)`` returns them at the instants ``t`` as :class:`ReferenceSamples` (one row per
    instant): ``x, y, yaw, v, w, s`` of the base and ``arm`` (joint angles [rad], shape (n, n_arm)).

    Attributes:
        path: the base's (a shipped path, a :class:`Trajectory`, or yours: :class:`ReferenceLike`).
        arm: the arm's (:class:`ArmReference`, :class:`ArmTrajectory`, or yours: :class:`ArmReferenceLike`).
    """

    path: ReferenceLike
    arm: ArmReferenceLike

    def sample(self, t: ArrayLike) -> ReferenceSamples:
        """The reference at the instants ``t`` [s].

        Args:
            t: the instants [s], a number or an array of them.

        Returns:
            The base's and the arm's references at each instant, one row per instant.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        b = self.path.sample(t)
        return ReferenceSamples(t=t, x=b.x, y=b.y, yaw=b.yaw, v=b.v, w=b.w, s=b.s, arm=self.arm.angles(t))


__all__ = [
    "ArmReference",
    "ArmReferenceLike",
    "ArmSquare",
    "ArmTrajectory",
    "BaseReference",
    "Circle",
    "Lemniscate",
    "Reference",
    "ReferenceLike",
    "ReferenceSamples",
    "SquarePath",
    "Trajectory",
    "check_feasible",
    "read_csv",
    "waypoints_trajectory",
    "arm_reach",
    "shoulder_position",
    "solve_ik",
]
