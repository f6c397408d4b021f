"""ADRC compensator (eq. 15-25) and R-NMPC (eq. 8).

The nominal model (eq. 15) runs alongside the robot with the nominal command ``u_n``; in
R-NMPC the NMPC plans from the nominal state (as the nominal controller of a tube scheme) and the
compensator closes the loop on the error between nominal model and robot. When that error
exceeds ``resync_error`` the nominal state is reset to the measurement. Per channel
``i`` (the paper's five outputs: heading, travelled distance along the heading, arm joints) the
error model output is ``y_i = zeta_i - zeta_bar_i = -Delta zeta_i`` (eq. 16, sign chosen so that
the compensation enters with ``+b_0``), and the extended state observer of eq. 21

    e = z1 - y
    z1' = z2 - beta1 * fal(e, a1, d)
    z2' = z3 + b0 * u_c - beta2 * fal(e, a2, d)
    z3' = -beta3 * fal(e, a3, d)

estimates it, its rate and the total disturbance ``z3``. The control law of eq. 24 with the
target ``y = 0`` gives ``u0 = kp * fal(-z1, c1, dc) + kd * fal(-z2, c2, dc)`` and eq. 22 the
compensation ``u_c = (u0 - z3) / b0``, with ``b0`` per channel the diagonal of
``B^T M^-1 B`` of the nominal model at the current configuration. The observer is discretized
by forward Euler at the control period with ``substeps`` sub-steps holding the measurement.

``fal(e, a, d) = e / d^(1 - a)`` if ``|e| <= d`` else ``|e|^a sign(e)`` (eq. 25, small-error
branch as in Han 2009). ``linear=True`` gives Gao's linear ESO (all exponents 1).

Gains: bandwidth parametrization (Gao 2003): ``beta = (3 w_o, 3 w_o^2, w_o^3)``,
``kp = w_c^2``, ``kd = 2 w_c``, per channel group (base, arm); Table 2's values, which do not
define a working design as printed, enter as the scale of the observer (``beta_i = 0.9``) and
of the controller gains (``beta_bar = 0.5`` base, ``0.8`` arm); see docs/deviations.md. The bandwidths
and the cross-track gain are tuned by the project's one procedure
(:mod:`ssmm_pin.studies.tuning`, docs/howto/tuning.md) per world, on random disturbed and
mismatched training conditions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ssmm_pin.angles import wrap_angle
from ssmm_pin.control.base import Command, Controller, check_gains
from ssmm_pin.control.nmpc import NmpcController, NmpcParams, NmpcStats
from ssmm_pin.errors import ControllerError
from ssmm_pin.paper import ADRC_CONTROLLER_SCALE, ADRC_OBSERVER_DELTA, ADRC_OBSERVER_SCALE


def fal(e, alpha: float, delta: float):
    """Han's fal function (eq. 25)."""
    e = np.asarray(e, dtype=float)
    small = np.abs(e) <= delta
    return np.where(small, e / delta ** (1.0 - alpha), np.abs(e) ** alpha * np.sign(e))


#: Most Euler sub-steps of the observer per control period: 1000 are 50 us steps of the default
#: 50 ms period, each one a few NumPy operations in every control step.
MAX_OBSERVER_SUBSTEPS = 1000


