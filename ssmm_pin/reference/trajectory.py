"""Trajectories from outside: time-stamped samples (a planner's CSV), waypoints with a speed
profile, and the check that the robot can follow them.

A :class:`Trajectory` holds the base's positions ``x, y`` [m] at instants ``t`` [s] and optionally
its heading ``yaw`` [rad]. Its speeds come from a cubic spline through the samples (scipy's
``CubicSpline``, not-a-knot ends): ``v`` is the spline velocity along the heading [m/s], ``w`` the
heading's rate [rad/s] (the spline of the unwrapped ``yaw`` when given; else the heading is the
direction of travel, ``w`` its curvature times the speed, and the heading holds while the base
stands). Before its first and after its last sample the reference holds the end pose at rest.

:func:`read_csv` reads a CSV file with the columns ``t, x, y`` and optionally ``yaw``, the arm's
joints (by their names, [rad]) or an end-effector target ``ee_x, ee_y, ee_z`` (base frame,
relative to the base origin [m], turned into joint angles by :func:`~ssmm_pin.reference.solve_ik`);
the arm's angles are interpolated linearly between samples. :func:`waypoints_trajectory` drives a
spline through waypoints with a trapezoidal speed profile. :func:`check_feasible` checks the
speeds against the URDF's velocity limits and the inputs the motion needs against the input
bounds, and names the first sample that asks for more.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ssmm_pin.errors import InfeasibleTrajectoryError, TrajectoryError
from ssmm_pin.reference.paths import BaseReference

if TYPE_CHECKING:
    from ssmm_pin.model.robot import Robot

__all__ = [
    "ArmTrajectory",
    "Trajectory",
    "check_feasible",
    "read_csv",
    "waypoints_trajectory",
]

#: Below this speed the base stands and its heading holds [m/s].
STANDING_SPEED = 1e-3
#: Samples of the dense grid per sample interval (heading, travelled distance) [-].
GRID_PER_INTERVAL = 8
#: The sideways speed a skid-steer base may be asked for: this plus a share of its speed [m/s, -].
LATERAL_SPEED, LATERAL_SHARE = 0.05, 0.1
#: The end-effector target's columns.
EE_COLUMNS = ("ee_x", "ee_y", "ee_z")


def _increasing(t: np.ndarray, source: str) -> None:
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise TrajectoryError(f"{source}: t must increase, but sample {k} (t = {t[k]:g} s) follows t = {t[k - 1]:g} s")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A time-stamped base trajectory (see the module docstring); a
    :class:`~ssmm_pin.reference.ReferenceLike`.

    Attributes:
        t: the sample instants [s], increasing.
        x, y: the base positions [m].
        yaw: the headings [rad] (``None``: the direction of travel).
        source: where the samples came from (errors name it).
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray | None = None
    source: str = "trajectory"
    _grid: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline

        arrays = {k: np.asarray(getattr(self, k), dtype=float).ravel() for k in ("t", "x", "y")}
        if self.yaw is not None:
            arrays["yaw"] = np.unwrap(np.asarray(self.yaw, dtype=float).ravel())
        n = arrays["t"].size
        if n < 2:
            raise TrajectoryError(f"{self.source}: a trajectory needs at least 2 samples, got {n}")
        for k, a in arrays.items():
            if a.size != n:
                raise TrajectoryError(f"{self.source}: {k} has {a.size} samples, t has {n}")
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise TrajectoryError(f"{self.source}: {k} of sample {int(bad[0])} is not a finite number")
            object.__setattr__(self, k, a)
        _increasing(arrays["t"], self.source)
        xy = CubicSpline(arrays["t"], np.column_stack([arrays["x"], arrays["y"]]))
        grid = np.unique(np.concatenate([np.linspace(a, b, GRID_PER_INTERVAL + 1) for a, b in zip(self.t, self.t[1:])]))
        d = xy(grid, 1)
        speed = np.hypot(d[:, 0], d[:, 1])
        if self.yaw is None:
            heading = np.arctan2(d[:, 1], d[:, 0])
            moving = speed > STANDING_SPEED
            if moving.any():  # standing: the heading of the last motion (the first one's before it)
                index = np.where(moving, np.arange(grid.size), -1)
                index = np.maximum.accumulate(index)
                index[index < 0] = np.flatnonzero(moving)[0]
                heading = heading[index]
            else:
                heading = np.zeros_like(grid)
            yaw_spline = None
            heading = np.unwrap(heading)
        else:
            yaw_spline = CubicSpline(self.t, self.yaw)
            heading = yaw_spline(grid)
        v = np.cos(heading) * d[:, 0] + np.sin(heading) * d[:, 1]
        s = np.concatenate([[0.0], np.cumsum(0.5 * (np.abs(v[1:]) + np.abs(v[:-1])) * np.diff(grid))])
        object.__setattr__(self, "_grid", {"t": grid, "yaw": heading, "s": s, "xy": xy, "yaw_spline": yaw_spline})

    @property
    def duration(self) -> float:
        """Time from the first sample to the last [s]."""
        return float(self.t[-1] - self.t[0])

    def sample(self, t: ArrayLike) -> BaseReference:
        """The base reference at the instants ``t`` [s] (held at rest outside the samples).

        Returns:
            The base reference, one entry per instant.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        g = self._grid
        inside = (t >= self.t[0]) & (t <= self.t[-1])
        tc = np.clip(t, self.t[0], self.t[-1])
        pos, d, dd = g["xy"](tc), g["xy"](tc, 1), g["xy"](tc, 2)
        if g["yaw_spline"] is None:
            yaw = np.interp(tc, g["t"], g["yaw"])
            speed2 = d[:, 0] ** 2 + d[:, 1] ** 2
            moving = speed2 > STANDING_SPEED**2
            w = np.where(moving, (d[:, 0] * dd[:, 1] - d[:, 1] * dd[:, 0]) / np.maximum(speed2, STANDING_SPEED**2), 0.0)
        else:
            yaw, w = g["yaw_spline"](tc), g["yaw_spline"](tc, 1)
        v = np.cos(yaw) * d[:, 0] + np.sin(yaw) * d[:, 1]
        return BaseReference(
            t=t,
            x=pos[:, 0],
            y=pos[:, 1],
            yaw=yaw,
            v=np.where(inside, v, 0.0),
            w=np.where(inside, w, 0.0),
            s=np.interp(tc, g["t"], g["s"]),
        )

    def lateral_speed(self, t: ArrayLike) -> np.ndarray:
        """The spline's speed across the heading at ``t`` [m/s] (a skid-steer base has none).

        Returns:
            The lateral speeds [m/s], shape (len(t),).
        """
        tc = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), self.t[0], self.t[-1])
        d = self._grid["xy"](tc, 1)
        yaw = self.sample(tc).yaw
        return -np.sin(yaw) * d[:, 0] + np.cos(yaw) * d[:, 1]


