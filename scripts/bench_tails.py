"""Where the NMPC's step-time tail comes from, in one closed loop: per step, its wall time (the
stats' ``solve_time``) and its CPU time (``time.thread_time``, which a preempted step does not
accrue), its RTI iterations and passivity corrections, whether ProxQP ran, and the garbage
collections during it. On a loaded machine the wall-time tail is the scheduler's; the CPU time's
is the step's own.

    python scripts/bench_tails.py [--duration 20] [--scenario circle-disturbance] [--controller nmpc]
                                  [--set KEY=VALUE]...
"""

from __future__ import annotations

import argparse
import gc
import time
from collections import defaultdict

import numpy as np

from ssmm_pin import load_robot
from ssmm_pin.closed_loop import run
from ssmm_pin.control.base import Controller
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.studies.compare import scenario_controller


class Timed(Controller):
    """``inner``'s steps, each with its CPU time and the garbage collections' time during it."""

    def __init__(self, inner):
        super().__init__(inner.robot)
        self.inner, self.name = inner, inner.name
        self.rows: list[tuple] = []
        self._gc, self._gc_start = 0.0, 0.0
        gc.callbacks.append(self._collect)

    def _collect(self, phase, info) -> None:
        if phase == "start":
            self._gc_start = time.perf_counter()
        else:
            self._gc += time.perf_counter() - self._gc_start

    def reset(self) -> None:
        self.inner.reset()
        self.rows = []

    def step(self, t, measurement, reference):
        self._gc = 0.0
        cpu = time.thread_time()
        cmd = self.inner.step(t, measurement, reference)
        cpu = time.thread_time() - cpu
        s = cmd.stats
        proxqp = getattr(s, "qp_iterations", 0) > 0 or "PROXQP" in s.status
        self.rows.append((s.solve_time, cpu, s.iterations, getattr(s, "socs", 0), proxqp, self._gc))
        return cmd


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=20.0, help="run length [s] (default 20)")
    ap.add_argument("--scenario", default="circle-disturbance")
    ap.add_argument("--controller", default="nmpc", choices=("nmpc", "ofnmpc", "rnmpc"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a scenario override")
    args = ap.parse_args(argv)
    scen = load_scenario(args.scenario, args.set).with_duration(args.duration)
    robot = load_robot()
    ctrl = Timed(scenario_controller(scen, args.controller, robot))
    run(scen, ctrl, robot, progress=False)
    gc.callbacks.remove(ctrl._collect)
    a = np.array(ctrl.rows, dtype=float)
    wall, cpu = a[:, 0] * 1e3, a[:, 1] * 1e3
    print(f"{args.controller} on {scen.name}, {len(a)} steps [ms]:")
    for name, x in (("wall", wall), ("CPU", cpu)):
        p50, p95 = np.median(x), np.percentile(x, 95)
        print(
            f"  {name:4s} median {p50:.3f}  p95 {p95:.3f}  p99 {np.percentile(x, 99):.3f}  max {x.max():.3f}  "
            f"p95/median {p95 / p50:.2f}  over 5 ms {int(np.sum(x > 5.0))}"
        )
    tail = wall >= np.percentile(wall, 95)
    print(f"  wall minus CPU in the wall-time tail (preemption): median {np.median((wall - cpu)[tail]):.3f}")
    print(f"  garbage collections during a step: {int(np.sum(a[:, 5] > 0))}, {int(np.sum(a[tail, 5] > 0))} in the tail")
    groups = defaultdict(list)
    for row, c in zip(a, cpu):
        groups[(int(row[2]), bool(row[3] > 0), bool(row[4]))].append(c)
    print("  CPU time by (RTI iterations, corrected, ProxQP): steps, median")
    for key in sorted(groups):
        print(f"    {key}: {len(groups[key])}, {np.median(groups[key]):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
