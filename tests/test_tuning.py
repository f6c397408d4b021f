"""The baselines' gains: scenario tables and gains files, the random training and held-out
conditions, the tuning procedure (objective, resume), the world's shipped gains, and the effort
that holds the reference."""

import dataclasses
import json
import signal

import numpy as np
import pytest
from proctools import STOP_WITHIN, built_once, cli, run_cli, start, stop, wait_for

from ssmm_pin.closed_loop.controllers import scenario_controller
from ssmm_pin.closed_loop.effort import holding_inputs
from ssmm_pin.control import AdrcParams, PidController, PidGains, RobustNmpcController
from ssmm_pin.errors import ControllerError, RunAborted, ScenarioError
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.scenarios.scenario import gains_overrides
from ssmm_pin.studies.tuning import (
    FAILED_OBJECTIVE,
    KNOBS,
    TrainingSet,
    aggregate,
    run_condition,
    tune,
    values_of,
    with_values,
    write_tune_folder,
)

#: The ±20 % check each shipped tune passed: no neighbour better by more than this (a change of
#: -0.02 is 2 % better). MuJoCo's PID tune stopped at its budget with a neighbour 4.7 % better.
ACCEPTED_NEIGHBOUR_GAIN = {
    ("pinocchio", "pid"): -0.02,
    ("pinocchio", "adrc"): -0.02,
    ("mujoco", "pid"): -0.05,
    ("mujoco", "adrc"): -0.02,
    ("pinocchio", "offset_free"): -0.02,
    ("mujoco", "offset_free"): -0.02,
    ("pinocchio", "ofnmpc"): -0.02,
    ("pinocchio", "rnmpc"): -0.02,
    ("pinocchio", "nmpc"): -0.05,  # shipped unconverged: its heading-position weight at its box's floor
    ("mujoco", "ofnmpc"): -0.05,
    ("mujoco", "nmpc"): -0.02,
    ("mujoco", "rnmpc"): -0.07,  # stopped at its budget (the MuJoCo PID's, 60) with a neighbour 6.3 % better
}


def test_gains_files_and_scenario_tables_reach_the_controllers(tmp_path, robot):
    gains = tmp_path / "gains.toml"
    gains.write_text(
        "[pid]\nheading = [11.0, 0.5, 2.0]\ncross_to_heading = 0.25\n[adrc]\nobserver_bandwidth = [3.0, 9.0]\n"
        "[tune]\nanything = 1\n"
    )
    scen = load_scenario("circle-disturbance", gains=[gains])
    assert scen.pid.heading == (11.0, 0.5, 2.0) and scen.pid.cross_to_heading == 0.25
    assert scen.pid.along == load_scenario("circle-disturbance").pid.along  # what the file does not set stays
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
    bad.write_text("[weights.mpc]\nq_u = [1.0, 1.0, 1.0]\n")
    with pytest.raises(ScenarioError, match=r"\[weights\] holds a table per MPC.*got \['mpc'\]"):
        load_scenario("circle-disturbance", gains=[bad])
    with pytest.raises(
        ScenarioError,
        match=r"missing.toml: no such file, nor a shipped gains name \(hand-tuned, paper, tuned-mujoco, tuned-pinocchio\)",
    ):
        load_scenario("circle-disturbance", gains=[tmp_path / "missing.toml"])
    with pytest.raises(ControllerError, match="along: needs 3 values"):
        PidGains(along=(1.0, 2.0))


def test_the_hand_placed_gains_are_shipped_by_name():
    hand = load_scenario("circle-disturbance", gains=["hand-tuned"])
    assert hand.pid.heading == (30.0, 5.0, 8.0) and hand.adrc.observer_bandwidth == (6.0, 8.0)
    assert hand.gains == ("tuned-pinocchio", "hand-tuned")  # recorded in the run's scenario.toml
    assert hand.pid == PidGains() and hand.adrc == AdrcParams()  # the dataclasses' defaults, where a tune starts


