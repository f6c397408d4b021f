"""Scenarios, the closed-loop runner, metrics, reports."""

from ssmm_pin.experiments.metrics import compute_metrics
from ssmm_pin.experiments.result import Result
from ssmm_pin.experiments.runner import build_plant, run
from ssmm_pin.experiments.scenario import Scenario, available_scenarios, load_scenario

__all__ = ["Result", "Scenario", "available_scenarios", "build_plant", "compute_metrics", "load_scenario", "run"]
