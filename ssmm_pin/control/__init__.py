"""Controllers sharing one contract: PID, NMPC, ADRC compensation, R-NMPC, offset-free NMPC."""

from __future__ import annotations

from ssmm_pin.control.adrc import AdrcCompensator, AdrcParams, RobustNmpcController, fal
from ssmm_pin.control.base import Command, Controller, StepStats, tracking_errors
from ssmm_pin.control.nmpc import NmpcController, NmpcParams
from ssmm_pin.control.offset_free import InputDisturbanceObserver, OffsetFreeNmpc, OffsetFreeParams
from ssmm_pin.control.pid import PidController, PidGains

#: ``control.disturbance_model``: "none" (the plain NMPC) or "input" (offset-free, as "ofnmpc").
DISTURBANCE_MODELS = ("none", "input")
CONTROLLERS = ("pid", "nmpc", "rnmpc", "ofnmpc")
#: The controllers built on the NMPC, each with its own weights.
MPCS = ("nmpc", "rnmpc", "ofnmpc")


def make_controller(
    name: str,
    robot,
    period: float = 0.05,
    *,
    pid: PidGains | None = None,
    adrc: AdrcParams | None = None,
    offset_free: OffsetFreeParams | None = None,
    model_values: dict | None = None,
    disturbance_model: str = "none",
    **nmpc_options,
) -> Controller:
    """Build a controller by name for the robot model it predicts with: ``pid`` gains for "pid"
    (default :class:`PidGains`' tuned ones), ``nmpc_options`` (:class:`NmpcParams` fields) for
    "nmpc", "rnmpc" and "ofnmpc", ``adrc`` for "rnmpc" (default :class:`AdrcParams`' tuned ones),
    ``offset_free`` for "ofnmpc" (the observer's gains, default :class:`OffsetFreeParams`);
    ``model_values``: entries of the prediction model's ``theta`` to predict with (e.g. an
    identified model; the NMPC's and the ADRC's nominal model); ``disturbance_model`` "input"
    makes "nmpc" the offset-free one.

    Raises:
        ControllerError: unknown name (lists the valid ones).
    """
    from ssmm_pin.errors import ControllerError

    if name == "pid":
        return PidController(robot, pid or PidGains(), period=period)
    if disturbance_model not in DISTURBANCE_MODELS:
        raise ControllerError(
            f"control.disturbance_model: unknown '{disturbance_model}' (valid: {', '.join(DISTURBANCE_MODELS)})"
        )
    nmpc = NmpcParams(dt=period, **nmpc_options)
    if name == "ofnmpc" or (name == "nmpc" and disturbance_model == "input"):
        return OffsetFreeNmpc(robot, nmpc, offset_free or OffsetFreeParams(), model_values=model_values)
    if name == "nmpc":
        return NmpcController(robot, nmpc, model_values=model_values)
    if name == "rnmpc":
        return RobustNmpcController(robot, nmpc, adrc or AdrcParams(), model_values=model_values)
    raise ControllerError(f"unknown controller '{name}' (valid: {', '.join(CONTROLLERS)})")


__all__ = [
    "CONTROLLERS",
    "DISTURBANCE_MODELS",
    "MPCS",
    "InputDisturbanceObserver",
    "OffsetFreeNmpc",
    "OffsetFreeParams",
    "AdrcCompensator",
    "AdrcParams",
    "Command",
    "Controller",
    "NmpcController",
    "NmpcParams",
    "PidController",
    "PidGains",
    "RobustNmpcController",
    "StepStats",
    "fal",
    "make_controller",
    "tracking_errors",
]
