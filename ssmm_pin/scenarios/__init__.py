"""The scenario: its schema (sections, the drawn conditions, the shipped gains files) and the
shipped scenario, gains and model files beside it."""

from ssmm_pin.scenarios.scenario import Scenario, available_scenarios, load_scenario

__all__ = ["Scenario", "available_scenarios", "load_scenario"]
