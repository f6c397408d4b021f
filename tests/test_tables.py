"""Every results table of the README and the manual is generated from a results file, and no
figure in a user page's prose is without a source.

The rule (``scripts/gen_tables.py``, :func:`unsourced_figures`): in the user pages (README,
index, getting-started, results, concepts, how-to, reference), outside code blocks, inline code,
link targets and the generated regions (``<!-- table:NAME -->`` ... ``<!-- /table -->``, and the
key reference's markers), a *figure* is a number with a decimal point (``0.048``) or a number
with a unit (``60 s``, ``2–11×``, ``22 %``, ``1.2 rad/s``). A figure has a source when each of
its numbers is a constant, a number literal of the package's code, its scenarios or the URDF
(the paper's parameters and percentages, the defaults, the search boxes; not the tuned or
identified gains files), or when it is in the short allow-list ``ALLOWED`` with its reason.
Everything measured (a time, a share, a ratio, an index) goes in a generated table, and the
prose cites that table instead of copying its numbers. A hand-typed results table in a user page
is caught by the same rule, as its cells are figures.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def gen():
    spec = importlib.util.spec_from_file_location("gen_tables", ROOT / "scripts" / "gen_tables.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["gen_tables"] = module
    spec.loader.exec_module(module)
    return module


def test_every_generated_table_is_current(gen):
    """A page whose table differs from what ``python scripts/gen_tables.py`` writes fails here."""
    pages = gen.generated()
    assert pages, "no page holds a generated table"
    stale = [str(p.relative_to(ROOT)) for p, text in pages.items() if p.read_text() != text]
    assert not stale, f"out of date: {stale}; run python scripts/gen_tables.py"


def test_no_figure_in_a_user_page_is_without_a_source(gen):
    bad = [
        f"{p.relative_to(ROOT)}:{i}: {fig}" for p in gen.user_pages() for i, fig in gen.unsourced_figures(p.read_text())
    ]
    assert not bad, "figures without a source (put them in a generated table and cite it):\n" + "\n".join(bad)


def test_every_page_is_a_user_page_or_named_outside_the_rule(gen):
    """A new page of the manual falls under the figure rule unless it is named, with a reason,
    in ``OUTSIDE_THE_RULE``."""
    outside = {p for pattern in gen.OUTSIDE_THE_RULE for p in ROOT.glob(pattern)}
    users = set(gen.user_pages())
    assert not outside & users
    unclassified = [str(p.relative_to(ROOT)) for p in gen.pages() if p not in users | outside]
    assert not unclassified, f"pages in neither USER_PAGES nor OUTSIDE_THE_RULE: {unclassified}"


def test_the_readme_and_the_index_open_with_the_generated_verdict(gen):
    for page in ("README.md", "docs/index.md"):
        text = (ROOT / page).read_text()
        head = text[: text.index("<!-- /table -->", text.index("<!-- table:paper-claims -->"))]
        assert "<!-- table:verdict -->" in head and "passivity row" in head, page
        # the opening: before the first code block (the install, the manual's contents)
        assert text.index("<!-- table:paper-claims -->") < text.index("```"), f"{page}: the verdict is not the opening"


def test_a_hand_typed_figure_and_a_stale_table_are_caught(gen):
    planted = "Intro.\n\n| test | C_zeta_b |\n|---|---|\n| circle | 0.0123 |\n\nIt took 17.25 ms.\n"
    assert [f for _, f in gen.unsourced_figures(planted)] == ["0.0123", "17.25 ms"]
    # inside a generated region, in code, or a constant of the code, a number is no finding
    fine = (
        "<!-- table:verdict -->\n| a | 0.0123 |\n<!-- /table -->\n`0.0123` and ```\n```\nTable 2's q_u 0.1, 9.8062 m.\n"
    )
    assert gen.unsourced_figures(fine) == []
    page = (ROOT / "README.md").read_text()
    start = page.index("<!-- table:verdict-table -->\n") + len("<!-- table:verdict-table -->\n")
    edited = page[:start] + "| our plant | PID | 0.001 |\n" + page[start:]
    assert gen.render(edited) == page  # the generator puts the data's table back
    with pytest.raises(SystemExit, match="names no table"):
        gen.render("<!-- table:nonesuch -->\n<!-- /table -->\n")


def test_the_verdict_reads_whatever_rows_the_files_have(gen, tmp_path, monkeypatch):
    """A results file with another controller row: the table shows it, and when it tracks best
    the verdict's sentence names it, with its win count."""
    for name in ("verdict-pinocchio.json", "verdict-mujoco.json"):
        shutil.copy(gen.RESULTS / name, tmp_path / name)
    data = json.loads((tmp_path / "verdict-pinocchio.json").read_text())
    best = dict(data["summary"]["controllers"]["nmpc"], median_C_zeta_b=0.001, worst_C_zeta_b=0.002)
    data["summary"]["controllers"]["nmpc-nominal"] = best
    data["summary"]["nmpc-nominal_beats_pid"] = {"wins": 49, "of": 50, "share": 0.98}
    (tmp_path / "verdict-pinocchio.json").write_text(json.dumps(data))
    monkeypatch.setattr(gen, "RESULTS", tmp_path)
    table, lines = gen.verdict_table(), gen.verdict_lines()
    assert "| our plant | **nmpc-nominal (" in table
    ours = next(line for line in lines.splitlines() if "Our plant" in line)
    assert "nmpc-nominal" in ours and "0.00100" in ours and "49 of 50" in ours
    assert "smallest worst case" not in ours  # the best median is also the best worst case
    mujoco = next(line for line in lines.splitlines() if "MuJoCo" in line)
    assert "nmpc-nominal" not in mujoco
    # a file of other conditions (fewer, shorter runs) is shown, labelled, and not compared
    short = json.loads((tmp_path / "verdict-pinocchio.json").read_text())
    short["spec"] = {**short["spec"], "n": 2, "duration": 1.0}
    short["summary"]["controllers"] = {
        "pid": dict(best, median_C_zeta_b=1e-4),
        "rnmpc": dict(best, median_C_zeta_b=1e-5),
    }
    (tmp_path / "verdict-short-pinocchio.json").write_text(json.dumps(short))
    assert "other conditions: 2 × 1 s" in gen.verdict_table()
    assert "nmpc-nominal" in next(line for line in gen.verdict_lines().splitlines() if "Our plant" in line)