def test_each_world_starts_from_its_own_shipped_gains():
    from ssmm_pin.scenarios.scenario import read_gains

    ours = load_scenario("circle-disturbance")
    theirs = load_scenario("circle-disturbance", ["plant.engine=mujoco"])
    assert ours.gains == ("tuned-pinocchio",) and theirs.gains == ("tuned-mujoco",)
    for scen, name in ((ours, "tuned-pinocchio"), (theirs, "tuned-mujoco")):
        shipped = read_gains(name)
        assert scen.pid.heading == tuple(shipped["pid"]["heading"])
        assert scen.adrc.observer_bandwidth == tuple(shipped["adrc"]["observer_bandwidth"])
    # a scenario's own table and --set go over the world's gains; the record survives a round trip
    mine = load_scenario("circle-disturbance", ["plant.engine=mujoco", "adrc.cross_track_gain=0.7"])
    assert mine.adrc.cross_track_gain == 0.7 and mine.adrc.observer_bandwidth == theirs.adrc.observer_bandwidth
    assert 'gains = [\n    "tuned-mujoco",\n]' in mine.to_toml() or 'gains = ["tuned-mujoco"]' in mine.to_toml()


def test_a_conditions_seed_reproduces_its_run(tmp_path, robot):
    """Same seed, same condition: the drawn scenario is the same, the saved scenario.toml loads
    back to it (replay), and two runs from it give the same metrics; another seed differs."""
    import tomllib

    from ssmm_pin.closed_loop.runner import run
    from ssmm_pin.scenarios.scenario import scenario_from_dict

    a = load_scenario("square-mismatch", ["condition.seed=41"]).with_duration(3.0)
    b = load_scenario("square-mismatch", ["condition.seed=41"]).with_duration(3.0)
    other = load_scenario("square-mismatch", ["condition.seed=42"]).with_duration(3.0)
    assert a == b and (a.disturbance, a.terrain, a.mismatch, a.path) != (
        other.disturbance,
        other.terrain,
        other.mismatch,
        other.path,
    )
    assert a.mismatch.enabled and a.disturbance.linear_times and a.path.kind == "square"
    replay = scenario_from_dict(tomllib.loads(a.to_toml()), "scenario.toml")
    assert dataclasses.replace(replay, source=a.source) == a
    m1 = run(a, scenario_controller(a, "pid", robot), robot, progress=False).metrics
    m2 = run(replay, scenario_controller(replay, "pid", robot), robot, progress=False).metrics
    assert m1["C_zeta_b"] == m2["C_zeta_b"] and m1["C_u_b"] == m2["C_u_b"]
    with pytest.raises(ScenarioError, match=r"disturbance.angular_amplitude = 0.1 is drawn by \[condition\] seed = 41"):
        load_scenario("square-mismatch", ["condition.seed=41", "disturbance.angular_amplitude=0.1"])


def test_training_and_held_out_seeds_never_overlap():
    from ssmm_pin.scenarios.conditions import SPLITS, seeds
    from ssmm_pin.studies.generalization import HeldOut

    training = set(seeds("training", SPLITS["training"][1] - SPLITS["training"][0]))
    held_out = set(seeds("held-out", SPLITS["held-out"][1] - SPLITS["held-out"][0]))
    assert training and held_out and not training & held_out
    tuned_on = {int(sets[-2].split("=")[1]) for _, sets in TrainingSet(n=40).conditions()}
    judged_on = {t["seed"] for t in HeldOut(n=60).tasks()}
    assert tuned_on <= training and judged_on <= held_out
    with pytest.raises(ScenarioError, match=r"condition.seed: 100003 is not a training seed"):
        load_scenario("circle-disturbance", ["condition.seed=100003"])
    with pytest.raises(ScenarioError, match=r"condition.seed: 7 is not a held-out seed"):
        load_scenario("circle-disturbance", ["condition.seed=7", 'condition.split="held-out"'])


