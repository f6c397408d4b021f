"""Evidence for the baselines' tuning (docs/howto/tuning.md), in two parts:

1. ``neighbours``: the shipped (or ``--gains``) PID and ADRC gains against each of their ±20 %
   one-knob neighbours, on the nominal tests they were tuned on, with the objective they were
   tuned for (C_tot_b for the base gains, C_tot_a for the arm's). The tune is a local optimum
   when no neighbour is better by more than 2 %.
2. ``orderings``: the PID's gains drawn in the ±20 % box around the shipped ones (scrambled
   Sobol, every knob at once), run on the five tests, against the NMPC's and R-NMPC's C_zeta_b of
   a reproduction folder (``scripts/reproduce_paper.py``): does any ordering R-NMPC < NMPC < PID
   flip?

    python scripts/check_tuning.py [neighbours|orderings|all] [--gains FILE] [--samples 16]
                                   [--paper runs/paper] [--workers 2] [--out runs/check_tuning]

Writes ``OUT/neighbours.md`` and ``OUT/orderings.md`` (and prints them).
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ssmm_pin.control import PidGains
from ssmm_pin.experiments import available_scenarios, load_scenario
from ssmm_pin.experiments.tuning import (
    GROUP_OBJECTIVE,
    KNOBS,
    NEIGHBOUR_STEP,
    Evaluator,
    neighbours,
    nominal_scenario,
    values_of,
    with_values,
)
from ssmm_pin.files import write_text_atomic

#: The tests whose nominal cases the shipped gains were tuned on.
TUNED_ON = ("circle-disturbance", "lemniscate-disturbance", "square-mismatch")


def check_neighbours(gains: list[str], workers: int) -> str:
    scen0 = load_scenario(TUNED_ON[0], gains=gains)
    scenarios = [nominal_scenario(load_scenario(n, gains=gains)) for n in TUNED_ON]
    lines = [
        "# The tuned gains against their ±20 % neighbours",
        "",
        f"Nominal {', '.join(TUNED_ON)} (no disturbance, no mismatch), full length.",
        "",
        "| controller | group | objective | tuned | knob | change at -20 % | at +20 % | locally optimal (none better by > 2 %) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for controller, params in (("pid", scen0.pid), ("adrc", scen0.adrc)):
        ev = Evaluator(controller, scenarios, budget=4 * len(KNOBS[controller]) + 2, workers=workers, progress=True)
        try:
            for group in GROUP_OBJECTIVE:
                knobs = tuple(k for k in KNOBS[controller] if k.group == group)
                f0, near = neighbours(controller, params, knobs, group, ev)
                ok = min(n.change for n in near) > -0.02
                for k in knobs:
                    lo = next(n for n in near if n.knob == k.name and n.factor < 1)
                    hi = next(n for n in near if n.knob == k.name and n.factor > 1)
                    lines.append(
                        f"| {controller} | {group} | {GROUP_OBJECTIVE[group]} | {f0:.5g} | {k.name} = "
                        f"{values_of(params, [k])[0]:.4g} {k.unit} | {lo.change:+.2%} | {hi.change:+.2%} | "
                        f"{'yes' if ok else '**no**'} |"
                    )
        finally:
            ev.close()
    return "\n".join(lines) + "\n"


def _pid_run(name: str, gains: list[str], pid: PidGains) -> float:
    import dataclasses

    from ssmm_pin import load_robot
    from ssmm_pin.experiments.compare import scenario_controller
    from ssmm_pin.experiments.runner import run

    robot = load_robot()
    scen = dataclasses.replace(load_scenario(name, gains=gains), pid=pid)
    return run(scen, scenario_controller(scen, "pid", robot), robot, progress=False).metrics["C_zeta_b"]


def check_orderings(gains: list[str], samples: int, paper: Path, workers: int, seed: int = 0) -> str:
    from scipy.stats import qmc

    base = load_scenario(TUNED_ON[0], gains=gains).pid
    knobs = KNOBS["pid"]
    x0 = values_of(base, knobs)
    unit = qmc.Sobol(len(knobs), scramble=True, seed=seed).random(samples)
    factors = np.exp(np.log(1 - NEIGHBOUR_STEP) + unit * (np.log(1 + NEIGHBOUR_STEP) - np.log(1 - NEIGHBOUR_STEP)))
    boxes = [with_values(base, knobs, x0 * f) for f in factors]
    tests = list(available_scenarios())
    jobs = [(name, b) for name in tests for b in boxes]
    with ProcessPoolExecutor(workers) as pool:
        futures = [pool.submit(_pid_run, name, gains, b) for name, b in jobs]
        czb = [f.result() for f in tqdm(futures, desc="PID in the ±20 % box", unit="run")]
    lines = [
        "# Orderings of C_zeta_b with the PID's gains in the ±20 % box",
        "",
        f"{samples} Sobol draws of all {len(knobs)} PID knobs at once, each within x0.8..x1.2 of the shipped gains; "
        f"NMPC and R-NMPC from `{paper}`. The PID columns count the draws in which the ordering holds; it "
        "flips in the box when that count is neither 0 nor all.",
        "",
        "| test | PID, shipped | PID, box min / max | NMPC | R-NMPC | R-NMPC < PID | NMPC < PID | R-NMPC < NMPC | "
        "flips in the box |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for i, name in enumerate(tests):
        summary = json.loads((paper / name / "summary.json").read_text())
        vals = np.array(czb[i * samples : (i + 1) * samples])
        nmpc, rnmpc = summary["nmpc"]["C_zeta_b"], summary["rnmpc"]["C_zeta_b"]
        n_r, n_n = int(np.sum(rnmpc < vals)), int(np.sum(nmpc < vals))
        flips = [w for w, n in (("R-NMPC vs PID", n_r), ("NMPC vs PID", n_n)) if n not in (0, samples)]
        lines.append(
            f"| {name} | {summary['pid']['C_zeta_b']:.4g} | {vals.min():.4g} / {vals.max():.4g} | {nmpc:.4g} | "
            f"{rnmpc:.4g} | {n_r}/{samples} | {n_n}/{samples} | {'yes' if rnmpc < nmpc else 'no'} | "
            f"{'**' + ', '.join(flips) + '**' if flips else 'none'} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("part", nargs="?", default="all", choices=["neighbours", "orderings", "all"])
    ap.add_argument("--gains", action="append", default=[], metavar="FILE", help="gains file(s) (default: shipped)")
    ap.add_argument("--samples", type=int, default=16, help="draws in the ±20 %% box (orderings)")
    ap.add_argument("--paper", default="runs/paper", help="a reproduce_paper.py folder (orderings)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/check_tuning")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.part in ("neighbours", "all"):
        text = check_neighbours(args.gains, args.workers)
        write_text_atomic(out / "neighbours.md", text)
        print(text)
    if args.part in ("orderings", "all"):
        paper = Path(args.paper)
        missing = [n for n in available_scenarios() if not (paper / n / "summary.json").is_file()]
        if missing:
            ap.error(f"--paper {paper}: no summary.json for {', '.join(missing)}; run scripts/reproduce_paper.py first")
        text = check_orderings(args.gains, args.samples, paper, args.workers)
        write_text_atomic(out / "orderings.md", text)
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