def test_reproduced_compares_sign_and_size(gen):
    assert gen.reproduced(-69, -56) == "yes"
    assert gen.reproduced(-90, -31) == "in part"
    assert gen.reproduced(-69, +126) == "no"
    assert gen.change({"a": {"m": 1.0}, "b": {"m": 4.0}}, "m", "a", "b") == -75.0


def test_a_results_file_says_how_it_was_made_and_is_never_half_written(tmp_path):
    from ssmm_pin.files import provenance, write_results

    started = provenance(["scripts/bench_x.py", "--results", "out dir/x.json"])
    path = write_results(tmp_path / "x.json", {"rows": [{"median": 0.5}]}, started)
    data = json.loads(path.read_text())
    assert data["command"] == "python scripts/bench_x.py --results 'out dir/x.json'"
    assert data["date"] <= data["finished"] and data["machine"]["cpus"] >= 1
    assert data["commit"] and data["rows"] == [{"median": 0.5}]
    with pytest.raises(TypeError):  # a value JSON cannot hold: the earlier file stays whole
        write_results(path, {"rows": [object()]}, started)
    assert json.loads(path.read_text())["rows"] == [{"median": 0.5}]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]


def test_a_results_file_is_dirty_for_changed_code_not_for_changed_results(tmp_path):
    """A measurement that rewrites a tracked results file or figure leaves the next one's commit
    clean; a changed source file makes it ``+dirty``."""
    import subprocess

    from ssmm_pin.files import provenance

    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    (tmp_path / "docs" / "results").mkdir(parents=True)
    (tmp_path / "docs" / "_static").mkdir()
    for name in ("code.py", "docs/results/x.json", "docs/_static/x.png"):
        (tmp_path / name).write_text("0\n")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "start")
    clean = provenance(["scripts/x.py"], root=tmp_path)["commit"]
    assert clean and not clean.endswith("+dirty")
    (tmp_path / "docs/results/x.json").write_text("1\n")
    (tmp_path / "docs/_static/x.png").write_text("1\n")
    assert provenance(["scripts/x.py"], root=tmp_path)["commit"] == clean
    (tmp_path / "code.py").write_text("1\n")
    assert provenance(["scripts/x.py"], root=tmp_path)["commit"] == f"{clean}+dirty"


def test_the_peers_sentences_follow_the_data(gen, tmp_path, monkeypatch):
    """docs/peers.md's "Reading it" is computed from bench-peers.json: a peer made faster than
    ours, or tracking apart on a case, changes the sentences that say so; a table has every row."""
    data = json.loads((gen.RESULTS / "bench-peers.json").read_text())
    monkeypatch.setattr(gen, "RESULTS", tmp_path)
    (tmp_path / "bench-peers.json").write_text(json.dumps(data))
    text = gen.peers_reading_lines()
    assert "*Speed.* No peer is faster." in text
    rows = data["rows"]
    assert gen.peers_table(arms=False).count("| 3R ") == sum(r["robot"] == "3r" for r in rows)
    ours = next(r for r in rows if r["robot"] == "3r" and r["solver"] == "ours")
    peer = next(r for r in rows if r["case"] == ours["case"] and r["solver"] == "fddp-1it")
    peer["median"] = ours["median"] / 2
    for r in rows:  # every peer tracks alike everywhere
        if r["solver"] not in ("ours", "ours-nopass"):
            r["czb"] = next(o["czb"] for o in rows if o["case"] == r["case"] and o["solver"] == "ours")
    (tmp_path / "bench-peers.json").write_text(json.dumps(data))
    text = gen.peers_reading_lines()
    assert f"Faster than ours: `fddp-1it` on {ours['case']}" in text
    assert "**Tracking is comparable.** Every peer's C_zeta_b is within 10 % of ours in every case" in text
    nopass = next(r for r in rows if r["case"] == ours["case"] and r["solver"] == "ours-nopass")
    nopass["czb"] *= 1.01  # the passivity rows changed a plan
    (tmp_path / "bench-peers.json").write_text(json.dumps(data))
    assert "our loops differ in 1 of" in gen.peers_reading_lines()
