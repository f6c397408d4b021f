"""NMPC (default RTI) wall time per control step against the arm's DoF: the paper's 3R arm,
z1 (6), panda (7), kinova (6, three continuous joints) and so100 (5; its fixed-base URDF, without
its registry loader's free flyer) on the base, 10 s of circle with disturbances each,
in one run. Each closed loop runs ``--repeat`` times (the same controller, reset): the row is the
run with the lowest median (the machines are shared; a slow hour moves every figure by 2x).
``page [MB]`` is the size of that run's self-contained 3D page (``ssmm-pin view RUN --html``).

Before that, per arm, a new process on an empty cache (``SSMM_PIN_CACHE`` a new folder) does what
``ssmm-pin run`` does until its NMPC runs compiled code: ``first step`` is the time from the
process's start to the end of its first closed-loop step (the NMPC on its interpreted functions
while its library is built in the background), ``full speed`` to the end of its first step on the
compiled library (docs/design/codegen.md); ``compilers CPU`` is the CPU time of its compiler
processes until then (what the build costs on free cores), ``load`` the machine's load average
then. ``--no-cold`` skips it.

    python scripts/bench_arms.py [--duration 10] [--arms 3r,z1,panda,kinova,so100] [--repeat 3] [--no-cold]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ssmm_pin import load_robot
from ssmm_pin.closed_loop import run
from ssmm_pin.control import NmpcController
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.viz.meshcat import write_html

#: How long a cold start may take to reach compiled code before the bench gives up [s].
COLD_DEADLINE_S = 900.0


def cold_start(arm: str) -> dict:
    """In this process, on the cache it was given: the scenario's world and the NMPC of ``arm``
    from nothing, closed-loop steps until the NMPC runs compiled code. Times from
    ``$BENCH_T0`` (the parent's clock when it started this process) [s]."""
    t0 = float(os.environ["BENCH_T0"])
    from ssmm_pin.closed_loop.runner import build_plant, initial_configuration
    from ssmm_pin.dynamics.cache import cache_root, read_manifest

    robot = load_robot(arm=None if arm == "3r" else arm)
    scen = load_scenario("circle-disturbance").with_duration(COLD_DEADLINE_S)
    ref = scen.build_reference(robot)
    plant = build_plant(scen, robot)
    ctrl = NmpcController(robot)
    meas = plant.reset(initial_configuration(scen, robot, ref))
    ctrl.reset()
    out: dict = {"interpreted_ms": []}
    while time.time() - t0 < COLD_DEADLINE_S:
        compiled = ctrl.codegen
        start = time.perf_counter()
        cmd = ctrl.step(meas.t, meas, ref)
        step = time.perf_counter() - start
        out.setdefault("first_step_s", time.time() - t0)
        if ctrl.codegen:
            out["full_speed_s"] = time.time() - t0
            out["switched_at_step"] = len(out["interpreted_ms"])
            children = resource.getrusage(resource.RUSAGE_CHILDREN)
            out["compilers_cpu_s"] = children.ru_utime + children.ru_stime
            out["load"] = os.getloadavg()[0]
            break
        if not compiled:
            out["interpreted_ms"].append(1e3 * step)
        meas = plant.advance(cmd.u)
    out["units"] = {
        lib.name.split("-")[0]: (read_manifest(lib) or {}).get("units", [])
        for lib in sorted((cache_root() / "codegen").glob("*.so"))
    }
    return out


def cold_row(arm: str) -> dict:
    """:func:`cold_start` of ``arm`` in a new process on an empty cache."""
    with tempfile.TemporaryDirectory(prefix="bench-arms-cache-") as cache:
        env = {**os.environ, "SSMM_PIN_CACHE": cache, "BENCH_T0": repr(time.time())}
        proc = subprocess.run(
            [sys.executable, __file__, "--cold-start", arm], env=env, capture_output=True, text=True, check=False
        )
    if proc.returncode != 0:
        raise SystemExit(f"bench_arms: the cold start of {arm} failed: {proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--arms", default="3r,z1,panda,kinova,so100")
    ap.add_argument(
        "--repeat", type=int, default=3, help="closed loops per arm; the one with the lowest median is shown"
    )
    ap.add_argument("--no-cold", action="store_true", help="skip the cold starts (first step, full speed)")
    ap.add_argument("--cold-start", metavar="ARM", help=argparse.SUPPRESS)  # the child process of cold_row
    args = ap.parse_args(argv)
    if args.cold_start:
        print(json.dumps(cold_start(args.cold_start)))
        return 0
    if args.repeat < 1:
        ap.error(f"--repeat: needs >= 1 run, got {args.repeat}")
    if not args.no_cold:
        import numpy as np

        print(
            f"{'arm':6s} {'first step [s]':>14s} {'full speed [s]':>14s} {'interpreted median [ms]':>24s} "
            f"{'compilers CPU [s]':>18s} {'load':>5s}"
        )
        for arm in args.arms.split(","):
            c = cold_row(arm)
            interp = np.median(c["interpreted_ms"]) if c["interpreted_ms"] else float("nan")
            print(
                f"{arm:6s} {c['first_step_s']:14.1f} {c.get('full_speed_s', float('nan')):14.1f} {interp:24.1f} "
                f"{c.get('compilers_cpu_s', float('nan')):18.1f} {c.get('load', float('nan')):5.1f}"
            )
            for lib, parts in c["units"].items():
                print(
                    f"{'':6s}   {lib}: "
                    + ", ".join(
                        f"{u['file']} {u['level']} {u['seconds']:.1f} s ({u.get('cpu_s', float('nan')):.1f} CPU s)"
                        for u in parts
                    )
                )
        print("(cold starts: a new process on an empty cache, times from its start; then, on the cache:)", flush=True)
    scen = load_scenario("circle-disturbance").with_duration(args.duration)
    print(
        f"{'arm':6s} {'DoF':>4s} {'build [s]':>9s} {'median [ms]':>12s} {'p95 [ms]':>9s} {'failures':>9s} {'RMS base [m]':>13s} {'page [MB]':>9s}"
    )
    for arm in args.arms.split(","):
        robot = load_robot(arm=None if arm == "3r" else arm)
        start = time.perf_counter()
        ctrl = NmpcController(robot)
        ctrl.wait_for_build()  # the medians are the compiled code's
        build = time.perf_counter() - start
        runs = []
        for _ in range(args.repeat):
            ctrl.reset()
            runs.append(run(scen, ctrl, robot, progress=False))
        best = min(runs, key=lambda r: r.metrics["solve_time_ms_median"])
        m = best.metrics
        with tempfile.TemporaryDirectory() as tmp:
            page_mb = write_html(best, robot, Path(tmp) / "page.html").stat().st_size / 1e6
        print(
            f"{arm:6s} {robot.n_arm:4d} {build:9.1f} {m['solve_time_ms_median']:12.2f} {m['solve_time_ms_p95']:9.2f} "
            f"{m['solver_failures']:9d} {m['rms_position_error_b']:13.3f} {page_mb:9.2f}",
            flush=True,
        )
    print(
        f"(build: generating and compiling the QP data, cached on disk after the first run; each row: the run "
        f"with the lowest median of {args.repeat})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
