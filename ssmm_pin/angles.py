"""Angles: the one wrapping rule."""

from __future__ import annotations

from typing import overload

import numpy as np

__all__ = ["wrap_angle"]


@overload
def wrap_angle(angle: float) -> float: ...
@overload
def wrap_angle(angle: np.ndarray) -> np.ndarray: ...
def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """``angle`` [rad] wrapped into (-pi, pi] as ``arctan2(sin, cos)`` (element-wise).

    Returns:
        The wrapped angle [rad], a number for a number, else an array of ``angle``'s shape.
    """
    return np.arctan2(np.sin(angle), np.cos(angle))
