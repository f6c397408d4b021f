"""What the commands share: the scenario and output folder of the arguments, the exit status of
failed runs, the help of ``--gains``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ssmm_pin.experiments.scenario import Scenario

from ssmm_pin.errors import EXIT_RUN_FAILED

ARM_HELP = "mount another arm: an example-robot-data name (z1, panda, ur5, ...) or a fixed-base arm URDF"
GAINS_HELP = "a gains file ([pid] / [adrc] tables, e.g. from `ssmm-pin tune`) over the scenario's (repeatable)"


def scenario_of(args: argparse.Namespace) -> Scenario:
    """The scenario of ``args.scenario`` with its ``--set`` and ``--gains``, cut to ``--duration``."""
    from ssmm_pin.experiments import load_scenario

    scen = load_scenario(args.scenario, args.set or [], gains=args.gains or [])
    return scen.with_duration(args.duration) if args.duration is not None else scen


def out_folder(args: argparse.Namespace, default: str) -> Path:
    """``--out``, or ``runs/<default>``."""
    return Path(args.out) if args.out else Path("runs") / default


def gains_and_sets(args: argparse.Namespace) -> tuple[str, ...]:
    """The ``KEY=VALUE`` overrides of ``--gains`` files, then of ``--set`` (which win)."""
    from ssmm_pin.experiments.scenario import gains_overrides

    return tuple(o for g in args.gains or [] for o in gains_overrides(g)) + tuple(args.set or [])


def failed_runs(results: dict) -> int:
    """0 when every run is "ok"; else each failure's reason on stderr and :data:`EXIT_RUN_FAILED`."""
    failed = {n: r.metrics for n, r in results.items() if r.metrics.get("status", "ok") != "ok"}
    for name, m in failed.items():
        print(f"ssmm-pin: run failed: {name} on {m['scenario']}: {m['status_reason']}", file=sys.stderr)
    return EXIT_RUN_FAILED if failed else 0
