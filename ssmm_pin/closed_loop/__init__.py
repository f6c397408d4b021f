"""The closed loop: the runner, its record (a run folder), its metrics and the controllers a
scenario names."""

from ssmm_pin.closed_loop.metrics import compute_metrics
from ssmm_pin.closed_loop.result import Result
from ssmm_pin.closed_loop.runner import build_plant, run

__all__ = ["Result", "build_plant", "compute_metrics", "run"]