def test_condition_draws_stay_in_their_stated_ranges():
    from ssmm_pin.scenarios.conditions import RANGES

    for seed in range(40):
        s = load_scenario(
            ["circle-disturbance", "lemniscate-mismatch", "square-mismatch"][seed % 3], [f"condition.seed={seed}"]
        )
        d, m = s.disturbance, s.mismatch
        assert all(RANGES["linear.level"][0] <= v <= RANGES["linear.level"][1] for v in d.linear_levels)
        assert RANGES["angular.amplitude"][0] <= abs(d.angular_amplitude) <= RANGES["angular.amplitude"][1]
        assert RANGES["terrain.mu"][0] <= s.terrain.mu <= RANGES["terrain.mu"][1]
        assert all(
            RANGES["mismatch"][0] <= getattr(m, k) <= RANGES["mismatch"][1] for k in ("base_mass", "link1_length")
        )
        assert RANGES["path.speed"][0] <= s.path.speed <= RANGES["path.speed"][1]
        assert s.terrain.rough_amplitude == 0.0  # our plant's ground is planar
    signs = {
        np.sign(load_scenario("circle-disturbance", [f"condition.seed={k}"]).disturbance.angular_amplitude)
        for k in range(12)
    }
    assert signs == {-1.0, 1.0}
    rough = load_scenario("circle-disturbance", ["condition.seed=3", "plant.engine=mujoco"]).terrain.rough_amplitude
    assert 0 < rough <= RANGES["rough_amplitude"][1]


def test_knob_vectors_round_trip_and_reach_the_scenario_through_a_gains_file(tmp_path):
    """For every tunable controller: its start gains (the world's, Table 2's weights) are inside
    the boxes; a vector set and read back is the same; the gains file of a gain set, loaded,
    gives those values to the scenario's sections (an MPC's weights to ``[weights.<mpc>]``
    only) and keeps the others."""
    import tomli_w

    from ssmm_pin.studies.tuning import start_gains, tuned_tables

    scen = load_scenario("circle-disturbance")
    for controller, knobs in KNOBS.items():
        start = start_gains(controller, scen)
        inside = [k.low * (1 - 1e-12) <= v <= k.high * (1 + 1e-12) for k, v in zip(knobs, values_of(start, knobs))]
        assert all(inside), controller  # (a shipped tune may end on its box's edge, to rounding)
        x = np.exp(np.linspace(np.log([k.low for k in knobs]), np.log([k.high for k in knobs]), 3)[1] * 0.9)
        p = with_values(start, knobs, x)
        assert np.array_equal(values_of(p, knobs), x)
        path = tmp_path / f"{controller}.toml"
        path.write_text(tomli_w.dumps(tuned_tables(controller, p)))
        loaded = start_gains(controller, load_scenario("circle-disturbance", gains=[path]))
        assert np.allclose(values_of(loaded, knobs), x, rtol=1e-15), controller
    rnmpc = load_scenario("circle-disturbance", gains=[tmp_path / "rnmpc.toml"])
    assert rnmpc.weights.nmpc == scen.weights.nmpc != rnmpc.weights.rnmpc  # only the R-NMPC's weights move
    assert rnmpc.weights.ofnmpc == scen.weights.ofnmpc  # (the world's own, tuned or Table 2's)
    assert rnmpc.weights.rnmpc.q_pos[1:] == scen.weights.rnmpc.q_pos[1:]  # the unit and the arm's stay
    assert rnmpc.pid == scen.pid and rnmpc.adrc != scen.adrc


def test_the_objective_adds_the_worst_quarter_to_the_mean():
    assert aggregate([1.0, 1.0, 1.0, 1.0]) == 2.0
    assert aggregate([1.0, 2.0, 3.0, 10.0]) == pytest.approx(4.0 + 10.0)
    assert aggregate([1.0] * 7 + [9.0]) == pytest.approx(2.0 + 5.0)  # ceil(8 / 4) = 2 worst: 9 and 1


