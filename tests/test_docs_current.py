"""The manual stays true to the code: a cross-reference to ssmm_pin resolves only when its object
exists (docs/_ext/live_refs.py, which the nitpicky -W build of tests/test_docs.py uses), and the
user pages and code describe the software as it is, not the history of its making."""

from __future__ import annotations

import re
import sys
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "_ext"))

import live_refs  # noqa: E402 (docs/_ext is no package)


@pytest.mark.parametrize(
    "path",
    [
        "ssmm_pin.control.NmpcController",  # a re-exported class
        "ssmm_pin.control.nmpc.condensed.CondensedRti",
        "ssmm_pin.reference.arm.IK_TRUST",  # a module constant
        "ssmm_pin.dynamics.prediction.NominalModel.theta_value",  # set in __init__
        "ssmm_pin.control.nmpc.params.NmpcParams.horizon",  # a dataclass field
        "ssmm_pin.studies",  # a package
    ],
)
def test_an_existing_object_is_found(path):
    assert live_refs.lookup(path) is not None


@pytest.mark.parametrize(
    "path",
    [
        "ssmm_pin.control.nmpc.solvers.CondensedRti",  # no module solvers
        "ssmm_pin.plant.mujoco_world.MujocoParams",  # no module mujoco_world
        "ssmm_pin.model.robot.Robot.symbolic",  # no such method
        "ssmm_pin.dynamics.prediction.NominalModel.thetas",  # no attribute of the class or its instances
    ],
)
def test_a_stale_name_is_not_found(path):
    with pytest.raises(LookupError):
        live_refs.lookup(path)


def test_the_documented_name_of_a_re_export():
    from ssmm_pin.control import NmpcController

    assert live_refs.canonical(NmpcController, "ssmm_pin.control.NmpcController") == (
        "ssmm_pin.control.nmpc.controller.NmpcController"
    )


#: Words that tell the story of the work rather than what the software does (tests/data/
#: history_words.txt: an aim, what one machine had time for, an earlier state).
WORDS = [
    w for w in (ROOT / "tests" / "data" / "history_words.txt").read_text().splitlines() if w and not w.startswith("#")
]
HISTORY = re.compile("|".join(map(re.escape, WORDS)), re.IGNORECASE)
#: Legitimate uses, as (file relative to the checkout, the matched text in lower case; None: every
#: match). None so far.
ALLOWED: set[tuple[str, str | None]] = set()


def user_pages() -> list[Path]:
    """README.md and the manual's pages, but not the design notes (which may tell why the code
    came to be as it is) or the changelog."""
    pages = [ROOT / "README.md", *(ROOT / "docs").rglob("*.md")]
    skip = (ROOT / "docs" / "design", ROOT / "docs" / "_build")
    return sorted(p for p in pages if not any(p.is_relative_to(s) for s in skip) and p.name != "changelog.md")


def code_text(path: Path) -> list[tuple[int, str]]:
    """The comments, docstrings and string literals of a Python file, with their line numbers."""
    with path.open("rb") as f:
        tokens = tokenize.tokenize(f.readline)
        return [(t.start[0], t.string) for t in tokens if t.type in (tokenize.COMMENT, tokenize.STRING)]


def history_hits(path: Path, texts: list[tuple[int, str]]) -> list[str]:
    where = str(path.relative_to(ROOT))
    if (where, None) in ALLOWED:
        return []
    return [
        f"{where}:{line}: {m.group(0)!r} in {text.strip()[:120]!r}"
        for line, text in texts
        for m in HISTORY.finditer(text)
        if (where, m.group(0).lower()) not in ALLOWED
    ]


def test_user_pages_and_code_describe_the_software_as_it_is():
    """No user page, no comment, docstring or string of ssmm_pin/, tests/, scripts/ or
    benchmarks/, and none of their TOML and JavaScript files, uses a word of
    tests/data/history_words.txt (an aim, what a machine had time for, an earlier state): they say
    what the software does and measures. History goes to CHANGELOG.md or a design note under
    docs/design/."""
    hits = []
    for page in user_pages():
        hits += history_hits(page, list(enumerate(page.read_text().splitlines(), start=1)))
    for folder in ("ssmm_pin", "tests", "scripts", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix == ".py":
                hits += history_hits(path, code_text(path))
            elif path.suffix in (".toml", ".js", ".md"):  # shipped scenarios and gains, the view's script
                hits += history_hits(path, list(enumerate(path.read_text().splitlines(), start=1)))
    assert not hits, "\n".join(hits)


def test_the_history_check_reads_comments_and_strings_not_names(tmp_path):
    """The check sees the words in a comment, a docstring and an f-string, not in a name."""
    src = tmp_path / "x.py"
    name, other = WORDS[0], WORDS[3]
    assert name.isidentifier()
    src.write_text(f'"""The {name}."""\n{name} = 1  # {other}\nprint(f"{{{name}}} {WORDS[-1]}n")\n')
    texts = [t for _, t in code_text(src)]
    assert [bool(HISTORY.search(t)) for t in texts] == [True, True, True]
    assert not any(f"{name} = 1" in t for t in texts)
