"""Our default NMPC against the field's own solvers on the same OCP, in one run: Crocoddyl's FDDP
(one iteration, and converged) and BoxFDDP (input bounds), mim-solvers' CSQP (input bounds and
joint limits as constraints), all on the paper's robot from the same URDF, every one controlling
its own copy of the same plant, interleaved step by step; then the floor of our step.

    python scripts/bench_peers.py [--duration 30] [--arm-duration 10] [--arms z1,panda]
                                  [--peers fddp-1it,fddp,boxfddp,csqp] [--out runs/bench_peers]
                                  [--results docs/results/bench-peers.json] [--note TEXT]

The peers run in their own virtual environment, made on the first run (crocoddyl 3.2.1 beside
our pin 4.1.0 drops gravity; it is correct with pin 4.0.0: see ``docs/peers.md``), behind a
pipe. Per solver and case: the step's CPU time, median and p95 [ms] (ours: the loop thread's
CPU time of the whole controller step; the peers': their process's CPU time of the step:
references set, warm start, solve; the pipe not counted; CPU time, as the machines are shared
and a niced process waits while it is timed), its ratio to our default's, the peers' CPU time
outside the Python parts of their models (the C++ of Crocoddyl and Pinocchio, plus the calls'
dispatch), the wall-time median, failures, mean linearizations per step (iterations), C_zeta_b
and its ratio to ours, the input variation (mean |u_{k+1} - u_k|: tau_b [N m], F_b [N], the
arm's worst joint [N m]). The floor: one linearization of the horizon (the generated
stage functions alone), the condensing alone, the QP alone, at a plan of the run, and our whole
step re-planned hot, as the parts are timed, from 40 starts of the closed loop (there each step
starts on caches the plant and the other solvers used); beside it Crocoddyl's own all-C++ floor on the
robot (one linearization and one FDDP iteration of a full-actuation horizon without our
resistance and costs), and its ratios to our step. Writes ``OUT/bench_peers.md`` (its tables drawn by
``scripts/gen_tables.py``'s renderers of ``docs/peers.md``'s); with
``--results``, every figure of it as JSON (``docs/peers.md`` is generated from that file), with
the run's settings (``spec``), both environments' versions and the :func:`model_checks` per robot.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from importlib import metadata
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from ssmm_pin import load_robot
from ssmm_pin.closed_loop.metrics import input_variation
from ssmm_pin.closed_loop.runner import initial_configuration
from ssmm_pin.control import NmpcController, NmpcParams
from ssmm_pin.control.nmpc.active_set import solve_qp
from ssmm_pin.control.nmpc.kernels import condensing_backward, condensing_columns
from ssmm_pin.control.nmpc.linearization import qp_functions
from ssmm_pin.control.nmpc.ocp import broadcast_map
from ssmm_pin.control.nmpc.qp import DenseQp
from ssmm_pin.dynamics.codegen import BufferedFunction
from ssmm_pin.files import provenance, write_results, write_text_atomic
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.studies.compare import controller_robot

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))  # the peers' bench: benchmarks/peers
sys.path.insert(0, str(Path(__file__).resolve().parent))  # gen_tables, which renders docs/peers.md's tables
from gen_tables import peers_cases, peers_floor_lines, peers_lengths, peers_rows_lines  # noqa: E402
from peers import PEER_REQUIREMENTS, SOLVERS, PeerController, PeerProcess, export_problem, peers_python  # noqa: E402
from peers.interleave import interleaved_runs  # noqa: E402

DEFAULT_PEERS = ("fddp-1it", "fddp", "boxfddp", "csqp")
#: Peers on the Python model of exactly our formulation (slow: the 3R only).
DEFAULT_EXACT = ("exact-fddp-1it",)
#: Our controllers: name -> NmpcParams overrides (the first is the ratios' reference).
OURS = {"ours": {}, "ours-nopass": {"passivity": False}}
SCENARIOS = ("circle-disturbance", "lemniscate-mismatch")


def median_time(fn, repeats: int) -> float:
    """Median CPU time (this thread's) of ``fn()`` over ``repeats`` calls [ms] (after one warm-up)."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.thread_time()
        fn()
        times.append(time.thread_time() - start)
    return 1e3 * float(np.median(times))


#: Calls of each part of the floor, and how many steps before the end of the run its plan is.
FLOOR_REPEATS, FLOOR_OFFSET = 300, 10


def floor(ctrl: NmpcController, w: np.ndarray, p: np.ndarray, repeats: int = FLOOR_REPEATS) -> dict:
    """What one linearization of the horizon and one QP cost at least [ms], at the plan ``w``:
    the stage functions alone (the compiled prediction step with its sensitivities, N times
    through one map), the condensing alone (the two hand-written sweeps), the QP alone (the
    condensed QP on the previous active set, as our step solves it; and ProxQP on it), and the
    whole QP data function (stages, costs, condensing, gathers) for comparison."""
    ocp = ctrl.ocp
    N, nx, nu, nz = ocp.N, ocp.nx, ocp.nu, ocp.nz
    fns = qp_functions(ocp)  # the cached library of the controller
    X, U, TH = ca.MX.sym("x", nx, N), ca.MX.sym("u", nu, N), ca.MX.sym("theta", ocp.ntheta)
    stages = BufferedFunction(
        ca.Function("floor_stages", [X, U, TH], [ca.densify(o) for o in broadcast_map(fns.dynamics, N)(X, U, TH)])
    )
    Z = w[: N * nz].reshape(N, nz).T
    xs, us, th = Z[:nx], Z[nx:], ocp.theta(p)
    kernels = [BufferedFunction(k(N, nx, nu)[0]) for k in (condensing_columns, condensing_backward)]
    rng = np.random.default_rng(0)
    kin = [[rng.standard_normal(k.function.nnz_in(i)) for i in range(k.function.n_in())] for k in kernels]
    data = BufferedFunction(fns.qp)
    H, g, C_T, lo, hi, lb, ub = (a.copy() for a in data(w, p)[:7])
    rti = ctrl.rti
    working = rti.working

    def qp_alone():
        solve_qp(DenseQp(H.T, g, C_T.T, lo, hi, lb, ub), working, rti.proxqp)

    def proxqp_alone():
        rti.proxqp.solve(DenseQp(H.T, g, C_T.T, lo, hi, lb, ub))

    out = {
        "stages": median_time(lambda: stages(xs, us, th), repeats),
        "condensing": sum(median_time(lambda k=k, a=a: k(*a), repeats) for k, a in zip(kernels, kin)),
        "qp": median_time(qp_alone, repeats),
        "proxqp": median_time(proxqp_alone, repeats),
        "qp_data": median_time(lambda: data(w, p), repeats),
    }
    out["floor"] = out["stages"] + out["condensing"] + out["qp"]
    return out


#: Steps of our closed loop re-planned hot (spread over the run), and the calls of each.
HOT_STEPS, HOT_REPEATS = 40, 20


def recording(ctrl: NmpcController, every: int) -> list[tuple]:
    """Record, every ``every``-th step of ``ctrl`` from now on, what its step starts from: ``(t,
    x0, reference, previous plan, active set)`` (the list is filled as it runs)."""
    snapshots: list[tuple] = []
    inner, count = ctrl.step, [0]

    def step(t, measurement, reference):
        if count[0] % every == 0 and ctrl._w is not None:
            x0 = ctrl.model.state(measurement.q, measurement.v)
            snapshots.append((t, x0, reference, ctrl._w.copy(), ctrl.rti.working))
        count[0] += 1
        return inner(t, measurement, reference)

    ctrl.step = step  # type: ignore[method-assign]
    return snapshots


def hot_steps(ctrl: NmpcController, snapshots: list[tuple], repeats: int = HOT_REPEATS) -> dict:
    """Our whole step (parameters, warm start, solve, statistics) re-planned ``repeats`` times from
    each recorded start, as the floor's parts are timed (hot): the median over the starts of each
    one's median CPU time [ms], and the share of the starts that take more than one RTI iteration.
    In the closed loop each step starts on caches the plant and the other solvers used."""
    times, multi = [], 0
    for t, x0, reference, w, working in snapshots:

        def once(t=t, x0=x0, reference=reference, w=w, working=working):
            ctrl._w, ctrl.rti.working = w.copy(), working
            ctrl.plan(t, x0, reference)

        times.append(median_time(once, repeats))
        sol = ctrl.last_solution
        multi += sol is not None and sol.iterations > 1
    return {"step": float(np.median(times)), "multi_share": multi / max(len(snapshots), 1), "starts": len(snapshots)}


def case_rows(label: str, runs: dict, peers: set, **case) -> list[dict]:
    """One row per controller of an interleaved case (see the module docstring); ``case``'s
    fields (robot, scenario, duration, steps) in each row."""
    rows = []
    for name, (res, log) in runs.items():
        t = 1e3 * np.asarray(res["solve_time"])
        cpu = 1e3 * np.array([s["cpu_time"] for s in log])
        du = input_variation(res["u"])
        row = {
            "case": label,
            **case,
            "solver": name,
            "median": float(np.median(cpu)),
            "p95": float(np.percentile(cpu, 95)),
            "wall": float(np.median(t)),
            "fail": int(res.metrics["solver_failures"]),
            "iters": float(np.mean([s.get("iterations", 1) for s in log])),
            "czb": float(res.metrics["C_zeta_b"]),
            "du": np.array([du[0], du[1], du[2:].max()]),
            "alone": None,
        }
        if name in peers:
            share = np.array([s["model_time"] for s in log]) / np.maximum(1e-3 * t, 1e-12)
            row["alone"] = float(np.median(cpu * (1 - share)))
        rows.append(row)
    return rows


def model_checks(proc: PeerProcess, ctrl: NmpcController, scen, reference) -> dict:
    """What the peers' side computes of the robot, against Pinocchio and ours: ``gravity``,
    Crocoddyl's free forward dynamics against the peers' Pinocchio ABA at a random configuration
    at rest with no torque (``difference``, largest entry [m/s², rad/s²]; ``arm_acceleration``,
    the arm's largest, i.e. gravity's, to show that it is there); ``native_rk4``, Crocoddyl's RK4
    (one step of ``dt``, the peers' own formulation) against our prediction step (``substeps``
    RK4 steps) at the scenario's start with every velocity at :data:`CHECK_VELOCITY` and
    ``u = u_ref`` (``difference``, the largest entry of the end states' tangent difference)."""
    robot, model, ocp = ctrl.robot, ctrl.model, ctrl.ocp
    rng = np.random.default_rng(3)
    q = robot.random_configuration(rng)
    ff = proc.request("free_fwd", x=np.concatenate([q, np.zeros(robot.nv)]), tau=np.zeros(robot.nv))
    gravity = {
        "difference": float(np.abs(ff["crocoddyl"] - ff["pinocchio"]).max()),
        "arm_acceleration": float(np.abs(ff["pinocchio"][robot.arm_idx_v]).max()),
    }
    x = model.state(initial_configuration(scen, robot, reference), np.full(robot.nv, CHECK_VELOCITY))
    _, rows = ocp.parameters(0.0, x, reference)
    u = np.asarray(ocp.uref_map(rows[:-1].T, ocp.theta_value)).T[0]
    theirs, ours = proc.request("native_step", x=x, u=u)["x_next"], model.simulate(x, u)
    nq = robot.nq
    diff = np.concatenate([pin.difference(robot.model, ours[:nq], theirs[:nq]), theirs[nq:] - ours[nq:]])
    native = {"difference": float(np.abs(diff).max()), "velocity": CHECK_VELOCITY}
    return {"gravity": gravity, "native_rk4": native}


#: Every velocity of the state at which :func:`model_checks` compares the two integrations [m/s, rad/s].
CHECK_VELOCITY = 0.3


def run_case(
    python, robot, scen_name: str, duration: float, peers: list[str], out: Path, label: str, name: str
) -> tuple:
    """One scenario on one robot, every solver interleaved; returns (rows, our default controller,
    its run, Crocoddyl's all-C++ floor on the robot, our step re-planned hot: :func:`hot_steps`,
    the :func:`model_checks`)."""
    scen = load_scenario(scen_name).with_duration(duration)
    model = controller_robot(scen, robot, out / f"model-{label}")
    ours = {name: NmpcController(model, NmpcParams(**over)) for name, over in OURS.items()}
    for ctrl in ours.values():
        ctrl.wait_for_build()  # the step times are the compiled code's
    spec = export_problem(ours["ours"])
    n_steps = int(round(scen.duration / scen.timing.control_period))
    snapshots = recording(ours["ours"], max(1, n_steps // HOT_STEPS))
    with PeerProcess(python) as proc:
        proc.request("setup", spec=spec, solvers=peers)
        checks = model_checks(proc, ours["ours"], scen, scen.build_reference(robot))
        ctrls = dict(ours)
        ctrls.update({p: PeerController(model, ours["ours"], proc, p) for p in peers})
        with tqdm(total=n_steps, desc=label, unit="step", leave=False, mininterval=5) as bar:
            runs = interleaved_runs(scen, robot, ctrls, on_round=lambda: bar.update(1))
        res = runs["ours"][0]
        croc = proc.request("cpp_floor", x0=ours["ours"].model.state(res["q"][-1], res["v"][-1]))
    hot = hot_steps(ours["ours"], snapshots)  # after the run: the closed loop is not disturbed
    case = {"robot": name, "scenario": scen_name, "duration": scen.duration, "steps": n_steps}
    return case_rows(label, runs, set(peers), **case), ours["ours"], res, croc, hot, checks


def table(rows: list[dict]) -> list[str]:
    """The table of ``rows`` (one or more cases), as ``docs/peers.md`` has it."""
    return peers_rows_lines(peers_cases({"rows": rows}))


def without_note(argv: list[str]) -> list[str]:
    """``argv`` without ``--note`` and its value: the results file's command is the one that
    repeats the measurement, the note (what else ran) is its own field."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == "--note":
            skip = True
        elif not a.startswith("--note="):
            out.append(a)
    return out


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=30.0, help="closed-loop length of the 3R cases [s] (default 30)")
    ap.add_argument("--arm-duration", type=float, default=10.0, help="of the arms' cases [s] (default 10)")
    ap.add_argument("--arms", default="z1,panda", help="arms of example-robot-data on the base ('' for none)")
    ap.add_argument("--peers", default=",".join(DEFAULT_PEERS), help=f"comma-separated, of: {', '.join(SOLVERS)}")
    ap.add_argument(
        "--exact-peers",
        default=",".join(DEFAULT_EXACT),
        help="further peers of the 3R's cases (default: exact-fddp-1it, the Python model of our exact formulation)",
    )
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="the 3R's scenarios ('' for none)")
    ap.add_argument("--arm-scenario", default=SCENARIOS[0], help=f"the arms' scenario (default {SCENARIOS[0]})")
    ap.add_argument("--out", default="runs/bench_peers", help="folder of bench_peers.md (default runs/bench_peers)")
    return ap


def _case_floor(ours, res, robot, scen_name: str, duration: float, case: list[dict], croc: dict, hot) -> dict:
    """The floor of our step at a plan of the run: the state 10 steps before the end, re-planned by ours."""
    k = len(res["t"]) - FLOOR_OFFSET
    x0 = ours.model.state(res["q"][k], res["v"][k])
    reference = load_scenario(scen_name).with_duration(duration).build_reference(robot)
    out = {"hot": hot}
    ours.plan(float(res["t"][k]), x0, reference)
    p, _ = ours.ocp.parameters(float(res["t"][k]), x0, reference)
    out.update(floor(ours, ours.last_plan, p))
    out["step"] = next(r["median"] for r in case if r["solver"] == "ours")
    out["crocoddyl"] = croc
    return out


def _report(versions: dict, rows: list[dict], floors: dict) -> str:
    """The table of every case and the floors of our step (bench_peers.md)."""
    lines = [
        f"Peers: {', '.join(f'{k} {v}' for k, v in versions.items())} (their own venv). N = 20, dt = 0.05 s, "
        f"2 RK4 steps per interval for every solver; each case's solvers interleaved step by step on copies of the "
        f"same plant. Ratios against `ours` (the default RTI, passivity on) of the same case. Each case ran "
        f"{peers_lengths(rows)}.",
        "",
        *table(rows),
        "",
        f"Floor of our step (CPU time, medians of {FLOOR_REPEATS} calls at a plan of the run) [ms]:",
        "",
        *peers_floor_lines(floors),
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = _parser()
    ap.add_argument(
        "--results",
        metavar="PATH",
        help="also write the results file (command, date, machine, commit and the figures, as JSON)",
    )
    ap.add_argument("--note", help="a note of the results file: what else ran on the machine (docs' tables show it)")
    args = ap.parse_args(argv)
    started = provenance(without_note(sys.argv if argv is None else [__file__, *argv]))  # what a results file records
    peers = [p for p in args.peers.split(",") if p]
    exact = [p for p in args.exact_peers.split(",") if p]
    unknown = [p for p in peers + exact if p not in SOLVERS]
    if unknown:
        ap.error(f"--peers: unknown solver(s) {', '.join(unknown)} (valid: {', '.join(SOLVERS)})")
    if not (args.duration > 0 and args.arm_duration > 0):
        ap.error(f"--duration, --arm-duration: need > 0 s, got {args.duration}, {args.arm_duration}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    python = peers_python(progress=print)
    names = [re.split(r"[=<>!~ ]", r, maxsplit=1)[0] for r in PEER_REQUIREMENTS]
    with PeerProcess(python) as proc:
        versions = proc.request("versions", names=names)
    print(f"peers: {versions}", flush=True)
    scenarios = [s for s in args.scenarios.split(",") if s]
    cases = [("3r", None, s, args.duration) for s in scenarios]
    cases += [(arm, arm, args.arm_scenario, args.arm_duration) for arm in args.arms.split(",") if arm]
    rows, floors, checks = [], {}, {}
    with threadpool_limits(limits=1, user_api="blas"):  # as the runner does, for every loop at once
        for robot_name, arm, scen_name, duration in cases:
            robot = load_robot(arm=arm)
            label = f"{robot_name} {scen_name} {duration:.0f} s"
            solvers = peers + (exact if arm is None else [])
            case, ours, res, croc, hot, checked = run_case(
                python, robot, scen_name, duration, solvers, out, label, robot_name
            )
            rows += case
            checks.setdefault(robot_name, checked)
            for line in table(case)[2:]:
                print(line, flush=True)
            if robot_name not in floors:
                floors[robot_name] = _case_floor(ours, res, robot, scen_name, duration, case, croc, hot)
    text = _report(versions, rows, floors)
    print(text)
    write_text_atomic(out / "bench_peers.md", text)
    if args.results:
        ours_versions = {}
        for name in names:
            try:
                ours_versions[name] = metadata.version(name)
            except metadata.PackageNotFoundError:
                pass
        spec = {
            "duration": args.duration,
            "arm_duration": args.arm_duration,
            "scenarios": scenarios,
            "arm_scenario": args.arm_scenario,
            "arms": [a for a in args.arms.split(",") if a],
            "peers": peers,
            "exact_peers": exact,
            "horizon": NmpcParams().horizon,
            "dt": NmpcParams().dt,
            "substeps": NmpcParams().substeps,
            "floor_repeats": FLOOR_REPEATS,
            "floor_offset": FLOOR_OFFSET,
            "hot_steps": HOT_STEPS,
            "hot_repeats": HOT_REPEATS,
        }
        data = {"spec": spec, "versions": versions, "ours_versions": ours_versions, "rows": rows, "floors": floors}
        data["checks"] = checks
        if args.note:
            data["note"] = args.note
        write_results(args.results, data, started)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
