"""The held-out generalisation table of one world: every controller on random conditions of the
held-out split (seeds disjoint from the tuner's training ones), with the world's shipped gains.

    python scripts/generalization.py --out runs/heldout-pinocchio
    python scripts/generalization.py --engine mujoco --out runs/heldout-mujoco

Writes results.csv (one row per run; a run started again into the same folder resumes),
summary.json, table.md, heldout_pairs.png (each controller against --reference, one dot per condition)
and heldout_box.png; prints the table. ``--results PATH`` also writes the results file the
manual's held-out tables are generated from (``docs/results/verdict-<world>.json``: the command,
date, machine and commit, the spec, the summary and where each MPC's weights came from;
``python scripts/gen_tables.py`` then rewrites the tables).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ssmm_pin.files import provenance, write_results
from ssmm_pin.studies.generalization import HeldOut, evaluate, table_markdown


def weights_sources(spec: HeldOut) -> dict[str, str]:
    """Where each MPC of ``spec`` took its NMPC weights from (a gains file's, or Table 2's), as
    its runs' metadata says it."""
    from ssmm_pin.control import MPCS
    from ssmm_pin.scenarios import load_scenario

    scen = load_scenario(spec.scenarios[0], list(spec.overrides), gains=list(spec.gains))
    return {c: scen.weights_source(c) for c in spec.controllers if c in MPCS}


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
    ap.add_argument("--results", metavar="PATH", help="also write the results file (docs/results/verdict-*.json)")
    ap.add_argument("--note", default="", help="a line the results file keeps (what differs about this run)")
    args = ap.parse_args()
    started = provenance()  # what a results file records: how the measurement began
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
    if args.results:
        data = {"spec": {**spec.__dict__}, "summary": summary, "weights": weights_sources(spec)}
        write_results(args.results, {**({"note": args.note} if args.note else {}), **data}, started)
        print(f"results: {args.results} (the docs' tables: python scripts/gen_tables.py)")
    print(f"folder: {out} (results.csv, summary.json, heldout_pairs.png, heldout_box.png)")


if __name__ == "__main__":
    main()
