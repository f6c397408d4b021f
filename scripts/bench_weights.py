"""The NMPC with a new weight set against the same NMPC cached, in one process: the weights are
data of the compiled OCP, so a new set should cost no build and no step time.

    python scripts/bench_weights.py [--scenario circle-disturbance] [--duration 60] [--sets 3]
                                    [--repeats 3] [--out runs/bench_weights]

First a controller on Table 2's weights is built (compiling its library if the cache does not have
it yet) and run once to warm up. Then, in turn: "cached", a controller built again on Table 2's
weights; "paper by set_weights", the first controller given Table 2's weights at run time (the
same problem: the runtime path's own cost); "new weights", a controller built on a weight set
drawn at random (each weight x exp(U(-2, 2))) that no run has used; "set_weights", the first
controller given such a set at run time. Per case: the libraries compiled while it was built
(counted), the build's wall time, the first closed loop's wall time, the median / p95 of the
control step over ``--repeats`` closed loops and the mean linearizations per step, and the ratios
to "cached". Another weight set is
another problem: its steps may take more or fewer iterations.
The table is also written to ``OUT/bench_weights.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ssmm_pin import load_robot
from ssmm_pin.closed_loop import run
from ssmm_pin.control import NmpcController, NmpcParams
from ssmm_pin.control.nmpc import NmpcWeights
from ssmm_pin.control.nmpc.params import PAPER_WEIGHTS, WEIGHT_FIELDS
from ssmm_pin.dynamics import codegen
from ssmm_pin.scenarios import load_scenario


def random_weights(rng) -> NmpcWeights:
    """Table 2's weights, each times exp(U(-2, 2)) (the terminal velocity weights drawn in (0, 1))."""
    out = {}
    for name in WEIGHT_FIELDS:
        paper = np.array(getattr(PAPER_WEIGHTS, name))
        base = np.where(paper > 0, paper, 1.0)
        out[name] = tuple(base * np.exp(rng.uniform(-2, 2, paper.size)) * (1.0 if name != "p_n_vel" else 0.1))
    return NmpcWeights(**out)


class BuildCounter:
    """Counts the libraries compiled (``codegen._build`` calls) while it is on."""

    def __init__(self):
        self.count, self._real = 0, codegen._build

    def __enter__(self):
        def counted(*args, **kwargs):
            self.count += 1
            return self._real(*args, **kwargs)

        codegen._build = counted
        return self

    def __exit__(self, *exc):
        codegen._build = self._real


def case(robot, scen, build, repeats: int) -> dict:
    """Build a controller by ``build()`` (timed, compiles counted) and run it closed loop
    ``repeats`` times (the step times pooled; the run's wall time, the first run's)."""
    with BuildCounter() as counter:
        start = time.perf_counter()
        ctrl = build()
        built = time.perf_counter() - start
    iterations: list[int] = []
    plan = ctrl.plan

    def counted(*args):
        out = plan(*args)
        iterations.append(out.stats.iterations)
        return out

    ctrl.plan = counted
    start = time.perf_counter()
    res = run(scen, ctrl, robot, progress=False)
    wall = time.perf_counter() - start
    times = [np.asarray(res["solve_time"])]
    for _ in range(repeats - 1):
        times.append(np.asarray(run(scen, ctrl, robot, progress=False)["solve_time"]))
    del ctrl.plan
    steps = np.concatenate(times) * 1e3
    return {
        "compiles": counter.count,
        "build": built,
        "run": wall,
        "median": float(np.median(steps)),
        "p95": float(np.percentile(steps, 95)),
        "failures": int(np.sum(res["failed"])),
        "iterations": float(np.mean(iterations)),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="circle-disturbance")
    ap.add_argument("--duration", type=float, default=60.0, help="closed-loop length [s] (default 60)")
    ap.add_argument("--sets", type=int, default=3, help="new weight sets (default 3)")
    ap.add_argument("--repeats", type=int, default=3, help="closed loops per case, step times pooled (default 3)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/bench_weights")
    args = ap.parse_args(argv)
    robot = load_robot()
    scen = load_scenario(args.scenario).with_duration(args.duration)
    rng = np.random.default_rng(args.seed)
    first = NmpcController(robot)  # compiles the library if the cache has not got it
    run(scen, first, robot, progress=False)  # warm-up
    rows: list[tuple[str, dict]] = [("cached", case(robot, scen, lambda: NmpcController(robot), args.repeats))]

    def paper():
        first.set_weights(PAPER_WEIGHTS)
        return first

    rows.append(("paper by set_weights", case(robot, scen, paper, args.repeats)))
    for i in range(args.sets):
        w = random_weights(rng)
        rows.append(
            (
                f"new weights {i + 1}",
                case(robot, scen, lambda w=w: NmpcController(robot, NmpcParams(**w.as_dict())), args.repeats),
            )
        )
    for i in range(args.sets):
        w = random_weights(rng)

        def given(w=w):
            first.set_weights(w)
            return first

        rows.append((f"set_weights {i + 1}", case(robot, scen, given, args.repeats)))
    ref = rows[0][1]
    lines = [
        f"{args.scenario}, {args.duration:g} s closed loops, one process; ratios to `cached` (Table 2's weights, "
        "library cached)",
        "",
        "| case | compiles | build [s] | run [s] | (build + run) / cached's | median step [ms] | ratio | p95 [ms] | "
        "iterations / step | failures |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows:
        lines.append(
            f"| {name} | {r['compiles']} | {r['build']:.2f} | {r['run']:.2f} | "
            f"{(r['build'] + r['run']) / (ref['build'] + ref['run']):.3f} | {r['median']:.3f} | "
            f"{r['median'] / ref['median']:.3f} | {r['p95']:.3f} | {r['iterations']:.2f} | {r['failures']} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_weights.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
