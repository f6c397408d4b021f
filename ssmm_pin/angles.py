"""Angles: the one wrapping rule."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["wrap_angle"]


def wrap_angle(angle: ArrayLike):
    """``angle`` [rad] wrapped into (-pi, pi] as ``arctan2(sin, cos)`` (element-wise)."""
    return np.arctan2(np.sin(angle), np.cos(angle))
