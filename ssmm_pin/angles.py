"""Angles: the one wrapping rule."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["wrap_angle"]


def wrap_angle(angle: ArrayLike):
    """``angle`` [rad] wrapped into (-pi, pi] as ``arctan2(sin, cos)`` (element-wise)."""
    return np.arctan2(np.sin(angle), np.cos(angle))
