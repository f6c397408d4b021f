"""Other arms on the skid-steer base: composition, locking, errors, dynamics, the closed loop."""

import csv
import json
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import ssmm_pin
from ssmm_pin.closed_loop import run
from ssmm_pin.control import NmpcController, NmpcParams, RobustNmpcController
from ssmm_pin.dynamics import SymbolicDynamics
from ssmm_pin.model.append import append_arm_model
from ssmm_pin.model.arms import ArmError, registry_arms
from ssmm_pin.scenarios import load_scenario

ARM_NAMES = ("z1", "panda")


@pytest.fixture(scope="module", params=ARM_NAMES)
def arm_robot(request):
    return request.param, ssmm_pin.load_robot(arm=request.param)


def test_composed_model_is_the_appended_model(arm_robot, rng):
    name, robot = arm_robot
    model = append_arm_model(name)
    data = model.createData()
    assert sorted(model.names[1:]) == sorted(robot.base_joint_names + robot.arm_joint_names)
    for _ in range(10):
        q = robot.random_configuration(rng)
        qa, perm = pin.neutral(model), []
        for jid in range(1, model.njoints):  # the two routes order joints differently: map by name
            j, ja = robot.joint(model.names[jid]), model.joints[jid]
            qa[ja.idx_q : ja.idx_q + ja.nq] = q[j.idx_q : j.idx_q + j.nq]
            perm += list(range(j.idx_v, j.idx_v + j.nv))
        Ma = pin.crba(model, data, qa)
        Ma = np.triu(Ma) + np.triu(Ma, 1).T
        assert np.max(np.abs(robot.mass_matrix(q)[np.ix_(perm, perm)] - Ma)) < 1e-12


def test_grippers_are_locked_and_limits_come_from_the_urdf(arm_robot):
    name, robot = arm_robot
    n = {"z1": 6, "panda": 7}[name]
    assert robot.n_arm == n and robot.nu == 2 + n
    assert not any("finger" in j or "Gripper" in j for j in robot.arm_joint_names)
    lo = robot.model.lowerPositionLimit[robot.arm_idx_q]
    hi = robot.model.upperPositionLimit[robot.arm_idx_q]
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)
    assert np.all(robot.input_limits[2:] > 0) and robot.input_limits[:2].tolist() == [100.0, 50.0]


def test_symbolic_matches_numeric(arm_robot, rng):
    _, robot = arm_robot
    sym = SymbolicDynamics.for_robot(robot)
    for _ in range(10):
        q = robot.random_configuration(rng)
        v, tau = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
        assert np.allclose(np.asarray(sym.aba(q, v, tau)).ravel(), robot.forward_dynamics(q, v, tau), atol=1e-9)
        assert np.allclose(np.asarray(sym.crba(q)), robot.mass_matrix(q), atol=1e-9)
        assert np.allclose(np.asarray(sym.rnea(q, v, tau)).ravel(), robot.rnea(q, v, tau), atol=1e-9)
        assert np.allclose(np.asarray(sym.frame_position(q)).ravel(), robot.frame_position(q), atol=1e-12)


@pytest.mark.slow
def test_viewer_scene_holds_the_arm_links(arm_robot):
    from ssmm_pin.viz.meshcat import MeshcatServer, RobotViewer

    name, robot = arm_robot
    link = {"z1": "link03", "panda": "panda_link4"}[name]
    with MeshcatServer() as server:
        viewer = RobotViewer(robot, server.zmq_url)
        nodes = viewer.link_nodes
    assert any(n.startswith(link) for n in nodes), nodes
    assert any(n.startswith("base_link") for n in nodes)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["nmpc", "rnmpc"])