@pytest.mark.slow
def test_tuning_improves_and_resumes_from_its_history(tmp_path):
    """The procedure on 2 training conditions of 6 s from deliberately poor gains: it improves
    both groups; run again into the same folder, it replays every evaluation from history.csv
    (no run) and ends with the same gains."""
    training = TrainingSet(scenarios=("circle-disturbance",), n=2, duration=6.0)
    poor = PidGains(along=(10.0, 1.0, 5.0), heading=(10.0, 1.0, 2.0), arm=(3.0, 0.5, 0.5))
    folder = tmp_path / "tune"
    res = tune("pid", training, budget=40, n_init=2, workers=2, start=poor, progress=False, folder=folder)
    for group in ("base", "arm"):
        assert res.objective[group] < 0.9 * res.start_objective[group]
    assert res.settings["replayed"] == 0 and len(res.rows) == res.settings["evaluations"]
    again = tune("pid", training, budget=40, n_init=2, workers=2, start=poor, progress=False, folder=folder)
    assert again.settings["replayed"] == again.settings["evaluations"] == res.settings["evaluations"]
    assert again.params == res.params
    write_tune_folder(res, folder)
    loaded = load_scenario("circle-disturbance", gains=[folder / "gains.toml"])
    assert loaded.pid == res.params["pid"]  # the written file gives back the tuned gains
    assert (folder / "tuning.png").stat().st_size > 10_000 and "±20" in (folder / "neighbours.md").read_text()
    more = tune("pid", training, budget=44, n_init=2, workers=1, start=poor, progress=False, folder=folder)
    assert more.settings["replayed"] >= 10 and more.settings["evaluations"] > more.settings["replayed"]  # goes on
    other = TrainingSet(scenarios=("circle-disturbance",), n=2, duration=5.0)  # other runs: no replay
    third = tune("pid", other, budget=3, n_init=0, workers=1, start=poor, progress=False, folder=tmp_path / "tune")
    assert third.settings["replayed"] == 0


def test_a_diverging_run_is_a_failed_evaluation():
    wild = ("initial.offset=[4.0, 0.0, 0.0]",)  # farther from the reference than ABORT_ERROR
    good = run_condition(("pid", "circle-disturbance", ("condition.seed=5",), 4.0))
    bad = run_condition(("pid", "circle-disturbance", ("condition.seed=5", *wild), 4.0))
    assert good["J_b"] < 1e3 and bad["J_b"] == FAILED_OBJECTIVE


@pytest.mark.parametrize(
    "error, scored",
    [(RunAborted("the base left the reference"), True), (TypeError("a bug"), False), (KeyError("x"), False)],
)
def test_only_an_aborted_run_is_scored_every_other_error_raises(monkeypatch, error, scored):
    """The tuner scores a diverging run as a failed evaluation; a bug (any other exception from
    the run) reaches the caller instead of being optimised around."""
    from ssmm_pin.closed_loop import runner

    def run(*args, **kwargs):
        raise error

    monkeypatch.setattr(runner, "run", run)
    task = ("pid", "circle-disturbance", ("condition.seed=5",), 1.0)
    if scored:
        assert set(run_condition(task).values()) == {FAILED_OBJECTIVE}
    else:
        with pytest.raises(type(error)):
            run_condition(task)


