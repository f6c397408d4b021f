"""The baselines' gains: scenario tables and gains files, the tuning procedure, the shipped gains'
local optimality, and the effort that holds the reference."""

import dataclasses

import numpy as np
import pytest

from ssmm_pin.control import AdrcParams, PidController, PidGains, RobustNmpcController
from ssmm_pin.errors import ControllerError, ScenarioError
from ssmm_pin.experiments import load_scenario
from ssmm_pin.experiments.compare import scenario_controller
from ssmm_pin.experiments.effort import holding_inputs
from ssmm_pin.experiments.scenario import gains_overrides
from ssmm_pin.experiments.tuning import (
    KNOBS,
    evaluate,
    neighbours,
    nominal_scenario,
    tune,
    values_of,
    with_values,
    write_tune_folder,
)

#: The tests whose nominal cases the shipped gains were tuned on (docs/howto/tuning.md).
TUNED_ON = ("circle-disturbance", "lemniscate-disturbance", "square-mismatch")


def test_gains_files_and_scenario_tables_reach_the_controllers(tmp_path, robot):
    gains = tmp_path / "gains.toml"
    gains.write_text(
        "[pid]\nheading = [11.0, 0.5, 2.0]\ncross_to_heading = 0.25\n[adrc]\nobserver_bandwidth = [3.0, 9.0]\n"
        "[tune]\nanything = 1\n"
    )
    scen = load_scenario("circle-disturbance", gains=[gains])
    assert scen.pid.heading == (11.0, 0.5, 2.0) and scen.pid.cross_to_heading == 0.25
    assert scen.pid.along == PidGains().along  # what the file does not set stays
    assert scen.adrc.observer_bandwidth == (3.0, 9.0)
    # the same file as --set overrides (how a sweep ships it to its workers), and --set wins
    again = load_scenario("circle-disturbance", gains_overrides(gains))
    assert again.pid == scen.pid and again.adrc == scen.adrc
    assert load_scenario("circle-disturbance", ["pid.cross_to_heading=0.5"], gains=[gains]).pid.cross_to_heading == 0.5
    pid = scenario_controller(scen, "pid", robot)
    assert isinstance(pid, PidController) and pid.gains == scen.pid
    assert "[pid]" in scen.to_toml() and "cross_to_heading = 0.25" in scen.to_toml()  # recorded in run folders


def test_bad_gains_are_named_errors(tmp_path):
    with pytest.raises(ScenarioError, match=r"pid.*PidGains.heading: needs values >= 0"):
        load_scenario("circle-disturbance", ["pid.heading=[1.0, -2.0, 3.0]"])
    with pytest.raises(ScenarioError, match=r"adrc.*observer_alpha: needs values in \(0, 1\]"):
        load_scenario("circle-disturbance", ["adrc.observer_alpha=[1.0, 1.5, 0.25]"])
    with pytest.raises(ScenarioError, match=r"pid: unknown key 'gain'"):
        load_scenario("circle-disturbance", ["pid.gain=1.0"])
    bad = tmp_path / "bad.toml"
    bad.write_text("[nmpc]\nhorizon = 3\n")
    with pytest.raises(ScenarioError, match=r"unknown table\(s\) \['nmpc'\]"):
        load_scenario("circle-disturbance", gains=[bad])
    with pytest.raises(ScenarioError, match=r"missing.toml: no such file, nor a shipped gains name \(hand-tuned\)"):
        load_scenario("circle-disturbance", gains=[tmp_path / "missing.toml"])
    with pytest.raises(ControllerError, match="along: needs 3 values"):
        PidGains(along=(1.0, 2.0))


def test_the_hand_placed_gains_are_shipped_by_name():
    hand = load_scenario("circle-disturbance", gains=["hand-tuned"])
    assert hand.pid.heading == (30.0, 5.0, 8.0) and hand.adrc.observer_bandwidth == (6.0, 8.0)
    assert hand.pid != PidGains() and hand.adrc != AdrcParams()  # the defaults are the tuned ones


def test_nominal_scenario_keeps_the_test_but_not_its_disturbance_or_mismatch():
    test = load_scenario("circle-mismatch")
    nom = nominal_scenario(test)
    assert test.disturbance.enabled and test.mismatch.enabled
    assert not nom.disturbance.enabled and not nom.mismatch.enabled
    assert (nom.path, nom.arm, nom.terrain, nom.duration) == (test.path, test.arm, test.terrain, test.duration)


def test_knob_vectors_round_trip():
    for controller, cls in (("pid", PidGains), ("adrc", AdrcParams)):
        knobs = KNOBS[controller]
        x = np.arange(1.0, len(knobs) + 1.0)
        p = with_values(cls(), knobs, x)
        assert np.array_equal(values_of(p, knobs), x)
        assert all(k.low <= v <= k.high for k, v in zip(knobs, values_of(cls(), knobs))), (
            "shipped gains outside the box"
        )