def test_closed_loop_with_other_arms(arm_robot, controller):
    """z1 and panda on 10 s of the disturbed circle. Interpreted (CasADi's VM, the same closed
    loop): compiling their NMPC takes 51 s and 87 s at -O3, a third of the suite on an empty cache;
    ``scripts/bench_arms.py`` runs the compiled ones."""
    _, robot = arm_robot
    scen = load_scenario("circle-disturbance").with_duration(10.0)
    interpreted = NmpcParams(codegen=False)
    ctrl = NmpcController(robot, interpreted) if controller == "nmpc" else RobustNmpcController(robot, nmpc=interpreted)
    res = run(scen, ctrl, robot, progress=False)
    assert np.all(np.isfinite(res["q"])) and np.all(np.isfinite(res["u"]))
    assert np.all(np.abs(res["u"]) <= robot.input_limits + 1e-9)
    assert res["ref_arm"].shape[1] == robot.n_arm
    assert res.metrics["rms_position_error_b"] < 5.0


def test_arm_errors(tmp_path):
    with pytest.raises(ArmError, match=r"unknown arm 'spot'.*panda.*z1"):
        ssmm_pin.load_robot(arm="spot")
    body = '<link name="a"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>{vis}</link><link name="b"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
    cases = {
        "floating.urdf": (
            f'<robot name="f"><link name="w"/>{body.format(vis="")}<joint name="free" type="floating"><parent link="w"/><child link="a"/></joint><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>',
            "floating root joint",
        ),
        "fixed.urdf": (
            f'<robot name="x">{body.format(vis="")}<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint></robot>',
            "no actuated joint",
        ),
        "mesh.urdf": (
            f'<robot name="m">{body.format(vis=chr(60) + "visual><geometry><mesh filename=" + chr(34) + "meshes/nope.stl" + chr(34) + "/></geometry></visual>")}<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>',
            r"mesh 'meshes/nope.stl' cannot be read",
        ),
    }
    for fname, (text, pattern) in cases.items():
        path = tmp_path / fname
        path.write_text(text)
        with pytest.raises(ArmError, match=pattern) as err:
            ssmm_pin.load_robot(arm=path)
        assert str(path) in str(err.value)
    assert all(registry_arms()[n].mountable for n in ARM_NAMES)


MOUNTABLE = sorted(n for n, i in registry_arms().items() if i.mountable)


def test_the_registry_gives_the_arms_and_refuses_the_rest_with_reasons(capsys):
    arms = registry_arms()
    assert {"z1", "panda", "ur5", "xarm7"} <= set(MOUNTABLE) and len(arms) > 50
    assert arms["panda"].tool == "panda_hand_tcp" and arms["ur5"].tool == "tool0" and arms["panda"].dof == 7
    assert arms["kinova"].continuous == 3 and arms["kinova"].mountable  # three continuous joints, still mountable
    assert arms["talos_arm"].mountable  # its point-mass sensor link sits on a fixed joint (merged)
    for name in ("so100", "so101"):  # LeRobot's arms: a free flyer in the loader, a fixed-base URDF
        assert arms[name].mountable and arms[name].dof == 5 and "free flyer" in arms[name].note
    assert "gripper" in arms["so100"].tool and "gripper" in arms["so101"].tool  # below the deepest joint
    for name, kg in (("bluevolta_bravo7_no_ee", 201), ("falcon_bravo7_gripper", 405)):  # an ROV carrying a Bravo 7
        assert not arms[name].mountable and f"a vehicle carrying an arm: {kg} kg" in arms[name].status
    assert arms["bravo7_no_ee"].mountable  # the same arm without its vehicle
    with pytest.raises(ArmError, match=r"'solo12' of example-robot-data cannot be mounted: floating base"):
        ssmm_pin.load_robot(arm="solo12")
    with pytest.raises(ArmError, match=r"'baxter' .* not a serial arm: the actuated joints branch"):
        ssmm_pin.load_robot(arm="baxter")
    with pytest.raises(ArmError, match=r"unknown arm 'kuka'.*'panda'"):
        ssmm_pin.load_robot(arm="kuka")
    from ssmm_pin.cli import main

    assert main(["arms"]) == 0
    out = capsys.readouterr().out
    assert "panda" in out and "panda_hand_tcp" in out and "yes (3 continuous joint(s))" in out
    assert "so100" in out and "mounted as its fixed-base URDF" in out


