"""scripts/compare_models.py writes the results file the identification page's tables are
generated from, and the generator takes the PID and nominal NMPC rows of a Table 2 file only when
that file ran the same world."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _module(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def gen():
    return _module("gen_tables")


def test_a_bad_variant_or_model_is_refused_before_any_run(tmp_path, capsys):
    script = _module("compare_models")
    model = str(ROOT / "ssmm_pin" / "scenarios" / "models" / "pinocchio.toml")
    with pytest.raises(SystemExit):
        script.main(["--model", model, "--variants", "pid,nmpc-identfied", "--out", str(tmp_path / "a")])
    assert "unknown variant 'nmpc-identfied'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        script.main(["--model", str(tmp_path / "none.toml"), "--out", str(tmp_path / "b")])
    assert "no such file" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


@pytest.mark.slow
def test_the_results_file_makes_the_table_beside_the_table2_runs_of_the_same_world(gen, tmp_path, monkeypatch):
    script = _module("compare_models")
    model = "ssmm_pin/scenarios/models/pinocchio.toml"
    results = tmp_path / "models-pinocchio.json"
    monkeypatch.chdir(ROOT)
    argv = ["--model", model, "--tests", "circle-disturbance", "--duration", "0.5", "--repeats", "2"]
    argv += ["--gains", "paper", "--out", str(tmp_path / "runs"), "--results", str(results)]
    assert script.main(argv) == 0
    data = json.loads(results.read_text())
    assert data["model"] == {"file": model, "command": "ssmm-pin identify --excite --out runs/pinocchio/model.toml"}
    assert data["world"] == {"engine": "pinocchio", "overrides": [], "gains": ["paper"]}
    metrics = data["tests"]["circle-disturbance"]["metrics"]
    assert list(metrics) == list(script.DEFAULT_VARIANTS)
    for m in metrics.values():
        assert m["steps"] == 10 and m["failed_at_s"] == [] and len(m["repeats"]) == 2
        assert m["repeats"][0]["C_zeta_b"] == m["C_zeta_b"] > 0
    assert (tmp_path / "runs" / "circle-disturbance" / "nmpc-identified.2" / "metrics.json").is_file()
    # the Table 2 file's PID and NMPC runs: here this run's own, as reproduce_paper.py writes them
    table2 = {
        "command": "python scripts/reproduce_paper.py --gains paper",
        "world": {"engine": "pinocchio", "overrides": ["adrc.cross_track_gain=1"], "gains": ["paper"]},
        "tests": {
            "circle-disturbance": {
                "duration": 0.5,
                "metrics": {c: {**metrics[c], "repeats": None} for c in ("pid", "nmpc")},
            }
        },
    }
    (tmp_path / "paper-table2-pinocchio.json").write_text(json.dumps(table2))
    monkeypatch.setattr(gen, "RESULTS", tmp_path)
    table = gen.identified_tests_table("pinocchio")
    row = next(line for line in table.splitlines() if line.startswith("| circle-disturbance (0.5 s)"))
    cells = row.split(" | ")[1:5]
    assert [c.strip("*") for c in cells] == [gen.fmt(metrics[c]["C_zeta_b"]) for c in gen.ID_COLUMNS]
    assert sum(c.startswith("**") for c in cells) == 1
    assert "`docs/results/models-pinocchio.json`" in table and "`docs/results/paper-table2-pinocchio.json`" in table
    # two runs of one command that differ: the median, and their range in brackets
    data["tests"]["circle-disturbance"]["metrics"]["ofnmpc-identified"]["repeats"][1]["C_zeta_b"] = 9.0
    results.write_text(json.dumps(data))
    assert f"–{gen.fmt(9.0)})" in gen.identified_tests_table("pinocchio")
    # a Table 2 file of other gains is not the same runs
    table2["world"]["gains"] = []
    (tmp_path / "paper-table2-pinocchio.json").write_text(json.dumps(table2))
    with pytest.raises(SystemExit, match="not the same runs"):
        gen.identified_tests_table("pinocchio")
