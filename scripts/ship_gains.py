"""Make a world's shipped gains file from its two tunes (the PID's and the ADRC's).

    ssmm-pin tune --controller pid --gains hand-tuned --out runs/tune-pid-pinocchio
    ssmm-pin tune --controller adrc --gains hand-tuned --out runs/tune-adrc-pinocchio
    python scripts/ship_gains.py runs/tune-pid-pinocchio runs/tune-adrc-pinocchio

writes ssmm_pin/scenarios/gains/tuned-<world>.toml: the [pid] and [adrc] tables, and each tune's
record as [tune_pid] / [tune_adrc] (how the gains were found; not read by the loader). Refuses
tunes of different worlds or training sets, and (unless --accept-unconverged) a tune whose ±20 %
check found a neighbour better by more than 2 %.
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import tomli_w

from ssmm_pin.experiments.scenario import scenario_dir
from ssmm_pin.files import write_text_atomic


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "folders", nargs="+", help="the tune folders (ssmm-pin tune --out): pid, adrc, optionally offset_free"
    )
    ap.add_argument("--out", default=None, help="default: the package's tuned-<world>.toml")
    ap.add_argument(
        "--accept-unconverged",
        action="store_true",
        help="ship a tune whose ±20 %% check found a better neighbour (its record says by how much)",
    )
    args = ap.parse_args()
    tables, records = {}, {}
    for folder in args.folders:
        data = tomllib.loads((Path(folder) / "gains.toml").read_text())
        record = data["tune"]
        controller = record["controller"]
        tables[controller], records[f"tune_{controller}"] = data[controller], record
        if record["worst_neighbour_change"] <= -0.02 and not args.accept_unconverged:
            raise SystemExit(f"{folder}: a ±20 % neighbour is better by {-record['worst_neighbour_change']:.1%}")
    if not {"pid", "adrc"} <= set(tables) <= {"pid", "adrc", "offset_free"} or len(tables) != len(args.folders):
        raise SystemExit(f"need one pid, one adrc and at most one offset_free tune, got {sorted(tables)}")
    worlds = {r["world"] for r in records.values()}

    def conditions(training: dict) -> str:  # what the runs are, less the gains each tune started from
        sets = [o for o in training["overrides"] if o.split(".")[0] not in ("pid", "adrc", "offset_free")]
        return tomli_w.dumps({**training, "overrides": sets})

    trainings = {conditions(r["training"]) for r in records.values()}
    if len(worlds) != 1 or len(trainings) != 1:
        raise SystemExit(f"the tunes differ in world ({sorted(worlds)}) or training set")
    world = worlds.pop()
    t = next(iter(records.values()))["training"]
    out = Path(args.out) if args.out else scenario_dir() / "gains" / f"tuned-{world}.toml"
    budgets = ", ".join(
        f"{c}: {records[f'tune_{c}']['evaluations']} of a budget of {records[f'tune_{c}']['budget']}" for c in tables
    )
    head = (
        f"# The gains a scenario on the {world} world starts from (its [pid] / [adrc] tables, --gains and --set go\n"
        f"# over them): `ssmm-pin tune` of each controller on the same {t['n']} random training conditions of\n"
        f"# {t['duration']:g} s ({', '.join(t['scenarios'])} path kinds); evaluations {budgets};\n"
        "# [tune_*] say how (scripts/ship_gains.py).\n"
    )
    write_text_atomic(out, head + tomli_w.dumps({**tables, **records}))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
