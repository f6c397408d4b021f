"""Every arm that ``ssmm-pin arms`` calls mountable, run: 5 s of circle-disturbance with the NMPC
and the R-NMPC each, one row per arm and controller: the controller's build time (generating and
compiling its code; near 0 when the cache has it), the step's wall time (median, p95), failed
solves, the run's status, the base's and the arm's RMS tracking errors, and where the arm square
was: the shipped one, or (for an arm whose workspace misses it) the same square where the arm
reaches it (:func:`~ssmm_pin.reference.arm.reachable_center`, as the error message suggests).

Slow (every arm's NMPC is compiled once, up to a minute or two each on a shared machine): run it
with ``nice``; ``--arms`` checks some only. The table goes to stdout and to ``<out>/check_arms.md``
(and ``check_arms.csv``), written as each row finishes.

    nice -n 10 python scripts/check_arms.py [--out runs/check_arms] [--duration 5] [--arms z1,panda]
        [--controllers nmpc,rnmpc] [--interpreted]
"""

from __future__ import annotations

import argparse
import csv
import time
import warnings
from pathlib import Path

import numpy as np

from ssmm_pin import load_robot
from ssmm_pin.closed_loop import run
from ssmm_pin.control import make_controller
from ssmm_pin.errors import RunFailedWarning, SsmmError, UnreachableTargetError
from ssmm_pin.files import write_text_atomic
from ssmm_pin.model.arms import registry_arms
from ssmm_pin.scenarios import load_scenario

COLUMNS = (
    "arm",
    "DoF",
    "controller",
    "build [s]",
    "median [ms]",
    "p95 [ms]",
    "failures",
    "steps",
    "status",
    "RMS base [m]",
    "RMS arm [rad]",
    "arm square centre [m]",
)


def check(arm: str, controller: str, duration: float, sets: tuple[str, ...] = (), codegen: bool = True) -> dict:
    """One row: ``controller`` with ``arm`` on circle-disturbance for ``duration`` [s] (scenario
    overrides ``sets``, as ``--set``; ``codegen``: compiled, else CasADi's VM)."""
    robot = load_robot(arm=arm)
    scen = load_scenario("circle-disturbance", list(sets)).with_duration(duration)
    centre = "shipped"
    try:
        reference = scen.build_reference(robot)
    except UnreachableTargetError as exc:
        # An arm whose workspace misses the shipped square (the TALOS arm reaches sideways) runs
        # the same square where it reaches it, as the error message tells a user to.
        if exc.center is None:
            raise
        centre = str(list(exc.center))
        scen = load_scenario("circle-disturbance", [*sets, f"arm.center={centre}"]).with_duration(duration)
        reference = scen.build_reference(robot)
    start = time.perf_counter()
    options = (scen.nmpc_options(controller) if controller != "pid" else {}) | {"codegen": codegen}
    ctrl = make_controller(controller, robot, scen.timing.control_period, pid=scen.pid, adrc=scen.adrc, **options)
    ctrl.wait_for_build()  # the step times are the compiled code's
    build = time.perf_counter() - start
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RunFailedWarning)  # the row says it
        res = run(scen, ctrl, robot, reference=reference, progress=False)
    m = res.metrics
    arm_err = res["ref_arm"] - res["arm"]
    return {
        "arm": arm,
        "DoF": robot.n_arm,
        "controller": controller,
        "build [s]": f"{build:.1f}",
        "median [ms]": f"{m['solve_time_ms_median']:.2f}",
        "p95 [ms]": f"{m['solve_time_ms_p95']:.2f}",
        "failures": m["solver_failures"],
        "steps": m["steps"],
        "status": m["status"] if m["status"] == "ok" else f"failed: {m['status_reason']}",
        "RMS base [m]": f"{m['rms_position_error_b']:.3f}",
        "RMS arm [rad]": f"{float(np.sqrt(np.mean(arm_err**2))):.4f}",
        "arm square centre [m]": centre,
    }


def markdown(rows: list[dict]) -> str:
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(str(r[c]) for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="runs/check_arms", help="folder of check_arms.md and check_arms.csv")
    ap.add_argument("--duration", type=float, default=5.0, help="run length [s]")
    ap.add_argument("--arms", default=None, help="comma-separated names (default: every mountable arm)")
    ap.add_argument("--controllers", default="nmpc,rnmpc")
    ap.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override (as ssmm-pin run --set)"
    )
    ap.add_argument("--interpreted", action="store_true", help="CasADi's VM instead of compiled code (no compile)")
    args = ap.parse_args(argv)
    mountable = [n for n, i in registry_arms().items() if i.mountable]
    arms = args.arms.split(",") if args.arms else mountable
    out = Path(args.out)
    rows: list[dict] = []
    print("| " + " | ".join(COLUMNS) + " |", flush=True)
    for arm in arms:
        for controller in args.controllers.split(","):
            try:
                row = check(arm, controller, args.duration, tuple(args.set), codegen=not args.interpreted)
            except SsmmError as exc:
                row = {c: "-" for c in COLUMNS} | {"arm": arm, "controller": controller, "status": f"error: {exc}"}
            rows.append(row)
            print("| " + " | ".join(str(row[c]) for c in COLUMNS) + " |", flush=True)
            write_text_atomic(out / "check_arms.md", markdown(rows))
            tmp = out / ".check_arms.csv.tmp"
            with tmp.open("w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=COLUMNS)
                w.writeheader()
                w.writerows(rows)
            tmp.replace(out / "check_arms.csv")
    bad = [r for r in rows if r["status"] != "ok" or r["failures"] not in (0, "0")]
    print(f"{len(rows)} runs, {len(bad)} with failed solves or a failed status; table: {out / 'check_arms.md'}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
