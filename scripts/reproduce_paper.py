"""Reproduce the paper's tests: the five shipped scenarios (sec. 6.2 and 6.3) at full length with
PID, NMPC, R-NMPC and the offset-free NMPC (``ofnmpc``, an input-disturbance estimate inside the
prediction, where the R-NMPC adds the ADRC outside it); writes one comparison folder per test and REPORT.md with our improvement
percentages next to the paper's.

    python scripts/reproduce_paper.py [--out runs/paper] [--duration S] [--tests a,b,...] [--workers 2]
                                      [--gains FILE ...] [--engine pinocchio|mujoco]
                                      [--set KEY=VALUE ...]

``--engine mujoco`` runs every test in the MuJoCo world (``plant.engine=mujoco``: real wheels on a
free-floating base) instead of our plant; the controllers are the same.

``--set KEY=VALUE`` overrides every test's scenario, e.g. ``--set control.passivity=error`` (the
NMPC's and R-NMPC's passivity mode).

The baselines run with the shipped (tuned) gains, or those of ``--gains`` files (``ssmm-pin tune``).

The tests run in ``--workers`` processes (one test per process at a time; the per-run progress
bars are off then, a bar over tests remains). Unless ``--no-converged``, each test also runs NMPC
and R-NMPC with the OCP solved to convergence (``control.solver=sqp``, folders ``nmpc-sqp``,
``rnmpc-sqp``) and REPORT.md checks the default real-time iteration against it: C_zeta_b within
10 %, the mean |du| per step of every input at most 1.5x the converged one's + 0.05 (N m or N),
no failed solve.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ssmm_pin import load_robot
from ssmm_pin.closed_loop.metrics import input_variation
from ssmm_pin.files import write_text_atomic
from ssmm_pin.scenarios import available_scenarios, load_scenario
from ssmm_pin.scenarios.scenario import ENGINES
from ssmm_pin.studies.compare import compare, run_one

#: Acceptance of the default NMPC against the converged OCP: C_zeta_b within this
#: fraction, input variation at most ``DU_FACTOR`` x the converged one's + ``DU_SLACK`` [N m or N].
CZB_TOLERANCE, DU_FACTOR, DU_SLACK = 0.10, 1.5, 0.05


def converged_check(results: dict, converged: dict) -> tuple[list[str], bool]:
    """Markdown rows comparing each default controller with its converged-OCP run, and whether
    every row passes."""
    rows, ok_all = [], True
    for name, conv in converged.items():
        res = results[name]
        czb, czb_c = res.metrics["C_zeta_b"], conv.metrics["C_zeta_b"]
        du, du_c = input_variation(res["u"]), input_variation(conv["u"])
        limit = DU_FACTOR * du_c + DU_SLACK
        ok = (
            abs(czb - czb_c) <= CZB_TOLERANCE * czb_c
            and bool(np.all(du <= limit))
            and res.metrics["solver_failures"] == 0
        )
        ok_all &= ok
        worst = int(np.argmax(du / limit))
        rows.append(
            f"| {name} | {czb:.4g} | {czb_c:.4g} | {100 * (czb - czb_c) / czb_c:+.1f} % | "
            f"{du[0]:.3f} / {du_c[0]:.3f} | {du[1]:.3f} / {du_c[1]:.3f} | {np.max(du[2:]):.4f} / {np.max(du_c[2:]):.4f} | "
            f"{du[worst] / limit[worst]:.2f} | {res.metrics['solver_failures']} / {conv.metrics['solver_failures']} | "
            f"{res.metrics['solve_time_ms_median']:.2f} / {res.metrics['solve_time_ms_p95']:.2f} | {'yes' if ok else '**no**'} |"
        )
    return rows, ok_all


CHECK_HEADER = [
    "| controller | C_zeta_b | converged | change | mean abs d tau_b [N m] (default / converged) | d F_b [N] | "
    "d tau_arm, worst joint [N m] | worst du / limit | failures (default / conv.) | step median / p95 [ms] | pass |",
    "|---|---|---|---|---|---|---|---|---|---|---|",
]


def _one_test(
    name: str,
    out: str,
    duration: float | None,
    progress: bool,
    converged: bool = True,
    gains: tuple[str, ...] = (),
    engine: str = "pinocchio",
    sets: tuple[str, ...] = (),
) -> tuple[str, str, float]:
    """Run the four controllers on one test (and NMPC, R-NMPC with the converged OCP) in the
    world ``engine``; returns (name, report section, wall time [s])."""
    robot = load_robot()
    world = [f"plant.engine={engine}", *sets]
    scen = load_scenario(name, world, gains=gains)
    if duration:
        scen = scen.with_duration(duration)
    t0 = time.perf_counter()
    folder = Path(out) / name
    results = compare(scen, robot, folder, progress=progress)
    section = (folder / "report.md").read_text()
    if converged:
        conv_scen = load_scenario(name, [*world, "control.solver=sqp"], gains=gains)
        if duration:
            conv_scen = conv_scen.with_duration(duration)
        conv = {n: run_one(conv_scen, n, robot, folder / f"{n}-sqp", progress=progress) for n in ("nmpc", "rnmpc")}
        rows, ok = converged_check(results, conv)
        section += (
            "\nDefault (RTI) against the OCP solved to convergence (`control.solver=sqp`): "
            + ("every criterion holds." if ok else "**a criterion fails.**")
            + "\n\n"
            + "\n".join(CHECK_HEADER + rows)
            + "\n\n"
        )
    wall = time.perf_counter() - t0
    return name, section + f"wall time: {wall:.1f} s; figures: `{name}/tracking.png`, `{name}/indices.png`\n", wall


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="runs/paper")
    ap.add_argument("--duration", type=float, default=None, help="shorten every test (default: full length)")
    ap.add_argument("--tests", default=",".join(available_scenarios()))
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2; 1 = in this process)")
    ap.add_argument(
        "--gains",
        action="append",
        default=[],
        metavar="FILE",
        help="gains file(s) of the baselines (default: the shipped tuned gains)",
    )
    ap.add_argument(
        "--no-converged",
        dest="converged",
        action="store_false",
        help="skip the NMPC/R-NMPC runs with the OCP solved to convergence",
    )
    ap.add_argument(
        "--engine",
        choices=ENGINES,
        default="pinocchio",
        help="the world the tests run in (default: our plant; mujoco: MuJoCo with real wheels)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override of every test, e.g. control.passivity=error",
    )
    return ap


def _run_tests(args, names: list[str], out: Path) -> dict[str, str]:
    """Each test's report section: in this process (``--workers 1``) or on a process pool."""
    sections: dict[str, str] = {}
    common = (args.converged, tuple(args.gains), args.engine, tuple(args.set))
    if args.workers == 1:
        for name in names:
            _, sections[name], wall = _one_test(name, str(out), args.duration, True, *common)
            print(f"{name}: done in {wall:.1f} s", flush=True)
        return sections
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        jobs = [pool.submit(_one_test, n, str(out), args.duration, False, *common) for n in names]
        for job in tqdm(as_completed(jobs), total=len(jobs), desc="tests", unit="test"):
            name, sections[name], wall = job.result()
            tqdm.write(f"{name}: done in {wall:.1f} s")
    return sections


def main(argv=None) -> int:
    ap = _parser()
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
    sections = _run_tests(args, names, out)
    world = "our plant (Pinocchio)" if args.engine == "pinocchio" else "MuJoCo (real wheels, free-floating base)"
    sets = f" Overrides: `{' '.join(args.set)}`." if args.set else ""
    text = ["# Reproduction of the paper's tests", "", f"World: {world}.{sets}", ""] + [sections[n] for n in names]
    text.append(f"Total wall time: {time.perf_counter() - start:.1f} s ({args.workers} worker(s))")
    write_text_atomic(out / "REPORT.md", "\n".join(text))
    print((out / "REPORT.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
