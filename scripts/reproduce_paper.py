"""Reproduce the paper's tests: the five shipped scenarios (sec. 6.2 and 6.3) at full length with
PID, NMPC and R-NMPC; writes one comparison folder per test and REPORT.md with our improvement
percentages next to the paper's.

    python scripts/reproduce_paper.py [--out runs/paper] [--duration S] [--tests a,b,...] [--workers 2]

The tests run in ``--workers`` processes (one test per process at a time; the per-run progress
bars are off then, a bar over tests remains).
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from tqdm import tqdm

from ssmm_pin import load_robot
from ssmm_pin.experiments import available_scenarios, load_scenario
from ssmm_pin.experiments.compare import compare, report_markdown


def _one_test(name: str, out: str, duration: float | None, progress: bool) -> tuple[str, str, float]:
    """Run the three controllers on one test; returns (name, report section, wall time [s])."""
    robot = load_robot()
    scen = load_scenario(name)
    if duration:
        scen = scen.with_duration(duration)
    t0 = time.perf_counter()
    results = compare(scen, robot, Path(out) / name, progress=progress)
    wall = time.perf_counter() - t0
    section = report_markdown(scen, {n: r.metrics for n, r in results.items()})
    return name, section + f"wall time: {wall:.1f} s; figures: `{name}/tracking.png`, `{name}/indices.png`\n", wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="runs/paper")
    ap.add_argument("--duration", type=float, default=None, help="shorten every test (default: full length)")
    ap.add_argument("--tests", default=",".join(available_scenarios()))
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2; 1 = in this process)")
    args = ap.parse_args(argv)
    names = args.tests.split(",")
    known = available_scenarios()
    for name in names:
        if name not in known:
            ap.error(f"--tests: unknown test '{name}' (valid: {', '.join(known)})")
    if args.workers < 1:
        ap.error(f"--workers must be >= 1, got {args.workers}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    sections: dict[str, str] = {}
    if args.workers == 1:
        for name in names:
            _, sections[name], wall = _one_test(name, str(out), args.duration, True)
            print(f"{name}: done in {wall:.1f} s", flush=True)
    else:
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            jobs = [pool.submit(_one_test, n, str(out), args.duration, False) for n in names]
            for job in tqdm(as_completed(jobs), total=len(jobs), desc="tests", unit="test"):
                name, sections[name], wall = job.result()
                tqdm.write(f"{name}: done in {wall:.1f} s")
    text = ["# Reproduction of the paper's tests", ""] + [sections[n] for n in names]
    text.append(f"Total wall time: {time.perf_counter() - start:.1f} s ({args.workers} worker(s))")
    tmp = out / ".REPORT.md.tmp"
    tmp.write_text("\n".join(text))
    tmp.replace(out / "REPORT.md")
    print((out / "REPORT.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
