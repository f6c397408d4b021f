"""Reproduce the paper's tests: the five shipped scenarios (sec. 6.2 and 6.3) at full length with
PID, NMPC and R-NMPC; writes one comparison folder per test and REPORT.md with our improvement
percentages next to the paper's.

    python scripts/reproduce_paper.py [--out runs/paper] [--duration S] [--tests a,b,...]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ssmm_pin import load_robot
from ssmm_pin.experiments import available_scenarios, load_scenario
from ssmm_pin.experiments.compare import compare, report_markdown


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="runs/paper")
    ap.add_argument("--duration", type=float, default=None, help="shorten every test (default: full length)")
    ap.add_argument("--tests", default=",".join(available_scenarios()))
    args = ap.parse_args(argv)
    robot = load_robot()
    out = Path(args.out)
    sections = ["# Reproduction of the paper's tests", ""]
    start = time.perf_counter()
    for name in args.tests.split(","):
        scen = load_scenario(name)
        if args.duration:
            scen = scen.with_duration(args.duration)
        t0 = time.perf_counter()
        results = compare(scen, robot, out / name)
        sections.append(report_markdown(scen, {n: r.metrics for n, r in results.items()}))
        sections.append(f"wall time: {time.perf_counter() - t0:.1f} s; figures: `{name}/tracking.png`, `{name}/indices.png`\n")
        print(f"{name}: done in {time.perf_counter() - t0:.1f} s", flush=True)
    sections.append(f"Total wall time: {time.perf_counter() - start:.1f} s")
    tmp = out / ".REPORT.md.tmp"
    tmp.write_text("\n".join(sections))
    tmp.replace(out / "REPORT.md")
    print((out / "REPORT.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
