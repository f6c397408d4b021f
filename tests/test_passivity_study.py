"""``scripts/passivity_study.py --results`` writes what ``scripts/gen_tables.py`` reads for
``docs/passivity.md``, and the page's sentences follow the figures of the file."""

from __future__ import annotations

import copy
import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"


@pytest.fixture(scope="module")
def gen():
    spec = importlib.util.spec_from_file_location("gen_tables", SCRIPTS / "gen_tables.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["gen_tables"] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def study(monkeypatch):
    monkeypatch.syspath_prepend(str(SCRIPTS))  # the study imports its sibling modules
    import passivity_study

    return passivity_study


@pytest.mark.slow
def test_a_short_sweep_writes_a_results_file_the_page_is_generated_from(gen, study, tmp_path, monkeypatch, capsys):
    results = tmp_path / "results"
    results.mkdir()
    # interpreted (no compile on a cold cache): the runs' figures are the same functions'
    args = ["sweep", "--out", str(tmp_path / "runs"), "--set", "control.codegen=false", "--conditions", "2"]
    args += ["--duration", "1", "--horizons", "2"]
    assert study.main([*args, "--results", str(results / "passivity-sweep.json")]) == 0
    data = json.loads((results / "passivity-sweep.json").read_text())
    assert data["command"].startswith("python") and "sweep" in data["command"]
    assert data["spec"]["conditions"] == 2 and data["spec"]["duration"] == 1.0
    assert len(data["runs"]) == 2 * 3  # 2 conditions x 3 modes at N = 2
    assert {r["mode"] for r in data["runs"]} == {"false", "energy", "error"}
    monkeypatch.setattr(gen, "RESULTS", results)
    table = gen.passivity_sweep_table()
    rows = [line for line in table.splitlines() if line.startswith("| 2 |")]
    assert len(rows) == 3
    assert "2 held-out conditions (seed 31), 1 s each, every run with `control.codegen=false`, 6 runs" in table
    lines = gen.passivity_sweep_lines()
    assert "At N = 2" in lines and "Of the 6 runs" in lines
    # a resume with another length would mix two sweeps: refused before any run, nothing changed
    before = (tmp_path / "runs" / "sweep.csv").read_text()
    argv = [*args[:-4], "--duration", "2", *args[-2:], "--results", str(results / "passivity-sweep.json")]
    assert argv[argv.index("--duration") + 1] == "2"
    assert study.main(argv) == 2
    assert "--duration 1.0, not --duration 2.0" in capsys.readouterr().err
    assert (tmp_path / "runs" / "sweep.csv").read_text() == before
    assert json.loads((results / "passivity-sweep.json").read_text()) == data


def test_the_energy_sentences_follow_the_samples(gen, tmp_path, monkeypatch):
    """A stage whose row reaches its bound, or whose dissipation is negative, changes the sentence."""
    monkeypatch.setattr(gen, "RESULTS", tmp_path)
    sample = {
        "test": "t",
        "balance_residual": 1e-6,
        "dissipation_rate": 1.0,
        "dissipated": 0.05,
        "fine_balance_residual": 1e-6,
        "rk4_energy_error": 1e-8,
        "trapezoid_error": 1e-3,
        "row": -0.05,
    }
    spec = {"tests": ["t"], "duration": 2.0, "plan_every": 40, "fine_steps": 400, "eps": 1e-3}
    runs = [
        {"test": "t", "mode": m, "C_zeta_b": 0.1, "max_error": 0.1, "du_tau_b": 0.1, "du_F_b": 0.1}
        | {"step_ms": 0.3, "failures": 0, "steps": 40, "horizon": 20, "active_steps": 0.0}
        | {"active_rows_mean": 0.0, "socs_steps": 0.1}
        for m in ("energy", "false")
    ]

    def write(samples):
        data = {"command": "test", "spec": spec, "runs": runs, "energy_samples": samples}
        (tmp_path / "passivity-finding.json").write_text(json.dumps(data))

    write([sample, sample])
    text = gen.passivity_energy_lines()
    assert "Every stage's row is below its bound" in text and "positive at every stage" in text
    bad = copy.deepcopy(sample) | {"row": 2e-3, "dissipation_rate": -0.1}
    write([sample, bad])
    text = gen.passivity_energy_lines()
    assert "On 1 of 2 stages the row is within 1e-6 J of its bound" in text
    assert "positive at 1 of 2 stages" in text
    assert "none of 40 control steps" in (found := gen.passivity_finding_lines())
    assert "the same with and without the row exactly" in found
    assert "| t | 0.0 % | 0.00 of 20 | 10.0 % |" in gen.passivity_finding_table()


def test_the_rnmpc_verdict_counts_the_tests_where_the_error_row_is_worse(gen, tmp_path, monkeypatch):
    monkeypatch.setattr(gen, "RESULTS", tmp_path)
    czb = {("a", "false"): 1.0, ("a", "energy"): 1.0, ("a", "error"): 1.2}
    czb |= {("b", "false"): 1.0, ("b", "energy"): 1.0, ("b", "error"): 0.9}
    runs = [
        {"test": t, "mode": m, "C_zeta_b": v, "solve_time_ms_median": 0.3, "solver_failures": 0}
        for (t, m), v in czb.items()
    ]
    data = {"command": "test", "spec": {"tests": ["a", "b"], "duration": None, "modes": ["false", "energy", "error"]}}
    (tmp_path / "passivity-rnmpc.json").write_text(json.dumps(data | {"runs": runs}))
    text = gen.passivity_rnmpc_lines()
    assert "equals no constraint" in text
    assert "worse on 1 of the 2 tests (+20.0 % to +20.0 % C_zeta_b)" in text and "better on 1 (b −10.0 %)" in text
