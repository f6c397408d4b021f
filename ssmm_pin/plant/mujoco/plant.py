"""The runtime MuJoCo world: the :class:`~ssmm_pin.plant.world.World` contract on the model of
:func:`~ssmm_pin.plant.mujoco.spec.mujoco_spec` (what it holds: :mod:`ssmm_pin.plant.mujoco`)."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ssmm_pin.dynamics.contact import WHEELS, side_tractions
from ssmm_pin.errors import ScenarioError, SimulationError, SsmmError
from ssmm_pin.plant.mujoco.diagnostics import RESET_WARNINGS, WARNINGS, capture_mujoco_warnings, warning_counts
from ssmm_pin.plant.mujoco.drive import drive_torque
from ssmm_pin.plant.mujoco.params import MujocoParams
from ssmm_pin.plant.mujoco.spec import ground_half_size, mujoco_spec
from ssmm_pin.plant.mujoco.urdf import PLANAR_JOINTS
from ssmm_pin.plant.world import Measurement, WorldSetup

if TYPE_CHECKING:
    from ssmm_pin.model.robot import Robot


class MujocoPlant:
    """The :class:`~ssmm_pin.plant.world.World` contract on MuJoCo (see :mod:`ssmm_pin.plant.mujoco`).

    Args:
        robot: the true robot (its URDF is what MuJoCo imports).
        setup: the terrain, the contact, the disturbance, the run length and the control period
            (a multiple of ``params.timestep``).
        params: the MuJoCo world's own settings.

    Raises:
        ScenarioError: ``params.timestep`` does not divide the control period.
    """

    def __init__(self, robot: Robot, setup: WorldSetup = WorldSetup(), params: MujocoParams = MujocoParams()):
        import mujoco

        capture_mujoco_warnings()
        control_period = setup.control_period
        n_sub = round(control_period / params.timestep)
        if n_sub < 1 or abs(n_sub * params.timestep - control_period) > 1e-9:
            raise ScenarioError(
                f"plant.mujoco_timestep: {params.timestep} s must divide the control period {control_period} s"
            )
        self.robot, self.setup, self.params = robot, setup, params
        self.terrain, self.contact_params, self.disturbance = setup.terrain, setup.contact, setup.disturbance
        self.duration, self.control_period, self.n_sub = setup.duration, control_period, n_sub
        # the drives update their torque every drive_period: whole MuJoCo steps dividing the period
        k = max(1, round(params.drive_period / params.timestep))
        while n_sub % k:
            k -= 1
        self.drive_steps = k
        self.spec = mujoco_spec(robot, setup.terrain, setup.contact, params)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        self._index_model()
        self._index_robot()
        self.reset(robot.configuration())

    def _index_model(self) -> None:
        """Where the base, the ground, the wheels and the arm are in MuJoCo's arrays."""
        import mujoco

        m, robot = self.model, self.robot
        jnt = {m.joint(i).name: m.joint(i) for i in range(m.njnt)}
        self._base_q, self._base_v = int(jnt["base"].qposadr[0]), int(jnt["base"].dofadr[0])
        self._ground_q = [int(jnt[n].qposadr[0]) for n in ("ground_x", "ground_y", "ground_yaw")]
        self._ground_v = [int(jnt[n].dofadr[0]) for n in ("ground_x", "ground_y", "ground_yaw")]
        self._wheel_q = np.array([int(jnt[f"wheel_{w}"].qposadr[0]) for w in WHEELS])
        self._ground_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ground")
        self._ground_geom_pos = m.geom_pos[self._ground_geom].copy()
        self._wheel_geoms = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"wheel_{w}") for w in WHEELS])
        self._wheel_bodies = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"wheel_{w}") for w in WHEELS])
        self._arm_q = np.array([int(jnt[n].qposadr[0]) for n in robot.arm_joint_names])
        self._arm_v = np.array([int(jnt[n].dofadr[0]) for n in robot.arm_joint_names])
        self._wheel_v = np.array([int(jnt[f"wheel_{w}"].dofadr[0]) for w in WHEELS])

    def _index_robot(self) -> None:
        """The Pinocchio layout of the measurement, the base's viscous friction (b1, b2) as
        MuJoCo's dof damping, and the wheels' track, radius and side."""
        m, robot = self.model, self.robot
        self._pin_arm_v = np.array([robot.joint(n).idx_v for n in robot.arm_joint_names])
        jx, jy, jyaw = (robot.joint(n) for n in PLANAR_JOINTS)
        self._pin_yaw = jyaw
        self._pin_xy_v = (jx.idx_v, jy.idx_v)
        self._b2 = float(robot.damping[jx.idx_v])
        self._b1 = float(robot.damping[jyaw.idx_v])
        # The base's viscous friction acts on its velocity relative to the ground: MuJoCo's
        # (implicit) dof damping on the world velocity, plus b * (ground velocity) applied.
        m.dof_damping[self._base_v : self._base_v + 6] = [self._b2, self._b2, 0.0, 0.0, 0.0, self._b1]
        wheel_y = m.body_pos[self._wheel_bodies, 1]
        self.track = float(np.ptp(wheel_y))
        self.wheel_radius = float(m.geom_size[self._wheel_geoms[0]][0])
        self._left = wheel_y > 0
        self.base_height = float(robot.frame_position(robot.configuration(), "base_link")[2])

    # ------------------------------------------------------------------ state
    def reset(self, q0: np.ndarray, v0: np.ndarray | None = None) -> Measurement:
        """Put the robot at ``q0`` on the ground (at rest unless ``v0``), let it settle onto its
        wheels for ``settle_time`` with the arm held at ``q0``, and start the clock at 0.

        Returns:
            The measurement at t = 0, after the settling.
        """
        import mujoco

        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        m.geom_pos[self._ground_geom] = self._ground_geom_pos
        q0 = np.asarray(q0, dtype=float)
        x, y, yaw = self.robot.base_pose(q0)
        z0 = self.base_height + float(np.max(self.terrain.height(np.array([x]), np.array([y]))))
        if self.terrain.rough_amplitude > 0:  # start above the highest point under the wheels
            c, s = np.cos(yaw), np.sin(yaw)
            wx = x + c * self.robot_wheels[:, 0] - s * self.robot_wheels[:, 1]
            wy = y + s * self.robot_wheels[:, 0] + c * self.robot_wheels[:, 1]
            z0 = self.base_height + float(np.max(self.terrain.height(wx, wy))) + 0.005
        d.qpos[self._base_q : self._base_q + 3] = [x, y, z0]
        d.qpos[self._base_q + 3 : self._base_q + 7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        d.qpos[self._arm_q] = self.robot.arm_positions(q0)  # a continuous joint's hinge angle too
        self.t = 0.0
        self._slip = np.zeros(2)
        self._start = (np.full(7, np.nan), np.full(4, np.nan), np.full(3, np.nan))
        self.last_mu = np.full(4, np.nan)
        self.ctrl = np.zeros(m.nu)
        mujoco.mj_forward(m, d)
        arm_q = d.qpos[self._arm_q].copy()
        for _ in range(int(round(self.params.settle_time / self.params.timestep))):
            d.qpos[self._arm_q], d.qvel[self._arm_v] = arm_q, 0.0
            d.qvel[self._base_v : self._base_v + 2] = 0.0
            d.qvel[self._base_v + 5] = 0.0
            mujoco.mj_step(m, d)
        d.qpos[self._arm_q], d.qvel[self._arm_v] = arm_q, 0.0
        if v0 is not None:
            v0 = np.asarray(v0, dtype=float)
            R = self._rotation()
            d.qvel[self._base_v : self._base_v + 2] = v0[list(self._pin_xy_v)]
            d.qvel[self._base_v + 3 : self._base_v + 6] = R.T @ np.array([0.0, 0.0, v0[self._pin_yaw.idx_v]])
            d.qvel[self._arm_v] = v0[self._pin_arm_v]
            rolling = (R.T @ np.r_[v0[list(self._pin_xy_v)], 0.0])[0] / self.wheel_radius
            d.qvel[self._wheel_v] = rolling
        d.time = 0.0
        mujoco.mj_forward(m, d)
        return self.measure()

    @property
    def robot_wheels(self) -> np.ndarray:
        """Wheel centres in the base frame (4, 2) [m]."""
        return np.array([self.model.body_pos[b][:2] for b in self._wheel_bodies])

    def base_pose3d(self) -> np.ndarray:
        """The base's world position [m] and orientation quaternion (w, x, y, z).

        Returns:
            ``[x, y, z, qw, qx, qy, qz]``, shape (7,).
        """
        return self.data.qpos[self._base_q : self._base_q + 7].copy()

    def _rotation(self) -> np.ndarray:
        import mujoco

        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, self.data.qpos[self._base_q + 3 : self._base_q + 7])
        return R.reshape(3, 3)

    def measure(self) -> Measurement:
        """The planar base state (x, y, yaw and their world rates) and the arm's joints, in the
        true robot's Pinocchio layout: what the controllers measure on our plant too.

        Returns:
            The measurement.
        """
        d, r = self.data, self.robot
        R = self._rotation()
        c = np.zeros(r.nv)  # every joint's position, then q on the manifold
        c[list(self._pin_xy_v)] = d.qpos[self._base_q : self._base_q + 2]
        c[self._pin_yaw.idx_v] = np.arctan2(R[1, 0], R[0, 0])
        c[self._pin_arm_v] = d.qpos[self._arm_q]
        q = r.from_coordinates(c)
        v = np.zeros(r.nv)
        v[list(self._pin_xy_v)] = d.qvel[self._base_v : self._base_v + 2]
        v[self._pin_yaw.idx_v] = (R @ d.qvel[self._base_v + 3 : self._base_v + 6])[2]
        v[self._pin_arm_v] = d.qvel[self._arm_v]
        return Measurement(t=self.t, q=q, v=v)

    def wheel_positions(self) -> np.ndarray:
        """World (x, y) of the wheel centres (4, 2) [m].

        Returns:
            The positions [m], shape (4, 2).
        """
        return self.data.xpos[self._wheel_bodies, :2].copy()

    def wheel_torques(self, u: np.ndarray) -> np.ndarray:
        """Wheel motor torques fl, fr, rl, rr [N m] of ``u = [tau_b, F_b, ...]`` (skid-steer
        relation, :func:`~ssmm_pin.dynamics.contact.side_tractions`: half per wheel, times the
        radius).

        Returns:
            The torques [N m], shape (4,).
        """
        left, right = side_tractions(float(u[0]), float(u[1]), self.track)
        return np.where(self._left, left, right) / 2 * self.wheel_radius

    def _move_ground(self, dv: float, dw: float) -> None:
        """Set the platform's velocity so the ground under the base moves by ``dv`` along the
        heading [m/s] and turns at ``dw`` [rad/s] about the base; and the base's viscous friction
        relative to it.

        The platform's hinge is first moved under the base, and its geom back by as much in the
        platform's frame, so the ground stays where it is in the world: then the ground turns
        about the base for the whole period (a hinge far away would sweep the ground point under
        the base sideways at ``dw^2`` times the distance).
        """
        import mujoco

        m, d = self.model, self.data
        p = d.qpos[self._base_q : self._base_q + 2]
        g = self._ground_geom
        ground_world = d.geom_xpos[g].copy()
        d.qpos[self._ground_q[:2]] = p
        c, s = np.cos(d.qpos[self._ground_q[2]]), np.sin(d.qpos[self._ground_q[2]])
        rel = ground_world[:2] - p
        m.geom_pos[g, :2] = [c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]]
        heading = self._rotation()[:2, 0]
        heading = heading / np.linalg.norm(heading)
        d.qvel[self._ground_v] = [dv * heading[0], dv * heading[1], dw]
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self._base_v : self._base_v + 2] = self._b2 * dv * heading
        d.qfrc_applied[self._base_v + 5] = self._b1 * dw
        mujoco.mj_kinematics(m, d)

    def _check_on_ground(self) -> None:
        d = self.data
        g = self._ground_geom
        R = d.geom_xmat[g].reshape(3, 3)
        local = (R.T @ (d.qpos[self._base_q : self._base_q + 3] - d.geom_xpos[g]))[:2]
        half = ground_half_size(self.terrain)
        if np.max(np.abs(local)) > half - 2.0:
            raise SimulationError(
                f"mujoco plant: at t = {self.t:.2f} s the robot is at {local.round(1)} m on a ground of "
                f"+-{half} m (it drove, or the slip carried it, off the simulated ground)"
            )

    def warnings(self) -> dict[str, int]:
        """How many times each of MuJoCo's :data:`WARNINGS` was raised since the last reset.

        Returns:
            Warning name -> count, for every name of :data:`WARNINGS`.
        """
        return warning_counts(self.data)

    def _check_warnings(self) -> None:
        """Record MuJoCo's warnings of the last period; a reset is a :class:`SimulationError`."""
        for name in RESET_WARNINGS:
            if self.warnings().get(name):
                raise SimulationError(
                    f"mujoco plant: {WARNINGS[name]} ({name}) in the period ending at t = {self.t:.3f} s; "
                    "the run cannot go on from a reset world (reduce plant.mujoco_timestep, or check the "
                    "inputs and the model's inertias)"
                )

    def advance(self, u: np.ndarray) -> Measurement:
        """Hold ``u`` for one control period (MuJoCo steps in one call); the next measurement.

        Returns:
            The measurement at the end of the period.

        Raises:
            SsmmError: ``u`` has the wrong size or is not finite (nothing is applied).
            SimulationError: the simulation became non-finite, MuJoCo reset it (its warnings
                :data:`RESET_WARNINGS`), or the robot left the ground.
        """
        import mujoco

        u = np.asarray(u, dtype=float).ravel()
        r, m, d = self.robot, self.model, self.data
        if u.shape != (r.nu,) or not np.all(np.isfinite(u)):
            raise SsmmError(f"mujoco plant: input u must be {r.nu} finite values, got {u}")
        self._slip = np.asarray(self.disturbance.at(self.t, self.duration), dtype=float)
        self._start = (
            self.base_pose3d(),
            d.qpos[self._wheel_q].copy(),
            self.ground_pose(),
        )  # the measurement's instant
        self._move_ground(*self._slip)
        xy = self.wheel_positions()
        self.last_mu = self.terrain.mu_at(xy[:, 0], xy[:, 1])
        m.geom_friction[self._wheel_geoms, 0] = self.last_mu
        tau = self.wheel_torques(u).tolist()
        d.ctrl[4:] = u[2:]
        rated, top = self.params.wheel_rated_speed, self.params.wheel_max_speed
        qvel, wheel_v, ctrl = d.qvel, self._wheel_v.tolist(), d.ctrl
        for _ in range(self.n_sub // self.drive_steps):  # the drives' torque-speed curve
            ctrl[:4] = drive_torque(tau, [qvel[i] for i in wheel_v], rated, top)
            mujoco.mj_step(m, d, nstep=self.drive_steps)
        self.t += self.control_period
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise SimulationError(f"mujoco plant: the state became non-finite at t = {self.t:.3f} s (input {u})")
        self._check_warnings()
        self._check_on_ground()
        return self.measure()

    def set_brakes(self, on: bool, torque: float = 100.0) -> None:
        """Brake the wheels (a Coulomb friction ``torque`` [N m] on each hinge) or release them
        (back to the rolling resistance)."""
        m = self.model
        if not hasattr(self, "_rolling"):
            self._rolling = m.dof_frictionloss[self._wheel_v].copy()
        m.dof_frictionloss[self._wheel_v] = torque if on else self._rolling

    def record(self) -> dict[str, np.ndarray]:
        """The slip and the friction under the wheels of the last period, plus what only this
        world has, at the period's start (the instant of the measurement the controller acted
        on): ``body`` (base position [m] and quaternion w, x, y, z), ``wheel_angle`` [rad] and
        ``ground`` (:meth:`ground_pose`), and ``warnings``: MuJoCo's warnings so far (a count).

        Returns:
            ``slip``, ``mu``, ``body``, ``wheel_angle``, ``ground`` and ``warnings``, by name.
        """
        body, wheels, ground = self._start
        return {
            "slip": self._slip.copy(),
            "mu": np.asarray(self.last_mu, dtype=float),
            "body": body.copy(),
            "wheel_angle": wheels.copy(),
            "ground": ground.copy(),
            "warnings": np.array([sum(self.warnings().values())], dtype=float),
        }

    def ground_pose(self) -> np.ndarray:
        """Where the slip has carried the ground: x [m], y [m], yaw [rad] of its geom, which
        starts at the world's origin (a terrain point (x0, y0) is now at this pose times it).

        Returns:
            ``[x, y, yaw]`` [m, m, rad], shape (3,).
        """
        g = self._ground_geom
        R = self.data.geom_xmat[g].reshape(3, 3)
        return np.array([*self.data.geom_xpos[g, :2], np.arctan2(R[1, 0], R[0, 0])])

    def describe(self) -> dict:
        """``engine`` "mujoco", its version, time step and settings, the disturbance's step times.

        Returns:
            The description, TOML- and JSON-able.
        """
        import mujoco

        return {
            "engine": "mujoco",
            "mujoco_version": mujoco.__version__,
            "timestep": self.params.timestep,
            "wheel_mass": self.params.wheel_mass,
            "impratio": self.params.impratio,
            "rough_terrain": self.terrain.rough_amplitude > 0,
            "disturbance_step_times": self.disturbance.step_times(self.duration),
            "codegen": False,
        }

    def model_files(self) -> dict[str, str]:
        """The MuJoCo model as MJCF, for the run folder (to read, or to open in MuJoCo's viewer:
        MuJoCo writes 6 significant digits). A rough terrain's heights are left out of it (the
        scenario's seed and amplitude give them); the ground is then the flat box.

        Returns:
            ``{"mujoco_world.xml": MJCF text}``.
        """
        if self.terrain.rough_amplitude > 0:
            flat = mujoco_spec(
                self.robot,
                dataclasses.replace(self.terrain, rough_amplitude=0.0),
                self.contact_params,
                self.params,
            )
            return {"mujoco_world.xml": flat.to_xml()}
        return {"mujoco_world.xml": self.spec.to_xml()}
