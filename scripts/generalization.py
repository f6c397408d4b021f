"""The held-out generalisation table of one world: every controller on random conditions of the
held-out split (seeds disjoint from the tuner's training ones), with the world's shipped gains.

    python scripts/generalization.py --out runs/heldout-pinocchio
    python scripts/generalization.py --engine mujoco --out runs/heldout-mujoco

Writes results.csv (one row per run; a run started again into the same folder resumes),
summary.json, table.md, heldout_pairs.png (each controller against --reference, one dot per condition)
and heldout_box.png; prints the table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ssmm_pin.studies.generalization import HeldOut, evaluate, table_markdown


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--engine", choices=["pinocchio", "mujoco"], default="pinocchio")
    ap.add_argument("--n", type=int, default=50, help="held-out conditions")
    ap.add_argument("--start", type=int, default=0, help="index of the first held-out seed")
    ap.add_argument("--duration", type=float, default=60.0, help="run length [s]")
    ap.add_argument("--controller", action="append", help="repeatable (default: pid, nmpc, rnmpc)")
    ap.add_argument("--gains", action="append", default=[], help="gains files over the world's shipped ones")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override of every run")
    ap.add_argument("--reference", default="pid", help="the controller the win rates and dots are against")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    spec = HeldOut(
        n=args.n,
        duration=args.duration,
        start=args.start,
        controllers=tuple(args.controller or ("pid", "nmpc", "rnmpc")),
        overrides=(f"plant.engine={args.engine}", *args.set),
        gains=tuple(args.gains),
    )
    out = Path(args.out or f"runs/heldout-{args.engine}")
    summary = evaluate(spec, out, workers=args.workers, reference=args.reference)
    print(table_markdown(summary))
    print(f"folder: {out} (results.csv, summary.json, heldout_pairs.png, heldout_box.png)")


if __name__ == "__main__":
    main()
