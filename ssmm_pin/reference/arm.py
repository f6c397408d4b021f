"""Arm references: a square of end-effector targets turned into joint angles by Pinocchio IK."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ssmm_pin.angles import wrap_angle
from ssmm_pin.errors import TrajectoryError, UnreachableTargetError

if TYPE_CHECKING:
    from ssmm_pin.model.robot import Robot

#: The paper's corner-change instants of the circle test (15, 65, 115 s of a 190 s run), as fractions.
PAPER_SWITCH_FRACTIONS = (15 / 190, 65 / 190, 115 / 190)


@dataclass(frozen=True)
class ArmSquare:
    """End-effector square in the base frame; each corner is held, then the next one.

    Attributes:
        width: side along the base's y axis [m].
        height: side along the vertical [m].
        center: centre of the square relative to the shoulder (origin of the second arm joint),
            in the base frame [m]. The default lies inside the Table 3 arm's thin reach shell
            (0.120 m to 0.158 m from the shoulder); the paper's 0.35 m x 0.25 m square does not.
        switch_fractions: fractions of the run where the target moves to the next corner.
    """

    width: float = 0.04
    height: float = 0.03
    center: tuple[float, float, float] = (0.14, 0.0, 0.03)
    switch_fractions: tuple[float, ...] = PAPER_SWITCH_FRACTIONS

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", tuple(float(c) for c in self.center))
        object.__setattr__(self, "switch_fractions", tuple(float(c) for c in self.switch_fractions))
        if len(self.center) != 3:
            raise TrajectoryError(f"arm square: center needs 3 coordinates [m], got {self.center}")
        if self.width < 0 or self.height < 0:
            raise TrajectoryError("arm square: width and height must be >= 0 m")
        f = self.switch_fractions
        if any(not 0 < a < 1 for a in f) or list(f) != sorted(f):
            raise TrajectoryError(f"arm square: switch_fractions must increase within (0, 1), got {f}")

    def corners(self) -> np.ndarray:
        """The corners (relative to the shoulder, base frame) in visiting order [m].

        Returns:
            The corners [m], shape (4, 3).
        """
        c = np.array(self.center)
        w, h = self.width / 2, self.height / 2
        offsets = [(-w, -h), (w, -h), (w, h), (-w, h)]
        return np.array([c + np.array([0.0, dy, dz]) for dy, dz in offsets])


def shoulder_position(robot: Robot) -> np.ndarray:
    """Shoulder (origin of the second arm joint, or the first) at the neutral configuration,
    relative to the base frame origin [m]."""
    q0 = robot.configuration()
    names = robot.arm_joint_names
    joint = robot.joint(names[1] if len(names) > 1 else names[0])
    pin.forwardKinematics(robot.model, robot.data, q0)
    base = robot.frame_position(q0, "base_link")
    return robot.data.oMi[joint.id].translation - base


def arm_reach(robot: Robot) -> float:
    """Upper bound of the end effector's distance from the shoulder [m] (sum of segment lengths).

    Returns:
        The reach [m].
    """
    q0 = robot.configuration()
    pin.forwardKinematics(robot.model, robot.data, q0)
    pin.updateFramePlacements(robot.model, robot.data)
    names = robot.arm_joint_names
    start = 1 if len(names) > 1 else 0
    pts = [robot.data.oMi[robot.joint(n).id].translation for n in names[start:]]
    pts.append(robot.data.oMf[robot.ee_frame_id].translation)
    return float(sum(np.linalg.norm(b - a) for a, b in zip(pts[:-1], pts[1:])))


def _bounded_step(J: np.ndarray, err: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``argmin |J dq - err|^2 + 1e-6 |dq|^2`` with ``lo <= dq <= hi`` (ProxQP, box constraints):
    the damped least-squares step when the joint limits cut it. Clipping the free step instead
    turns it away from the target, and the iteration stalled against a limit 1-2 cm short of
    targets the arm reaches (UR5, UR10 of example-robot-data)."""
    import proxsuite

    n = J.shape[1]
    qp = proxsuite.proxqp.dense.QP(n, 0, 0, True)
    qp.settings.eps_abs = 1e-10
    qp.settings.verbose = False
    qp.init(J.T @ J + 1e-6 * np.eye(n), -J.T @ err, None, None, None, None, None, lo, hi)
    qp.solve()
    return np.clip(qp.results.x, lo, hi)


