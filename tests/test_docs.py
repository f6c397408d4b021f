"""The README and the manual are checked like code: the Sphinx build has no warning, every Python
block runs, every ``ssmm-pin`` command parses with today's options and scenario keys, every script
a page names exists, and no user-facing text or code speaks of internal issue numbers."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted([ROOT / "README.md", ROOT / "CHANGELOG.md", *(ROOT / "docs").rglob("*.md")])
PAGES = [p for p in PAGES if "_build" not in p.parts]
#: A line ``<!-- no-run: why -->`` just before a code block keeps that block out of the snippet run.
NO_RUN = re.compile(r"<!--\s*no-run:\s*(.+?)\s*-->")
FENCE = re.compile(r"^```(\w*)\s*$")


def code_blocks(page: Path) -> list[tuple[str, int, str, str | None]]:
    """The fenced blocks of a Markdown page: (language, first line number, text, no-run reason)."""
    blocks, lines, i = [], page.read_text().splitlines(), 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if m and m.group(1):
            prev = next((lines[j] for j in range(i - 1, -1, -1) if lines[j].strip()), "")
            skip = NO_RUN.search(prev)
            j = i + 1
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            blocks.append((m.group(1), i + 2, "\n".join(lines[i + 1 : j]), skip.group(1) if skip else None))
            i = j
        i += 1
    return blocks


def page_id(page: Path) -> str:
    return str(page.relative_to(ROOT))


@pytest.mark.slow
def test_the_manual_builds_without_a_warning(tmp_path):
    """sphinx-build -W --keep-going: a broken reference, a docstring autodoc cannot read, a page in
    no toctree or a stale CLI option fails here."""
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "-d", str(tmp_path / "doctrees")]
    proc = subprocess.run([*cmd, str(ROOT / "docs"), str(tmp_path / "html")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-6000:]
    index = (tmp_path / "html" / "index.html").read_text()
    for page in ("getting-started", "reference/cli", "reference/api", "results", "deviations"):
        assert f'href="{page}.html"' in index, page
    cli = (tmp_path / "html" / "reference" / "cli.html").read_text()
    assert "--controller" in cli and "--vary" in cli  # generated from build_parser, not copied
    api = (tmp_path / "html" / "reference" / "api.html").read_text()
    assert "ssmm_pin.closed_loop.runner.run" in api and "NmpcParams" in api


@pytest.mark.parametrize(
    "page", [p for p in PAGES if any(b[0] == "python" and not b[3] for b in code_blocks(p))], ids=page_id
)
@pytest.mark.slow
def test_python_blocks_run(page, tmp_path, monkeypatch):
    """Each page's Python blocks run in order in one namespace (a later block may use an earlier
    one's names), in an empty folder, so that what a reader copies works."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    import types

    module = types.ModuleType("__snippet__")  # a module, as a reader's script is (a dataclass looks it up)
    monkeypatch.setitem(sys.modules, "__snippet__", module)
    namespace: dict = module.__dict__
    ran = 0
    for lang, line, text, skip in code_blocks(page):
        if lang != "python" or skip:
            continue
        code = compile(text, f"{page_id(page)}:{line}", "exec")
        exec(code, namespace)  # noqa: S102 (the documentation's own examples)
        ran += 1
    assert ran > 0


def test_scenario_files_shown_load():
    """Every TOML block that is a scenario (it has a top-level ``name`` and ``duration``) loads
    into a valid :class:`~ssmm_pin.scenarios.Scenario`; a gains file loads as gains."""
    import tomllib

    from ssmm_pin.scenarios.scenario import scenario_from_dict

    checked = 0
    for page in PAGES:
        for lang, line, text, _ in code_blocks(page):
            if lang == "toml":
                data = tomllib.loads(text)
                if "name" in data and "duration" in data:
                    scenario_from_dict(data, source=f"{page_id(page)}:{line}")
                    checked += 1
    assert checked > 0


def shell_commands(page: Path) -> list[tuple[int, list[str]]]:
    """The commands of a page's bash blocks, continuation lines joined and comments dropped."""
    out = []
    for lang, line, text, _ in code_blocks(page):
        if lang not in ("bash", "sh", "console"):
            continue
        joined = text.replace("\\\n", " ")
        for k, cmd in enumerate(joined.splitlines()):
            words = shlex.split(cmd, comments=True)
            if words:
                out.append((line + k, words))
    return out


def _validate_ssmm_pin(words: list[str]) -> None:
    from ssmm_pin.cli import build_parser
    from ssmm_pin.scenarios.scenario import available_scenarios, load_scenario
    from ssmm_pin.studies.sweep import parse_vary

    args = build_parser().parse_args(words)
    scenario = getattr(args, "scenario", None)
    if isinstance(scenario, list):  # tune takes several
        scenario = scenario[0]
    if scenario in available_scenarios():
        gains = [g for g in (getattr(args, "gains", None) or []) if not g.startswith("runs/")]
        load_scenario(scenario, overrides=getattr(args, "set", None) or [], gains=gains)
        for vary in getattr(args, "vary", None) or []:
            key, (lo, _, _) = parse_vary(vary)
            load_scenario(scenario, overrides=[f"{key}={lo}"])


def test_shell_commands_name_todays_options_and_keys():
    """Every ``ssmm-pin`` command of the README and the manual parses with the CLI's parser, its
    ``--set`` / ``--vary`` keys and ``--gains`` files are valid for its scenario, and every
    ``python scripts/...`` or ``python examples/...`` command names a script that exists."""
    checked, bad = 0, []
    for page in PAGES:
        for line, words in shell_commands(page):
            where = f"{page_id(page)}:{line}: {' '.join(words)}"
            if words[0] in ("ssmm-pin", ".venv/bin/ssmm-pin"):
                try:
                    _validate_ssmm_pin(words[1:])
                except SystemExit:
                    bad.append(f"{where}: the parser refuses it")
                except Exception as exc:  # noqa: BLE001 (reported with the line that raised it)
                    bad.append(f"{where}: {type(exc).__name__}: {exc}")
                checked += 1
            elif words[0] == "python" and len(words) > 1 and words[1].startswith(("scripts/", "examples/")):
                if not (ROOT / words[1]).is_file():
                    bad.append(f"{where}: no such script")
                checked += 1
    assert not bad, "\n".join(bad)
    assert checked > 30


def test_quick_start_is_what_ci_runs():
    """The README's two Quick start commands stand verbatim in .ci/run, and the manual's getting
    started page shows the same two."""
    quick = next(text for lang, _, text, _ in code_blocks(ROOT / "README.md") if lang == "bash").splitlines()
    assert len(quick) == 2 and quick[0].startswith("python3 -m venv"), quick
    ci = (ROOT / ".ci" / "run").read_text()
    for command in quick:
        assert command in ci, command
    started = [text for lang, _, text, _ in code_blocks(ROOT / "docs" / "getting-started.md") if lang == "bash"]
    assert "\n".join(quick) in started, started


def test_no_issue_numbers_in_code_tests_scripts_or_docs():
    """User-facing text and code say what they check, not which tracker item asked for it."""
    pattern = re.compile(r"\bissues? #?\d+", re.IGNORECASE)
    files = [*PAGES]
    for folder in ("ssmm_pin", "tests", "scripts"):
        files += [p for p in (ROOT / folder).rglob("*") if p.suffix in (".py", ".toml", ".js", ".md")]
    hits = [f"{page_id(p)}: {m.group(0)}" for p in files for m in pattern.finditer(p.read_text())]
    assert not hits, hits
