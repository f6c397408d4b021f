"""The plant: what the world does to the SSMM.

Pinocchio's forward dynamics (ABA, through its CasADi algorithms) of the whole robot, driven by
the paper's input ``u`` through the wheel-terrain contact of :mod:`ssmm_pin.dynamics.contact`, plus
the viscous friction ``b1..b5`` of the URDF, with the ground itself moving under the base by the
slip disturbance (:mod:`ssmm_pin.plant.disturbances`).

Integration: classical RK4 at a fixed step (1 ms default) on the configuration manifold (each
stage moves ``q`` with Pinocchio's ``integrate``). RK4 because the contact friction is stiff
(``mu N / v_eps`` up to ~1e3 N s/m per wheel) and the light arm links are fast: at 1 ms its
stability region covers both with margin, and its 4th order keeps the energy balance of long
runs tight. The control input, the slip and the friction under each wheel are held over one
control period (zero-order hold); the whole period is one call of a compiled CasADi function.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import pinocchio as pin

from ssmm_pin.dynamics.codegen import compiled
from ssmm_pin.dynamics.contact import WheelContactModel
from ssmm_pin.dynamics.symbolic import SymbolicDynamics
from ssmm_pin.errors import CompilationError, ScenarioError, SimulationError, SsmmError
from ssmm_pin.plant.terrain import Terrain
from ssmm_pin.plant.world import Measurement, WorldSetup

if TYPE_CHECKING:
    from ssmm_pin.model.robot import Robot


def check_flat(terrain: Terrain) -> None:
    """Refuse rough terrain: this plant's wheel law is planar.

    Raises:
        ScenarioError: ``terrain.rough_amplitude > 0``.
    """
    if terrain.rough_amplitude > 0:
        raise ScenarioError(
            f"terrain.rough_amplitude = {terrain.rough_amplitude} m: this plant's ground is flat (a planar "
            'wheel law); rough terrain runs on MuJoCo (plant.engine = "mujoco")'
        )


class Plant:
    """Closed-loop simulator of one robot on one terrain.

    Args:
        robot: the robot the world moves (the *true* robot, never the controller's model).
        setup: the terrain (flat), the contact, the disturbance, the run length and the control
            period (a multiple of ``dt``).
        dt: integration step [s].
        codegen: compile the period function to C (falls back to CasADi's VM when False).

    Raises:
        SsmmError: the control period is not a positive multiple of ``dt``.
        ScenarioError: rough terrain (:func:`check_flat`).
    """

    def __init__(self, robot: Robot, setup: WorldSetup = WorldSetup(), dt: float = 1e-3, codegen: bool = True):
        control_period = setup.control_period
        n_sub = round(control_period / dt)
        if dt <= 0 or n_sub < 1 or abs(n_sub * dt - control_period) > 1e-9:
            raise SsmmError(f"plant: control_period {control_period} s must be a positive multiple of dt {dt} s")
        check_flat(setup.terrain)
        self.robot = robot
        self.setup = setup
        self.terrain = setup.terrain
        self.contact = WheelContactModel(robot, setup.contact)
        self.disturbance = setup.disturbance
        self.duration = setup.duration
        self.dt = float(dt)
        self.control_period = control_period
        self.n_sub = n_sub
        self._build(codegen)
        self.reset(robot.configuration())

    # ------------------------------------------------------------------ CasADi functions
    def _build(self, codegen: bool) -> None:
        r = self.robot
        sym = SymbolicDynamics.for_robot(r)
        nq, nv, nu = r.nq, r.nv, r.nu
        q, v = ca.SX.sym("q", nq), ca.SX.sym("v", nv)
        u, mu, slip = ca.SX.sym("u", nu), ca.SX.sym("mu", 4), ca.SX.sym("slip", nv)
        D = ca.diag(ca.DM(r.damping))
        tau_c, p_trac, loads = self.contact.generalized_forces(sym, q, v, u, mu)
        arm_tau = ca.SX.zeros(nv)
        for k, iv in enumerate(r.arm_idx_v):
            arm_tau[int(iv)] = u[2 + k]
        tau = arm_tau + tau_c - ca.mtimes(D, v)
        a = sym.aba(q, v, tau)
        p_in = ca.dot(v, arm_tau) + p_trac  # actuator power [W]
        p_total = ca.dot(v, tau)
        ode = ca.Function(
            "plant_ode",
            [q, v, u, mu, slip],
            [v + slip, a, p_in, p_in - p_total],
            ["q", "v", "u", "mu", "slip"],
            ["qdot", "a", "p_in", "p_diss"],
        )
        h = self.dt
        w = ca.SX.sym("w", 2)  # accumulated [actuator work, dissipated energy] [J]

        def stage(qq: ca.SX, vv: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
            qd, acc, pi, pd = ode(qq, vv, u, mu, slip)
            return qd, acc, ca.vertcat(pi, pd)

        k1 = stage(q, v)
        k2 = stage(sym.integrate(q, 0.5 * h * k1[0]), v + 0.5 * h * k1[1])
        k3 = stage(sym.integrate(q, 0.5 * h * k2[0]), v + 0.5 * h * k2[1])
        k4 = stage(sym.integrate(q, h * k3[0]), v + h * k3[1])
        comb = [(k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) / 6 for i in range(3)]
        x = ca.vertcat(q, v, w)
        x_next = ca.vertcat(sym.integrate(q, h * comb[0]), v + h * comb[1], w + h * comb[2])
        step = ca.Function("plant_step", [x, u, mu, slip], [x_next], ["x", "u", "mu", "slip"], ["x_next"])
        period = step.mapaccum("plant_period", self.n_sub)
        # Only the state at the end of the period is needed.
        X = ca.MX.sym("x", x.shape[0])
        U, MU, S = ca.MX.sym("u", nu), ca.MX.sym("mu", 4), ca.MX.sym("slip", nv)
        traj = period(X, U, MU, S)
        advance = ca.Function("plant_advance", [X, U, MU, S], [traj[:, -1]], ["x", "u", "mu", "slip"], ["x_next"])
        wheel_q = ca.SX.sym("q", nq)
        pos, _ = sym.frames_placement(wheel_q)
        wheels = ca.Function(
            "plant_wheels",
            [wheel_q],
            [pos[:2, self.contact.frame_ids], self.contact.normal_loads(sym, wheel_q)],
            ["q"],
            ["xy", "loads"],
        )
        self.ode = ode
        self.codegen = False
        if codegen:
            try:
                fns = compiled([advance, wheels], "plant")  # the cache is keyed by the functions' content
                advance, wheels = fns["plant_advance"], fns["plant_wheels"]
                self.codegen = True
            except CompilationError as exc:
                warnings.warn(f"plant runs interpreted (slower): {exc}", RuntimeWarning, stacklevel=2)
        self._advance = advance
        self._wheels = wheels

    # ------------------------------------------------------------------ state
    def reset(self, q0: np.ndarray, v0: np.ndarray | None = None) -> Measurement:
        """Put the robot at ``q0`` with velocity ``v0`` (default at rest) at t = 0.

        Returns:
            The measurement at t = 0.
        """
        self.t = 0.0
        self.q = np.array(q0, dtype=float)
        self.v = np.zeros(self.robot.nv) if v0 is None else np.array(v0, dtype=float)
        self.work = np.zeros(2)
        self.last_mu = np.full(4, np.nan)  # friction under the wheels during the last period
        return self.measure()

    def slip(self, t: float) -> np.ndarray:
        """Generalized slip velocity of the ground under the base at ``t`` (nv).

        Returns:
            The slip velocity, shape (nv,).
        """
        dv, dw = self.disturbance.at(t, self.duration)
        r = self.robot
        _, _, yaw = r.base_pose(self.q)
        s = np.zeros(r.nv)
        s[r.joint("base_x").idx_v] = dv * np.cos(yaw)
        s[r.joint("base_y").idx_v] = dv * np.sin(yaw)
        s[r.joint("base_yaw").idx_v] = dw
        return s

    def wheel_friction(self) -> np.ndarray:
        """Friction coefficient under each wheel (fl, fr, rl, rr) at the current pose.

        Returns:
            The coefficients [-], shape (4,).
        """
        xy = np.asarray(self._wheels(self.q)[0])
        return self.terrain.mu_at(xy[0], xy[1])

    def normal_loads(self) -> np.ndarray:
        """Normal load of each wheel [N] at the current configuration.

        Returns:
            The loads [N], shape (4,).
        """
        return np.asarray(self._wheels(self.q)[1]).ravel()

    def measure(self) -> Measurement:
        """The measurement at the current instant.

        Returns:
            The measurement (copies of the state).
        """
        return Measurement(t=self.t, q=self.q.copy(), v=self.v + self.slip(self.t))

    def advance(self, u: np.ndarray) -> Measurement:
        """Apply ``u`` for one control period and return the next measurement.

        Returns:
            The measurement at the end of the period.

        Raises:
            SsmmError: ``u`` has the wrong size or is not finite (nothing is applied).
            SimulationError: the state became non-finite.
        """
        u = np.asarray(u, dtype=float).ravel()
        if u.shape != (self.robot.nu,) or not np.all(np.isfinite(u)):
            raise SsmmError(f"plant: input u must be {self.robot.nu} finite values, got {u}")
        x = np.concatenate([self.q, self.v, self.work])
        self.last_mu = self.wheel_friction()
        x = np.asarray(self._advance(x, u, self.last_mu, self.slip(self.t))).ravel()
        nq, nv = self.robot.nq, self.robot.nv
        self.q, self.v, self.work = x[:nq], x[nq : nq + nv], x[nq + nv :]
        # Keep the continuous joints' (cos, sin) on the unit circle against round-off.
        self.q = pin.normalize(self.robot.model, self.q)
        self.t += self.control_period
        if not np.all(np.isfinite(x)):
            raise SimulationError(f"plant: the state became non-finite at t = {self.t:.3f} s (input {u})")
        return self.measure()

    def record(self) -> dict[str, np.ndarray]:
        """The slip applied at the start of the last period and the friction under each wheel
        during it (the :class:`~ssmm_pin.plant.world.World` contract).

        Returns:
            ``slip`` (2,) [m/s, rad/s] and ``mu`` (4,).
        """
        return {
            "slip": np.asarray(self.disturbance.at(self.t - self.control_period, self.duration), dtype=float),
            "mu": np.asarray(self.last_mu, dtype=float),
        }

    def model_files(self) -> dict[str, str]:
        """Nothing beyond the scenario: the plant is generated from the robot's URDF (in the run folder).

        Returns:
            An empty dict.
        """
        return {}

    def describe(self) -> dict:
        """``engine``, the disturbance's step times [s] and whether the plant runs generated C.

        Returns:
            The description, TOML- and JSON-able.
        """
        return {
            "engine": "pinocchio",
            "disturbance_step_times": self.disturbance.step_times(self.duration),
            "codegen": bool(self.codegen),
        }

    def energy(self) -> float:
        """Kinetic + potential energy of the robot [J] (velocity relative to the ground).

        Returns:
            The energy [J].
        """
        return self.robot.kinetic_energy(self.q, self.v) + self.robot.potential_energy(self.q)
