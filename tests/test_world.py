"""The world: plant physics, disturbances, references, IK, scenarios, runner."""

import numpy as np
import pinocchio as pin
import pytest

from ssmm_pin import errors
from ssmm_pin.closed_loop import Result, run
from ssmm_pin.control import PidController, make_controller
from ssmm_pin.model.variants import mismatched_robot
from ssmm_pin.plant import Patch, Plant, SpeedDisturbance, Terrain
from ssmm_pin.reference import ArmReference, ArmSquare, Circle, Lemniscate, shoulder_position, solve_ik
from ssmm_pin.scenarios import available_scenarios, load_scenario
from ssmm_pin.scenarios.scenario import scenario_from_dict


@pytest.fixture(scope="module")
def plant(robot):
    return Plant(robot, duration=100.0)


def test_rest_stays_at_rest(robot, plant):
    q0 = robot.configuration(3.0, -1.0, 0.4, arm=[0.0, 0.0, 0.0])
    plant.reset(q0)
    hold = np.zeros(robot.nu)
    hold[2:] = robot.gravity(q0)[robot.arm_idx_v]  # hold the arm against gravity
    for _ in range(40):  # 2 s
        m = plant.advance(hold)
    assert np.max(np.abs(m.v)) < 1e-9
    assert np.max(np.abs(pin.difference(robot.model, q0, m.q))) < 1e-9


def test_straight_drive_settles_where_traction_balances_friction(robot, plant):
    """F_b = b2 v + c_rr m g at steady state (rolling resistance saturated)."""
    F = 2.5
    weight = robot.total_mass * 9.8062
    v_ss = (F - plant.contact.params.rolling_resistance * weight) / robot.damping[robot.joint("base_x").idx_v]
    q0 = robot.configuration(arm=[0.0, 0.0, 0.0])
    u = np.zeros(robot.nu)
    u[1] = F
    u[2:] = robot.gravity(q0)[robot.arm_idx_v]
    for v0 in (v_ss, 0.5 * v_ss):
        v = np.zeros(robot.nv)
        v[robot.joint("base_x").idx_v] = v0
        plant.reset(q0, v)
        speeds = []
        for _ in range(200):  # 10 s
            speeds.append(plant.advance(u).v[robot.joint("base_x").idx_v])
        if v0 == v_ss:
            assert np.max(np.abs(np.array(speeds) - v_ss)) < 0.01 * v_ss
        else:
            gaps = np.abs(np.array(speeds) - v_ss)
            assert np.all(np.diff(gaps) < 0), "the speed does not approach the balance speed"


def _steady_turn_torque(robot, mu, w=0.3):
    plant = Plant(robot, terrain=Terrain(mu=mu), duration=10.0)
    q = robot.configuration(arm=[0.0, 0.0, 0.0])
    v = np.zeros(robot.nv)
    v[robot.joint("base_yaw").idx_v] = w
    iw = robot.joint("base_yaw").idx_v
    lo, hi = 0.0, 100.0
    for _ in range(60):  # bisection on the yaw acceleration
        tau = 0.5 * (lo + hi)
        u = np.zeros(robot.nu)
        u[0] = tau
        u[2:] = robot.gravity(q)[robot.arm_idx_v]
        a = np.asarray(plant.ode(q, v, u, [mu] * 4, np.zeros(robot.nv))[1]).ravel()
        lo, hi = (tau, hi) if a[iw] < 0 else (lo, tau)
    return 0.5 * (lo + hi)


def test_turning_costs_more_yaw_torque_on_grippier_ground(robot):
    taus = [_steady_turn_torque(robot, mu) for mu in (0.25, 0.5, 0.9)]
    assert taus[0] < taus[1] < taus[2]
    assert taus[0] > 1.0  # skidding resistance well above the viscous b1 * w = 0.3 N m


