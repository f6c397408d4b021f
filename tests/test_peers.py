"""The peers' model of our robot (Crocoddyl, in the peers' own environment) against ours: the
same forward dynamics, the same RK4 step and sensitivities, the same cost at a plan.

The peers' environment is made on first use (``~/.cache/ssmm_pin/peers-venv``, about 30 s from
the package index; reused afterwards): the test runs its checks there through the same pipe as
``scripts/bench_peers.py``. It is skipped only when that environment cannot be made (e.g. no
crocoddyl 3.2.1 wheel for this Python), with pip's message as the reason.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ssmm_pin import load_robot
from ssmm_pin.closed_loop.runner import initial_configuration
from ssmm_pin.control import NmpcController
from ssmm_pin.scenarios import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))  # the peers' bench: benchmarks/peers
from peers import PeerProcess, PeerSetupError, export_problem, peers_python  # noqa: E402


@pytest.fixture(scope="module")
def peers():
    try:
        python = peers_python(progress=lambda msg: None)
    except PeerSetupError as exc:
        pytest.skip(f"the peers' environment (crocoddyl) cannot be made here: {exc}")
    robot = load_robot()
    ctrl = NmpcController(robot)
    with PeerProcess(python) as proc:
        proc.request("setup", spec=export_problem(ctrl), solvers=["fddp-1it"])
        yield robot, ctrl, proc


def random_state(robot, rng):
    q = robot.random_configuration(rng)
    return np.concatenate([q, rng.standard_normal(robot.nv)]), rng.uniform(-1, 1, robot.nu) * robot.input_limits


def tangent(robot, x1, x0):
    nq = robot.nq
    return np.concatenate([pin.difference(robot.model, x0[:nq], x1[:nq]), x1[nq:] - x0[nq:]])


def test_peers_run_on_a_crocoddyl_that_keeps_gravity(peers):
    robot, _, proc = peers
    assert proc.request("versions")["pin"] == "4.0.0"
    x, _ = random_state(robot, np.random.default_rng(3))
    out = proc.request("free_fwd", x=x, tau=np.zeros(robot.nv))
    # With zero torques the arm falls: gravity is in both, and they agree.
    assert np.abs(out["pinocchio"][robot.arm_idx_v]).max() > 1.0
    np.testing.assert_allclose(out["crocoddyl"], out["pinocchio"], atol=1e-10)


def test_peer_dynamics_equal_ours(peers):
    robot, ctrl, proc = peers
    m, nq = ctrl.model, robot.nq
    rng = np.random.default_rng(0)
    for _ in range(3):
        x, u = random_state(robot, rng)
        a_ours = np.asarray(m.ode(x, u, m.theta_value)).ravel()[robot.nv :]
        a_peer = proc.request("aba", x=x, u=u)["a"]
        np.testing.assert_allclose(a_peer, a_ours, rtol=0, atol=1e-8 * max(1.0, np.abs(a_ours).max()))
        out = proc.request("rk4", x=x, u=u)
        xn = m.simulate(x, u)
        np.testing.assert_allclose(tangent(robot, out["x_next"], xn), 0.0, atol=1e-10)
        # The peers' analytical sensitivities (Pinocchio's ABA derivatives through the RK4 stages)
        # against central differences of our step, in tangent coordinates.
        eps, n = 1e-6, 2 * robot.nv

        def moved(d, x=x):
            return np.concatenate([pin.integrate(robot.model, x[:nq], d[: robot.nv]), x[nq:] + d[robot.nv :]])

        Fx = np.column_stack(
            [
                tangent(robot, m.simulate(moved(eps * e), u), m.simulate(moved(-eps * e), u)) / (2 * eps)
                for e in np.eye(n)
            ]
        )
        Fu = np.column_stack(
            [
                tangent(robot, m.simulate(x, u + eps * e), m.simulate(x, u - eps * e)) / (2 * eps)
                for e in np.eye(robot.nu)
            ]
        )
        np.testing.assert_allclose(out["Fx"], Fx, atol=1e-6)
        np.testing.assert_allclose(out["Fu"], Fu, atol=1e-6)


def test_peer_cost_equals_ours_at_a_random_plan(peers):
    robot, ctrl, proc = peers
    ocp = ctrl.ocp
    scen = load_scenario("circle-disturbance")
    reference = scen.build_reference(robot)
    x0 = ctrl.model.state(initial_configuration(scen, robot, reference), np.zeros(robot.nv))
    p, rows = ocp.parameters(3.0, x0, reference)
    rng = np.random.default_rng(1)
    N, nx, nz, nq = ocp.N, ocp.nx, ocp.nz, robot.nq
    w = ctrl.warm_start(x0, rows)
    xs = [x0]
    for k in range(1, N + 1):  # the rollout moved on the manifold (configurations stay valid)
        x = w[k * nz : k * nz + nx]
        d = 0.05 * rng.standard_normal(robot.nv)
        x = np.concatenate([pin.integrate(robot.model, x[:nq], d), x[nq:] + 0.1 * rng.standard_normal(robot.nv)])
        w[k * nz : k * nz + nx] = x
        xs.append(x)
    us = [w[k * nz + nx : (k + 1) * nz] + 0.1 * ocp.u_max * rng.standard_normal(ocp.nu) for k in range(N)]
    for k, u in enumerate(us):
        w[k * nz + nx : (k + 1) * nz] = u
    urefs = np.asarray(ocp.uref_map(rows[:-1].T, ocp.theta_value)).T
    ours = float(ocp.objective(w, p))
    theirs = proc.request("cost", xs=xs, us=us, rows=rows, urefs=urefs)["cost"]
    assert ours > 1.0  # a plan away from the optimum: every residual counts
    assert theirs == pytest.approx(ours, rel=1e-9)


def test_interleaved_loops_take_turns_one_at_a_time():
    from peers.interleave import Turns

    rounds = []
    turns = Turns(["a", "b", "c"], on_round=lambda: rounds.append(1))
    log, running, most = [], [0], [0]

    def loop(name: str, steps: int) -> None:
        turns.wait(name)
        for _ in range(steps):  # as TakingTurns.step: hand the turn on, wait for it, then work
            turns.pass_on(name)
            turns.wait(name)
            running[0] += 1
            most[0] = max(most[0], running[0])
            log.append(name)
            time.sleep(0.002)
            running[0] -= 1
        turns.pass_on(name, leaving=True)

    threads = [threading.Thread(target=loop, args=a) for a in (("a", 3), ("b", 3), ("c", 2))]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=30)
    assert log == ["a", "b", "c", "a", "b", "c", "a", "b"]  # a fixed round; c stops after 2 steps
    assert most[0] == 1
    assert len(rounds) >= 2


@pytest.mark.slow
def test_the_bench_writes_what_the_peers_page_is_generated_from(peers, tmp_path, monkeypatch):
    """A short run of ``scripts/bench_peers.py --results``: the file holds the rows, floors,
    versions and model checks that ``docs/peers.md``'s tables read (``scripts/gen_tables.py``),
    with the peers' gravity intact and Crocoddyl's one-step RK4 apart from ours; the note is a
    field of its own, not part of the recorded command."""
    import importlib.util
    import json

    root = Path(__file__).resolve().parents[1]
    modules = {}
    for name in ("bench_peers", "gen_tables"):
        spec = importlib.util.spec_from_file_location(name, root / "scripts" / f"{name}.py")
        modules[name] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(modules[name])
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "bench-peers.json"
    argv = ["--duration", "1", "--scenarios", "circle-disturbance", "--arms", "", "--peers", "fddp-1it"]
    argv += ["--exact-peers", "", "--out", "run", "--results", str(out), "--note", "a test"]
    assert modules["bench_peers"].main(argv) == 0
    data = json.loads(out.read_text())
    assert data["note"] == "a test" and "--note" not in data["command"]
    assert data["versions"]["pin"] == "4.0.0" and data["ours_versions"]["pin"] != "4.0.0"
    assert {r["solver"] for r in data["rows"]} == {"ours", "ours-nopass", "fddp-1it"}
    assert all(r["steps"] == 20 and r["robot"] == "3r" for r in data["rows"])
    check = data["checks"]["3r"]
    assert check["gravity"]["difference"] < 1e-10 < 1.0 < check["gravity"]["arm_acceleration"]
    assert check["native_rk4"]["difference"] > 1e-6  # one step of dt is not our two substeps
    floor = data["floors"]["3r"]
    assert 0 < floor["floor"] < floor["hot"]["step"] and floor["crocoddyl"]["fddp_iteration"] > 0
    gen = modules["gen_tables"]
    monkeypatch.setattr(gen, "RESULTS", tmp_path)
    assert "`fddp-1it`" in gen.peers_table(arms=False) and "| 3R |" in gen.peers_floor_table()
    assert "a test" in gen.peers_versions_table()
    assert "**Speed, 3R.**" in gen.peers_reading_lines() and "3R" in gen.peers_checks_lines()
