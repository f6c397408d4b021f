"""A results file from a REPORT.md that ``scripts/reproduce_paper.py`` wrote without
``--results``: its metrics tables read back as data, in the schema ``--results`` writes.

    python scripts/report_to_results.py runs/paper-tuned/REPORT.md \
        --command "python scripts/reproduce_paper.py --no-converged --set model.file=pinocchio --out runs/paper-tuned" \
        --out docs/results/paper-tuned-pinocchio.json

The figures are the report's (4 significant digits). The report does not say where or at which
commit it ran: the file's ``commit`` and ``date`` are those of the commit that added the report
(``git log``), its ``machine`` is ``null``, and ``source`` names the report. A run of
``reproduce_paper.py --results`` replaces such a file with one that records all of it.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

from ssmm_pin.files import write_text_atomic

ROOT = Path(__file__).resolve().parents[1]
SECTION = re.compile(r"^# (?P<name>[\w-]+) \((?P<duration>[\d.]+) s\)$", re.MULTILINE)
WORLD = re.compile(r"^World: (?P<world>our plant|MuJoCo)[^.]*\.(?: Overrides: `(?P<sets>[^`]*)`\.)?", re.MULTILINE)


def _number(cell: str) -> float:
    """A metric cell: its first number (``4.52e+04 (103 %)`` is 45200)."""
    return float(cell.split()[0])


def parse(text: str) -> dict:
    """The world and, per test, each controller's metrics and the holding effort of a REPORT.md.

    Raises:
        SystemExit: the text has no world line or no test section.
    """
    world = WORLD.search(text)
    heads = list(SECTION.finditer(text))
    if world is None or not heads:
        raise SystemExit("not a REPORT.md of scripts/reproduce_paper.py: no 'World:' line or no '# test (N s)' section")
    tests: dict = {}
    for head, nxt in zip(heads, [*heads[1:], None]):
        body = text[head.end() : nxt.start() if nxt else len(text)]
        rows = [
            [c.strip() for c in line.strip().strip("|").split("|")]
            for line in body.splitlines()
            if line.startswith("|")
        ]
        header = next(r for r in rows if r[0] == "metric")
        names = header[1:]
        metrics: dict = {n: {} for n in names}
        holding: dict = {}
        for row in rows:
            if row[0] in ("metric", "change", "---") or row[0].startswith("---") or row[0].startswith("C_zeta_b:"):
                continue
            if len(row) != len(header):
                continue
            m = re.fullmatch(r"(\w+) holding the reference \(any controller\)", row[0])
            if m:
                holding[m.group(1)] = _number(row[1])
                continue
            for n, cell in zip(names, row[1:]):
                metrics[n][row[0]] = _number(cell)
        tests[head["name"]] = {"duration": float(head["duration"]), "metrics": metrics, "holding": holding}
    engine = "pinocchio" if world["world"] == "our plant" else "mujoco"
    sets = world["sets"].split() if world["sets"] else []
    return {"world": {"engine": engine, "overrides": sets, "gains": []}, "tests": tests}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("report", type=Path)
    ap.add_argument("--command", required=True, help="the reproduce_paper.py command that wrote the report")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    data = parse(args.report.read_text())
    log = subprocess.run(
        ["git", "-C", str(ROOT), "log", "--diff-filter=A", "--format=%h %cI", "--", str(args.report.resolve())],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    commit, date = (log[-2], log[-1]) if log else ("unknown", "unknown")
    record = {
        "command": args.command,
        "date": date,
        "machine": None,
        "commit": commit,
        "source": f"{args.report.resolve().relative_to(ROOT)} (the commit that added it; the run's own commit and machine are not recorded)",
        **data,
    }
    write_text_atomic(args.out, json.dumps(record, indent=2) + "\n")
    print(f"wrote {args.out}: {len(data['tests'])} tests")
    return 0


if __name__ == "__main__":
    sys.exit(main())
