"""Sweeps: local pool and Dask give the same table; failures are recorded; interrupted sweeps resume."""

import contextlib
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from proctools import (
    STOP_WITHIN,
    alive,
    built_once,
    children,
    cli,
    descends_from,
    recorded_pids,
    run_cli,
    slow_compiler,
    start,
    stop,
    wait_for,
)

from ssmm_pin.cli import main
from ssmm_pin.studies.sweep import TIMING_COLUMNS, SweepSpec, read_table, reliability_summary, sweep

SPEC = SweepSpec(
    scenario="circle-disturbance",
    controllers=("pid",),
    vary={"disturbance.angular_amplitude": (0.0, 0.3, 3), "terrain.mu": (0.4, 0.8, 2)},
    duration=2.0,
)


def comparable(rows):
    return sorted(tuple((k, v) for k, v in sorted(r.items()) if k not in TIMING_COLUMNS) for r in rows)


@pytest.mark.slow
def test_local_pool_and_dask_give_the_same_table(tmp_path):
    local = sweep(SPEC, tmp_path / "local", workers=2, progress=False)
    dask = sweep(SPEC, tmp_path / "dask", workers=2, dask_local=True, progress=False)
    assert len(local) == 6 and all(r["status"] == "ok" for r in local)
    assert comparable(local) == comparable(dask)
    assert len({r["C_zeta_b"] for r in local}) == 6  # the varied values change the runs
    assert (tmp_path / "local" / "sweep_terrain_mu.png").is_file()


@pytest.mark.slow
def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path):
    spec = SweepSpec(
        scenario="circle-disturbance", controllers=("pid",), vary={"arm.width": (0.02, 0.5, 2)}, duration=1.0
    )
    rows = sweep(spec, tmp_path, progress=False)
    status = {r["arm.width"]: r for r in rows}
    assert status[0.02]["status"] == "ok"
    assert status[0.5]["status"] == "error" and "UnreachableTargetError" in status[0.5]["error"]
    assert np.isnan(status[0.5]["C_zeta_b"])


@pytest.mark.slow
def test_interrupted_sweep_resumes_to_the_same_table(tmp_path):
    whole = sweep(SPEC, tmp_path / "whole", progress=False)
    part = sweep(SPEC, tmp_path / "resumed", max_runs=2, progress=False)
    assert len(part) == 2
    resumed = sweep(SPEC, tmp_path / "resumed", progress=False)
    assert comparable(resumed) == comparable(whole)
    kept = {r["run_id"]: r for r in part}
    for r in resumed:  # finished runs are not redone: their rows are unchanged, timings included
        if r["run_id"] in kept:
            assert r == kept[r["run_id"]]