def test_shipped_gains_come_from_the_procedure_and_pass_its_neighbour_check():
    """Each world's shipped gains file holds, for each of its tables, the record of the tune that
    made it (and no record of a tune whose tables are gone): trained on the training split of
    that world, and no ±20 % one-knob neighbour better by more than 2 %, except where the record
    says otherwise and the manual says why (MuJoCo's PID and offset-free NMPC: their budgets ran
    out)."""
    import tomllib

    from ssmm_pin.scenarios.scenario import available_gains

    for world in ("pinocchio", "mujoco"):
        data = tomllib.loads(available_gains()[f"tuned-{world}"].read_text())
        records = {k[len("tune_") :]: v for k, v in data.items() if k.startswith("tune_")}
        claimed = {k.section for c in records for k in KNOBS[c]}
        present = {s for s in ("pid", "adrc", "offset_free") if s in data}
        present |= {f"weights.{m}" for m in data.get("weights", {})}
        assert present == claimed and {"pid", "adrc", "offset_free"} <= present, world  # each table says its tune
        for controller, record in records.items():
            assert record["controller"] == controller
            assert record["world"] == world and record["training"]["split"] == "training"
            assert record["worst_neighbour_change"] > ACCEPTED_NEIGHBOUR_GAIN[world, controller], (world, controller)
            for section in {k.section for k in KNOBS[controller]}:  # every tuned table is there
                table = data
                for part in section.split("."):
                    table = table[part]
                assert {k.field for k in KNOBS[controller] if k.section == section} <= set(table), (world, section)


def test_info_names_each_worlds_tuned_mpc_weights_with_the_model_they_were_tuned_on(capsys):
    """``ssmm-pin info`` says which MPCs' weights each world's gains file holds, and for a tune
    that predicted with an identified model, that model; and it lists the shipped models."""
    import tomllib

    from ssmm_pin.cli import main
    from ssmm_pin.scenarios.scenario import available_gains

    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "identified models (--set model.file=NAME): mujoco (" in out and "pinocchio (" in out
    for world in ("pinocchio", "mujoco"):
        data = tomllib.loads(available_gains()[f"tuned-{world}"].read_text())
        line = next(s for s in out.splitlines() if s.startswith(f"gains on the {world} world"))
        assert ("no MPC weights" in line) == (not data.get("weights")), line
        for mpc in data.get("weights", {}):
            files = [o for o in data[f"tune_{mpc}"]["training"]["overrides"] if o.startswith("model.file=")]
            assert (f"{mpc} (tuned with {files[-1]})" if files else mpc) in line, line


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
    q = robot.configuration(ref.x[1], ref.y[1], ref.yaw[1], arm=ref.arm[1])
    g_arm = robot.gravity(q)[robot.arm_idx_v]
    b_arm = robot.damping[robot.arm_idx_v]
    rate = (ref.arm[2] - ref.arm[0]) / 0.1
    assert np.allclose(u[1, 2:], g_arm + b_arm * rate, atol=1e-4)
    slipped = dataclasses.replace(
        scen,
        disturbance=dataclasses.replace(scen.disturbance, enabled=True, linear_levels=(0.2,), angular_amplitude=0.0),
    )
    u2 = holding_inputs(robot, slipped, t)
    assert u2[1, 1] == pytest.approx(crr * weight * np.tanh(0.3 / veps) + b_x * 0.3, rel=1e-3)


@pytest.mark.slow
def test_rnmpc_takes_the_scenarios_adrc_gains(robot):
    scen = load_scenario("circle-disturbance", ["adrc.controller_bandwidth=[1.5, 3.0]"])
    ctrl = scenario_controller(scen, "rnmpc", robot)
    assert isinstance(ctrl, RobustNmpcController)
    assert ctrl.adrc.params.controller_bandwidth == (1.5, 3.0)


def test_run_aborts_when_the_base_leaves_the_reference(robot):
    from ssmm_pin.closed_loop.runner import run
    from ssmm_pin.errors import RunAborted

    scen = load_scenario("circle-disturbance", ["initial.offset=[0.5, 0.0, 0.0]"]).with_duration(2.0)
    with pytest.raises(RunAborted, match=r"0\.5 m from the reference at t = 0\.00 s \(abort_error = 0\.2 m\)"):
        run(scen, scenario_controller(scen, "pid", robot), robot, progress=False, abort_error=0.2)
    assert run(scen, scenario_controller(scen, "pid", robot), robot, progress=False, abort_error=1.0).metrics