def solve_ik(
    robot: Robot,
    target: np.ndarray,
    q_arm0: ArrayLike | None = None,
    tol: float = 1e-6,
    max_iter: int = 200,
    margin: float = 0.02,
) -> np.ndarray:
    """Arm joint angles [rad] putting the end effector at ``target`` (base frame, relative to the
    base origin) [m], within the joint limits (damped least squares on Pinocchio's frame
    Jacobian, projected on the limits shrunk by ``margin`` of each joint's range, so that a
    reference never sits on a limit the controllers must respect; several starts).

    When no start reaches the target, a second pass runs from the same starts with steps of at
    most :data:`IK_TRUST` rad and the joint limits inside each step's least-squares problem
    (:func:`_bounded_step`): the full steps overshoot far from the solution and the clip
    stalls them against a limit (UR5/UR10 with their limited joints missed reachable targets by
    2-6 cm). The first pass is the original scheme, so every target it reached keeps its angles.

    Returns:
        The arm's joint angles [rad], shape (n_arm,).

    Raises:
        UnreachableTargetError: no start reaches the target within 1e-4 m; the message gives
            the target, its distance from the shoulder and the arm's reach.
    """
    lo, hi = robot.arm_position_limits
    continuous = ~(np.isfinite(lo) & np.isfinite(hi))
    # A continuous joint has no limits: its angle moves freely (within two turns, never reached)
    # and is given back in (-pi, pi]; the starts cover one turn.
    lo, hi = np.where(continuous, -2 * np.pi, lo), np.where(continuous, 2 * np.pi, hi)
    span = np.where(continuous, 0.0, hi - lo)
    lo, hi = lo + margin * span, hi - margin * span
    start_lo, start_hi = np.where(continuous, -np.pi, lo), np.where(continuous, np.pi, hi)
    base = robot.frame_position(robot.configuration(), "base_link")
    target_w = base + np.asarray(target, dtype=float)
    rng = np.random.default_rng(0)
    starts = [np.zeros(robot.n_arm) if q_arm0 is None else np.asarray(q_arm0, dtype=float)]
    starts += [rng.uniform(start_lo, start_hi) for _ in range(15)]
    best, best_err = starts[0], np.inf
    for careful in (False, True):
        for qa in starts:
            qa = _descend(robot, target_w, np.clip(qa, lo, hi), lo, hi, tol, max_iter, careful)
            e = float(np.linalg.norm(target_w - robot.frame_position(robot.configuration(arm=qa))))
            if e < best_err:
                best, best_err = qa, e
            if e < tol:
                return _wrapped(best, continuous)
    if best_err > 1e-4:
        dist = np.linalg.norm(np.asarray(target) - shoulder_position(robot))
        raise UnreachableTargetError(
            f"arm target {np.round(target, 4).tolist()} m (base frame) is unreachable: it lies "
            f"{dist:.4f} m from the shoulder, the arm's reach is {arm_reach(robot):.4f} m "
            f"(closest IK solution misses by {best_err:.4f} m within the joint limits)"
        )
    return _wrapped(best, continuous)


def _wrapped(qa: np.ndarray, continuous: np.ndarray) -> np.ndarray:
    """``qa`` with the continuous joints' angles in (-pi, pi]."""
    return np.where(continuous, wrap_angle(qa), qa)


#: Largest joint step [rad] of :func:`solve_ik`'s second pass.
IK_TRUST = 0.5


def _descend(
    robot: Robot,
    target_w: np.ndarray,
    qa: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    tol: float,
    max_iter: int,
    careful: bool,
) -> np.ndarray:
    """Damped least-squares iterations from ``qa`` towards ``target_w``, the target in the world
    frame [m]; ``careful``: trust-region steps with the limits inside the step (see
    :func:`solve_ik`)."""
    model, data = robot.model, robot.data
    for _ in range(max_iter):
        q = robot.configuration(arm=qa)
        pin.framesForwardKinematics(model, data, q)
        err = target_w - data.oMf[robot.ee_frame_id].translation
        if np.linalg.norm(err) < tol:
            break
        J = pin.computeFrameJacobian(model, data, q, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3, robot.arm_idx_v]
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(3), err)
        if careful:
            norm = np.linalg.norm(dq)
            if norm > IK_TRUST:
                dq *= IK_TRUST / norm
            if np.any(qa + dq < lo) or np.any(qa + dq > hi):
                dq = _bounded_step(J, err, np.maximum(lo - qa, -IK_TRUST), np.minimum(hi - qa, IK_TRUST))
        qa = np.clip(qa + dq, lo, hi)
    return qa


