"""Controllers sharing one contract: PID, NMPC, ADRC compensation, R-NMPC."""

from ssmm_pin.control.base import Command, Controller, tracking_errors
from ssmm_pin.control.pid import PidController, PidGains

__all__ = ["Command", "Controller", "PidController", "PidGains", "tracking_errors"]