def test_a_folder_named_like_an_arm_does_not_shadow_it(tmp_path, monkeypatch):
    from ssmm_pin.errors import UrdfNotFoundError
    from ssmm_pin.model.arms import arm_urdf_path

    monkeypatch.chdir(tmp_path)
    (tmp_path / "ur5").mkdir()  # e.g. a run folder named after the arm
    assert arm_urdf_path("ur5")[0] == registry_arms()["ur5"].urdf
    (tmp_path / "my_arm").mkdir()
    with pytest.raises(UrdfNotFoundError, match=r"tried the path .*my_arm \(a folder, not a URDF file\) and example"):
        arm_urdf_path("my_arm")
    own = tmp_path / "ur5.urdf"
    own.write_text(registry_arms()["ur5"].urdf.read_text())
    assert arm_urdf_path("ur5.urdf")[0] == Path("ur5.urdf")  # a URDF file is the path


def test_point_masses_on_fixed_joints_pass_and_on_moving_joints_are_refused(tmp_path):
    from ssmm_pin.errors import InertiaError
    from ssmm_pin.model.urdf import check_inertials, read_urdf

    link = '<link name="{n}"><inertial><mass value="{m}"/><inertia ixx="{i}" iyy="{i}" izz="{i}" ixy="0" ixz="0" iyz="0"/></inertial></link>'
    joint = '<joint name="j{c}" type="{t}"><parent link="{p}"/><child link="{c}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
    for jtype, ok in (("fixed", True), ("revolute", False)):
        path = tmp_path / f"{jtype}.urdf"
        path.write_text(
            f'<robot name="r">{link.format(n="a", m=1, i=0.01)}{link.format(n="sensor", m=0.1, i=0)}'
            f"{joint.format(c='sensor', t=jtype, p='a')}</robot>"
        )
        if ok:
            check_inertials(read_urdf(path), path)
        else:
            with pytest.raises(InertiaError, match=r"link 'sensor'.*not positive definite"):
                check_inertials(read_urdf(path), path)


@pytest.mark.parametrize("name", MOUNTABLE)
def test_every_mountable_registry_arm_composes_and_loads_with_exact_dynamics(name, rng):
    """Every fixed-base serial arm of the registry: composed by name, loaded by Pinocchio, with
    its symbolic mass matrix equal to Pinocchio's CRBA at random configurations, and the IK
    reaching targets the arm can reach (forward kinematics of random joint angles 5 % inside
    the limits)."""
    from ssmm_pin.reference import solve_ik

    robot = ssmm_pin.load_robot(arm=name)
    assert robot.n_arm == registry_arms()[name].dof
    crba = SymbolicDynamics.for_robot(robot).crba
    for _ in range(3):
        q = robot.random_configuration(rng)
        assert np.max(np.abs(np.asarray(crba(q)) - robot.mass_matrix(q))) < 1e-9
    lo, hi = robot.arm_position_limits
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)  # continuous: a turn
    base = robot.frame_position(robot.configuration(), "base_link")
    for _ in range(5):
        target = robot.frame_position(
            robot.configuration(arm=rng.uniform(lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo)))
        )
        qa = solve_ik(robot, target - base)
        assert np.linalg.norm(robot.frame_position(robot.configuration(arm=qa)) - target) < 1e-4


@pytest.fixture(scope="module")
def kinova():
    return ssmm_pin.load_robot(arm="kinova")