@dataclass(frozen=True)
class AdrcParams:
    """ADRC settings (base channels: heading, along-track; arm channels: joints).

    Attributes:
        observer_bandwidth: ``w_o`` (base, arm) [rad/s].
        controller_bandwidth: ``w_c`` (base, arm) [rad/s].
        observer_scale: Table 2's beta_i, multiplies the observer gains.
        controller_scale: Table 2's beta_bar_i (base, arm), multiplies kp and kd.
        observer_alpha: fal exponents (a1, a2, a3) of the ESO.
        observer_delta: linear zone of the ESO's fal (base, arm) [channel units]: Table 2's delta_bar.
        cross_track_gain: cross-track error [m] added to the heading channel [rad/m].
        resync_error: (position [m], angle [rad]) beyond which the nominal state is reset to the
            measurement (the compensator cannot close such a gap).
        control_alpha: fal exponents (c1, c2) of the control law.
        control_delta: linear zone of the control law's fal.
        linear: use the linear ESO and control law (all exponents 1).
        substeps: Euler sub-steps of the observer per control period (1 to 1000).
        u_c_max: bound on ``|u_c|`` as a fraction of the input bounds.

    The default bandwidths and ``cross_track_gain`` are hand-placed (the shipped ``hand-tuned``
    gains file holds the same values) and are where ``ssmm-pin tune`` starts; a scenario starts
    from its world's tuned gains instead (``tuned-pinocchio``, ``tuned-mujoco``).
    """

    observer_bandwidth: tuple[float, float] = (6.0, 8.0)
    controller_bandwidth: tuple[float, float] = (2.0, 4.0)
    observer_scale: float = ADRC_OBSERVER_SCALE
    controller_scale: tuple[float, float] = ADRC_CONTROLLER_SCALE
    observer_alpha: tuple[float, float, float] = (1.0, 0.5, 0.25)
    observer_delta: tuple[float, float] = ADRC_OBSERVER_DELTA
    cross_track_gain: float = 0.5
    resync_error: tuple[float, float] = (1.0, 0.5)
    control_alpha: tuple[float, float] = (1.0, 1.0)
    control_delta: float = 0.05
    linear: bool = False
    substeps: int = 5
    u_c_max: float = 1.0

    def __post_init__(self):
        for name, value in vars(self).items():
            if isinstance(value, list):
                object.__setattr__(self, name, tuple(value))
        check_gains(
            self,
            {
                "observer_bandwidth": 2,
                "controller_bandwidth": 2,
                "controller_scale": 2,
                "observer_alpha": 3,
                "observer_delta": 2,
                "resync_error": 2,
                "control_alpha": 2,
            },
            positive=(
                "observer_bandwidth",
                "controller_bandwidth",
                "observer_scale",
                "controller_scale",
                "observer_delta",
                "resync_error",
                "control_delta",
                "substeps",
                "u_c_max",
            ),
            unit_interval=("observer_alpha", "control_alpha"),
        )
        if not isinstance(self.substeps, int) or self.substeps > MAX_OBSERVER_SUBSTEPS:
            raise ControllerError(
                f"AdrcParams.substeps: needs an integer from 1 to {MAX_OBSERVER_SUBSTEPS}, got {self.substeps!r}"
            )


class AdrcCompensator:
    """The ESO-based compensator of one robot's nominal model (see module docstring).

    ``simulate(x, u) -> x_next``: one period of the nominal model (default ``model.simulate``;
    the R-NMPC passes its NMPC's compiled step).
    """

    def __init__(self, robot, model, params: AdrcParams, period: float, simulate=None):
        self.robot = robot
        self.model = model
        self.simulate = model.simulate if simulate is None else simulate
        self.params = params
        self.period = period
        self.n = 2 + robot.n_arm
        group = np.array([0, 0] + [1] * robot.n_arm)
        wo = np.array(params.observer_bandwidth)[group]
        wc = np.array(params.controller_bandwidth)[group]
        cs = np.array(params.controller_scale)[group]
        self.beta = params.observer_scale * np.stack([3 * wo, 3 * wo**2, wo**3])
        self.delta = np.array(params.observer_delta)[group]
        self.kp = cs * wc**2
        self.kd = cs * 2 * wc
        self.reset()

    def reset(self) -> None:
        self.z = np.zeros((3, self.n))
        self.x_nom: np.ndarray | None = None
        self.last_u_c = np.zeros(self.n)
        self.resyncs = 0

    def _too_far(self, q) -> bool:
        r, x_nom = self.robot, self.x_nom
        assert x_nom is not None, "the nominal state is set at the first step"
        pose, pose_n = r.base_pose(q), r.base_pose(x_nom[: r.nq])
        ang = np.abs(wrap_angle(pose[2] - pose_n[2]))
        ang = max(ang, float(np.max(np.abs(r.difference(x_nom[: r.nq], q)[r.arm_idx_v]))))
        return np.hypot(*(pose[:2] - pose_n[:2])) > self.params.resync_error[0] or ang > self.params.resync_error[1]

    def outputs(self, q, q_nom) -> np.ndarray:
        """Channel outputs ``y = zeta - zeta_bar``: heading [rad], along-track [m], joints [rad]."""
        r = self.robot
        x, y, yaw = r.base_pose(q)
        xn, yn, yawn = r.base_pose(q_nom)
        along = np.cos(yawn) * (x - xn) + np.sin(yawn) * (y - yn)
        cross = -np.sin(yawn) * (x - xn) + np.cos(yawn) * (y - yn)
        dyaw = wrap_angle(yaw - yawn) + self.params.cross_track_gain * cross
        return np.concatenate([[dyaw, along], r.difference(q_nom, q)[r.arm_idx_v]])

    def b0(self, q) -> np.ndarray:
        """Input gains per channel: the diagonal of ``B^T M^-1 B`` of the nominal model."""
        r = self.model.robot
        B = r.input_map(q)
        Minv = np.linalg.inv(r.mass_matrix(q))
        return np.einsum("ij,jk,ki->i", B.T, Minv, B)

    def compensation(self, measurement) -> np.ndarray:
        """Update the observer with the measurement and return ``u_c``."""
        p, r = self.params, self.robot
        if self.x_nom is None or self._too_far(measurement.q):
            self.resyncs += self.x_nom is not None
            self.x_nom = self.model.state(measurement.q, measurement.v)
            self.z[:2] = 0.0  # the error restarts at 0; the disturbance estimate z3 is kept
        q_nom = self.x_nom[: r.nq]
        y = self.outputs(measurement.q, q_nom)
        b0 = self.b0(measurement.q)
        a = (1.0, 1.0, 1.0) if p.linear else p.observer_alpha
        h = self.period / p.substeps
        z1, z2, z3 = self.z
        for _ in range(p.substeps):
            e = z1 - y
            z1, z2, z3 = (
                z1 + h * (z2 - self.beta[0] * fal(e, a[0], self.delta)),
                z2 + h * (z3 + b0 * self.last_u_c - self.beta[1] * fal(e, a[1], self.delta)),
                z3 + h * (-self.beta[2] * fal(e, a[2], self.delta)),
            )
        self.z = np.stack([z1, z2, z3])
        c = (1.0, 1.0) if p.linear else p.control_alpha
        u0 = self.kp * fal(-z1, c[0], p.control_delta) + self.kd * fal(-z2, c[1], p.control_delta)
        u_c = (u0 - z3) / b0
        lim = p.u_c_max * r.input_limits
        return np.clip(u_c, -lim, lim)

    def advance_nominal(self, u_n: np.ndarray, u_c_applied: np.ndarray) -> None:
        """Move the nominal model by one period with ``u_n``; remember the applied ``u_c``."""
        self.x_nom = self.simulate(self.x_nom, u_n)
        self.last_u_c = u_c_applied


