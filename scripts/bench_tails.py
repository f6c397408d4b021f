"""Where the NMPC's step-time tail comes from, in one closed loop: per step, its wall time (the
stats' ``solve_time``) and its CPU time (``time.thread_time``, which a preempted step does not
accrue), its RTI iterations and passivity corrections, its QP solves on a predicted active set and
its ProxQP fallbacks, and the garbage collections during it. On a loaded machine the wall-time
tail is the scheduler's; the CPU time's is the step's own.

    python scripts/bench_tails.py [--duration 20] [--scenario circle-disturbance] [--controller nmpc]...
                                  [--arm 3r|panda]... [--set KEY=VALUE]... [--profile] [--results PATH]

Every ``--controller`` runs on every ``--arm``, each one closed loop, in this process;
``--results`` writes their rows (the percentiles of both clocks) for the manual's table
(``docs/results/bench-tails.json``; ``python scripts/gen_tables.py`` then rewrites it).

With ``--profile``, each kind of step (its RTI iterations, whether a passivity row was
corrected) is split into the CPU time of its phases (medians over the steps of that kind): the
parameters, the warm start, the QP data, the first QP solve of each iteration (Cholesky
factorization, active-set solves, any ProxQP), the passivity corrections with their re-solves,
the plan's passivity rows of the step's statistics, and the rest (the solver's and the
controller's Python between them). The timers add about a microsecond per timed call.
"""

from __future__ import annotations

import argparse
import gc
import time
from collections import defaultdict
from contextlib import ExitStack, contextmanager

import numpy as np

from ssmm_pin import load_robot
from ssmm_pin.closed_loop import run
from ssmm_pin.control.base import Controller
from ssmm_pin.control.nmpc import active_set, condensed, controller, corrections, ocp, proxqp
from ssmm_pin.files import provenance, write_results
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.studies.compare import scenario_controller

#: The phases of ``--profile``: name -> (owner, attribute) of the callable timed, none nested in another.
PHASES = {
    "parameters": (ocp.Ocp, "parameters"),
    "warm start": (controller.NmpcController, "warm_start"),
    "QP data": (condensed.CondensedRti, "linearize"),
    "first QP": (condensed, "solve_qp"),
    "corrections": (corrections.PassivityCorrections, "run"),
    "stats rows": (controller.NmpcController, "passivity_rows"),
}
#: Calls counted per step: name -> (owner, attribute).
COUNTED = {
    "active-set solves": (active_set, "on_working_set"),
    "ProxQP": (proxqp.DenseProxQp, "solve"),
}


@contextmanager
def patched(owner, name: str, wrap):
    """``owner.name`` replaced by ``wrap(original)`` while inside."""
    original = getattr(owner, name)
    setattr(owner, name, wrap(original))
    try:
        yield
    finally:
        setattr(owner, name, original)


class Timed(Controller):
    """``inner``'s steps, each with its CPU time, its collections and (``profile``) its phases' CPU
    times and its counted calls."""

    def __init__(self, inner, profile: bool = False):
        super().__init__(inner.robot)
        self.inner, self.name, self.profile = inner, inner.name, profile
        self.rows: list[tuple] = []
        self.phases: list[dict] = []
        self._acc: dict[str, float] = defaultdict(float)
        self._collections = 0

    def _collect(self, phase, info) -> None:
        if phase == "start":
            self._collections += 1

    def timer(self, label: str):
        acc = self._acc

        def wrap(fn):
            def timed(*args, **kwargs):
                start = time.thread_time()
                try:
                    return fn(*args, **kwargs)
                finally:
                    acc[label] += time.thread_time() - start

            return timed

        return wrap

    def counter(self, label: str):
        acc = self._acc

        def wrap(fn):
            def counted(*args, **kwargs):
                acc[label] += 1
                return fn(*args, **kwargs)

            return counted

        return wrap

    def instrumented(self) -> ExitStack:
        """The context of the run: the collections' callback, the counters, and with ``profile``
        the phases' timers."""
        stack = ExitStack()
        gc.callbacks.append(self._collect)
        stack.callback(gc.callbacks.remove, self._collect)
        for label, (owner, name) in COUNTED.items():
            stack.enter_context(patched(owner, name, self.counter(label)))
        if self.profile:
            for label, (owner, name) in PHASES.items():
                stack.enter_context(patched(owner, name, self.timer(label)))
        return stack

    def reset(self) -> None:
        self.inner.reset()
        self.rows, self.phases = [], []

    def step(self, t, measurement, reference):
        self._acc.clear()
        self._collections = 0
        cpu = time.thread_time()
        cmd = self.inner.step(t, measurement, reference)
        cpu = time.thread_time() - cpu
        s = cmd.stats
        acc = self._acc
        self.rows.append(
            (s.solve_time, cpu, s.iterations, getattr(s, "socs", 0), acc["ProxQP"], self._collections,
             acc["active-set solves"])
        )  # fmt: skip
        phases = {label: acc[label] for label in PHASES} if self.profile else {}
        if phases:
            phases["rest"] = cpu - sum(phases.values())
        self.phases.append(phases)
        return cmd


