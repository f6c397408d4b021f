"""Offset-free NMPC: an input-disturbance estimate inside the prediction.

The prediction model is driven by ``u + d`` (:mod:`ssmm_pin.dynamics.prediction`: the input
offset ``d`` per input, ``tau_b``, ``F_b`` and the arm torques, is part of ``theta``, so it is
data: no new code). :class:`InputDisturbanceObserver` estimates ``d`` from the prediction model's
own one-step error, and the NMPC predicts with the estimate held constant over its horizon:

    r_k = v_k - F_v(x_{k-1}, u_{k-1}, d_{k-1})        (the last step's velocity residual)
    d_k = d_{k-1} + L G_k^+ r_k,   G_k = dF_v/du at (x_{k-1}, u_{k-1}, d_{k-1})

``G^+`` is the least-squares inverse of the step's input sensitivity (the RTI's compiled
``B_k``): the input offset that best explains the residual; ``L`` (per channel group, in (0, 1])
filters it. This is the fixed-gain (steady-state) form of a Kalman filter on the state augmented
with a random-walk input disturbance, whose measurement is the state itself: with the full
state measured, the state part of the estimate is the measurement and only the disturbance part
remains, with one gain per input. We chose it over the ESO's estimate fed into the prediction:
the ESO estimates a total disturbance in its own channel coordinates (heading plus cross-track,
along-track) against the ADRC's diagonal input gains ``b0`` and a nominal state that it
resynchronizes, which is not the prediction model's error; and over a full EKF because the
measured state leaves the covariance recursion nothing to weigh, while its per-step Jacobians
and Riccati update would cost what this reads from the RTI's compiled functions for free.

Why it is offset-free: at a steady state the residual is zero, so the model with the estimate
reproduces the measured motion, and the NMPC's plan tracks the reference on the model that does
(Pannocchia and Rawlings 2003; Maeder, Borrelli and Morari 2009).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ssmm_pin.control.base import Command, check_gains
from ssmm_pin.control.nmpc import NmpcController, NmpcParams, NmpcStats
from ssmm_pin.errors import ControllerError

if TYPE_CHECKING:
    from ssmm_pin.model.robot import Robot
    from ssmm_pin.plant.simulator import Measurement
    from ssmm_pin.reference import Reference


@dataclass(frozen=True)
class OffsetFreeParams:
    """Gains of the input-disturbance observer (:class:`InputDisturbanceObserver`).

    Attributes:
        gain: ``L`` per channel group (base inputs tau_b and F_b, arm torques): the fraction of the
            last step's unexplained input offset taken into the estimate, in (0, 1]; 1 is
            deadbeat, smaller filters more (a time constant of about ``dt / L``).
        max_offset: bound on ``|d|`` as a fraction of the input bounds (keeps a transient, e.g. a
            collision or a solver failure, from driving the prediction far off).
    """

    gain: tuple[float, float] = (0.3, 0.3)
    max_offset: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.gain, list):
            object.__setattr__(self, "gain", tuple(self.gain))
        check_gains(self, {"gain": 2}, positive=("gain", "max_offset"), unit_interval=("gain",))


@dataclass(frozen=True)
class OffsetFreeStats(NmpcStats):
    """One step of the offset-free NMPC: :class:`~ssmm_pin.control.nmpc.NmpcStats` and
    ``input_offset``, the estimate ``d`` predicted with [N m, N, N m...]."""

    input_offset: np.ndarray | None = None


class InputDisturbanceObserver:
    """Estimates the prediction model's input offset from its one-step error (module docstring).

    Args:
        nmpc: the :class:`~ssmm_pin.control.nmpc.NmpcController` whose model and compiled
            sensitivities it uses.
        params: :class:`OffsetFreeParams`.
    """

    def __init__(self, nmpc: NmpcController, params: OffsetFreeParams):
        self.nmpc, self.params = nmpc, params
        robot = nmpc.robot
        self.nq, self.nu = robot.nq, robot.nu
        model = nmpc.model
        self.offset_idx = np.array([model.names.index(f"input_offset.{n}") for n in robot.input_names])
        self.gain = np.array([params.gain[0]] * 2 + [params.gain[1]] * robot.n_arm)
        self.limit = params.max_offset * robot.input_limits
        self._dyn: Callable[[np.ndarray, np.ndarray, np.ndarray], list[np.ndarray]]
        self._bind()
        self.reset()

    def _bind(self) -> None:
        """The step and its input sensitivity: the RTI's (compiled once built) or, for an NLP
        solver, the exact ones, interpreted."""
        nmpc, model = self.nmpc, self.nmpc.model
        self._source = nmpc.functions.dynamics if nmpc.functions is not None else None
        if nmpc.functions is not None:  # the RTI's step and input sensitivities, on buffers
            from ssmm_pin.dynamics.codegen import BufferedFunction

            dyn = nmpc.functions.dynamics
            X, U, TH = (ca.MX.sym(n, dyn.sparsity_in(i)) for i, n in enumerate(("x", "u", "theta")))
            F, _, B = dyn(X, U, TH)
            self._dyn = BufferedFunction(ca.Function("offset_dyn", [X, U, TH], [F, ca.densify(B)]))
        else:  # an NLP solver: the exact sensitivities, interpreted
            X, U, TH = ca.MX.sym("x", model.nx), ca.MX.sym("u", self.nu), ca.MX.sym("theta", model.theta.numel())
            F = model.step(X, U, TH)
            fn = ca.Function("offset_dyn", [X, U, TH], [F, ca.densify(ca.jacobian(F, U))])
            self._dyn = lambda x, u, th: [np.asarray(o) for o in fn(x, u, th)]

    def reset(self) -> None:
        self.d = np.zeros(self.nu)
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    def update(self, x: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """The estimate after measuring ``x = [q, v]``; ``theta`` is what the last step predicted
        with. Returns ``d`` [N m, N, N m...]."""
        if self.nmpc.functions is not None and self.nmpc.functions.dynamics is not self._source:
            self._bind()  # the NMPC switched to its compiled code
        if self._last is not None and np.all(np.isfinite(x)):
            x_prev, u_prev = self._last
            out = self._dyn(x_prev, u_prev, theta)
            F, G = np.asarray(out[0]).ravel(), np.asarray(out[-1]).reshape(-1, self.nu, order="F")
            residual = x[self.nq :] - F[self.nq :]
            delta = np.linalg.lstsq(G[self.nq :], residual, rcond=1e-8)[0]
            if np.all(np.isfinite(delta)):
                self.d = np.clip(self.d + self.gain * delta, -self.limit, self.limit)
        return self.d

    def remember(self, x: np.ndarray, u: np.ndarray) -> None:
        """The state and the applied input of this step (what the next update predicts from)."""
        self._last = (np.array(x, dtype=float), np.array(u, dtype=float))


class OffsetFreeNmpc(NmpcController):
    """The NMPC predicting with an input-disturbance estimate (module docstring).

    Args:
        robot, params, model_values: as :class:`~ssmm_pin.control.nmpc.NmpcController`.
        offset_free: :class:`OffsetFreeParams`, the observer's gains.
    """

    name = "ofnmpc"

    def __init__(
        self,
        robot: Robot,
        params: NmpcParams = NmpcParams(),
        offset_free: OffsetFreeParams = OffsetFreeParams(),
        model_values: dict | None = None,
    ):
        if not isinstance(offset_free, OffsetFreeParams):
            raise ControllerError(f"offset_free: needs OffsetFreeParams, got {type(offset_free).__name__}")
        super().__init__(robot, params, model_values=model_values)
        self.theta_model = self.model.theta_value.copy()
        self.observer = InputDisturbanceObserver(self, offset_free)
        self.reset()

    def reset(self) -> None:
        super().reset()
        observer = getattr(self, "observer", None)  # None while NmpcController.__init__ resets
        if observer is not None:
            observer.reset()
            self.set_theta(self.theta_model)

    def step(self, t: float, measurement: Measurement, reference: Reference) -> Command:
        with self.stepping(t, measurement):
            x0 = self.model.state(measurement.q, measurement.v)
            d = self.observer.update(x0, self.model.theta_value)
            theta = self.theta_model.copy()
            theta[self.observer.offset_idx] += d
            self.set_theta(theta)
            plan = self.plan(t, x0, reference)
            u = plan.u
            self.observer.remember(x0, u)
            stats = OffsetFreeStats(**vars(plan.stats), input_offset=d.copy())
            return Command(u_n=u, u_c=np.zeros_like(u), u=u, stats=stats)
