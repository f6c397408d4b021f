"""A plant that is the controller's nominal model: no slip, no contact limits, no mismatch.

Used to check a controller against the model it believes (e.g. NMPC tracking on its own model).
It implements the :class:`~ssmm_pin.plant.world.World` contract the runner uses.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ssmm_pin.plant.world import Measurement

if TYPE_CHECKING:
    from ssmm_pin.dynamics.prediction import NominalModel


class NominalPlant:
    """Advances a :class:`~ssmm_pin.dynamics.prediction.NominalModel` by its own step."""

    def __init__(self, model: NominalModel, duration: float):
        self.model = model
        self.robot = model.robot
        self.duration = float(duration)
        self.control_period = model.params.dt
        self.reset(self.robot.configuration())

    def reset(self, q0: np.ndarray, v0: np.ndarray | None = None) -> Measurement:
        """Put the model at ``q0`` with velocity ``v0`` (default at rest) at t = 0.

        Returns:
            The measurement at t = 0.
        """
        self.t = 0.0
        v0 = np.zeros(self.robot.nv) if v0 is None else np.asarray(v0, dtype=float)
        self.x = self.model.state(np.asarray(q0, dtype=float), v0)
        return self.measure()

    def measure(self) -> Measurement:
        """The measurement at the current instant.

        Returns:
            The measurement (copies of the state).
        """
        nq = self.robot.nq
        return Measurement(t=self.t, q=self.x[:nq].copy(), v=self.x[nq:].copy())

    def advance(self, u: np.ndarray) -> Measurement:
        """Hold ``u`` for one control period: one step of the nominal model.

        Returns:
            The measurement at the end of the period.
        """
        self.x = self.model.simulate(self.x, np.asarray(u, dtype=float))
        self.t += self.control_period
        return self.measure()

    def record(self) -> dict[str, np.ndarray]:
        """No slip and no terrain in the nominal model.

        Returns:
            ``slip`` zeros (2,) and ``mu`` NaN (4,).
        """
        return {"slip": np.zeros(2), "mu": np.full(4, np.nan)}

    def model_files(self) -> dict[str, str]:
        """Nothing beyond the scenario: the controller's own model.

        Returns:
            An empty dict.
        """
        return {}

    def describe(self) -> dict:
        """``engine`` "nominal-model", no disturbance steps, no generated C.

        Returns:
            The description, TOML- and JSON-able.
        """
        return {"engine": "nominal-model", "disturbance_step_times": [], "codegen": False}