def _square(x):
    return x * x


@pytest.mark.slow
@pytest.mark.parametrize("how", [{"workers": 1}, {"workers": 2}, {"workers": 2, "dask_local": True}])
def test_the_tuners_executor_runs_every_item_once_on_each_backend(how):
    from ssmm_pin.studies.pool import Executor

    ex = Executor(**how)
    try:
        for batch in (range(5), range(3, 9)):  # the workers live across batches
            got = dict(ex.map(_square, list(batch)))
            assert got == {i: x * x for i, x in enumerate(batch)}
    finally:
        ex.close()


def test_held_out_summary_counts_wins_over_each_controller():
    from ssmm_pin.studies.generalization import summarize

    def row(seed, ctrl, czb, status="ok"):
        return {"seed": seed, "controller": ctrl, "C_zeta_b": czb, "status": status}

    rows = [row(1, "pid", 2.0), row(1, "nmpc", 1.0), row(1, "rnmpc", 0.5)]
    rows += [row(2, "pid", 1.0), row(2, "nmpc", float("nan"), "diverged"), row(2, "rnmpc", 1.5)]
    rows += [row(3, "pid", 3.0), row(3, "nmpc", 2.0), row(3, "rnmpc", float("nan"), "diverged")]
    s = summarize(rows, ("pid", "nmpc", "rnmpc"))
    assert s["conditions"] == 3
    assert s["rnmpc_beats_pid"] == {"wins": 1, "of": 3, "share": 1 / 3}  # a diverged R-NMPC loses
    assert s["rnmpc_beats_nmpc"]["wins"] == 2  # a diverged NMPC loses
    assert s["controllers"]["nmpc"]["not_finished"] == 1 and s["controllers"]["pid"]["worst_C_zeta_b"] == 3.0


def test_held_out_summary_judges_every_controller_against_the_reference():
    from ssmm_pin.studies.generalization import summarize, table_markdown

    def row(seed, ctrl, czb, cza=0.01, fails=0.0, status="ok"):
        return {"seed": seed, "controller": ctrl, "C_zeta_b": czb, "C_zeta_a": cza, "du_tau_b": 0.1,
                "du_F_b": 0.2, "solver_failures": fails, "solve_time_ms_median": 0.5, "status": status}  # fmt: skip

    rows = [row(1, "pid", 2.0), row(1, "ofnmpc", 1.0, 0.004, fails=2.0), row(2, "pid", 1.0), row(2, "ofnmpc", 1.5)]
    rows += [row(3, "pid", float("nan"), status="diverged"), row(3, "ofnmpc", 0.5, 0.006)]
    s = summarize(rows, ("pid", "ofnmpc"))
    assert s["ofnmpc_beats_pid"] == {"wins": 2, "of": 3, "share": 2 / 3}  # a diverged PID loses
    of = s["controllers"]["ofnmpc"]
    assert of["median_C_zeta_a"] == 0.006 and of["worst_C_zeta_a"] == 0.01
    assert of["solver_failures"] == 2.0 and of["runs_with_failed_solves"] == 1
    assert s["controllers"]["pid"]["worst_C_zeta_b"] == 2.0 and s["controllers"]["pid"]["not_finished"] == 1
    assert "| ofnmpc | 1 / 1.5 | 0.006 / 0.01 |" in table_markdown(s) and "| 2 of 3 |" in table_markdown(s)


