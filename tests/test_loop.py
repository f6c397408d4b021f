"""Your loop: ``make_controller`` returns a controller with its world's tuned gains (or the paper's,
the hand-tuned ones, a gains file), whose ``step`` runs BLAS on one thread, warns when ``t`` does
not advance by its period and checks the measurement it is given; and the examples of
``examples/`` run (the R-NMPC in a MuJoCo loop of the script's own, your controller beside the
shipped ones, a CSV trajectory)."""

from __future__ import annotations

import importlib.util
import os
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from ssmm_pin.control import AdrcParams, PidGains, make_controller
from ssmm_pin.errors import ControllerError, ScenarioError, StepTimingWarning
from ssmm_pin.plant import Measurement
from ssmm_pin.scenarios.gains import read_gains

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def example(name: str):
    """The example script ``name`` as a module (its ``main(argv)`` runs it)."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_make_controller_starts_from_its_worlds_tuned_gains(robot, tmp_path):
    for world in ("pinocchio", "mujoco"):
        tuned = read_gains(f"tuned-{world}")["pid"]
        gains = make_controller("pid", robot, world=world).gains
        assert gains.along == tuple(tuned["along"]) and gains.heading == tuple(tuned["heading"])
    assert make_controller("pid", robot).gains == make_controller("pid", robot, world="pinocchio").gains
    assert make_controller("pid", robot, world="mujoco").gains != make_controller("pid", robot).gains
    assert make_controller("pid", robot, gains="paper").gains == PidGains()
    hand = read_gains("hand-tuned")["pid"]
    assert make_controller("pid", robot, gains="hand-tuned").gains.along == tuple(hand["along"])
    own = tmp_path / "gains.toml"
    own.write_text("[pid]\nalong = [1.0, 2.0, 3.0]\n")
    assert make_controller("pid", robot, gains=own).gains.along == (1.0, 2.0, 3.0)
    with pytest.raises(ControllerError, match=r"unknown world 'gazebo' \(valid: pinocchio, mujoco\)"):
        make_controller("pid", robot, world="gazebo")
    with pytest.raises(ScenarioError, match="no such file, nor a shipped gains name"):
        make_controller("pid", robot, gains=tmp_path / "none.toml")
    own.write_text("[pid]\nalong = [1.0, 2.0, 3.0]\nbogus = 1.0\n")
    with pytest.raises(ControllerError, match=r"unknown key\(s\) \['bogus'\] of PidGains"):
        make_controller("pid", robot, gains=own)


@pytest.mark.slow
def test_the_rnmpc_of_make_controller_has_the_tuned_adrc_gains(robot):
    rnmpc = make_controller("rnmpc", robot, world="mujoco")
    assert rnmpc.adrc.params == AdrcParams(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in read_gains("tuned-mujoco")["adrc"].items()}
    )
    assert make_controller("rnmpc", robot, gains="paper").adrc.params == AdrcParams()
    assert rnmpc.period == 0.05


class Spy:
    """A reference that records the BLAS threads while the controller samples it (in its step)."""

    def __init__(self, reference):
        self.reference, self.threads = reference, []

    def sample(self, t):
        from threadpoolctl import threadpool_info

        self.threads.append({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
        return self.reference.sample(t)


def test_step_limits_blas_checks_its_period_and_its_measurement(robot, circle_start):
    from threadpoolctl import threadpool_info, threadpool_limits

    ref, x0 = circle_start
    pid = make_controller("pid", robot, 0.05)
    spy = Spy(ref)
    q, v = x0[: robot.nq], x0[robot.nq :]
    with threadpool_limits(limits=2, user_api="blas"):  # the user's process: BLAS on two threads
        with warnings.catch_warnings():
            warnings.simplefilter("error", StepTimingWarning)
            for k in range(3):
                pid.step(0.05 * k, Measurement(0.05 * k, q, v), spy)
        outside = {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
    assert spy.threads == [{1}] * 3
    if os.cpu_count() and os.cpu_count() > 1:
        assert outside == {2}  # restored after each step
    with pytest.warns(StepTimingWarning, match=r"step at t = 0.3 s, 0.2 s after the last one.*its period 0.05 s"):
        pid.step(0.3, Measurement(0.3, q, v), ref)
    with pytest.warns(StepTimingWarning, match="after the last one"):
        pid.step(0.3, Measurement(0.3, q, v), ref)  # the same instant again
    pid.reset()  # a new run: any start time
    with warnings.catch_warnings():
        warnings.simplefilter("error", StepTimingWarning)
        pid.step(7.0, Measurement(7.0, q, v), ref)
    with pytest.raises(ControllerError, match=r"measurement.q needs shape \(7,\) for this robot, got \(3,\)"):
        pid.step(7.05, Measurement(7.05, np.zeros(3), v), ref)


@pytest.mark.slow
def test_the_embedding_example_runs_the_tuned_rnmpc_on_one_blas_thread(tmp_path, monkeypatch):
    """The R-NMPC driving a MuJoCo model the script steps itself: the tuned MuJoCo gains, one BLAS
    thread inside every step, the base on the reference."""
    from threadpoolctl import threadpool_info

    from ssmm_pin.control import RobustNmpcController
    from ssmm_pin.reference import Reference

    seen: list[set] = []
    inside = []
    sample, step = Reference.sample, RobustNmpcController.step

    def spying(self, t):
        if inside:
            seen.append({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
        return sample(self, t)

    def stepping(self, *args):
        inside.append(True)
        try:
            return step(self, *args)
        finally:
            inside.pop()

    monkeypatch.setattr(Reference, "sample", spying)
    monkeypatch.setattr(RobustNmpcController, "step", stepping)
    with warnings.catch_warnings():
        warnings.simplefilter("error", StepTimingWarning)  # the script steps once per period
        log = example("embed_rnmpc_mujoco").main(["--duration", "1.5", "--out", str(tmp_path)])
    tuned = read_gains("tuned-mujoco")["adrc"]
    assert log["controller"].adrc.params.observer_bandwidth == tuple(tuned["observer_bandwidth"])
    assert log["steps"] == 30 and log["max_position_error_m"] < 0.1
    assert (tmp_path / "log.json").is_file()
    assert len(seen) == 30 and all(s == {1} for s in seen)  # one BLAS thread in every step


@pytest.mark.slow
def test_your_controller_and_a_csv_trajectory_examples_run(tmp_path, monkeypatch):
    from ssmm_pin.control import registry

    monkeypatch.setattr(registry, "_RESOLVED", {})  # the example's "pd" stays in this test
    results = example("own_controller").main(["--duration", "1", "--out", str(tmp_path / "own")])
    assert list(results) == ["pid", "rnmpc", "pd"]
    assert "| metric | pid | rnmpc | pd |" in (tmp_path / "own" / "report.md").read_text()
    assert all(r.metrics["status"] == "ok" for r in results.values())
    res = example("csv_trajectory").main(["--duration", "2", "--out", str(tmp_path / "csv")])
    assert res.metrics["status"] == "ok" and res.metrics["max_position_error_b"] < 0.1
    assert np.allclose(res["ref_x"], 0.4 * res["t"], atol=1e-6)  # the planner's x = 0.4 t
