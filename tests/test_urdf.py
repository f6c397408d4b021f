"""The paper's SSMM URDF: Table 1 / Table 3 / section 6.1 values, read by yourdfpy and Pinocchio."""

import re

import numpy as np
import pytest
import yourdfpy

import ssmm_pin
from ssmm_pin import errors, paper
from ssmm_pin.dynamics import SymbolicDynamics
from ssmm_pin.model.urdf import default_urdf_path

TABLE3_MASSES = paper.MASSES
LIMITS = paper.JOINT_LIMITS
DAMPING = paper.FRICTION


@pytest.fixture(scope="module")
def urdf():
    return yourdfpy.URDF.load(str(default_urdf_path()), load_meshes=False, build_scene_graph=False)


def test_yourdfpy_and_pinocchio_agree_with_table3(robot, urdf):
    model = robot.model
    for link, mass in TABLE3_MASSES.items():
        assert urdf.link_map[link].inertial.mass == pytest.approx(mass)
        jid = model.frames[model.getFrameId(link)].parentJoint
        assert model.inertias[jid].mass == pytest.approx(mass)
    assert urdf.link_map["base_link"].inertial.inertia[2, 2] == pytest.approx(paper.BASE_INERTIA)
    assert model.inertias[robot.joint("base_yaw").id].inertia[2, 2] == pytest.approx(paper.BASE_INERTIA)
    assert robot.total_mass == pytest.approx(sum(TABLE3_MASSES.values()))
    for name, lim in LIMITS.items():
        j = urdf.joint_map[name]
        assert (j.limit.lower, j.limit.upper) == (pytest.approx(-lim, abs=1e-5), pytest.approx(lim, abs=1e-5))
        info = robot.joint(name)
        assert model.lowerPositionLimit[info.idx_q] == pytest.approx(j.limit.lower)
        assert model.upperPositionLimit[info.idx_q] == pytest.approx(j.limit.upper)
        assert (
            model.effortLimit[info.idx_v]
            == pytest.approx(j.limit.effort)
            == pytest.approx(paper.INPUT_BOUNDS["tau_arm"])
        )
    for name, b in DAMPING.items():
        assert float(urdf.joint_map[name].dynamics.damping) == pytest.approx(b)
        assert robot.damping[robot.joint(name).idx_v] == pytest.approx(b)
    bounds = paper.INPUT_BOUNDS
    assert robot.input_limits.tolist() == pytest.approx([bounds["tau_b"], bounds["F_b"], *[bounds["tau_arm"]] * 3])
    actuated = [n for n, j in urdf.joint_map.items() if j.type != "fixed"]
    assert actuated == list(robot.base_joint_names + robot.arm_joint_names)


def test_dh_geometry_of_table1(robot):
    """Arm pointing straight up (theta_m2 = pi/2, theta_m3 = 0): the tip is d1 + d2 + d3 above joint 1."""
    q = robot.configuration(arm=[0.0, np.pi / 2, 0.0])
    top = robot.frame_position(q, "arm_link_1")
    tip = robot.frame_position(q)
    assert tip - top == pytest.approx([0.0, 0.0, 0.06 + 0.019 + 0.139], abs=1e-12)
    q = robot.configuration(yaw=np.pi / 2, arm=[0.0, 0.0, 0.0])  # arm horizontal, base turned left
    assert (robot.frame_position(q) - top)[:2] == pytest.approx([0.0, 0.019 + 0.139], abs=1e-12)


def test_input_map_drives_along_heading(robot):
    q = robot.configuration(yaw=0.7)
    B = robot.input_map(q)
    f = B @ np.array([0.0, 10.0, 0.0, 0.0, 0.0])
    assert f[robot.joint("base_x").idx_v] == pytest.approx(10 * np.cos(0.7))
    assert f[robot.joint("base_y").idx_v] == pytest.approx(10 * np.sin(0.7))
    assert (B @ np.array([3.0, 0, 0, 0, 0]))[robot.joint("base_yaw").idx_v] == 3.0


