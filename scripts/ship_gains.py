"""Make a world's shipped gains file from its tunes (the PID's, the ADRC's, the observer's, each
MPC's weights).

    ssmm-pin tune --controller pid --gains hand-tuned --out runs/tune-pid-pinocchio
    ssmm-pin tune --controller adrc --gains hand-tuned --out runs/tune-adrc-pinocchio
    python scripts/ship_gains.py runs/tune-pid-pinocchio runs/tune-adrc-pinocchio
    ssmm-pin tune --controller rnmpc --out runs/tune-rnmpc-pinocchio
    python scripts/ship_gains.py --add runs/tune-rnmpc-pinocchio

writes ssmm_pin/scenarios/gains/tuned-<world>.toml: the tuned tables ([pid], [adrc],
[offset_free], [weights.nmpc]...), and each tune's record as [tune_<controller>] (how the gains
were found; not read by the loader). With --add, the tunes go over the world's file as it is (its
other tables and records kept). A later tune's table replaces an earlier one's (e.g. the R-NMPC's
tune, which tunes the ADRC's gains with its weights, replaces the ADRC's own tune): the record of
a tune none of whose tables is left is dropped, so that each table says which tune made it.
Refuses tunes of different worlds or training sets (an MPC's model.file is no part of the
training set: the record keeps it), and (unless --accept-unconverged) a tune
whose ±20 % check found a neighbour better by more than 2 %.
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import tomli_w

from ssmm_pin.files import write_text_atomic
from ssmm_pin.scenarios.gains import GAIN_SECTIONS, merged_table
from ssmm_pin.scenarios.scenario import scenario_dir
from ssmm_pin.studies.tuning.knobs import sections, tunable


def tuned_sections(controller: str) -> set[str]:
    """The gains file's tables a tune of ``controller`` writes (``weights.rnmpc``, ``adrc``...)."""
    return set(sections(tunable(controller)))


def table_of(data: dict, section: str) -> dict | None:
    """The table at the dotted ``section`` of ``data``, or None."""
    node = data
    for part in section.split("."):
        node = node.get(part) if isinstance(node, dict) else None
    return node


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", nargs="+", help="the tune folders (ssmm-pin tune --out)")
    ap.add_argument("--out", default=None, help="default: the package's tuned-<world>.toml")
    ap.add_argument("--add", action="store_true", help="put the tunes over the world's file as it is")
    ap.add_argument(
        "--accept-unconverged",
        action="store_true",
        help="ship a tune whose ±20 %% check found a better neighbour (its record says by how much)",
    )
    args = ap.parse_args(argv)
    tables: dict = {}
    records: dict = {}
    new = []
    for folder in args.folders:
        data = tomllib.loads((Path(folder) / "gains.toml").read_text())
        record = data["tune"]
        controller = record["controller"]
        if record["worst_neighbour_change"] <= -0.02 and not args.accept_unconverged:
            raise SystemExit(f"{folder}: a ±20 % neighbour is better by {-record['worst_neighbour_change']:.1%}")
        new.append((controller, {k: data[k] for k in GAIN_SECTIONS if k in data}, record))
    worlds = {r["world"] for _, _, r in new}
    if len(worlds) != 1:
        raise SystemExit(f"the tunes differ in world ({sorted(worlds)})")
    world = worlds.pop()
    out = Path(args.out) if args.out else scenario_dir() / "gains" / f"tuned-{world}.toml"
    if args.add:
        old = tomllib.loads(out.read_text())
        tables = {k: old[k] for k in GAIN_SECTIONS if k in old}
        records = {k: v for k, v in old.items() if k.startswith("tune_")}
    elif not {"pid", "adrc"} <= {c for c, _, _ in new}:
        raise SystemExit(f"need a pid and an adrc tune (or --add), got {sorted(c for c, _, _ in new)}")
    if len({c for c, _, _ in new}) != len(new):
        raise SystemExit("give one tune per controller")
    for controller, tuned, record in new:
        for name in list(records):  # an earlier tune whose every table this one replaces goes
            earlier = tuned_sections(records[name]["controller"])
            if name != f"tune_{controller}" and earlier <= tuned_sections(controller):
                print(f"dropping {name}: the {controller} tune replaces its tables {sorted(earlier)}")
                del records[name]
        tables = merged_table(tables, tuned)
        records[f"tune_{controller}"] = record

    def conditions(training: dict) -> str:  # what the runs are, less the gains each tune started from
        # and the model an MPC predicted with (model.file: the controller's, not the conditions')
        sets = [o for o in training["overrides"] if o.split(".")[0] not in (*GAIN_SECTIONS, "model")]
        return tomli_w.dumps({**training, "overrides": sets})

    if len({conditions(r["training"]) for r in records.values()}) != 1:
        raise SystemExit("the tunes differ in training set")
    for name, record in records.items():
        missing = [s for s in tuned_sections(record["controller"]) if table_of(tables, s) is None]
        if missing:
            raise SystemExit(f"{name}: its tables {missing} are not in the file")
    t = next(iter(records.values()))["training"]
    budgets = ", ".join(f"{r['controller']}: {r['evaluations']} of a budget of {r['budget']}" for r in records.values())
    head = (
        f"# The gains a scenario on the {world} world starts from (its [pid], [adrc], [offset_free] and [weights]\n"
        f"# tables; --gains and --set go over them): `ssmm-pin tune` of each controller on the same {t['n']} random\n"
        f"# training conditions of {t['duration']:g} s ({', '.join(t['scenarios'])} path kinds); evaluations\n"
        f"# {budgets}; [tune_*] say how (scripts/ship_gains.py).\n"
    )
    write_text_atomic(out, head + tomli_w.dumps({**tables, **records}))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