def profile_table(a: np.ndarray, phases: list[dict]) -> list[str]:
    """Per kind of step (RTI iterations, corrected): steps, counts, the CPU time and its phases
    (medians) [ms]."""
    labels = [*PHASES, "rest"]
    lines = [
        "| RTI iterations | corrected | steps | CPU median | " + " | ".join(labels) + " | active-set solves | "
        "corrections | ProxQP |",
        "|---|---|---|---|" + "---|" * len(labels) + "---|---|---|",
    ]
    groups = defaultdict(list)
    for i, row in enumerate(a):
        groups[(int(row[2]), bool(row[3] > 0))].append(i)
    for (iters, corrected), idx in sorted(groups.items()):
        med = [np.median([phases[i][label] for i in idx]) * 1e3 for label in labels]
        lines.append(
            f"| {iters} | {'yes' if corrected else 'no'} | {len(idx)} | {np.median(a[idx, 1]) * 1e3:.3f} | "
            + " | ".join(f"{m:.3f}" for m in med)
            + f" | {a[idx, 6].mean():.1f} | {a[idx, 3].mean():.1f} | {int(a[idx, 4].sum())} |"
        )
    return lines


def measure(args: argparse.Namespace, name: str, arm: str | None) -> dict:
    """One closed loop of the controller ``name`` (on ``arm``; None: the 3R): prints its step times and
    where the tail comes from; returns the figures of its results row."""
    scen = load_scenario(args.scenario, args.set).with_duration(args.duration)
    robot = load_robot(arm=arm)
    ctrl = Timed(scenario_controller(scen, name, robot), profile=args.profile)
    with ctrl.instrumented():
        run(scen, ctrl, robot, progress=False)
    a = np.array(ctrl.rows, dtype=float)
    wall, cpu = a[:, 0] * 1e3, a[:, 1] * 1e3
    row: dict = {"controller": name, "arm": arm or "3r", "steps": len(a)}
    print(f"{name} on {scen.name}{f' with {arm}' if arm else ''}, {len(a)} steps [ms]:")
    for clock, x in (("wall", wall), ("CPU", cpu)):
        p50, p95 = np.median(x), np.percentile(x, 95)
        print(
            f"  {clock:4s} median {p50:.3f}  p95 {p95:.3f}  p99 {np.percentile(x, 99):.3f}  max {x.max():.3f}  "
            f"p95/median {p95 / p50:.2f}  over 5 ms {int(np.sum(x > 5.0))}"
        )
        key = clock.lower()
        row |= {
            f"{key}_median_ms": float(p50),
            f"{key}_p95_ms": float(p95),
            f"{key}_p99_ms": float(np.percentile(x, 99)),
            f"{key}_max_ms": float(x.max()),
            f"{key}_p95_over_median": float(p95 / p50),
        }
    tail = wall >= np.percentile(wall, 95)
    cpu_tail = cpu >= np.percentile(cpu, 95)
    print(f"  wall minus CPU in the wall-time tail (preemption): median {np.median((wall - cpu)[tail]):.3f}")
    print(
        f"  garbage collections during a step: {int(np.sum(a[:, 5]))} in {int(np.sum(a[:, 5] > 0))} steps, "
        f"{int(np.sum(a[cpu_tail, 5] > 0))} of them in the CPU time's tail; ProxQP in {int(np.sum(a[:, 4] > 0))} steps"
    )
    row["two_iteration_share"] = float(np.mean(a[:, 2] > 1))
    if args.profile:
        print("  CPU time by kind of step and phase (medians) [ms], and counts per step (means):")
        for line in profile_table(a, ctrl.phases):
            print("  " + line)
    else:
        groups = defaultdict(list)
        for r, c in zip(a, cpu):
            groups[(int(r[2]), bool(r[3] > 0), bool(r[4] > 0))].append(c)
        print("  CPU time by (RTI iterations, corrected, ProxQP): steps, median")
        for key in sorted(groups):
            print(f"    {key}: {len(groups[key])}, {np.median(groups[key]):.3f}")
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=20.0, help="run length [s] (default 20)")
    ap.add_argument("--scenario", default="circle-disturbance")
    ap.add_argument(
        "--controller",
        action="append",
        choices=("nmpc", "ofnmpc", "rnmpc"),
        help="repeatable (default: nmpc); each runs on every --arm",
    )
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a scenario override")
    ap.add_argument(
        "--arm", action="append", help="an arm of example-robot-data on the base, repeatable; 3r: the paper's (default)"
    )
    ap.add_argument("--profile", action="store_true", help="each kind of step's CPU time by phase")
    ap.add_argument(
        "--results", metavar="PATH", help="also write the results file (command, date, machine, commit, rows)"
    )
    args = ap.parse_args(argv)
    started = provenance()
    rows = [
        measure(args, name, None if arm == "3r" else arm)
        for arm in (args.arm or ["3r"])
        for name in (args.controller or ["nmpc"])
    ]
    if args.results:
        data = {"scenario": args.scenario, "duration": args.duration, "overrides": args.set, "rows": rows}
        write_results(args.results, data, started)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
