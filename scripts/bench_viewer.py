"""Size and write time of the self-contained 3D page for a full-length run (190 s circle with
disturbances, PID so the run itself is fast), at the default frame rate and at twice it.

    python scripts/bench_viewer.py [--duration 190]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from ssmm_pin import load_robot
from ssmm_pin.control import PidController
from ssmm_pin.experiments import load_scenario, run
from ssmm_pin.viz.meshcat_view import DEFAULT_FPS, write_html


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=190.0)
    args = ap.parse_args(argv)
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
