"""The wheel drives' torque-speed curve."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Sequence


def drive_torque(command: Sequence[float], speed: Sequence[float], rated: float, top: float) -> list[float]:
    """What a wheel drive delivers [N m] of its ``command`` at the wheel's ``speed`` [rad/s]: all of
    it up to the ``rated`` speed, then linearly less, nothing at the ``top`` speed, when it drives
    the wheel faster (braking and reversing always get all of it). Without such a curve a wheel
    that leaves the ground spins up without bound under a torque meant to move the robot.

    Plain floats: it runs at every drive update (``MujocoParams.drive_period``), where numpy's
    ufuncs on four values cost more than the arithmetic.
    """
    span = top - rated
    return [
        c * min(1.0, max(0.0, (top - abs(w)) / span)) if c * w > 0 else c for c, w in zip(list(command), list(speed))
    ]
