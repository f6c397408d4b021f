"""The ssmm-pin command line: run folders, overrides, errors, compare."""

import csv
import json
import tomllib

import numpy as np
import pytest

from ssmm_pin.cli import main
from ssmm_pin.closed_loop import Result
from ssmm_pin.closed_loop.metrics import base_errors


@pytest.mark.slow
def test_run_writes_every_file_with_consistent_metrics(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(
        [
            "run",
            "circle-disturbance",
            "--controller",
            "pid",
            "--duration",
            "4",
            "--out",
            str(out),
            "--set",
            "disturbance.angular_amplitude=0.2",
            "--set",
            "terrain.mu=0.5",
            "--html",
        ]
    )
    assert rc == 0
    for name in ("metrics.json", "timeseries.npz", "scenario.toml", "metadata.json", "tracking.png", "animation.html"):
        assert (out / name).is_file(), name
    metrics = json.loads((out / "metrics.json").read_text())
    for key in (
        "C_zeta_b",
        "C_u_b",
        "C_tot_b",
        "C_zeta_a",
        "C_u_a",
        "C_tot_a",
        "rms_position_error_b",
        "max_position_error_b",
        "solve_time_ms_median",
        "solve_time_ms_p95",
        "solve_time_ms_p99",
        "solve_time_ms_max",
        "solver_failures",
        "time_limited_steps",
        "realtime_factor",
        "duration_s",
        "controller",
        "scenario",
    ):
        assert key in metrics, key
    res = Result.load(out)
    e = base_errors(*res["base_pose"].T, res["ref_x"], res["ref_y"], res["ref_yaw"])
    assert metrics["C_zeta_b"] == pytest.approx(np.sum(e**2) * 0.05, rel=1e-12)
    assert metrics["C_u_b"] == pytest.approx(np.sum(res["u"][:, :2] ** 2) * 0.05, rel=1e-12)
    scen = tomllib.loads((out / "scenario.toml").read_text())
    assert scen["disturbance"]["angular_amplitude"] == 0.2 and scen["terrain"]["mu"] == 0.5
    assert scen["duration"] == 4.0
    assert np.allclose(res["mu"], 0.5)


def test_bad_names_and_overrides(tmp_path, capsys):
    assert main(["run", "no-such", "--controller", "pid", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "ScenarioError" in err and "circle-disturbance" in err and "square-mismatch" in err
    assert main(["run", "circle-disturbance", "--controller", "pid", "--set", "path.radiuz=3"]) == 2
    assert "unknown key 'radiuz'" in capsys.readouterr().err
    assert main(["run", "circle-disturbance", "--controller", "pid", "--set", "path.radius=big"]) == 2
    assert "path.radius: expected a number" in capsys.readouterr().err
    assert main(["run", "circle-disturbance", "--controller", "pid", "--set", "nonsense"]) == 2
    assert "KEY=VALUE" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_scenarios_lists_all(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in (
        "circle-disturbance",
        "lemniscate-disturbance",
        "circle-mismatch",
        "lemniscate-mismatch",
        "square-mismatch",
    ):
        assert name in out


@pytest.mark.slow
def test_compare_writes_table_report_and_figures(tmp_path):
    out = tmp_path / "cmp"
    assert main(["compare", "circle-mismatch", "--duration", "3", "--out", str(out)]) == 0
    for name in ("metrics.csv", "report.md", "tracking.png", "indices.png", "scenario.toml"):
        assert (out / name).is_file(), name
    with open(out / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["controller"] for r in rows] == ["pid", "nmpc", "rnmpc", "ofnmpc"]
    assert {r["scenario"] for r in rows} == {"circle-mismatch"} and {r["status"] for r in rows} == {"ok"}
    assert "| C_zeta_b: nmpc vs pid | -55 % |" in (out / "report.md").read_text()
    assert (out / "nmpc" / "mismatched.urdf").is_file()  # the controller's model is kept


@pytest.mark.slow
def test_circle_disturbance_30s_the_offset_free_estimate_beats_the_plain_nmpc(tmp_path):
    """The demo's run (30 s of the disturbed circle, the nominal model, the world's tuned gains):
    the input-disturbance estimate inside the prediction (offset-free NMPC) tracks the base better
    than the plain NMPC, and every MPC tracks the arm far better than the PID. (How the R-NMPC and
    the PID rank, on held-out conditions, is the manual's results.)"""
    out = tmp_path / "cmp"
    assert main(["compare", "circle-disturbance", "--duration", "30", "--out", str(out)]) == 0
    with open(out / "metrics.csv", newline="") as fh:
        rows = {row["controller"]: row for row in csv.DictReader(fh)}
    base = {c: float(r["C_zeta_b"]) for c, r in rows.items()}
    arm = {c: float(r["C_zeta_a"]) for c, r in rows.items()}
    assert base["ofnmpc"] < 0.8 * base["nmpc"], base
    assert all(arm[c] < 0.5 * arm["pid"] for c in ("nmpc", "rnmpc", "ofnmpc")), arm


def test_index_figure_compares_with_pid_as_the_paper_does():
    from ssmm_pin.paper import PAPER_CLAIMS
    from ssmm_pin.viz.figures import relative_to_pid

    metrics = {
        "pid": {"C_zeta_b": 10.0, "C_u_b": 4.0},
        "nmpc": {"C_zeta_b": 6.0, "C_u_b": 5.0},
        "rnmpc": {"C_zeta_b": 2.5, "C_u_b": 4.0},
    }
    ours, paper = relative_to_pid(metrics, "C_zeta_b", PAPER_CLAIMS["circle-disturbance"])
    assert ours == {"nmpc": -40.0, "rnmpc": -75.0}
    assert paper == {"nmpc": -40.0, "rnmpc": -69.0}  # Figure 5's
    ours, paper = relative_to_pid(metrics, "C_u_b", PAPER_CLAIMS["circle-disturbance"])
    assert ours == {"nmpc": 25.0, "rnmpc": 0.0} and paper["rnmpc"] == -72.0 and np.isnan(paper["nmpc"])
