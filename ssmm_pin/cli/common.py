"""What the commands share: the scenario and output folder of the arguments, the exit status of
failed runs, the help of ``--gains``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ssmm_pin.scenarios.scenario import Scenario

from ssmm_pin.errors import EXIT_RUN_FAILED

ARM_HELP = "mount another arm: an example-robot-data name (z1, panda, ur5, ...) or a fixed-base arm URDF"
CONTROLLER_HELP = (
    "pid, nmpc, rnmpc, ofnmpc, an installed controller (see `ssmm-pin info`) or your own as module:factory"
)
GAINS_HELP = "a gains file ([pid] / [adrc] tables, e.g. from `ssmm-pin tune`) over the scenario's (repeatable)"


def scenario_of(args: argparse.Namespace) -> Scenario:
    """The scenario of ``args.scenario`` with its ``--set`` and ``--gains``, cut to ``--duration``."""
    from ssmm_pin.scenarios import load_scenario

    scen = load_scenario(args.scenario, args.set or [], gains=args.gains or [])
    return scen.with_duration(args.duration) if args.duration is not None else scen


#: The help of ``--overwrite``.
OVERWRITE_HELP = (
    "replace an earlier output of ssmm-pin at --out (without it, the new one goes to the next free "
    "OUT.1, OUT.2, ...); a folder of other files is never touched"
)


def add_out(p: argparse.ArgumentParser, help: str) -> None:
    """``--out`` and ``--overwrite``."""
    p.add_argument("--out", default=None, help=help)
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)


def out_folder(args: argparse.Namespace, default: str, kind: str, resume=None) -> Path:
    """``--out``, or ``runs/<default>``, as :func:`~ssmm_pin.files.output_folder` resolves it for
    an output of ``kind`` (checked before any work: a user's files are never replaced)."""
    from ssmm_pin.files import output_folder

    asked = Path(args.out) if args.out else Path("runs") / default
    return output_folder(asked, kind, overwrite=args.overwrite, resume=resume)


def gains_and_sets(args: argparse.Namespace) -> tuple[str, ...]:
    """The ``KEY=VALUE`` overrides of ``--gains`` files, then of ``--set`` (which win)."""
    from ssmm_pin.scenarios.scenario import gains_overrides

    return tuple(o for g in args.gains or [] for o in gains_overrides(g)) + tuple(args.set or [])


def failed_runs(results: dict) -> int:
    """0 when every run is "ok"; else each failure's reason on stderr and :data:`EXIT_RUN_FAILED`."""
    failed = {n: r.metrics for n, r in results.items() if r.metrics.get("status", "ok") != "ok"}
    for name, m in failed.items():
        print(f"ssmm-pin: run failed: {name} on {m['scenario']}: {m['status_reason']}", file=sys.stderr)
    return EXIT_RUN_FAILED if failed else 0