def test_tuning_finds_a_local_optimum_on_a_short_run(tmp_path):
    """The procedure itself, on 15 s of the nominal circle from deliberately poor gains: it
    improves both groups, and no ±20 % neighbour of its result is better by more than 2 %."""
    scen = load_scenario("circle-disturbance").with_duration(15.0)
    poor = PidGains(along=(10.0, 1.0, 5.0), heading=(10.0, 1.0, 2.0), arm=(3.0, 0.5, 0.5))
    res = tune("pid", [scen], budget=90, n_init=4, workers=2, start=poor, progress=False)
    for group in ("base", "arm"):
        assert res.objective[group] < 0.9 * res.start_objective[group]
    assert len(res.neighbours) == 2 * len(KNOBS["pid"])
    assert res.worst_neighbour().change > -0.02, res.worst_neighbour()
    folder = write_tune_folder(res, tmp_path / "tune")
    again = load_scenario("circle-disturbance", gains=[folder / "gains.toml"])
    assert again.pid == res.params  # the written file gives back the tuned gains
    assert (folder / "tuning.png").stat().st_size > 10_000 and "±20" in (folder / "neighbours.md").read_text()


@pytest.mark.parametrize("controller", ["pid", "adrc"])
def test_shipped_gains_are_locally_optimal_on_the_nominal_tests(controller):
    """The shipped defaults are a local optimum of the objective they were tuned on (full
    length): every ±20 % one-knob neighbour is at most 2 % better, per group."""
    scenarios = [nominal_scenario(load_scenario(n)) for n in TUNED_ON]
    shipped = PidGains() if controller == "pid" else AdrcParams()
    from ssmm_pin.experiments.tuning import Evaluator

    ev = Evaluator(controller, scenarios, budget=100, workers=2, progress=False)
    try:
        for group in ("base", "arm"):
            knobs = tuple(k for k in KNOBS[controller] if k.group == group)
            f0, near = neighbours(controller, shipped, knobs, group, ev)
            worst = min(near, key=lambda n: n.change)
            assert worst.change > -0.02, (group, worst, f0)
    finally:
        ev.close()


def test_evaluate_counts_a_diverging_loop_as_failed():
    scen = nominal_scenario(load_scenario("circle-disturbance").with_duration(3.0))
    wild = PidGains(heading=(1e6, 0.0, 0.0))
    good = evaluate("pid", PidGains(), [scen])
    bad = evaluate("pid", wild, [scen])
    assert bad["C_tot_b"] > 10 * good["C_tot_b"]


def test_holding_inputs_match_rolling_resistance_and_gravity_on_a_straight_line(robot):
    """A (nearly) straight path at 0.5 m/s: F_b holds rolling resistance and the drive's viscous
    friction, tau_b ~ 0, the arm torques hold gravity; a linear slip of 0.2 m/s along the
    heading lowers the wheels' speed over the ground to 0.3 m/s."""
    scen = load_scenario("circle-disturbance", ["path.radius=1e6", "path.speed=0.5"])
    t = np.array([10.0, 10.05, 10.1])
    u = holding_inputs(robot, scen, t)
    weight = robot.total_mass * float(-robot.model.gravity.linear[2])
    crr, veps = scen.contact.rolling_resistance, scen.contact.v_eps
    b_x = robot.damping[robot.joint("base_x").idx_v]
    assert u[1, 1] == pytest.approx(crr * weight * np.tanh(0.5 / veps) + b_x * 0.5, rel=1e-3)
    assert abs(u[1, 0]) < 1e-3
    ref = scen.build_reference(robot).sample(t)
    q = robot.configuration(ref["x"][1], ref["y"][1], ref["yaw"][1], arm=ref["arm"][1])
    g_arm = robot.gravity(q)[robot.arm_idx_v]
    b_arm = robot.damping[robot.arm_idx_v]
    rate = (ref["arm"][2] - ref["arm"][0]) / 0.1
    assert np.allclose(u[1, 2:], g_arm + b_arm * rate, atol=1e-4)
    slipped = dataclasses.replace(
        scen,
        disturbance=dataclasses.replace(scen.disturbance, enabled=True, linear_levels=(0.2,), angular_amplitude=0.0),
    )
    u2 = holding_inputs(robot, slipped, t)
    assert u2[1, 1] == pytest.approx(crr * weight * np.tanh(0.3 / veps) + b_x * 0.3, rel=1e-3)


def test_rnmpc_takes_the_scenarios_adrc_gains(robot):
    scen = load_scenario("circle-disturbance", ["adrc.controller_bandwidth=[1.5, 3.0]"])
    ctrl = scenario_controller(scen, "rnmpc", robot)
    assert isinstance(ctrl, RobustNmpcController)
    assert ctrl.adrc.params.controller_bandwidth == (1.5, 3.0)


def test_run_aborts_when_the_base_leaves_the_reference(robot):
    from ssmm_pin.errors import RunAborted
    from ssmm_pin.experiments.runner import run

    scen = load_scenario("circle-disturbance", ["initial.offset=[0.5, 0.0, 0.0]"]).with_duration(2.0)
    with pytest.raises(RunAborted, match=r"0\.5 m from the reference at t = 0\.00 s \(abort_error = 0\.2 m\)"):
        run(scen, scenario_controller(scen, "pid", robot), robot, progress=False, abort_error=0.2)
    assert run(scen, scenario_controller(scen, "pid", robot), robot, progress=False, abort_error=1.0).metrics
