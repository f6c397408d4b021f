"""Trajectories from outside: a planner's CSV file (speeds by a cubic spline, against the analytic
ones), waypoints with a trapezoidal speed profile, the feasibility check that names the first
offending sample, and a planner-style CSV run closed loop by every controller on both worlds."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from ssmm_pin.errors import InfeasibleTrajectoryError, ScenarioError, TrajectoryError
from ssmm_pin.reference import (
    ArmReferenceLike,
    ReferenceLike,
    Trajectory,
    check_feasible,
    read_csv,
    waypoints_trajectory,
)
from ssmm_pin.scenarios import load_scenario


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> Path:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        w.writerows(np.column_stack(list(columns.values())).tolist())
    return path


def arc(t: np.ndarray, radius: float = 5.0, accel: float = 0.25):
    """A planner's arc: from rest at the origin heading +x, counter-clockwise on a circle of
    ``radius`` [m], the speed rising at ``accel`` [m/s^2]: positions, heading, speed, yaw rate."""
    s = 0.5 * accel * t**2
    th = s / radius
    return radius * np.sin(th), radius * (1 - np.cos(th)), th, accel * t, accel * t / radius


def test_csv_speeds_are_the_splines_and_match_the_analytic_ones(robot, tmp_path):
    t = np.arange(0.0, 4.01, 0.1)
    x, y, yaw, v, w = arc(t)
    for with_yaw in (True, False):
        cols = {"t": t, "x": x, "y": y, **({"yaw": yaw} if with_yaw else {})}
        base, arm = read_csv(write_csv(tmp_path / f"arc{with_yaw}.csv", cols), robot)
        assert arm is None and isinstance(base, ReferenceLike)
        tm = np.linspace(0.5, 3.5, 31)  # between the samples too
        xm, ym, yawm, vm, wm = arc(tm)
        b = base.sample(tm)
        assert np.allclose(b.x, xm, atol=1e-5) and np.allclose(b.y, ym, atol=1e-5)
        assert np.allclose(b.v, vm, atol=2e-3) and np.allclose(b.w, wm, atol=2e-3)
        assert np.allclose(b.yaw, yawm, atol=2e-3)
        assert np.allclose(b.s, 0.5 * 0.25 * tm**2, atol=2e-3)
        after = base.sample([4.0, 10.0])  # after the last sample: the end pose, at rest
        assert after.x[1] == pytest.approx(after.x[0]) and after.v[1] == 0.0 and after.w[1] == 0.0
    check_feasible(robot, base)


def test_bad_csv_files_are_named_errors(robot, tmp_path):
    t = np.arange(0.0, 1.01, 0.1)
    with pytest.raises(TrajectoryError, match=r"missing \['y'\].*valid: t, x, y \(required\), yaw, the arm joints"):
        read_csv(write_csv(tmp_path / "a.csv", {"t": t, "x": t}), robot)
    with pytest.raises(TrajectoryError, match=r"unknown \['speed'\]"):
        read_csv(write_csv(tmp_path / "b.csv", {"t": t, "x": t, "y": t, "speed": t}), robot)
    with pytest.raises(TrajectoryError, match=r"sample 3 \(t = 0.1 s\) follows t = 0.2 s"):
        read_csv(write_csv(tmp_path / "c.csv", {"t": t[[0, 1, 2, 1, 4]], "x": t[:5], "y": t[:5]}), robot)
    (tmp_path / "d.csv").write_text("t,x,y\n0,0,0\n0.1,zero,0\n")
    with pytest.raises(TrajectoryError, match=r"line 3, column x: 'zero' is not a number"):
        read_csv(tmp_path / "d.csv", robot)
    with pytest.raises(TrajectoryError, match="no such file"):
        read_csv(tmp_path / "none.csv", robot)
    with pytest.raises(TrajectoryError, match=r"need all of \['arm_joint_1', 'arm_joint_2', 'arm_joint_3'\]"):
        read_csv(write_csv(tmp_path / "e.csv", {"t": t, "x": t, "y": t, "arm_joint_1": t}), robot)


def test_an_infeasible_trajectory_names_its_first_offending_sample(robot, tmp_path):
    t = np.arange(0.0, 2.01, 0.1)
    fast = 0.5 * t + np.where(t > 1.0, 6.0 * (t - 1.0), 0.0)  # 6.5 m/s after 1 s: beyond the 5 m/s limit
    base, _ = read_csv(write_csv(tmp_path / "fast.csv", {"t": t, "x": fast, "y": 0 * t}), robot)
    with pytest.raises(
        InfeasibleTrajectoryError, match=r"sample 1[01] \(t = 1\.[01] s.*forward speed v \[m/s\] .* beyond its bound 5"
    ):
        check_feasible(robot, base)
    short = t[t < 0.75]
    jerk = np.where(short < 0.3, 0.0, 4.0 * (short - 0.3) ** 2)  # 8 m/s^2 from 0.3 s: F_b = m a > 50 N
    base, _ = read_csv(write_csv(tmp_path / "jerk.csv", {"t": short, "x": jerk, "y": 0 * short}), robot)
    with pytest.raises(InfeasibleTrajectoryError, match=r"input F_b it needs .* beyond its bound 50"):
        check_feasible(robot, base)
    sideways = {"t": t, "x": 0 * t, "y": 0.3 * t, "yaw": 0 * t}  # heading +x, moving along +y
    base, _ = read_csv(write_csv(tmp_path / "side.csv", sideways), robot)
    with pytest.raises(InfeasibleTrajectoryError, match=r"sample 0 .* sideways speed"):
        check_feasible(robot, base)
    scen = load_scenario("circle-disturbance", [f"reference.file={tmp_path / 'fast.csv'}"])
    with pytest.raises(InfeasibleTrajectoryError):
        scen.build_reference(robot)  # before any run


def test_waypoints_drive_through_their_points_from_rest_to_rest(robot):
    points = [(0.0, 0.0), (4.0, 0.0), (6.0, 2.0), (6.0, 5.0)]
    traj = waypoints_trajectory(points, speed=0.5, accel=0.25)
    b = traj.sample(np.linspace(0.0, traj.t[-1], 2001))
    assert b.v[0] == pytest.approx(0.0, abs=1e-6) and b.v[-1] == pytest.approx(0.0, abs=1e-3)
    assert b.v.max() == pytest.approx(0.5, abs=2e-3) and b.v.min() > -1e-6
    for p in points:
        assert np.min(np.hypot(b.x - p[0], b.y - p[1])) < 0.01
    assert np.max(np.abs(traj.lateral_speed(b.t))) < 1e-2  # heading along the path
    check_feasible(robot, traj)
    scen = load_scenario("circle-disturbance", ["reference.waypoints=[[0, 0], [4, 0], [6, 2], [6, 5]]"])
    ref = scen.build_reference(robot).sample([0.0, 10.0])
    assert np.allclose(ref["x"], traj.sample([0.0, 10.0]).x)
    with pytest.raises(ScenarioError, match="a file or waypoints, not both"):
        load_scenario("circle-disturbance", ["reference.waypoints=[[0, 0], [1, 0]]", "reference.file=a.csv"])
    with pytest.raises(TrajectoryError, match=r"points 1 and 2 are the same"):
        waypoints_trajectory([(0, 0), (1, 0), (1, 0)], 0.5, 0.25)


def test_arm_columns_give_the_arms_reference(robot, tmp_path):
    from ssmm_pin.reference import shoulder_position

    t = np.array([0.0, 1.0, 2.0])
    joints = {n: np.array([0.0, 0.2, 0.4]) * (i + 1) for i, n in enumerate(robot.arm_joint_names)}
    _, arm = read_csv(write_csv(tmp_path / "j.csv", {"t": t, "x": 0.1 * t, "y": 0 * t, **joints}), robot)
    assert isinstance(arm, ArmReferenceLike)
    assert np.allclose(arm.angles([0.5])[0], [0.1, 0.2, 0.3])
    target = shoulder_position(robot) + np.array([0.14, 0.0, 0.03])
    ee = {"ee_x": np.full(3, target[0]), "ee_y": np.full(3, target[1]), "ee_z": np.full(3, target[2])}
    _, arm = read_csv(write_csv(tmp_path / "ee.csv", {"t": t, "x": 0.1 * t, "y": 0 * t, **ee}), robot)
    q = robot.configuration(arm=arm.angles([1.0])[0])
    base = robot.frame_position(robot.configuration(), "base_link")
    assert np.allclose(robot.frame_position(q) - base, target, atol=1e-4)


def test_a_reference_of_your_own_is_what_the_reference_holds(robot):
    """The protocol: any object with ``sample(t)`` is a base reference; the shipped paths are ones."""
    from ssmm_pin.reference import ArmReference, ArmSquare, Circle, Reference
    from ssmm_pin.reference.paths import BaseReference

    class Still:
        def sample(self, t):
            t = np.asarray(t, dtype=float)
            z = np.zeros_like(t)
            return BaseReference(t=t, x=z + 1.0, y=z, yaw=z, v=z, w=z, s=z)

    assert isinstance(Circle(), ReferenceLike) and isinstance(Still(), ReferenceLike)
    ref = Reference(path=Still(), arm=ArmReference.build(robot, ArmSquare(), 10.0))
    assert ref.sample([0.0, 5.0])["x"].tolist() == [1.0, 1.0]
    assert not isinstance(object(), ReferenceLike)
    assert isinstance(Trajectory(np.array([0.0, 1.0]), np.zeros(2), np.zeros(2)), ReferenceLike)


@pytest.mark.slow
@pytest.mark.parametrize("world", ["pinocchio", "mujoco"])
def test_a_planner_csv_runs_closed_loop_with_every_controller(robot, tmp_path, world):
    """A 1.5 s planner-style CSV (t, x, y, yaw), from ``--set reference.file=...``, run by the four
    shipped controllers: every run ok, the recorded reference is the file's, the base follows it."""
    from ssmm_pin.studies.compare import compare

    t = np.arange(0.0, 1.51, 0.1)
    x, y, yaw, _, _ = arc(t, radius=5.0, accel=0.4)
    path = write_csv(tmp_path / "planner.csv", {"t": t, "x": x, "y": y, "yaw": yaw})
    scen = load_scenario(
        "circle-disturbance", [f"reference.file={path}", f"plant.engine={world}", "disturbance.enabled=false"]
    ).with_duration(1.5)
    results = compare(scen, robot, tmp_path / "out", progress=False)
    assert list(results) == ["pid", "nmpc", "rnmpc", "ofnmpc"]
    for name, res in results.items():
        assert res.metrics["status"] == "ok", (name, res.metrics["status_reason"])
        k = np.searchsorted(res["t"], 1.0)
        assert res["ref_x"][k] == pytest.approx(np.interp(1.0, t, x), abs=1e-3)  # the file's reference
        assert res["ref_yaw"][k] == pytest.approx(np.interp(1.0, t, yaw), abs=1e-2)
        off = np.hypot(res["base_pose"][:, 0] - res["ref_x"], res["base_pose"][:, 1] - res["ref_y"])
        assert off.max() < 0.1, (name, off.max())
