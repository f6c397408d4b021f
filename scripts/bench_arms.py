"""NMPC (default RTI) wall time per control step against the arm's DoF: the paper's 3R arm,
z1 (6), panda (7), kinova (6, three continuous joints) and so100 (5; its fixed-base URDF, without
its registry loader's free flyer) on the base, 10 s of circle with disturbances each,
in one run. Each closed loop runs ``--repeat`` times (the same controller, reset): the row is the
run with the lowest median (the machines are shared; a slow hour moves every figure by 2x).
``page [MB]`` is the size of that run's self-contained 3D page (``ssmm-pin view RUN --html``).

    python scripts/bench_arms.py [--duration 10] [--arms 3r,z1,panda,kinova,so100] [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from ssmm_pin import load_robot
from ssmm_pin.control import NmpcController
from ssmm_pin.experiments import load_scenario, run
from ssmm_pin.viz.meshcat import write_html


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--arms", default="3r,z1,panda,kinova,so100")
    ap.add_argument(
        "--repeat", type=int, default=3, help="closed loops per arm; the one with the lowest median is shown"
    )
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat: needs >= 1 run, got {args.repeat}")
    scen = load_scenario("circle-disturbance").with_duration(args.duration)
    print(
        f"{'arm':6s} {'DoF':>4s} {'build [s]':>9s} {'median [ms]':>12s} {'p95 [ms]':>9s} {'failures':>9s} {'RMS base [m]':>13s} {'page [MB]':>9s}"
    )
    for arm in args.arms.split(","):
        robot = load_robot(arm=None if arm == "3r" else arm)
        start = time.perf_counter()
        ctrl = NmpcController(robot)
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
