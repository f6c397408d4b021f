"""The SSMM as one URDF -> one :class:`pinocchio.Model`, with its numeric dynamics.

Everything else in ssmm_pin (the NMPC prediction model, the ADRC nominal model, the plant) is
built from a :class:`Robot`. Joints and frames are looked up by name, never by fixed offsets.
:func:`~ssmm_pin.model.loading.load_robot` builds one (with another arm mounted, if asked);
:func:`~ssmm_pin.model.build.robot_from_urdf` builds one from an SSMM URDF as it is.

Conventions (SI units throughout):

- ``q`` is Pinocchio's configuration (size ``nq``): ``base_x`` [m], ``base_y`` [m], ``base_yaw`` as
  (cos, sin) of the heading (a continuous joint), then the arm joints [rad] (a continuous arm
  joint as (cos, sin) too). Read and write positions and errors through the manifold methods
  (:meth:`Robot.coordinates`, :meth:`Robot.with_arm`, :meth:`Robot.difference`, ...), never by
  indexing ``q``.
- ``v`` is the generalized velocity (size ``nv``): [m/s, m/s, rad/s, arm rad/s].
- ``u`` is the paper's input (eq. 7): ``[tau_b, F_b, tau_1, ..., tau_n]``: the yaw torque [N m],
  the traction force along the heading [N], the arm torques [N m]. ``B(q) u`` maps it to
  generalized forces.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ssmm_pin.errors import FrameNotFoundError, JointNotFoundError, SsmmError
from ssmm_pin.model.urdf import BASE_JOINT_NAMES

__all__ = ["JointInfo", "Robot"]


@dataclass(frozen=True)
class JointInfo:
    """Where a named joint lives in ``q`` and ``v``."""

    name: str
    id: int
    idx_q: int
    idx_v: int
    nq: int
    nv: int


class Robot:
    """An SSMM model: the planar base joints plus a fixed-base arm, loaded from a URDF.

    Build it with :func:`~ssmm_pin.model.loading.load_robot`. The Pinocchio model is the single
    source of truth; numeric methods use Pinocchio's algorithms (CRBA, RNEA, ABA, energies) and
    :meth:`SymbolicDynamics.for_robot <ssmm_pin.dynamics.symbolic.SymbolicDynamics.for_robot>`
    returns the same algorithms as named ``casadi.Function`` objects.
    """

    def __init__(self, model: pin.Model, urdf_path: Path, ee_frame: str, visual_model: pin.GeometryModel | None = None):
        self.model = model
        self.data = model.createData()
        self.urdf_path = Path(urdf_path)
        self.visual_model = visual_model
        if not model.existFrame(ee_frame):
            raise FrameNotFoundError(
                f"{urdf_path}: no frame named '{ee_frame}' for the end effector "
                f"(frames: {[f.name for f in model.frames]})"
            )
        self.ee_frame = ee_frame
        self.ee_frame_id = model.getFrameId(ee_frame)
        self.base_joint_names = BASE_JOINT_NAMES
        self.arm_joint_names = tuple(n for n in list(model.names)[1:] if n not in BASE_JOINT_NAMES)
        self._joints = {
            name: JointInfo(
                name=name,
                id=jid,
                idx_q=model.joints[jid].idx_q,
                idx_v=model.joints[jid].idx_v,
                nq=model.joints[jid].nq,
                nv=model.joints[jid].nv,
            )
            for jid, name in enumerate(model.names)
            if jid > 0
        }
        for name in self.arm_joint_names:
            j = self._joints[name]
            if j.nv != 1 or j.nq not in (1, 2):
                raise SsmmError(
                    f"{urdf_path}: arm joint '{name}' has nq={j.nq}, nv={j.nv}; the arm's joints must "
                    "have one degree of freedom (revolute, prismatic or continuous)"
                )

    # ------------------------------------------------------------------ sizes and names
    @property
    def nq(self) -> int:
        """Size of the configuration vector."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Number of degrees of freedom."""
        return self.model.nv

    @property
    def n_arm(self) -> int:
        """Number of arm joints."""
        return len(self.arm_joint_names)

    @property
    def nu(self) -> int:
        """Size of the paper's input ``u = [tau_b, F_b, tau_1..tau_n]``."""
        return 2 + self.n_arm

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the entries of ``u``."""
        return ("tau_b", "F_b") + tuple(f"tau_{n}" for n in self.arm_joint_names)

    def joint(self, name: str) -> JointInfo:
        """Index information of the joint called ``name``.

        Returns:
            Its name, Pinocchio id, first indices in ``q`` and ``v``, and sizes there.

        Raises:
            JointNotFoundError: listing the joints of the model.
        """
        try:
            return self._joints[name]
        except KeyError:
            raise JointNotFoundError(
                f"no joint named '{name}' in {self.urdf_path} (joints: {list(self._joints)})"
            ) from None

    def frame_id(self, name: str) -> int:
        """Pinocchio index of the frame ``name``.

        Returns:
            The frame's index in ``model.frames``.

        Raises:
            FrameNotFoundError: listing the frames of the model.
        """
        if not self.model.existFrame(name):
            raise FrameNotFoundError(
                f"no frame named '{name}' in {self.urdf_path} (frames: {[f.name for f in self.model.frames]})"
            )
        return self.model.getFrameId(name)

    @cached_property
    def arm_idx_q(self) -> np.ndarray:
        """First index of each arm joint in ``q`` (a continuous joint holds (cos, sin) there: read
        and write positions with :meth:`coordinates`, :meth:`with_arm` and :meth:`difference`)."""
        return np.array([self._joints[n].idx_q for n in self.arm_joint_names], dtype=int)

    @cached_property
    def arm_idx_v(self) -> np.ndarray:
        """Indices of the arm joints in ``v``."""
        return np.array([self._joints[n].idx_v for n in self.arm_joint_names], dtype=int)

    @cached_property
    def base_idx_v(self) -> list[int]:
        """Indices of ``base_x``, ``base_y``, ``base_yaw`` in ``v`` (and in :meth:`coordinates`)."""
        return [self._joints[n].idx_v for n in self.base_joint_names]

    @cached_property
    def continuous_idx_q(self) -> list[int]:
        """First index in ``q`` of every continuous joint's (cos, sin) pair (the yaw's included)."""
        return [j.idx_q for j in self._joints.values() if j.nq == 2]

    @cached_property
    def content_hash(self) -> str:
        """Hash of the model's full content (used to key caches of generated code)."""
        return hashlib.sha256(self.model.saveToString().encode()).hexdigest()[:16]

    # ------------------------------------------------------------------ configuration manifold
    # The one place that says how configurations are moved and compared: Pinocchio's integrate and
    # difference (a continuous joint, the base yaw included, is a unit complex number (cos, sin) in
    # q). Everything else reads positions as coordinates and errors as differences.
    def integrate(self, q: np.ndarray, dv: np.ndarray) -> np.ndarray:
        """``q`` moved by the tangent step ``dv`` (nv) [m, rad] (Pinocchio's ``integrate``).

        Returns:
            The configuration, shape (nq,).
        """
        return pin.integrate(self.model, np.asarray(q, dtype=float), np.asarray(dv, dtype=float))

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """The tangent step ``dv`` (nv) from ``q0`` to ``q1`` [m, rad] (Pinocchio's ``difference``:
        a continuous joint's in (-pi, pi]).

        Returns:
            The step, shape (nv,).
        """
        return pin.difference(self.model, np.asarray(q0, dtype=float), np.asarray(q1, dtype=float))

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """Positions (nv) of every joint of ``q``: base x, y [m], yaw [rad], arm joints [rad or m]
        (the difference from the neutral configuration: continuous joints in (-pi, pi]).

        Returns:
            The positions, shape (nv,).
        """
        return self.difference(self._neutral, q)

    def from_coordinates(self, c: np.ndarray) -> np.ndarray:
        """The configuration of the joint positions ``c`` (nv) (inverse of :meth:`coordinates`).

        Returns:
            The configuration, shape (nq,).
        """
        return self.integrate(self._neutral, c)

    @cached_property
    def _neutral(self) -> np.ndarray:
        return pin.neutral(self.model)

    def heading(self, q: np.ndarray | ca.SX | ca.MX) -> tuple:
        """``(cos yaw, sin yaw)`` of the base in ``q`` (NumPy or CasADi): the yaw joint's own
        coordinates when it is continuous, else the cosine and sine of its angle.

        Returns:
            ``(cos yaw, sin yaw)``, of ``q``'s kind (floats, or CasADi expressions).
        """
        j = self.joint("base_yaw")
        if j.nq == 2:
            return q[j.idx_q], q[j.idx_q + 1]
        if isinstance(q, (ca.SX, ca.MX)):
            return ca.cos(q[j.idx_q]), ca.sin(q[j.idx_q])
        return np.cos(q[j.idx_q]), np.sin(q[j.idx_q])

    def normalized(self, q: np.ndarray | ca.SX | ca.MX) -> np.ndarray | ca.SX | ca.MX:
        """``q`` with each continuous joint's (cos, sin) scaled onto the unit circle (NumPy or
        CasADi). Pinocchio's ``difference`` reads a pair off the circle as no angle at all (0), so
        a symbolic difference of states that an optimizer moves off it normalizes them first: its
        derivative then has no radial part, as the angle itself.

        Returns:
            The normalized configuration, shape (nq,), a NumPy array or a CasADi expression for a
            symbolic ``q``.
        """
        if not isinstance(q, (ca.SX, ca.MX)):
            return pin.normalize(self.model, np.asarray(q, dtype=float))
        out = ca.vertcat(q)
        for i in self.continuous_idx_q:
            out[i : i + 2] = q[i : i + 2] / ca.norm_2(q[i : i + 2])
        return out

    def arm_positions(self, q: np.ndarray) -> np.ndarray:
        """The arm joints' positions in ``q`` [rad or m] (continuous joints in (-pi, pi]).

        Returns:
            The positions, shape (n_arm,).
        """
        return self.coordinates(q)[self.arm_idx_v]

    def with_arm(self, q: np.ndarray, arm: ArrayLike) -> np.ndarray:
        """``q`` with the arm joints at the positions ``arm`` [rad or m].

        Returns:
            A new configuration, shape (nq,); ``q`` is not changed.
        """
        c = self.coordinates(q)
        c[self.arm_idx_v] = np.asarray(arm, dtype=float)
        return self.from_coordinates(c)

    def arm_errors(self, q: np.ndarray, arm_ref: ArrayLike) -> np.ndarray:
        """Arm reference minus the arm's positions in ``q`` [rad or m]: a difference on the
        manifold, so a continuous joint's error is the short way round (in (-pi, pi]).

        Returns:
            The errors, shape (n_arm,).
        """
        return self.difference(q, self.with_arm(q, arm_ref))[self.arm_idx_v]

    @cached_property
    def arm_position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper position limits per arm joint [rad or m] from the URDF; a continuous
        joint has none (-inf, inf)."""
        lo, hi = np.full(self.n_arm, -np.inf), np.full(self.n_arm, np.inf)
        for k, name in enumerate(self.arm_joint_names):
            j = self._joints[name]
            if j.nq == 1:
                lo[k], hi[k] = self.model.lowerPositionLimit[j.idx_q], self.model.upperPositionLimit[j.idx_q]
        return lo, hi

    @cached_property
    def limited_arm_idx_q(self) -> np.ndarray:
        """Indices in ``q`` of the arm joints that have position limits (not continuous)."""
        lo, hi = self.arm_position_limits
        keep = np.isfinite(lo) | np.isfinite(hi)
        return self.arm_idx_q[keep]

    def configuration(
        self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, arm: ArrayLike | None = None
    ) -> np.ndarray:
        """Configuration ``q`` from a base pose (x, y [m], yaw [rad]) and arm positions [rad].

        Returns:
            The configuration, shape (nq,) (the arm at its neutral positions when ``arm`` is None).
        """
        c = np.zeros(self.nv)
        c[self.base_idx_v] = (x, y, yaw)
        if arm is not None:
            c[self.arm_idx_v] = np.asarray(arm, dtype=float)
        return self.from_coordinates(c)

    def base_pose(self, q: np.ndarray) -> np.ndarray:
        """Base pose ``[x, y, yaw]`` from ``q`` (yaw in (-pi, pi] when the yaw joint is continuous).

        Returns:
            ``[x, y, yaw]`` [m, m, rad], shape (3,).
        """
        return self.coordinates(q)[self.base_idx_v]

    def random_configuration(self, rng: np.random.Generator, yaw_turns: float = 3.0) -> np.ndarray:
        """A random configuration within the arm limits (continuous joints over a turn), with a
        yaw over several turns.

        Returns:
            The configuration, shape (nq,).
        """
        lo, hi = self.arm_position_limits
        lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
        return self.configuration(
            x=rng.uniform(-20, 20),
            y=rng.uniform(-20, 20),
            yaw=rng.uniform(-2 * np.pi * yaw_turns, 2 * np.pi * yaw_turns),
            arm=rng.uniform(lo, hi),
        )

    # ------------------------------------------------------------------ input map
    def input_map(self, q: np.ndarray) -> np.ndarray:
        """``B(q)`` (nv x nu): generalized forces from ``u = [tau_b, F_b, tau_1..]``.

        ``F_b`` [N] acts along the heading, ``tau_b`` [N m] about the vertical axis, each arm
        torque [N m] on its joint.

        Returns:
            ``B(q)``, shape (nv, nu).
        """
        _, _, yaw = self.base_pose(q)
        B = np.zeros((self.nv, self.nu))
        B[self.joint("base_yaw").idx_v, 0] = 1.0
        B[self.joint("base_x").idx_v, 1] = np.cos(yaw)
        B[self.joint("base_y").idx_v, 1] = np.sin(yaw)
        for k, iv in enumerate(self.arm_idx_v):
            B[iv, 2 + k] = 1.0
        return B

    @cached_property
    def input_limits(self) -> np.ndarray:
        """Bounds ``|u_i| <= limit_i`` from the URDF efforts: [N m, N, N m...] (section 6.1)."""
        eff = self.model.effortLimit
        return np.array(
            [eff[self.joint("base_yaw").idx_v], eff[self.joint("base_x").idx_v]] + [eff[i] for i in self.arm_idx_v]
        )

    @property
    def damping(self) -> np.ndarray:
        """Viscous friction per DoF (URDF ``<dynamics damping>``, Table 3's b1..b5) [N s/m or N m s/rad]."""
        return np.asarray(self.model.damping, dtype=float).copy()

    # ------------------------------------------------------------------ numeric dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Full symmetric joint-space inertia ``M(q)`` (CRBA, including armature).

        Returns:
            ``M(q)`` [kg, kg m, kg m^2], shape (nv, nv).
        """
        M = pin.crba(self.model, self.data, q).copy()
        return np.triu(M) + np.triu(M, 1).T

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Coriolis matrix ``C(q, v)`` with ``Mdot - 2 C`` skew-symmetric.

        Returns:
            ``C(q, v)``, shape (nv, nv).
        """
        return pin.computeCoriolisMatrix(self.model, self.data, q, v).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Generalized gravity ``G(q)`` (RNEA with v = a = 0).

        Returns:
            ``G(q)`` [N, N m], shape (nv,).
        """
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``C(q, v) v + G(q)`` (RNEA with a = 0).

        Returns:
            ``C(q, v) v + G(q)`` [N, N m], shape (nv,).
        """
        return pin.nonLinearEffects(self.model, self.data, q, v).copy()

    def rnea(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Inverse dynamics ``M a + C v + G`` (RNEA).

        Returns:
            The generalized forces [N, N m], shape (nv,).
        """
        return pin.rnea(self.model, self.data, q, v, a).copy()

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Accelerations ``M^-1 (tau - C v - G)`` (ABA); ``tau`` are generalized forces.

        Returns:
            The accelerations [m/s^2, rad/s^2], shape (nv,).
        """
        return pin.aba(self.model, self.data, q, v, tau).copy()

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """``1/2 v^T M(q) v`` [J], including the armature.

        Returns:
            The kinetic energy [J].
        """
        return float(pin.computeKineticEnergy(self.model, self.data, q, v))

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential energy ``P(q)`` [J] (zero at height 0).

        Returns:
            The potential energy [J].
        """
        return float(pin.computePotentialEnergy(self.model, self.data, q))

    def frame_position(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """World position [m] of ``frame`` (default: the end effector).

        Returns:
            The position [m], shape (3,).
        """
        fid = self.ee_frame_id if frame is None else self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[fid].translation.copy()

    def center_of_mass(self, q: np.ndarray) -> np.ndarray:
        """World position of the whole robot's centre of mass [m].

        Returns:
            The position [m], shape (3,).
        """
        return pin.centerOfMass(self.model, self.data, q).copy()

    @property
    def total_mass(self) -> float:
        """Mass of the whole robot [kg]."""
        return float(sum(i.mass for i in self.model.inertias))

    def __repr__(self) -> str:
        return (
            f"Robot({self.urdf_path.name}: nq={self.nq}, nv={self.nv}, "
            f"arm={list(self.arm_joint_names)}, ee='{self.ee_frame}', mass={self.total_mass:.3f} kg)"
        )