def _edit(tmp_path, pattern, repl, count=1):
    text = default_urdf_path().read_text()
    new, n = re.subn(pattern, repl, text, count=count)
    assert n, pattern
    path = tmp_path / "edited.urdf"
    path.write_text(new)
    return path


def test_missing_file(tmp_path):
    path = tmp_path / "nope.urdf"
    with pytest.raises(errors.UrdfNotFoundError, match=re.escape(str(path))):
        ssmm_pin.load_robot(path)


def test_malformed_xml(tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(errors.UrdfParseError, match=re.escape(str(path))):
        ssmm_pin.load_robot(path)


def test_missing_base_joint(tmp_path):
    path = _edit(tmp_path, r'joint name="base_y"', 'joint name="base_lateral"')
    with pytest.raises(errors.MissingJointError, match=r"base_y.*found joints") as err:
        ssmm_pin.load_robot(path)
    assert str(path) in str(err.value)


def test_wrong_base_joint_type(tmp_path):
    path = _edit(tmp_path, r'name="base_x" type="prismatic"', 'name="base_x" type="revolute"')
    with pytest.raises(errors.MissingJointError, match="base_x.*revolute"):
        ssmm_pin.load_robot(path)


def test_missing_end_effector(tmp_path):
    path = _edit(tmp_path, r'"end_effector"', '"tool0"', count=0)
    with pytest.raises(errors.FrameNotFoundError, match="end_effector") as err:
        ssmm_pin.load_robot(path)
    assert str(path) in str(err.value) and "tool0" in str(err.value)


def test_non_physical_inertia(tmp_path):
    path = _edit(tmp_path, r'izz="0.5"', 'izz="5.0"')  # violates I_a + I_b >= I_c
    with pytest.raises(errors.InertiaError, match=r"base_link.*triangle") as err:
        ssmm_pin.load_robot(path)
    assert str(path) in str(err.value)
    path = _edit(tmp_path, r'<mass value="0.79"/>', '<mass value="-0.79"/>')
    with pytest.raises(errors.InertiaError, match=r"arm_link_3.*-0.79"):
        ssmm_pin.load_robot(path)


def test_unknown_joint_and_frame_names(robot):
    with pytest.raises(errors.JointNotFoundError, match="arm_joint_1"):
        robot.joint("elbow")
    with pytest.raises(errors.FrameNotFoundError, match="wheel_fl_contact"):
        robot.frame_id("camera")


def test_other_ssmm_urdf_symbolic_matches_numeric(tmp_path, rng):
    """An SSMM-style URDF with a 2-joint arm and other masses: the pipeline is not tied to 3R."""
    text = default_urdf_path().read_text()
    text = re.sub(r'<joint name="arm_joint_3".*?</joint>', "", text, flags=re.S)
    text = re.sub(r'<link name="arm_link_3">.*?</link>', "", text, flags=re.S)
    text = text.replace(
        '<parent link="arm_link_3"/><child link="end_effector"/>',
        '<parent link="arm_link_2"/><child link="end_effector"/>',
    )
    text = text.replace('<mass value="0.633"/>', '<mass value="1.5"/>')
    path = tmp_path / "ssmm2.urdf"
    path.write_text(text)
    robot2 = ssmm_pin.load_robot(path)
    assert robot2.arm_joint_names == ("arm_joint_1", "arm_joint_2") and robot2.nu == 4
    sym2 = SymbolicDynamics.for_robot(robot2)
    for _ in range(10):
        q = robot2.random_configuration(rng)
        v = rng.normal(size=robot2.nv)
        tau = rng.normal(size=robot2.nv)
        assert np.allclose(np.asarray(sym2.aba(q, v, tau)).ravel(), robot2.forward_dynamics(q, v, tau), atol=1e-9)
        assert np.allclose(np.asarray(sym2.crba(q)), robot2.mass_matrix(q), atol=1e-9)