@dataclass(frozen=True, eq=False)
class ArmTrajectory:
    """Arm joint references at instants, linear between them, held outside them.

    Attributes:
        t: the sample instants [s], increasing.
        joint_angles: (len(t), n_arm) [rad].
    """

    t: np.ndarray
    joint_angles: np.ndarray

    def angles(self, t: ArrayLike) -> np.ndarray:
        """Joint references at the instants ``t`` [s], shape (len(t), n_arm).

        Returns:
            The joint references [rad], shape (len(t), n_arm).
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.column_stack([np.interp(t, self.t, a) for a in self.joint_angles.T])

    def rates(self) -> np.ndarray:
        """The joint rates between samples [rad/s], shape (len(t) - 1, n_arm).

        Returns:
            The rates [rad/s], shape (len(t) - 1, n_arm).
        """
        return np.diff(self.joint_angles, axis=0) / np.diff(self.t)[:, None]


def _read_rows(path: Path) -> tuple[list[str], np.ndarray]:
    """The header and the numbers of a CSV file."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise TrajectoryError(f"reference.file {path}: cannot read it ({exc})") from exc
    rows = [r for r in csv.reader(text.splitlines()) if r and not r[0].lstrip().startswith("#")]
    if len(rows) < 2:
        raise TrajectoryError(f"reference.file {path}: needs a header row (t, x, y, ...) and samples")
    header = [h.strip() for h in rows[0]]
    values = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise TrajectoryError(
                f"reference.file {path}: line {i + 2} has {len(row)} values, the header {len(header)}"
            )
        for j, cell in enumerate(row):
            try:
                values[i, j] = float(cell)
            except ValueError:
                raise TrajectoryError(
                    f"reference.file {path}: line {i + 2}, column {header[j]}: {cell!r} is not a number"
                ) from None
    return header, values