@dataclass(frozen=True)
class RobustNmpcStats(NmpcStats):
    """One R-NMPC step: the NMPC's :class:`~ssmm_pin.control.nmpc.NmpcStats` and ``resyncs``, the
    ADRC's resynchronizations of its nominal state since ``reset``."""

    resyncs: int = 0


class RobustNmpcController(Controller):
    """R-NMPC: ``u = sat(u_n + u_c)`` (eq. 8), NMPC nominal input plus ADRC compensation."""

    name = "rnmpc"

    def __init__(
        self,
        robot,
        nmpc: NmpcParams = NmpcParams(),
        adrc: AdrcParams = AdrcParams(),
        plan_from_nominal: bool = False,
        model_values: dict | None = None,
    ):
        super().__init__(robot)
        self.period = nmpc.dt
        self.plan_from_nominal = plan_from_nominal
        # model_values: the prediction model's parameters (e.g. identified), which the ADRC's
        # nominal model shares (it advances with the NMPC's step).
        self.nmpc = NmpcController(robot, nmpc, model_values=model_values)
        self.adrc = AdrcCompensator(robot, self.nmpc.model, adrc, nmpc.dt, simulate=self.nmpc.predict)
        self.reset()

    @property
    def building(self) -> str:
        return self.nmpc.building

    def wait_for_build(self) -> None:
        self.nmpc.wait_for_build()

    def reset(self) -> None:
        self.nmpc.reset()
        self.adrc.reset()
        self.restart_clock()

    def step(self, t, measurement, reference) -> Command:
        with self.stepping(t, measurement):
            # The ancillary loop first: it (re)synchronizes the nominal state, from which the NMPC
            # plans; the NMPC input drives the nominal model, the ADRC pulls the robot onto it.
            u_c = self.adrc.compensation(measurement)
            x0 = self.nmpc.model.state(measurement.q, measurement.v)
            if self.plan_from_nominal and self.adrc.x_nom is not None:  # x_nom: set by compensation()
                x0 = self.adrc.x_nom
            plan = self.nmpc.plan(t, x0, reference)
            u_n = plan.u
            u = self.saturate(u_n + u_c)
            self.adrc.advance_nominal(u_n, u - u_n)
            stats = RobustNmpcStats(**vars(plan.stats), resyncs=self.adrc.resyncs)
            return Command(u_n=u_n, u_c=u - u_n, u=u, stats=stats)