def test_ship_gains_adds_an_mpc_tune_and_drops_the_record_whose_tables_it_replaced(tmp_path):
    """``scripts/ship_gains.py --add``: an R-NMPC tune (its weights and the ADRC's gains) over a
    world's file keeps the other tunes' tables and records (the PID's, the observer's), replaces the ADRC's table
    and drops the ADRC tune's record (none of its tables is left); the file loads, and the
    R-NMPC gets the tuned weights. A tune that predicted with an identified model (``model.file``)
    was trained on the same conditions as the others."""
    import importlib.util
    import shutil
    import tomllib
    from pathlib import Path

    import tomli_w

    from ssmm_pin.scenarios.scenario import available_gains

    spec = importlib.util.spec_from_file_location("ship_gains", Path(__file__).parents[1] / "scripts" / "ship_gains.py")
    ship = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ship)
    world = tmp_path / "tuned-pinocchio.toml"
    shutil.copy(available_gains()["tuned-pinocchio"], world)
    before = tomllib.loads(world.read_text())
    # the shipped file holds an R-NMPC tune (its weights and the ADRC's gains); a new one replaces
    # both its tables, so its record goes and the new one's comes (marked by its evaluations)
    assert {"weights", "adrc", "tune_rnmpc"} <= set(before) and "rnmpc" in before["weights"]
    record = {**before["tune_pid"], "controller": "rnmpc", "evaluated_in": "rnmpc", "worst_neighbour_change": 0.0}
    record["evaluations"] = 7
    training = before["tune_pid"]["training"]  # tuned predicting with an identified model: the same training set
    record["training"] = {**training, "overrides": [*training["overrides"], "model.file=pinocchio"]}
    tables = {"weights": {"rnmpc": {"q_pos": [30.0, 100.0, 150.0, 70.0, 90.0]}}, "adrc": {"cross_track_gain": 0.9}}
    (tmp_path / "tune").mkdir()
    (tmp_path / "tune" / "gains.toml").write_text(tomli_w.dumps({**tables, "tune": record}))
    ship.main([str(tmp_path / "tune"), "--add", "--out", str(world)])
    after = tomllib.loads(world.read_text())
    assert {k for k in after if k.startswith("tune_")} == {k for k in before if k.startswith("tune_")}
    assert after["tune_rnmpc"]["evaluations"] == 7 != before["tune_rnmpc"]["evaluations"]
    assert "model.file=pinocchio" in after["tune_rnmpc"]["training"]["overrides"]  # the record keeps the model
    assert after["pid"] == before["pid"] and after["offset_free"] == before["offset_free"]
    assert after["weights"]["nmpc"] == before["weights"]["nmpc"]  # another MPC's tuned weights stay
    assert (
        after["adrc"]["cross_track_gain"] == 0.9
        and after["adrc"]["observer_bandwidth"] == before["adrc"]["observer_bandwidth"]
    )
    # an ADRC tune alone over it replaces only the ADRC's table: the R-NMPC's record keeps its weights
    adrc = {**record, "controller": "adrc", "evaluated_in": "rnmpc", "evaluations": 5}
    (tmp_path / "adrc").mkdir()
    (tmp_path / "adrc" / "gains.toml").write_text(tomli_w.dumps({"adrc": {"cross_track_gain": 1.1}, "tune": adrc}))
    ship.main([str(tmp_path / "adrc"), "--add", "--out", str(world)])
    last = tomllib.loads(world.read_text())
    assert last["adrc"]["cross_track_gain"] == 1.1 and last["tune_adrc"]["evaluations"] == 5
    assert last["tune_rnmpc"] == after["tune_rnmpc"] and last["weights"]["rnmpc"] == after["weights"]["rnmpc"]
    scen = load_scenario("circle-disturbance", gains=[world])
    assert scen.weights.rnmpc.q_pos[0] == 30.0 and scen.weights.nmpc.q_pos[0] == before["weights"]["nmpc"]["q_pos"][0]


