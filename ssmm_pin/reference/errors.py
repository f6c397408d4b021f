"""Tracking errors of the base against its reference, shared by the controllers and the metrics."""

from __future__ import annotations

import numpy as np

from ssmm_pin.angles import wrap_angle


def base_errors(
    x: np.ndarray | float,
    y: np.ndarray | float,
    yaw: np.ndarray | float,
    rx: np.ndarray | float,
    ry: np.ndarray | float,
    ryaw: np.ndarray | float,
) -> np.ndarray:
    """Rows ``[e_yaw, e_along, e_cross]`` (reference minus robot)."""
    dx, dy = rx - x, ry - y
    c, s = np.cos(ryaw), np.sin(ryaw)
    e_yaw = wrap_angle(ryaw - yaw)
    return np.column_stack([e_yaw, c * dx + s * dy, -s * dx + c * dy])