@pytest.mark.slow
def test_energy_balance_over_a_run(robot):
    scen = load_scenario("circle-disturbance", ["disturbance.enabled=false"]).with_duration(20.0)
    from ssmm_pin.closed_loop import build_plant

    plant = build_plant(scen, robot)
    ref = scen.build_reference(robot)
    ctrl = PidController(robot)
    res = run(scen, ctrl, robot, reference=ref, plant=plant, progress=False)
    assert res.metrics["rms_position_error_b"] < 1.0
    # Re-run by hand from the same start to read the plant's energy accounts.
    q0 = res["q"][0]
    plant.reset(q0)
    e0 = plant.energy()
    for u in res["u"]:
        plant.advance(u)
    w_in, w_diss = plant.work
    change = plant.energy() - e0
    assert abs(change - (w_in - w_diss)) <= 1e-3 * max(abs(w_in), abs(w_diss))
    assert w_diss > 0


def test_disturbance_instants_and_amplitudes():
    d = SpeedDisturbance()
    T = 190.0
    for frac, level in zip((0.0, 0.2, 0.4, 0.6, 0.8), (0.0, 0.1, 0.25, 0.35, 0.45)):
        assert d.at(frac * T + 0.01, T)[0] == level
        if frac > 0:
            assert d.at(frac * T - 0.01, T)[0] != level
    assert d.at(0.6 * T - 0.01, T)[1] == 0.0 and d.at(0.6 * T + 0.01, T)[1] == 0.3 and d.at(T, T)[1] == 0.3
    assert d.step_times(100.0) == pytest.approx([20, 40, 60, 80])
    assert SpeedDisturbance(enabled=False).at(150, T) == (0.0, 0.0)


def test_slip_moves_the_base(robot):
    plant = Plant(robot, disturbance=SpeedDisturbance(linear_levels=(0.4,), angular_amplitude=0.0), duration=10.0)
    q0 = robot.configuration(arm=[0.0, 0.0, 0.0])
    plant.reset(q0)
    hold = np.zeros(robot.nu)
    hold[2:] = robot.gravity(q0)[robot.arm_idx_v]
    for _ in range(20):
        m = plant.advance(hold)
    assert robot.base_pose(m.q)[0] == pytest.approx(0.4 * 1.0, rel=0.05)


def test_circle_and_lemniscate_references():
    c = Circle(15.0, 0.5).sample(np.linspace(0, 190, 3801))
    assert np.allclose(c.v, 0.5) and np.allclose(c.w / c.v, 1 / 15)
    assert np.allclose(np.hypot(np.gradient(c.x, c.t), np.gradient(c.y, c.t))[5:-5], 0.5, rtol=1e-3)
    le = Lemniscate(30.0, 15.0, 190.0).sample(np.linspace(0, 190, 20001))
    assert np.ptp(le.x) == pytest.approx(30.0, rel=1e-4) and np.ptp(le.y) == pytest.approx(15.0, rel=1e-4)
    speed = np.hypot(np.gradient(le.x, le.t), np.gradient(le.y, le.t))
    assert np.allclose(le.v[5:-5], speed[5:-5], rtol=1e-3)


@pytest.mark.slow
def test_ik_reaches_and_refuses(robot):
    ref = ArmReference.build(robot, ArmSquare(), 190.0)
    for target, angles in zip(ref.targets, ref.joint_angles):
        q = robot.configuration(arm=angles)
        base = robot.frame_position(q, "base_link")
        assert np.linalg.norm(robot.frame_position(q) - base - target) < 1e-4
        assert np.all(angles >= robot.model.lowerPositionLimit[robot.arm_idx_q])
        assert np.all(angles <= robot.model.upperPositionLimit[robot.arm_idx_q])
    paper = shoulder_position(robot) + np.array([0.35, 0.0, 0.25])
    with pytest.raises(errors.UnreachableTargetError, match=r"reach is 0.158"):
        solve_ik(robot, paper)
    with pytest.raises(errors.UnreachableTargetError):
        ArmReference.build(robot, ArmSquare(width=0.35, height=0.25), 190.0)


def test_mismatched_model_differs_by_the_stated_percentages(robot, tmp_path):
    m = mismatched_robot(robot, tmp_path)

    def mass(r, link):
        return r.model.inertias[r.model.frames[r.model.getFrameId(link)].parentJoint]

    assert mass(m, "base_link").mass == pytest.approx(1.3 * 12.0)
    assert mass(m, "base_link").inertia[2, 2] == pytest.approx(1.3 * 0.5)
    for link, m0 in (("arm_link_1", 2.867), ("arm_link_2", 0.633), ("arm_link_3", 0.79)):
        assert mass(m, link).mass == pytest.approx(1.1 * m0)
    j2 = robot.joint("arm_joint_2").id
    assert m.model.jointPlacements[j2].translation[2] == pytest.approx(1.35 * 0.06)
    assert robot.model.jointPlacements[j2].translation[2] == pytest.approx(0.06)  # original untouched
    assert mass(robot, "base_link").mass == pytest.approx(12.0)