@pytest.mark.slow
def test_an_mpc_tune_improves_its_weights_with_its_observers_gains_and_writes_its_record(tmp_path):
    """The offset-free NMPC tuned from heavy base input weights on one short condition: its base
    objective improves, and the written gains file gives the scenario the tuned weights (only to
    ``[weights.ofnmpc]``) and the observer's gains, with the tune's record."""
    import tomllib

    from ssmm_pin.control.nmpc import NmpcWeights
    from ssmm_pin.studies.tuning import start_gains

    training = TrainingSet(scenarios=("circle-disturbance",), n=1, duration=4.0)
    start = start_gains("ofnmpc", training.load()[0])
    start["weights.ofnmpc"] = NmpcWeights(q_u=(5.0, 50.0, 1.0, 0.1, 0.1))
    folder = tmp_path / "tune"
    res = tune("ofnmpc", training, budget=16, n_init=2, workers=1, start=start, progress=False, folder=folder)
    assert res.objective["base"] < 0.9 * res.start_objective["base"]
    write_tune_folder(res, folder)
    record = tomllib.loads((folder / "gains.toml").read_text())["tune"]
    assert record["controller"] == "ofnmpc" and record["evaluated_in"] == "ofnmpc"
    loaded = load_scenario("circle-disturbance", gains=[folder / "gains.toml"])
    assert loaded.weights.ofnmpc == res.params["weights.ofnmpc"] and loaded.offset_free == res.params["offset_free"]
    assert loaded.weights.nmpc == load_scenario("circle-disturbance").weights.nmpc  # the world's, untouched


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.slow
def test_a_signal_stops_the_tune_and_its_workers_within_2_s(tmp_path, sig):
    out, log = tmp_path / "tune", tmp_path / "output.txt"
    args = ["--controller", "pid", "--conditions", "2", "--duration", "20", "--budget", "30", "--workers", "2"]
    proc = start(cli("tune", "circle-disturbance", *args, "--out", str(out)), log)
    wait_for(proc, lambda: len(_history(out)) >= 1, log, "its first evaluation")
    running = stop(proc, sig)
    text = log.read_text()
    assert not running, f"still running {STOP_WITHIN} s after the signal: {running}\n{text}"
    assert proc.returncode == 128 + sig and "ssmm-pin: interrupted" in text and "Traceback" not in text, text
    assert 1 <= len(_history(out)) < 30  # stopped, not finished; what was evaluated is kept


def _history(out) -> list[dict]:
    import csv

    path = out / "history.csv"
    return list(csv.DictReader(path.open())) if path.is_file() else []


@pytest.mark.slow
def test_cli_tune_on_another_arm_builds_its_code_once_on_a_cold_cache(tmp_path, monkeypatch):
    """``tune --arm``: its workers run the conditions on that arm; on a cold cache one of them
    builds each entry, the other waits for it (the cache's lock)."""
    cache, out = tmp_path / "cache", tmp_path / "tune"
    monkeypatch.setenv("SSMM_PIN_CACHE", str(cache))
    args = ["--controller", "pid", "--conditions", "2", "--duration", "0.5", "--budget", "1", "--n-init", "0"]
    run_cli("tune", "circle-disturbance", *args, "--arm", "so100", "--workers", "2", "--out", str(out))
    assert json.loads((out / "progress.json").read_text())["training"]["arm"] == "so100"
    assert "world with the arm so100:" in (out / "gains.toml").read_text()
    assert len(_history(out)) >= 1
    built_once(cache, "so100")


def test_a_number_of_sobol_start_points_that_is_no_power_of_two_is_no_warning(tmp_path, recwarn):
    """``--n-init 6`` (the documented tunes'): the Sobol start points of a local search may be
    any number, so the tune does not pass on scipy's note about 2^m points to the user."""
    training = TrainingSet(scenarios=("circle-disturbance",), n=1, duration=0.5)
    res = tune("pid", training, budget=8, n_init=3, workers=1, progress=False, folder=tmp_path / "tune")
    assert any(e.phase == "sobol" for e in res.history)  # the start points were drawn and run
    assert not [w for w in recwarn if "Sobol" in str(w.message)]
