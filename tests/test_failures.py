"""Runs that say when they failed: a controller that fails too often, a world that goes unstable
(our plant, MuJoCo's reset), durations no run can have; each gives a status, a named warning and
the CLI's exit status 3."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from ssmm_pin.cli import EXIT_RUN_FAILED, main
from ssmm_pin.closed_loop.runner import MAX_FAILED_SHARE, build_plant, run, run_status
from ssmm_pin.control.base import Command
from ssmm_pin.errors import RunFailedWarning, ScenarioError, SimulationError
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.studies.compare import scenario_controller


class FailingEvery:
    """A PID whose steps are reported failed every ``k``-th step (its command is still applied)."""

    def __init__(self, inner, k: int):
        self.inner, self.k, self.name = inner, k, inner.name
        self.n = 0

    def reset(self):
        self.inner.reset()
        self.n = 0

    def step(self, t, meas, ref):
        cmd = self.inner.step(t, meas, ref)
        self.n += 1
        return dataclasses.replace(cmd, stats=dataclasses.replace(cmd.stats, failed=self.n % self.k == 0))


def _scen(duration=1.0):
    return load_scenario("circle-disturbance").with_duration(duration)


def test_the_failed_share_decides_the_status():
    assert run_status(5, 100) == ("ok", "")
    status, why = run_status(6, 100)
    assert status == "failed" and "6 of 100 steps" in why and "MAX_FAILED_SHARE = 5 %" in why
    assert run_status(0, 100, "state became non-finite")[0] == "failed"
    assert MAX_FAILED_SHARE == 0.05


@pytest.mark.slow
def test_a_run_whose_solver_fails_too_often_is_failed_with_a_warning(robot):
    scen = _scen()
    pid = scenario_controller(scen, "pid", robot)
    with pytest.warns(RunFailedWarning, match=r"run failed: the controller failed in 10 of 20 steps"):
        res = run(scen, FailingEvery(pid, 2), robot, progress=False)
    assert res.metrics["status"] == "failed" and res.metrics["solver_failures"] == 10
    ok = run(scen, FailingEvery(pid, 25), robot, progress=False)  # no failure in 20 steps
    assert ok.metrics["status"] == "ok" and ok.metrics["status_reason"] == ""


@pytest.mark.slow
def test_a_world_that_goes_unstable_ends_the_run_as_failed(robot):
    scen = _scen()
    plant = build_plant(scen, robot)
    advance, calls = plant.advance, []

    def unstable(u):
        calls.append(u)
        if len(calls) == 8:
            raise SimulationError("plant: the state became non-finite at t = 0.400 s")
        return advance(u)

    plant.advance = unstable
    with pytest.warns(RunFailedWarning, match="world unstable: plant: the state became non-finite"):
        res = run(scen, scenario_controller(scen, "pid", robot), robot, plant=plant, progress=False)
    assert res.metrics["status"] == "failed" and res.metrics["status_reason"].startswith("world unstable")
    assert res.metrics["steps"] == 8 and res.metrics["steps_planned"] == 20 and len(res["t"]) == 8
    assert np.isnan(res["slip"][-1]).all() and np.isfinite(res["slip"][:-1]).all()


@pytest.mark.slow
def test_mujoco_resetting_the_world_is_a_simulation_error_and_its_warnings_are_counted(robot, tmp_path, monkeypatch):
    from ssmm_pin.plant.mujoco import MESSAGES, MujocoParams, MujocoPlant

    monkeypatch.chdir(tmp_path)

    plant = MujocoPlant(robot, duration=1.0, params=MujocoParams(settle_time=0.0))
    plant.advance(np.zeros(robot.nu))
    assert plant.warnings() == {}
    plant.data.qvel[:] = 1e30  # what a blown-up contact leaves: MuJoCo warns and resets
    with pytest.raises(SimulationError, match=r"MuJoCo reset the simulation \(mjWARN_BAD"):
        plant.advance(np.zeros(robot.nu))
    assert set(plant.warnings()) & {"mjWARN_BADQACC", "mjWARN_BADQVEL"}
    assert "unstable" in MESSAGES[-1] and not Path("MUJOCO_LOG.TXT").exists()  # captured, not in the cwd


@pytest.mark.slow
def test_cli_run_that_failed_exits_3_and_records_its_status(tmp_path, monkeypatch, capsys):
    import ssmm_pin.studies.compare as compare

    real = compare.scenario_controller
    monkeypatch.setattr(compare, "scenario_controller", lambda *a: FailingEvery(real(*a), 1))
    out = tmp_path / "run"
    with pytest.warns(RunFailedWarning):
        code = main(["run", "circle-disturbance", "--controller", "pid", "--duration", "0.5", "--out", str(out)])
    assert code == EXIT_RUN_FAILED != 2
    assert (
        "ssmm-pin: run failed: pid on circle-disturbance: the controller failed in 10 of 10" in capsys.readouterr().err
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "failed" and "10 of 10 steps" in metrics["status_reason"]


@pytest.mark.parametrize("duration", ["inf", "nan", "1e12"])
def test_a_duration_no_run_can_have_is_a_named_error(duration, capsys):
    code = main(["run", "circle-disturbance", "--controller", "pid", "--duration", duration])
    err = capsys.readouterr().err
    assert code == 2 and "ScenarioError" in err and "Traceback" not in err
    assert ("GB of this machine's" in err) if duration == "1e12" else ("duration must be > 0 s and finite" in err)
    with pytest.raises(ScenarioError):
        _scen(float(duration))


def test_command_stats_default_is_not_failed():
    assert not Command(u=np.zeros(2), u_n=np.zeros(2), u_c=np.zeros(2)).stats.failed


SAVER = """
import sys, numpy as np
from ssmm_pin.closed_loop.runner import Result
series = {"t": np.arange(20000.0), "q": np.random.default_rng(0).normal(size=(20000, 12))}
k = 0
while True:  # the same run folder written again and again, until killed
    k += 1
    Result(series=series, metrics={"k": k, "status": "ok"}, metadata={"k": k}, scenario_toml="x = 1").save(sys.argv[1])
    print(k, flush=True)
"""


@pytest.mark.slow
def test_a_process_killed_mid_save_leaves_the_run_folder_complete_or_absent(tmp_path):
    import os
    import random
    import signal
    import subprocess
    import sys
    import time

    from ssmm_pin.closed_loop.runner import Result

    folder = tmp_path / "run"
    rng = random.Random(3)
    for _ in range(5):
        proc = subprocess.Popen([sys.executable, "-c", SAVER, str(folder)], stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline()  # one save done: the folder exists
        time.sleep(rng.uniform(0.0, 0.3))  # then killed at some instant of a later save
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        if folder.exists():  # complete: every file there and consistent
            res = Result.load(folder)
            assert res.metrics["k"] == res.metadata["k"] and res["q"].shape == (20000, 12)
    Result(series={"t": np.zeros(1)}, metrics={}, metadata={}).save(folder)  # the next save cleans up
    assert [p.name for p in tmp_path.iterdir()] == ["run"]
