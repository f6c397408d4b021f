"""The MuJoCo world against ours: rest, straight drive, turning, mass matrix, moving ground."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from ssmm_pin.closed_loop import build_plant, run
from ssmm_pin.errors import ScenarioError
from ssmm_pin.plant import Plant, SpeedDisturbance, Terrain
from ssmm_pin.plant.mujoco import MujocoPlant
from ssmm_pin.plant.world import World
from ssmm_pin.scenarios import load_scenario


@pytest.fixture(scope="module")
def world(robot):
    return MujocoPlant(robot, duration=100.0)


def _hold(robot, q):
    u = np.zeros(robot.nu)
    u[2:] = robot.gravity(q)[robot.arm_idx_v]  # hold the arm against gravity
    return u


def test_it_is_a_world_and_records_what_only_it_has(robot, world):
    assert isinstance(world, World)
    world.reset(robot.configuration(arm=[0.0, 0.0, 0.0]))
    world.advance(_hold(robot, robot.configuration()))
    rec = world.record()
    assert rec["body"].shape == (7,) and rec["wheel_angle"].shape == (4,)
    assert world.describe()["engine"] == "mujoco"


def test_rest_stays_at_rest(robot, world):
    q0 = robot.configuration(3.0, -1.0, 0.4, arm=[0.0, 0.0, 0.0])
    m0 = world.reset(q0)
    hold = _hold(robot, q0)
    for _ in range(100):  # 5 s
        m = world.advance(hold)
    creep = np.linalg.norm(m.q[:2] - m0.q[:2])
    assert creep < 1e-3, f"the base crept {creep * 1e3:.2f} mm in 5 s"
    assert abs(pin.difference(robot.model, m0.q, m.q)[robot.joint("base_yaw").idx_v]) < 1e-3
    assert abs(world.base_pose3d()[2] - world.base_height) < 2e-3  # on its (preloaded) tyres


def test_straight_drive_settles_where_traction_balances_friction(robot, world):
    """As in our plant: F_b = b2 v + c_rr m g at the steady speed (here 1 m/s)."""
    ix = robot.joint("base_x").idx_v
    weight = robot.total_mass * 9.8062
    v_ss = 1.0
    F = 0.01 * weight + robot.damping[ix] * v_ss
    q0 = robot.configuration(arm=[0.0, 0.0, 0.0])
    u = _hold(robot, q0)
    u[1] = F
    for v0 in (v_ss, 0.5 * v_ss):
        v = np.zeros(robot.nv)
        v[ix] = v0
        world.reset(q0, v)
        speeds = np.array([world.advance(u).v[ix] for _ in range(100)])  # 5 s
        if v0 == v_ss:
            assert np.max(np.abs(speeds - v_ss)) < 0.02 * v_ss
        else:  # the balance speed's time constant is m / b2 ~ 4 min: it approaches, slowly
            assert speeds[-1] > speeds[0] + 0.005 and speeds[-1] < v_ss


def _speed_after(robot, plant, F, seconds):
    q0 = robot.configuration(arm=[0.0, 0.0, 0.0])
    plant.reset(q0)
    u = _hold(robot, q0)
    u[1] = F
    for _ in range(int(round(seconds / plant.control_period))):
        m = plant.advance(u)
    return m.v[robot.joint("base_x").idx_v]


def _yaw_after(robot, plant, tau, seconds):
    q0 = robot.configuration(arm=[0.0, 0.0, 0.0])
    plant.reset(q0)
    u = _hold(robot, q0)
    u[0] = tau
    yaw, prev = 0.0, robot.base_pose(q0)[2]
    for _ in range(int(round(seconds / plant.control_period))):
        now = robot.base_pose(plant.advance(u).q)[2]
        yaw += np.arctan2(np.sin(now - prev), np.cos(now - prev))
        prev = now
    return yaw


@pytest.mark.slow
def test_traction_and_turning_order_with_friction_as_in_our_plant(robot):
    """A drive beyond ice's traction is slower on ice; a turn under a moderate torque (12 N m,
    below the breakaway on grippy ground) is faster on slippery ground."""
    mus = (0.1, 0.4, 0.9)
    results = {}
    for engine in ("mujoco", "pinocchio"):
        speeds, yaws = [], []
        for mu in mus:
            kind = MujocoPlant if engine == "mujoco" else Plant
            plant = kind(robot, terrain=Terrain(mu=mu), duration=10.0)
            speeds.append(_speed_after(robot, plant, 30.0, 1.0))  # below the drives' rated speed
            yaws.append(_yaw_after(robot, plant, 12.0, 2.0))
        results[engine] = (speeds, yaws)
        print(engine, "speeds", np.round(speeds, 3), "yaw", np.round(yaws, 3))
        assert speeds[0] < speeds[1] <= speeds[2] + 1e-6, f"{engine}: drive speeds {speeds} on mu {mus}"
        assert yaws[0] > yaws[1] > yaws[2], f"{engine}: yaw turned {yaws} on mu {mus}"
    # the two worlds agree where neither saturates: full traction on grippy ground
    s_mj, s_pin = results["mujoco"][0][2], results["pinocchio"][0][2]
    assert abs(s_mj - s_pin) < 0.1 * s_pin, (s_mj, s_pin)


@pytest.mark.slow
@pytest.mark.parametrize("arm", [None, "z1", "kinova"])
def test_mass_matrix_and_gravity_equal_pinocchio(robot, rng, arm):
    """The imported model (the paper's robot, z1's and kinova's composed URDFs; kinova's
    continuous joints are hinges there, their angles Pinocchio's (cos, sin)), wheels locked, base
    flat: MuJoCo's M and G are Pinocchio's, and the measured configuration is the one set."""
    from ssmm_pin import load_robot

    robot = robot if arm is None else load_robot(arm=arm)
    world = MujocoPlant(robot, duration=10.0)
    m = world.model
    d = mujoco.MjData(m)
    b = world._base_v
    idx = [b, b + 1, b + 5, *world._arm_v]
    pin_idx = [robot.joint(n).idx_v for n in ("base_x", "base_y", "base_yaw")] + list(world._pin_arm_v)
    for _ in range(5):
        q = robot.random_configuration(rng)
        x, y, yaw = robot.base_pose(q)
        d.qpos[:] = m.qpos0  # the tyres at their rest length
        d.qpos[world._base_q : world._base_q + 7] = [x, y, world.base_height, np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        d.qpos[world._arm_q] = robot.arm_positions(q)
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        M_pin = robot.mass_matrix(q)[np.ix_(pin_idx, pin_idx)]
        np.testing.assert_allclose(M[np.ix_(idx, idx)], M_pin, atol=1e-9, rtol=1e-9)
        np.testing.assert_allclose(d.qfrc_bias[world._arm_v], robot.gravity(q)[world._pin_arm_v], atol=1e-9)
        assert d.qfrc_bias[b + 2] == pytest.approx(robot.total_mass * 9.8062, rel=1e-12)
        world.data.qpos[:] = d.qpos
        np.testing.assert_allclose(robot.difference(q, world.measure().q), 0.0, atol=1e-9)


def test_moving_ground_carries_a_braked_robot_by_the_disturbance(robot):
    dist = SpeedDisturbance(linear_levels=(0.2,), angular_amplitude=0.3, angular_start=0.0)
    world = MujocoPlant(robot, disturbance=dist, duration=4.0)
    q0 = robot.configuration(2.0, 1.0, 0.5, arm=[0.0, 0.0, 0.0])
    world.reset(q0)
    world.set_brakes(True)
    hold = _hold(robot, q0)
    xs = []
    for _ in range(80):  # 4 s
        m = world.advance(hold)
        xs.append(robot.base_pose(m.q))
    world.set_brakes(False)
    x, y, yaw = xs[-1]
    assert yaw - 0.5 == pytest.approx(0.3 * 4.0, abs=0.03)
    # the ground under the base moves 0.2 m/s along the heading while the heading turns at 0.3
    # rad/s: an arc of length 0.8 m
    t = np.linspace(0, 4.0, 4001)
    arc = np.array([2.0, 1.0]) + np.array(
        [np.trapezoid(0.2 * np.cos(0.5 + 0.3 * t), t), np.trapezoid(0.2 * np.sin(0.5 + 0.3 * t), t)]
    )
    assert np.hypot(x - arc[0], y - arc[1]) < 0.02, (x, y, arc)


def test_scenario_selects_the_engine_and_refuses_rough_terrain_on_ours(robot):
    scen = load_scenario("circle-disturbance", ["plant.engine=mujoco"]).with_duration(1.0)
    assert isinstance(build_plant(scen, robot), MujocoPlant)
    with pytest.raises(ScenarioError, match="plant.engine"):
        load_scenario("circle-disturbance", ["plant.engine=bullet"])
    rough = load_scenario("circle-disturbance", ["terrain.rough_amplitude=0.02"])
    with pytest.raises(ScenarioError, match="rough terrain runs on MuJoCo"):
        build_plant(rough, robot)


@pytest.mark.slow
def test_pid_tracks_on_mujoco_flat_and_rough(robot):
    from ssmm_pin.studies.compare import scenario_controller

    for extra in ([], ["terrain.rough_amplitude=0.005", "terrain.rough_wavelength=2.0"]):
        scen = load_scenario("circle-disturbance", ["plant.engine=mujoco", "disturbance.enabled=false", *extra])
        scen = scen.with_duration(10.0)
        res = run(scen, scenario_controller(scen, "pid", robot), robot, progress=False)
        err = np.hypot(res["base_pose"][:, 0] - res["ref_x"], res["base_pose"][:, 1] - res["ref_y"])
        assert np.sqrt(np.mean(err**2)) < 0.15, extra
        body = res["world_body"]
        if extra:  # on bumps the base pitches, rolls and moves up and down
            tilt = 2 * np.arcsin(np.clip(np.hypot(body[:, 4], body[:, 5]), 0, 1))
            assert np.ptp(body[:, 2]) > 5e-3 and np.max(tilt) > 0.01
        assert np.ptp(res["world_wheel_angle"][:, 0]) > 1.0  # the wheels turn
        assert res.metadata["world"]["engine"] == "mujoco"


def test_drive_curve_gives_full_torque_to_the_rated_speed_and_none_at_the_top():
    from ssmm_pin.plant.mujoco import drive_torque

    cmd = np.array([2.0, 2.0, 2.0, -2.0])
    out = drive_torque(cmd, np.array([10.0, 30.0, 45.0, 45.0]), rated=20.0, top=40.0)
    np.testing.assert_allclose(out, [2.0, 1.0, 0.0, -2.0])  # braking a fast wheel gets all of it


def _wheels_in_contact(plant) -> int:
    d = plant.data
    wheels = set(plant._wheel_geoms.tolist())
    return len({g for i in range(d.ncon) for g in (d.contact[i].geom1, d.contact[i].geom2) if g in wheels})


@pytest.mark.slow
def test_tyres_keep_the_four_wheels_on_rough_ground(robot):
    """A rigid four-wheel chassis stands on three wheels somewhere on bumps; on tyres it stands
    on four (the skid-steer's turning resistance needs them)."""
    from ssmm_pin.plant.mujoco import MujocoParams

    rough = Terrain(rough_amplitude=0.01, rough_wavelength=2.0, rough_seed=3)
    counts = {}
    for k in (4000.0, 0.0):
        plant = MujocoPlant(robot, terrain=rough, duration=10.0, params=MujocoParams(tyre_stiffness=k))
        counts[k] = []
        for x in np.linspace(-10, 10, 9):
            plant.reset(robot.configuration(x, 0.5 * x, 0.3 * x, arm=[0.0, 0.0, 0.0]))
            counts[k].append(_wheels_in_contact(plant))
    assert min(counts[4000.0]) == 4, counts
    assert min(counts[0.0]) < 4, counts


@pytest.mark.slow
def test_a_sweep_runs_on_mujoco_over_the_terrain_roughness(tmp_path):
    from ssmm_pin.studies.sweep import SweepSpec, sweep

    spec = SweepSpec(
        scenario="circle-disturbance",
        controllers=("pid",),
        vary={"terrain.rough_amplitude": (0.0, 0.01, 2)},
        duration=3.0,
        overrides=("plant.engine=mujoco",),
    )
    rows = sweep(spec, tmp_path, progress=False)
    assert [r["status"] for r in rows] == ["ok", "ok"], rows
    assert sorted(float(r["terrain.rough_amplitude"]) for r in rows) == [0.0, 0.01]
    assert all(float(r["C_zeta_b"]) < 1.0 for r in rows)


def test_a_friction_patch_acts_where_the_scenario_puts_it(robot):
    """An ice patch under the start: the wheels carry its friction and slip there, the map is
    recorded; off the patch the same drive has the ground's grip."""
    from ssmm_pin.plant import Patch

    ice = Terrain(mu=0.9, patches=(Patch("ice", "ice", center=(0.0, 0.0), size=(4.0, 4.0)),))
    speeds = {}
    for name, terrain in (("ice", ice), ("ground", Terrain(mu=0.9))):
        plant = MujocoPlant(robot, terrain=terrain, duration=10.0)
        speeds[name] = _speed_after(robot, plant, 30.0, 1.0)
        if name == "ice":
            np.testing.assert_allclose(plant.record()["mu"], 0.1)
    assert speeds["ice"] < 0.7 * speeds["ground"], speeds


@pytest.mark.slow
def test_cli_run_on_mujoco_keeps_the_model_and_the_engine(tmp_path):
    import json

    from ssmm_pin.cli import main

    out = tmp_path / "run"
    assert main(["run", "circle-disturbance", "--controller", "pid", "--duration", "2", "--out", str(out),
                 "--set", "plant.engine=mujoco"]) == 0  # fmt: skip
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["world"]["engine"] == "mujoco" and meta["world"]["timestep"] == 0.001
    model = mujoco.MjModel.from_xml_path(str(out / "mujoco_world.xml"))  # the kept model loads
    assert model.nu == 4 + 3
    assert 'engine = "mujoco"' in (out / "scenario.toml").read_text()


def test_a_scenario_on_mujoco_refuses_an_arm_with_continuous_joints_by_name():
    """Kinova's model loads in MuJoCo (its M and G are checked above), but its closed loop
    diverges there: a scenario on MuJoCo with continuous arm joints is a named error."""
    from ssmm_pin import load_robot

    scen = load_scenario("circle-disturbance", ["plant.engine=mujoco"])
    with pytest.raises(ScenarioError, match=r"j2s6s200_joint_1.*continuous.*plant.engine = 'pinocchio'"):
        build_plant(scen, load_robot(arm="kinova"))
