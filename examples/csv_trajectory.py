"""A trajectory from a planner: a CSV file of time-stamped base positions and headings, tracked
by the R-NMPC. The speeds are derived by a cubic spline through the samples, and the trajectory is
checked against the robot's velocity limits and input bounds before the run.

From the command line: ``ssmm-pin run circle-disturbance --set reference.file=planner.csv``.

    python examples/csv_trajectory.py --duration 4 --out runs/csv
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ssmm_pin import load_robot, load_scenario
from ssmm_pin.studies.compare import run_one


def planner_csv(path: Path, duration: float) -> Path:
    """What a planner writes: an S-bend at 0.4 m/s, sampled every 0.1 s (t [s], x, y [m], yaw [rad])."""
    t = np.arange(0.0, duration + 1e-9, 0.1)
    x = 0.4 * t
    y = 0.5 * np.sin(2 * np.pi * x / 8.0)
    yaw = np.arctan2(0.5 * 2 * np.pi / 8.0 * np.cos(2 * np.pi * x / 8.0), 1.0)
    rows = "\n".join(f"{a:.3f},{b:.5f},{c:.5f},{d:.5f}" for a, b, c, d in zip(t, x, y, yaw))
    path.write_text("t,x,y,yaw\n" + rows + "\n")
    return path


def main(argv: list[str] | None = None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="length of the trajectory and the run [s]")
    parser.add_argument("--out", default="runs/csv", help="the folder of the CSV file and the run folder")
    parser.add_argument("--controller", default="rnmpc")
    args = parser.parse_args(argv)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    csv = planner_csv(out / "planner.csv", args.duration)
    scenario = load_scenario("circle-disturbance", [f"reference.file={csv}", "disturbance.enabled=false"])
    folder = out / args.controller
    result = run_one(scenario.with_duration(args.duration), args.controller, load_robot(), folder, progress=False)
    error = result.metrics["max_position_error_b"]
    print(f"{args.controller} on {csv}: max position error {error:.3f} m; run folder {folder}")
    return result


if __name__ == "__main__":
    main()