@pytest.mark.slow
def test_cli_sweep_and_random_samples(tmp_path, capsys):
    out = tmp_path / "cli"
    assert (
        main(
            [
                "sweep",
                "circle-disturbance",
                "--controller",
                "pid",
                "--vary",
                "terrain.mu=0.3:0.9:2",
                "--samples",
                "2",
                "--seed",
                "3",
                "--duration",
                "1",
                "--workers",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rows = read_table(out / "results.csv")
    assert len(rows) == 2 and all(0.3 <= r["terrain.mu"] <= 0.9 for r in rows)
    assert main(["sweep", "circle-disturbance", "--vary", "terrain.mu=0.3:0.9"]) == 2
    assert "KEY=LO:HI:N" in capsys.readouterr().err


@pytest.mark.slow
def test_summary_counts_failures_and_events_per_controller(tmp_path):
    rows = [
        {
            "run_id": "a",
            "controller": "nmpc",
            "status": "ok",
            "solver_failures": 2.0,
            "input_bound_violations": 0.0,
            "non_finite_inputs": 0.0,
        },
        {"run_id": "b", "controller": "nmpc", "status": "error", "solver_failures": float("nan")},
        {
            "run_id": "c",
            "controller": "nmpc",
            "status": "ok",
            "solver_failures": 0.0,
            "input_bound_violations": 3.0,
            "non_finite_inputs": 1.0,
        },
        {
            "run_id": "d",
            "controller": "pid",
            "status": "ok",
            "solver_failures": 0.0,
            "input_bound_violations": 0.0,
            "non_finite_inputs": 0.0,
        },
    ]
    s = reliability_summary(rows)
    assert s["nmpc"]["runs"] == 3 and s["nmpc"]["failed_runs"] == 1 and s["nmpc"]["failed_run_ids"] == ["b"]
    assert s["nmpc"]["solver_failures"] == 2 and s["nmpc"]["solver_failures_run_ids"] == ["a"]
    assert s["nmpc"]["input_bound_violations"] == 3 and s["nmpc"]["non_finite_inputs_run_ids"] == ["c"]
    assert s["pid"] == {**s["pid"], "runs": 1, "failed_runs": 0, "solver_failures": 0, "non_finite_inputs": 0}
    sweep(SPEC, tmp_path, max_runs=3, progress=False)  # a real sweep writes it
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written["pid"]["runs"] == 3 and written["pid"]["failed_runs"] == 0


LONG = [
    "sweep",
    "circle-disturbance",
    "--controller",
    "pid",
    "--vary",
    "disturbance.angular_amplitude=0:0.3:40",
    "--duration",
    "20",
    "--workers",
    "2",
]


def _rows(path) -> int:
    return len(read_table(path)) if path.is_file() else 0


@pytest.mark.parametrize(
    ("backend", "sig", "group"),
    [
        ("pool", signal.SIGINT, True),  # Ctrl-C in the terminal
        ("pool", signal.SIGINT, False),
        ("pool", signal.SIGTERM, False),  # a supervisor, `timeout`
        ("dask", signal.SIGINT, True),
    ],
    ids=["pool-ctrl-c", "pool-sigint-to-main", "pool-sigterm", "dask-ctrl-c"],
)
@pytest.mark.slow
def test_a_signal_stops_the_sweep_and_its_workers_within_2_s(tmp_path, backend, sig, group):
    out = tmp_path / "sweep"
    log = tmp_path / "output.txt"
    proc = start(cli(*LONG, "--out", str(out), *(["--dask-local"] if backend == "dask" else [])), log)
    wait_for(proc, lambda: _rows(out / "results.csv") >= 2, log, "its second finished run")
    before = _rows(out / "results.csv")
    running = stop(proc, sig, group=group)
    out_text = log.read_text()
    assert not running, f"still running {STOP_WITHIN} s after the signal: {running}\n{out_text}"
    assert proc.returncode == 128 + sig, out_text
    assert "run the same command again to resume" in out_text
    assert "Traceback" not in out_text, out_text  # the workers leave Ctrl-C to the main process
    rows = read_table(out / "results.csv")  # complete rows only, every one finished
    assert before <= len(rows) < 40 and all(r["status"] == "ok" for r in rows)  # stopped, not completed


@pytest.mark.slow
def test_a_signal_stops_the_workers_compilers_and_leaves_no_partial_library(tmp_path, monkeypatch):
    """On a cold cache each worker compiles its controller: a signal then kills the compilers
    (the gcc driver and its cc1) with the workers and leaves only the entries' locks."""
    monkeypatch.setenv("SSMM_PIN_CACHE", str(tmp_path / "cache"))
    pids = tmp_path / "compiler.pids"
    monkeypatch.setenv("CC", slow_compiler(tmp_path, pids))
    out, log = tmp_path / "sweep", tmp_path / "output.txt"
    proc = start(cli(*LONG[:3], "nmpc", *LONG[4:], "--out", str(out)), log)
    wait_for(proc, lambda: len(recorded_pids(pids)) >= 2, log, "a worker's compile")  # the driver and its cc1
    running = stop(proc, signal.SIGINT, also=recorded_pids(pids), group=False)
    assert not running, f"still running {STOP_WITHIN} s after the signal: {running}\n{log.read_text()}"
    assert proc.returncode == 130 and "Traceback" not in log.read_text()
    left = sorted(p.name for p in (tmp_path / "cache" / "codegen").iterdir())
    assert left and all(n.endswith(".lock") for n in left), left  # no partial library, no temporary folder


@pytest.mark.slow
def test_cli_sweep_on_another_arm_builds_its_code_once_on_a_cold_cache(tmp_path, monkeypatch):
    """``sweep --arm``: the two workers want the arm's functions and world at once; one builds
    each entry, the other waits for it (the cache's lock) and loads it."""
    cache, out = tmp_path / "cache", tmp_path / "sweep"
    monkeypatch.setenv("SSMM_PIN_CACHE", str(cache))
    args = ["--controller", "pid", "--vary", "disturbance.angular_amplitude=0:0.2:2", "--duration", "0.5"]
    run_cli("sweep", "circle-disturbance", *args, "--arm", "so100", "--workers", "2", "--out", str(out))
    assert [r["status"] for r in read_table(out / "results.csv")] == ["ok", "ok"]
    assert json.loads((out / "sweep.json").read_text())["arm"] == "so100"
    built_once(cache, "so100")


def test_sweep_figures_group_grid_values_and_bin_random_draws():
    """A grid's figure has a point per value; random draws are binned (each run in one bin)."""
    from ssmm_pin.studies.sweep import FIGURE_BINS, figure_groups

    centers, members = figure_groups(np.repeat([0.2, 0.6, 1.0], 4))
    assert np.allclose(centers, [0.2, 0.6, 1.0]) and [m.size for m in members] == [4, 4, 4]
    draws = np.random.default_rng(3).uniform(0.0, 0.6, 100)
    centers, members = figure_groups(draws)
    assert len(centers) <= FIGURE_BINS and np.all(np.diff(centers) > 0)
    assert sorted(np.concatenate(members).tolist()) == list(range(100))
    for c, m in zip(centers, members):  # each run in the bin around its centre
        assert np.all(np.abs(draws[m] - c) <= 0.6 / FIGURE_BINS / 2 + 1e-12)


def test_a_failed_run_is_counted_as_failed_and_the_sweep_goes_on(tmp_path, monkeypatch):
    import ssmm_pin.closed_loop.runner as runner

    real = runner.run

    def failing_at_high_slip(scen, ctrl, robot, **kw):  # a run that reports itself failed
        res = real(scen, ctrl, robot, **kw)
        if scen.disturbance.angular_amplitude > 0.2:
            res.metrics.update(status="failed", status_reason="the controller failed in 9 of 10 steps")
        return res

    monkeypatch.setattr(runner, "run", failing_at_high_slip)
    spec = SweepSpec(
        scenario="circle-disturbance", controllers=("pid",), vary={"disturbance.angular_amplitude": (0.0, 0.3, 2)}
    )
    rows = sweep(dataclasses.replace(spec, duration=0.5), tmp_path, progress=False)
    by = {r["disturbance.angular_amplitude"]: r for r in rows}
    assert by[0.0]["status"] == "ok" and by[0.3]["status"] == "failed"
    assert by[0.3]["error"] == "the controller failed in 9 of 10 steps" and np.isfinite(by[0.3]["C_zeta_b"])
    summary = json.loads((tmp_path / "summary.json").read_text())["pid"]
    assert (summary["failed_runs"], summary["error_runs"], summary["failed_run_ids"]) == (1, 0, [by[0.3]["run_id"]])


KILLED_RUNS = 4
KILLED = [f"disturbance.angular_amplitude=0:0.3:{KILLED_RUNS}", "--duration", "60", "--workers", "2"]  # runs of ~2 s


def _attempt_pids(folder: Path) -> dict[str, list[int]]:
    """Run id -> the pids that started it, from the sweep's attempt logs (complete lines only:
    a worker may be writing one)."""
    logs = folder.glob("*") if folder.is_dir() else []
    return {log.name: [int(x) for x in log.read_text().split("\n")[:-1] if x.isdigit()] for log in logs}


def _kill_a_worker_mid_run(out: Path, proc, deadline: float = 120.0) -> tuple[str, int]:
    """SIGKILL a worker in the middle of a run; the run's id and the worker's pid.

    The worker is first stopped (SIGSTOP), so that it cannot finish the run while its state is
    read: it is in run R when R's attempt log is the only one that holds its pid (a worker that
    finished R and started another is in two), R is not in results.csv, and some run has not
    started yet (so a worker that finished R would not be idle). Otherwise it goes on (SIGCONT).
    Only the sweep's own workers (descendants of its main process) are signalled.
    """
    end = time.monotonic() + deadline
    while time.monotonic() < end and proc.poll() is None:
        for run_id, pids in _attempt_pids(out / ".attempts").items():
            if len(pids) != 1 or not descends_from(pids[0], proc.pid):
                continue
            pid = pids[0]
            os.kill(pid, signal.SIGSTOP)
            logs = _attempt_pids(out / ".attempts")
            done = {r["run_id"] for r in read_table(out / "results.csv")}
            if [r for r, p in logs.items() if pid in p] == [run_id] and run_id not in done and len(logs) < KILLED_RUNS:
                os.kill(pid, signal.SIGKILL)
                return run_id, pid
            os.kill(pid, signal.SIGCONT)
        time.sleep(0.02)
    raise AssertionError("no worker was seen in the middle of a run")


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["pool", "dask"])
def test_a_worker_killed_mid_run_costs_one_attempt_and_the_sweep_completes(tmp_path, backend):
    out = tmp_path / "sweep"
    args = ["sweep", "circle-disturbance", "--controller", "pid", "--vary", *KILLED, "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "ssmm_pin.cli", *args, *(["--dask-local"] if backend == "dask" else [])],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        run_id, pid = _kill_a_worker_mid_run(out, proc)
        text, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, text
    rows = {r["run_id"]: r for r in read_table(out / "results.csv")}
    assert len(rows) == KILLED_RUNS and all(r["status"] == "ok" for r in rows.values()), text
    assert rows[run_id]["attempts"] == 2  # killed once, started again, finished
    assert not (out / ".attempts").exists()


#: Three short runs at angular slips 0, 0.15 and 0.3 rad/s (for the tests of dying workers).
THREE_SLIPS = SweepSpec(
    scenario="circle-disturbance",
    controllers=("pid",),
    vary={"disturbance.angular_amplitude": (0.0, 0.3, 3)},
    duration=0.5,
)


@pytest.mark.slow
def test_a_run_whose_worker_dies_every_time_is_an_error_after_one_retry(tmp_path, monkeypatch):
    import ssmm_pin.closed_loop.runner as runner

    real = runner.run

    def dies_on_high_slip(scen, ctrl, robot, **kw):  # in the forked workers of the pool
        if scen.disturbance.angular_amplitude > 0.2:
            os.kill(os.getpid(), signal.SIGKILL)
        return real(scen, ctrl, robot, **kw)

    monkeypatch.setattr(runner, "run", dies_on_high_slip)
    rows = {r["disturbance.angular_amplitude"]: r for r in sweep(THREE_SLIPS, tmp_path, workers=2, progress=False)}
    assert rows[0.0]["status"] == rows[0.15]["status"] == "ok"
    assert rows[0.3]["status"] == "error" and "died in each of its 2 attempts" in rows[0.3]["error"]


@pytest.mark.slow
def test_a_worker_that_dies_while_the_runs_are_submitted_costs_one_attempt(tmp_path, monkeypatch):
    """A worker may die before the sweep has submitted every run to its pool (the first run starts
    at once): the runs not submitted yet are started again with the others, never lost, and the
    sweep completes. The first pool here waits after each submit until it is broken, as a main
    process preempted right after the first submit would."""
    from concurrent.futures import ProcessPoolExecutor

    import ssmm_pin.closed_loop.runner as runner
    import ssmm_pin.studies.sweep.backends as sweep_module

    real, pools = runner.run, []

    def dies_on_its_first_attempt(scen, ctrl, robot, **kw):  # in the forked workers of the pool
        if scen.disturbance.angular_amplitude == 0.0 and len(pools) == 1:
            os.kill(os.getpid(), signal.SIGKILL)
        return real(scen, ctrl, robot, **kw)

    class PreemptedPool(ProcessPoolExecutor):
        def __init__(self, *args, **kw):
            super().__init__(*args, **kw)
            pools.append(self)

        def submit(self, *args, **kw):
            future = super().submit(*args, **kw)
            end = time.monotonic() + 60
            while len(pools) == 1 and not self._broken and time.monotonic() < end:
                time.sleep(0.01)
            return future

    monkeypatch.setattr(runner, "run", dies_on_its_first_attempt)
    monkeypatch.setattr(sweep_module, "ProcessPoolExecutor", PreemptedPool)
    rows = {r["disturbance.angular_amplitude"]: r for r in sweep(THREE_SLIPS, tmp_path, workers=2, progress=False)}
    assert pools[0]._broken  # the first pool did break during the submits
    assert all(r["status"] == "ok" for r in rows.values()), rows
    assert rows[0.0]["attempts"] == 2 and rows[0.15]["attempts"] == rows[0.3]["attempts"] == 1


@pytest.mark.slow
def test_killing_the_main_process_takes_its_pool_workers_within_5_s(tmp_path):
    out = tmp_path / "sweep"
    proc = subprocess.Popen(
        [sys.executable, "-m", "ssmm_pin.cli", *LONG, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while _rows(out / "results.csv") < 1 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
        workers = children(proc.pid)
        assert proc.poll() is None and workers, "the sweep did not start"
        proc.kill()
        proc.wait(timeout=10)
        deadline = time.monotonic() + 5.0
        while any(alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [p for p in workers if alive(p)], "pool workers outlived the main process"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