@pytest.mark.parametrize("name", sorted(available_scenarios()))
def test_each_scenario_loads_and_runs(robot, name):
    scen = load_scenario(name)
    assert scen.duration >= 100
    res = run(scen.with_duration(5.0), PidController(robot), robot, progress=False)
    assert len(res["t"]) == 100 and np.all(np.isfinite(res["q"]))
    assert np.all(np.isfinite(list(v for v in res.metrics.values() if isinstance(v, float))))


def test_terrain_patches_change_wheel_friction(robot):
    t = Terrain(mu=0.7, patches=(Patch("mud hole", "mud", (0.0, 0.0), (0.5, 0.2)),))
    plant = Plant(robot, terrain=t, duration=1.0)
    plant.reset(robot.configuration(0.0, 0.0, 0.0))
    assert plant.wheel_friction().tolist() == [0.7] * 4  # wheels at y = +-0.27 lie outside
    plant.reset(robot.configuration(0.0, 0.27, 0.0))
    assert sorted(plant.wheel_friction().tolist()) == [0.25, 0.25, 0.7, 0.7]


def test_scenario_errors_name_file_and_key(tmp_path):
    good = (available_scenarios()["circle-disturbance"]).read_text()
    cases = {
        "unknown key": (good.replace("radius = 15.0", "radius = 15.0\nradiuss = 3"), r"path.*unknown key 'radiuss'"),
        "wrong type": (good.replace("radius = 15.0", 'radius = "big"'), r"path.radius: expected a number"),
        "negative duration": (good.replace("duration = 190.0", "duration = -5.0"), r"duration must be > 0"),
        "unknown patch": (
            good + '\n[[terrain.patches]]\nname = "p"\nsurface = "lava"\ncenter = [0.0, 0.0]\nsize = [1.0, 1.0]\n',
            r"terrain.patches\[0\].*unknown surface 'lava'",
        ),
    }
    for label, (text, pattern) in cases.items():
        path = tmp_path / f"{label.replace(' ', '_')}.toml"
        path.write_text(text)
        with pytest.raises(errors.ScenarioError, match=pattern) as err:
            load_scenario(path)
        assert str(path) in str(err.value), label
    with pytest.raises(errors.ScenarioError, match="circle-disturbance"):
        load_scenario("no-such-scenario")


def test_result_round_trip(robot, tmp_path):
    scen = load_scenario("circle-disturbance").with_duration(2.0)
    res = run(scen, PidController(robot), robot, progress=False)
    folder = res.save(tmp_path / "run")
    back = Result.load(folder)
    assert back.metrics == res.metrics
    assert set(back.series) == set(res.series)
    assert np.array_equal(back["u"], res["u"])
    again = scenario_from_dict(__import__("tomllib").loads(back.scenario_toml), "saved")
    assert again.to_dict() == scen.to_dict()
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())


def test_scenario_control_section_sets_the_nmpc_solver(robot):
    scen = load_scenario("circle-disturbance", ["control.solver=sqp", "control.passivity=false", "control.horizon=10"])
    ctrl = make_controller("nmpc", robot, **scen.control.nmpc_options())
    assert (ctrl.params.solver, ctrl.params.passivity, ctrl.params.horizon) == ("sqp", False, 10)
    assert 'solver = "sqp"' in scen.to_toml()  # the run folder records it
    for override, pattern in (
        ("control.solver=fmincon", r"control.*unknown solver 'fmincon' \(valid: rti, sqp"),
        ("control.qp_solver=gurobi2", r"control.*unknown QP solver 'gurobi2'"),
        ("control.horizon=2.5", r"control.horizon: expected an integer"),
    ):
        with pytest.raises(errors.ScenarioError, match=pattern):
            load_scenario("circle-disturbance", [override])