def read_csv(path: str | Path, robot: Robot) -> tuple[Trajectory, ArmTrajectory | None]:
    """The base trajectory and, when the file has arm columns, the arm's (see the module
    docstring) of the CSV file ``path`` for ``robot``.

    Returns:
        The pair ``(base, arm)`` of the base's :class:`Trajectory`, and the arm's :class:`ArmTrajectory` or
        ``None`` when the file has no arm columns.

    Raises:
        TrajectoryError: a missing file, a missing or unknown column, a value that is no number,
            instants that do not increase.
        UnreachableTargetError: an end-effector target the arm does not reach.
    """
    from ssmm_pin.reference.arm import solve_ik

    path = Path(path)
    if not path.is_file():
        raise TrajectoryError(f"reference.file {path}: no such file")
    header, values = _read_rows(path)
    joints = list(robot.arm_joint_names)
    valid = ["t", "x", "y", "yaw", *joints, *EE_COLUMNS]
    unknown = [h for h in header if h not in valid]
    missing = [h for h in ("t", "x", "y") if h not in header]
    if unknown or missing or len(set(header)) != len(header):
        raise TrajectoryError(
            f"reference.file {path}: columns {header}: "
            + (f"missing {missing}; " if missing else "")
            + (f"unknown {unknown}; " if unknown else "")
            + f"valid: t, x, y (required), yaw, the arm joints {joints} or an end-effector target {list(EE_COLUMNS)}"
        )
    col = {h: values[:, i] for i, h in enumerate(header)}
    base = Trajectory(col["t"], col["x"], col["y"], col.get("yaw"), source=f"reference.file {path}")
    given_joints = [j for j in joints if j in col]
    given_ee = [e for e in EE_COLUMNS if e in col]
    if given_joints and given_ee:
        raise TrajectoryError(f"reference.file {path}: give the arm joints or an end-effector target, not both")
    if given_joints and len(given_joints) != len(joints):
        raise TrajectoryError(f"reference.file {path}: arm columns {given_joints}: need all of {joints}")
    if given_ee and len(given_ee) != len(EE_COLUMNS):
        raise TrajectoryError(f"reference.file {path}: end-effector columns {given_ee}: need all of {list(EE_COLUMNS)}")
    if given_joints:
        return base, ArmTrajectory(base.t, np.column_stack([col[j] for j in joints]))
    if given_ee:
        angles, prev = [], None
        for target in np.column_stack([col[e] for e in EE_COLUMNS]):
            prev = solve_ik(robot, target, q_arm0=prev)
            angles.append(prev)
        return base, ArmTrajectory(base.t, np.array(angles))
    return base, None


def waypoints_trajectory(points: ArrayLike, speed: float, accel: float, sample_time: float = 0.05) -> Trajectory:
    """A trajectory through ``points`` ((n, 2) [m]): a cubic spline in arc length, driven from
    rest to rest with a trapezoidal speed profile (up to ``speed`` [m/s] at ``accel`` [m/s^2]),
    sampled every ``sample_time`` [s], heading along the spline's tangent.

    Returns:
        The trajectory, its samples every ``sample_time`` from rest at the first point to rest at
        the last.

    Raises:
        TrajectoryError: fewer than 2 points, two equal consecutive points, a speed or an
            acceleration that is not > 0.
    """
    from scipy.interpolate import CubicSpline

    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise TrajectoryError(f"reference.waypoints: needs at least 2 points [x, y], got {p.tolist()}")
    if not (speed > 0 and accel > 0):
        raise TrajectoryError(f"reference: speed ({speed} m/s) and accel ({accel} m/s^2) must be > 0")
    chord = np.hypot(*np.diff(p, axis=0).T)
    if np.any(chord <= 0):
        k = int(np.flatnonzero(chord <= 0)[0])
        raise TrajectoryError(f"reference.waypoints: points {k} and {k + 1} are the same, {p[k].tolist()}")
    u = np.concatenate([[0.0], np.cumsum(chord)])
    path = CubicSpline(u, p)
    fine = np.linspace(0.0, u[-1], 50 * len(p))
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path(fine), axis=0).T))])
    length = arc[-1]
    t_ramp = min(speed / accel, np.sqrt(length / accel))  # a short path never reaches the speed
    top = accel * t_ramp
    t_end = 2 * t_ramp + (length - accel * t_ramp**2) / top
    t = np.arange(0.0, t_end, sample_time)
    t = np.append(t, t_end) if t_end - t[-1] > 1e-9 else t
    dist = np.where(
        t < t_ramp,
        0.5 * accel * t**2,
        np.where(
            t < t_end - t_ramp,
            0.5 * accel * t_ramp**2 + top * (t - t_ramp),
            length - 0.5 * accel * np.maximum(t_end - t, 0.0) ** 2,
        ),
    )
    uu = np.interp(dist, arc, fine)
    xy, d = path(uu), path(uu, 1)
    return Trajectory(t, xy[:, 0], xy[:, 1], np.unwrap(np.arctan2(d[:, 1], d[:, 0])), source="reference.waypoints")


