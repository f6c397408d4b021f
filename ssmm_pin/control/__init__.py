"""Controllers sharing one contract: PID, NMPC, ADRC compensation, R-NMPC."""

from __future__ import annotations

from ssmm_pin.control.adrc import AdrcCompensator, AdrcParams, RobustNmpcController, fal
from ssmm_pin.control.base import Command, Controller, tracking_errors
from ssmm_pin.control.nmpc import NmpcController, NmpcParams
from ssmm_pin.control.pid import PidController, PidGains

CONTROLLERS = ("pid", "nmpc", "rnmpc")


def make_controller(
    name: str,
    robot,
    period: float = 0.05,
    *,
    pid: PidGains | None = None,
    adrc: AdrcParams | None = None,
    **nmpc_options,
) -> Controller:
    """Build a controller by name for the robot model it predicts with: ``pid`` gains for "pid"
    (default :class:`PidGains`' tuned ones), ``nmpc_options`` (:class:`NmpcParams` fields) for
    "nmpc" and "rnmpc", ``adrc`` for "rnmpc" (default :class:`AdrcParams`' tuned ones).

    Raises:
        ControllerError: unknown name (lists the valid ones).
    """
    from ssmm_pin.errors import ControllerError

    if name == "pid":
        return PidController(robot, pid or PidGains(), period=period)
    if name == "nmpc":
        return NmpcController(robot, NmpcParams(dt=period, **nmpc_options))
    if name == "rnmpc":
        return RobustNmpcController(robot, NmpcParams(dt=period, **nmpc_options), adrc or AdrcParams())
    raise ControllerError(f"unknown controller '{name}' (valid: {', '.join(CONTROLLERS)})")


__all__ = [
    "CONTROLLERS",
    "AdrcCompensator",
    "AdrcParams",
    "Command",
    "Controller",
    "NmpcController",
    "NmpcParams",
    "PidController",
    "PidGains",
    "RobustNmpcController",
    "fal",
    "make_controller",
    "tracking_errors",
]