@dataclass(frozen=True)
class ArmReference:
    """Piecewise-constant arm joint references from an :class:`ArmSquare`."""

    square: ArmSquare
    targets: np.ndarray  # corners in the base frame relative to the base origin [m]
    joint_angles: np.ndarray  # (n_corners, n_arm) [rad]
    duration: float

    @classmethod
    def build(cls, robot: Robot, square: ArmSquare, duration: float) -> ArmReference:
        """The corners' joint angles by :func:`solve_ik`.

        Raises:
            UnreachableTargetError: a corner is out of the arm's reach; the message also gives a
                centre where this arm reaches the whole square (:func:`reachable_center`), if any.
        """
        try:
            return cls._solved(robot, square, duration)
        except UnreachableTargetError as exc:
            keys = f"arm.center = {list(square.center)} m, arm.width = {square.width} m, arm.height = {square.height} m"
            center = reachable_center(robot, square)
            if center is None:
                raise UnreachableTargetError(f"the arm square ({keys}): {exc}") from exc
            error = UnreachableTargetError(
                f"the arm square ({keys}): {exc}; this arm reaches the same square centred at {list(center)} m "
                f"from its shoulder (base frame): set arm.center = {list(center)}"
            )
            error.center = center
            raise error from exc

    @classmethod
    def _solved(cls, robot: Robot, square: ArmSquare, duration: float) -> ArmReference:
        targets = square.corners() + shoulder_position(robot)
        angles, prev = [], None
        for target in targets:
            prev = solve_ik(robot, target, q_arm0=prev)
            angles.append(prev)
        return cls(square=square, targets=targets, joint_angles=np.array(angles), duration=duration)

    def index(self, t: ArrayLike) -> np.ndarray:
        """Index of the held corner at times ``t`` [s]."""
        edges = np.array(self.square.switch_fractions) * self.duration
        return np.minimum(np.searchsorted(edges, np.asarray(t), side="right"), len(self.targets) - 1)

    def angles(self, t: ArrayLike) -> np.ndarray:
        """Joint references at times ``t`` [s], shape (len(t), n_arm)."""
        return self.joint_angles[self.index(np.atleast_1d(t))]


#: Workspace samples (random configurations within the joint limits) and how many of them
#: :func:`reachable_center` tries as centres, nearest to the wanted centre first.
WORKSPACE_SAMPLES, CENTRE_TRIES = 2000, 12


def reachable_center(robot: Robot, square: ArmSquare, seed: int = 0) -> tuple[float, float, float] | None:
    """A centre for ``square`` (relative to the shoulder, base frame, rounded to 1 cm) [m] at which
    ``robot``'s arm reaches all four corners within its joint limits, or ``None``.

    The candidates are end-effector positions of random configurations within the limits, tried
    nearest to ``square.center`` first; each is checked by solving the corners' IK. For an arm
    whose workspace lies elsewhere than the paper's arm's (the TALOS left arm reaches sideways).
    """
    lo, hi = robot.arm_position_limits
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    rng = np.random.default_rng(seed)
    base = robot.frame_position(robot.configuration(), "base_link")
    origin = base + shoulder_position(robot)
    points = np.array(
        [robot.frame_position(robot.configuration(arm=rng.uniform(lo, hi))) - origin for _ in range(WORKSPACE_SAMPLES)]
    )
    order = np.argsort(np.linalg.norm(points - np.array(square.center), axis=1))
    for point in points[order[:CENTRE_TRIES]]:
        cx, cy, cz = (float(c) for c in np.round(point, 2))
        center = (cx, cy, cz)
        try:
            ArmReference._solved(robot, ArmSquare(square.width, square.height, center, square.switch_fractions), 1.0)
        except UnreachableTargetError:
            continue
        return center
    return None