@pytest.mark.parametrize("name", ["paper", "z1", "kinova"])
def test_configurations_move_and_compare_on_the_manifold(name, rng):
    """``integrate`` / ``difference`` round trips, coordinates and back, on composed robots (the
    base yaw and kinova's three joints are continuous: (cos, sin) in q); an arm error is the short
    way round a continuous joint."""
    robot = ssmm_pin.load_robot() if name == "paper" else ssmm_pin.load_robot(arm=name)
    for _ in range(5):
        q = robot.random_configuration(rng)
        dv = rng.normal(size=robot.nv) * 0.5
        q1 = robot.integrate(q, dv)
        np.testing.assert_allclose(robot.difference(q, q1), dv, atol=1e-10)
        c = robot.coordinates(q)
        np.testing.assert_allclose(robot.from_coordinates(c), q, atol=1e-12)
        np.testing.assert_allclose(robot.base_pose(q), c[[0, 1, 2]], atol=1e-12)
        arm = robot.arm_positions(q1)
        np.testing.assert_allclose(robot.arm_positions(robot.with_arm(q, arm)), arm, atol=1e-12)
        np.testing.assert_allclose(robot.arm_errors(q, arm), dv[robot.arm_idx_v], atol=1e-10)
    if name == "kinova":
        first = robot.arm_joint_names[0]
        assert robot.joint(first).nq == 2 and not np.isfinite(robot.arm_position_limits[0][0])
        q = robot.configuration(arm=[-np.pi + 0.1, *robot.arm_positions(robot.configuration())[1:]])
        ref = robot.arm_positions(q)
        ref[0] = np.pi - 0.1
        assert robot.arm_errors(q, ref)[0] == pytest.approx(-0.2, abs=1e-12)  # not 2 pi - 0.2


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["nmpc", "rnmpc", "pid"])
def test_an_arm_with_continuous_joints_runs_closed_loop(kinova, controller):
    """Kinova (6 DoF, three continuous joints) on 10 s of the disturbed circle: NMPC and R-NMPC
    (interpreted: its compile takes minutes, the result is the same) hold the input bounds and the
    limited joints' limits, never fail, and track the base within 0.15 m RMS; the PID holds its
    bounds and stays finite. The metrics and figures read the arm through the manifold."""
    from ssmm_pin.control import make_controller
    from ssmm_pin.viz.figures import tracking_figure

    scen = load_scenario("circle-disturbance").with_duration(10.0)
    interpreted = NmpcParams(codegen=False)
    ctrl = {
        "nmpc": lambda: NmpcController(kinova, interpreted),
        "rnmpc": lambda: RobustNmpcController(kinova, nmpc=interpreted),
        "pid": lambda: make_controller("pid", kinova, scen.timing.control_period, gains="paper"),
    }[controller]()
    res = run(scen, ctrl, kinova, progress=False)
    assert np.all(np.isfinite(res["q"])) and np.all(np.isfinite(res["u"]))
    assert np.all(np.abs(res["u"]) <= kinova.input_limits + 1e-9)
    assert res.metrics["input_bound_violations"] == 0 and res.metrics["non_finite_inputs"] == 0
    limited = kinova.limited_arm_idx_q
    lo, hi = kinova.model.lowerPositionLimit[limited], kinova.model.upperPositionLimit[limited]
    if controller != "pid":  # the PID knows no joint limits (its default gains are the 3R's hand-placed ones)
        assert np.all(res["q"][:, limited] >= lo - 1e-3) and np.all(res["q"][:, limited] <= hi + 1e-3)
    arm_error = np.abs(res["ref_arm"] - res["arm"])
    assert arm_error.max() < np.pi  # the short way round: never a 2 pi jump
    if controller != "pid":
        assert res.metrics["solver_failures"] == 0
        assert res.metrics["rms_position_error_b"] < 0.15
        assert arm_error[-1].max() < 0.05  # the arm settles on its corner
    figure = tracking_figure({controller: res}, Path(tempfile.mkdtemp()) / "tracking.png")
    assert figure.stat().st_size > 0