def check_feasible(robot: Robot, base: Trajectory, arm: ArmTrajectory | None = None) -> None:
    """Check at each sample of ``base`` that the robot can follow it: the forward speed and the
    yaw rate within the URDF's velocity limits of the base joints, no sideways speed (a skid-steer
    base has none), the arm's rates within its joints' limits, and the inputs the motion needs
    within the input bounds (``u = B(q)^+ (M(q) a + h(q, v) + R(q, v))``: Pinocchio's inverse
    dynamics with the nominal model's friction and ground resistance, on its default ground).

    Raises:
        InfeasibleTrajectoryError: naming the first sample that asks for more, the quantity, its
            value and its bound.
    """
    from ssmm_pin.dynamics.prediction import NominalModel, NominalModelParams

    t = base.t
    ref = base.sample(t)
    limits = np.asarray(robot.model.velocityLimit, dtype=float)
    jx, jy, jw = robot.base_idx_v
    lateral = base.lateral_speed(t)
    arm_rate = np.zeros((len(t), robot.n_arm))
    arm_angles = np.zeros((len(t), robot.n_arm))
    if arm is not None:
        arm_angles = arm.angles(t)
        arm_rate[1:] = arm.rates()
    checks = [
        ("forward speed v [m/s]", np.abs(ref.v), limits[jx]),
        ("yaw rate w [rad/s]", np.abs(ref.w), limits[jw]),
        ("sideways speed [m/s]", np.abs(lateral), LATERAL_SPEED + LATERAL_SHARE * np.abs(ref.v)),
    ]
    for i, name in enumerate(robot.arm_joint_names):
        checks.append((f"{name} rate [rad/s]", np.abs(arm_rate[:, i]), limits[robot.arm_idx_v[i]]))
    for what, value, bound in checks:
        bad = np.flatnonzero(value > bound * (1 + 1e-9))
        if bad.size:
            _infeasible(
                base, int(bad[0]), what, float(value[bad[0]]), float(np.broadcast_to(bound, value.shape)[bad[0]])
            )
    model = NominalModel(robot, NominalModelParams())
    spline = base._grid["xy"]
    acc = spline(t, 2)
    yaw_acc = np.gradient(ref.w, t) if len(t) > 2 else np.zeros(len(t))
    for k in range(len(t)):
        q = robot.configuration(ref.x[k], ref.y[k], ref.yaw[k], arm=arm_angles[k])
        v = np.zeros(robot.nv)
        v[jx], v[jy], v[jw] = ref.v[k] * np.cos(ref.yaw[k]), ref.v[k] * np.sin(ref.yaw[k]), ref.w[k]
        v[robot.arm_idx_v] = arm_rate[k]
        a = np.zeros(robot.nv)
        a[jx], a[jy], a[jw] = acc[k, 0], acc[k, 1], yaw_acc[k]
        tau = robot.rnea(q, v, a) + model.resistance_at(model.state(q, v))
        u = np.linalg.lstsq(robot.input_map(q), tau, rcond=None)[0]
        over = np.flatnonzero(np.abs(u) > robot.input_limits * (1 + 1e-9))
        if over.size:
            i = int(over[0])
            _infeasible(
                base, k, f"input {robot.input_names[i]} it needs", float(abs(u[i])), float(robot.input_limits[i])
            )


def _infeasible(base: Trajectory, k: int, what: str, value: float, bound: float) -> None:
    raise InfeasibleTrajectoryError(
        f"{base.source}: sample {k} (t = {base.t[k]:g} s, x = {base.x[k]:g} m, y = {base.y[k]:g} m) asks for "
        f"{what} {value:.4g}, beyond its bound {bound:.4g}: slow the trajectory down there"
    )
