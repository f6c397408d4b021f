"""The 3D view's costs, in one run:

- ``page``: size and write time of the self-contained 3D page for a full-length run (190 s
  circle with disturbances, PID so the run itself is fast), at the default frame rate and twice it;
- ``live``: the wall time of an NMPC run on the circle with disturbances with the live view on
  (``ssmm-pin run --view``: the managed server, updates at most ``--rate`` per second) against
  the same run without it, as a ratio (pooled over ``--repeats`` alternating pairs).

    python scripts/bench_viewer.py [page|live|all] [--duration 190] [--live-duration 60]
                                   [--rate 10] [--repeats 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from ssmm_pin import load_robot
from ssmm_pin.closed_loop import run
from ssmm_pin.control import PidController
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.viz.meshcat import DEFAULT_FPS, write_html


def bench_live(duration: float, rate: float, repeats: int) -> None:
    """The live view's overhead on an NMPC run, as a ratio of wall times."""
    import numpy as np

    from ssmm_pin.studies.compare import scenario_controller
    from ssmm_pin.viz.meshcat import LiveScene, ViewServer

    robot = load_robot()
    scen = load_scenario("circle-disturbance").with_duration(duration)
    ctrl = scenario_controller(scen, "nmpc", robot)
    run(scen.with_duration(2.0), ctrl, robot, progress=False)  # compile / load before timing
    ref = scen.build_reference(robot).sample(np.arange(0.0, duration, 0.05))
    walls: dict[str, list[float]] = {"without": [], "with": []}
    updates = 0
    with ViewServer() as server:
        live = LiveScene(
            server, robot, np.column_stack([ref["x"], ref["y"]]), {"nmpc": ("tab:blue", "NMPC")}, rate=rate
        )
        print(f"live view of the benchmark: {server.url}")
        for _ in range(repeats):
            for mode in ("without", "with"):
                observer = live.observer("nmpc") if mode == "with" else None
                start = time.perf_counter()
                run(scen, ctrl, robot, progress=False, observer=observer)
                walls[mode].append(time.perf_counter() - start)
        updates = live.updates["nmpc"]
    w0, w1 = float(np.median(walls["without"])), float(np.median(walls["with"]))
    print(
        f"live view, NMPC on circle-disturbance, {duration:.0f} s, at most {rate:g} updates/s, {repeats} pairs: "
        f"median wall {w0:.2f} s without, {w1:.2f} s with ({updates} updates sent): ratio {w1 / w0:.3f}"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("part", nargs="?", default="all", choices=["page", "live", "all"])
    ap.add_argument("--duration", type=float, default=190.0, help="run length of the page benchmark [s]")
    ap.add_argument("--live-duration", type=float, default=60.0, help="run length of the live benchmark [s]")
    ap.add_argument("--rate", type=float, default=10.0, help="live view updates per second at most")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    if args.part in ("live", "all"):
        bench_live(args.live_duration, args.rate, args.repeats)
    if args.part == "live":
        return 0
    robot = load_robot()
    scen = load_scenario("circle-disturbance").with_duration(args.duration)
    res = run(scen, PidController(robot), robot, progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        for fps in (DEFAULT_FPS, 2 * DEFAULT_FPS):
            start = time.perf_counter()
            path = write_html(res, robot, Path(tmp) / f"a{fps:.0f}.html", fps=fps)
            wall = time.perf_counter() - start
            print(
                f"{args.duration:.0f} s run at {fps:.0f} frames/s: {path.stat().st_size / 1e6:.1f} MB, written in {wall:.1f} s"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