@pytest.mark.slow
def test_check_arms_runs_the_newly_mountable_arms_without_a_failed_solve(tmp_path, capsys):
    """scripts/check_arms.py on so100 and so101 (mounted by name since their fixed-base URDFs are
    used as they are), interpreted and short: the CI's share of the full check (too slow for CI)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("check_arms", Path(__file__).parents[1] / "scripts" / "check_arms.py")
    check_arms = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(check_arms)
    argv = ["--arms", "so100,so101", "--duration", "1", "--controllers", "nmpc", "--out", str(tmp_path)]
    results = tmp_path / "check-arms.json"
    assert check_arms.main([*argv, "--interpreted", "--results", str(results)]) == 0, capsys.readouterr().out
    rows = list(csv.DictReader((tmp_path / "check_arms.csv").open()))
    assert [r["arm"] for r in rows] == ["so100", "so101"]
    assert all(r["status"] == "ok" and r["failures"] == "0" and r["steps"] == "20" for r in rows)
    assert all(float(r["RMS base [m]"]) < 0.5 for r in rows)
    # the results file holds the same rows as numbers, with how they were measured
    data = json.loads(results.read_text())
    assert "--results" in data["command"] and data["machine"]["cpus"] >= 1 and data["commit"]
    assert [(r["arm"], r["steps"], r["RMS base [m]"]) for r in data["rows"]] == [
        (r["arm"], float(r["steps"]), float(r["RMS base [m]"])) for r in rows
    ]


def test_ur10_limited_plans_next_to_its_joint_limits_without_a_failed_solve():
    """The UR10 with limited joints folds to reach the arm square (elbow and wrists within 0.2 rad
    of their +-pi limits): there the paper's energy rows are far from linear, their second-order
    corrections diverge and a re-solve has no feasible step. That ends the corrections, not the
    solve: the QP's own step stands. Every step of the first 0.3 s is planned."""
    from ssmm_pin.control import make_controller

    robot = ssmm_pin.load_robot(arm="ur10_limited")
    scen = load_scenario("circle-disturbance").with_duration(5.0)  # the square's first corner switch in the horizon
    options = scen.control.nmpc_options() | {"codegen": False}
    ctrl = make_controller("nmpc", robot, scen.timing.control_period, **options)
    res = run(scen.with_duration(0.3), ctrl, robot, progress=False, reference=scen.build_reference(robot))
    assert res.metrics["solver_failures"] == 0
    assert res.metrics["rms_position_error_b"] < 0.05


@pytest.mark.slow
def test_bravo7_whose_continuous_joints_have_no_effort_limit_plans_every_step():
    """bravo7's three continuous joints have no effort limit in its URDF (unbounded inputs): the
    NMPC and the R-NMPC plan every step of its first 0.3 s (interpreted: the same QP data as its
    compiled code, without a compile of minutes)."""
    from ssmm_pin.control import make_controller

    robot = ssmm_pin.load_robot(arm="bravo7_no_ee")
    assert np.count_nonzero(~np.isfinite(robot.input_limits)) == 3
    scen = load_scenario("circle-disturbance").with_duration(0.3)
    for controller in ("nmpc", "rnmpc"):
        options = scen.nmpc_options(controller) | {"codegen": False}
        ctrl = make_controller(controller, robot, scen.timing.control_period, **options)
        res = run(scen, ctrl, robot, progress=False)
        steps = round(0.3 / scen.timing.control_period)
        assert res.metrics["steps"] == steps and res.metrics["solver_failures"] == 0, controller
        assert res.metrics["rms_position_error_b"] < 0.05


def test_an_arm_that_misses_the_shipped_square_is_told_where_it_reaches_it():
    """The TALOS left arm reaches sideways: the shipped square (0.14 m ahead of the shoulder) is
    out of its workspace. The error names a centre where it reaches the same square, and there
    the reference builds, within 1e-4 m of every corner."""
    from ssmm_pin.errors import UnreachableTargetError
    from ssmm_pin.reference.arm import ArmReference, ArmSquare, reachable_center

    robot = ssmm_pin.load_robot(arm="talos_arm")
    with pytest.raises(UnreachableTargetError, match=r"set arm.center = \[") as info:
        ArmReference.build(robot, ArmSquare(), 10.0)
    center = reachable_center(robot, ArmSquare())
    assert center is not None and info.value.center == center and str(list(center)) in str(info.value)
    ref = ArmReference.build(robot, ArmSquare(center=center), 10.0)
    for target, qa in zip(ref.targets, ref.joint_angles):
        reached = robot.frame_position(robot.configuration(arm=qa)) - robot.frame_position(
            robot.configuration(), "base_link"
        )
        assert np.linalg.norm(reached - target) < 1e-4