def test_scenario_control_defaults_are_the_nmpc_defaults_and_are_recorded():
    """No placeholders: an unset [control] key holds NmpcParams' own value, so scenario.toml says
    which solver ran; a placeholder of old run folders (horizon = 0, empty weights) is a named error."""
    import tomllib

    from ssmm_pin.control import NmpcParams

    scen = load_scenario("circle-disturbance")
    defaults = NmpcParams()
    written = tomllib.loads(scen.to_toml())["control"]
    assert written["solver"] == defaults.solver == "rti" and written["horizon"] == defaults.horizon == 20
    assert written["passivity_soc"] == defaults.passivity_soc and "q_pos" not in written
    weights = tomllib.loads(scen.to_toml())["weights"]
    assert all(tuple(weights[m]["q_pos"]) == scen.weights.of(m).q_pos for m in ("nmpc", "rnmpc", "ofnmpc"))
    with pytest.raises(errors.ScenarioError, match=r"control.*horizon=0"):
        load_scenario("circle-disturbance", ["control.horizon=0"])
    with pytest.raises(errors.ScenarioError, match=r"q_pos: needs >= 3 finite weights.*Table 2's"):
        load_scenario("circle-disturbance", ["weights.rnmpc.q_pos=[]"])


def test_both_plants_implement_the_world_contract_and_the_runner_refuses_others(robot):
    from ssmm_pin.closed_loop import run
    from ssmm_pin.closed_loop.runner import build_plant
    from ssmm_pin.control import PidController
    from ssmm_pin.dynamics.prediction import NominalModel
    from ssmm_pin.errors import SsmmError
    from ssmm_pin.plant.nominal_plant import NominalPlant
    from ssmm_pin.plant.world import World
    from ssmm_pin.scenarios import load_scenario

    scen = load_scenario("circle-disturbance").with_duration(13.0)  # past the first two slip steps
    plant = build_plant(scen, robot)
    nominal = NominalPlant(NominalModel(robot), scen.duration)
    assert isinstance(plant, World) and isinstance(nominal, World)
    res = run(scen, PidController(robot), robot, plant=plant, progress=False)
    # the record is the disturbance the plant applied, period by period, and the terrain's mu
    expected = np.array([scen.disturbance.at(t, scen.duration) for t in res["t"]])
    assert np.array_equal(res["slip"], expected) and np.abs(res["slip"][:, 0]).max() > 0.05
    assert np.all(np.isfinite(res["mu"])) and res.metadata["world"]["engine"] == "pinocchio"
    assert res.metadata["disturbance_step_times"] == scen.disturbance.step_times(scen.duration)
    res = run(scen.with_duration(2.0), PidController(robot), robot, plant=nominal, progress=False)
    assert (
        np.all(res["slip"] == 0) and np.all(np.isnan(res["mu"])) and res.metadata["world"]["engine"] == "nominal-model"
    )

    class NotAWorld:  # no record(), no describe()
        duration, control_period = 2.0, 0.05

        def __init__(self, true_robot):
            self.robot = true_robot

        def reset(self, q0, v0=None): ...

        def advance(self, u): ...

    with pytest.raises(SsmmError, match=r"plant NotAWorld does not implement the World contract"):
        run(scen.with_duration(2.0), PidController(robot), robot, plant=NotAWorld(robot), progress=False)


def test_a_stop_request_ends_the_run_at_its_next_control_step_and_is_consumed(robot):
    """``run(stop=event)``: an event set during a step (as the CLI's Ctrl-C handler does) stops
    the run before the next controller step, with KeyboardInterrupt, and is cleared; a run
    without a request runs to its end."""
    import threading

    scen = load_scenario("circle-disturbance").with_duration(1.0)
    stop, seen = threading.Event(), []

    def observer(t, q, pose):  # set during the third control step
        seen.append(t)
        if len(seen) == 3:
            stop.set()

    at = f"t = {3 * scen.timing.control_period:.2f} s"
    with pytest.raises(KeyboardInterrupt, match=f"pid on circle-disturbance stopped at {at}"):
        run(scen, PidController(robot), robot, progress=False, observer=observer, stop=stop)
    assert len(seen) == 3 and not stop.is_set()
    res = run(scen, PidController(robot), robot, progress=False, stop=stop)
    assert res.metrics["steps"] == res.metrics["steps_planned"] == round(1.0 / scen.timing.control_period)
