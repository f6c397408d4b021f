"""Controllers from outside the package: a package on the path (``tests/data/outside``, with a real
``dist-info`` folder that registers ``pd`` under the entry point group ``ssmm_pin.controllers``)
is listed, run, compared, swept and tuned from the CLI like the shipped controllers, and a bad
name or a failing factory is a named error that lists what is valid."""

from __future__ import annotations

import csv
import json
import os
import tomllib
from pathlib import Path

import pytest

from ssmm_pin.cli import main
from ssmm_pin.errors import ControllerFactoryError, ControllerNotFoundError, ScenarioError

OUTSIDE = Path(__file__).parent / "data" / "outside"


@pytest.fixture()
def outside(monkeypatch):
    """The package and its dist-info on ``sys.path`` (and on the workers' ``PYTHONPATH``), and no
    controller resolved before in this process."""
    from ssmm_pin.control import registry

    monkeypatch.setattr(registry, "_RESOLVED", {})
    monkeypatch.syspath_prepend(str(OUTSIDE))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(OUTSIDE), os.environ.get("PYTHONPATH", "")]))
    yield OUTSIDE


def test_the_entry_point_is_found_and_listed(outside, capsys):
    from ssmm_pin.control.registry import installed_controllers, known_controllers, resolve

    assert installed_controllers()["pd"] == "ssmm_outside_demo:pd"
    assert "pd" in known_controllers()
    entry = resolve("pd")
    assert entry.name == "pd" and entry.params_class.__name__ == "PdParams"
    assert [k.name for k in entry.knobs] == ["kp_along", "kp_heading", "kp_arm"]
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "pd: ssmm_outside_demo:pd (PdParams, table [pd], tunable: kp_along, kp_heading, kp_arm)" in out


def test_a_bad_name_or_a_failing_factory_is_a_named_error(outside, robot, tmp_path, capsys):
    from ssmm_pin.control import make_controller
    from ssmm_pin.control.registry import controller_entry

    with pytest.raises(ControllerNotFoundError) as err:
        make_controller("lqr", robot)
    assert "shipped: pid, nmpc, rnmpc, ofnmpc" in str(err.value) and "pd (ssmm_outside_demo:pd)" in str(err.value)
    with pytest.raises(ControllerNotFoundError, match="has no 'nothing'"):
        make_controller("ssmm_outside_demo:nothing", robot)
    with pytest.raises(ControllerFactoryError, match="its factory failed: RuntimeError: the gain schedule"):
        make_controller("ssmm_outside_demo:broken", robot)
    with pytest.raises(ControllerFactoryError, match="returned int, not a ssmm_pin.control.Controller"):
        controller_entry(lambda robot, period: 42, name="answer").build(robot, 0.05)
    with pytest.raises(ControllerFactoryError, match="a factory takes \\(robot, period\\[, params\\]\\)"):
        controller_entry(lambda robot: None, name="short")
    out = tmp_path / "runs"
    rc = main(["compare", "circle-disturbance", "--controller", "pid", "--controller", "nope", "--out", str(out)])
    assert rc == 2 and not out.exists()  # before any run
    assert "ControllerNotFoundError: unknown controller 'nope'" in capsys.readouterr().err


def test_the_table_of_its_name_fills_its_parameters(outside, robot):
    from ssmm_pin.closed_loop.controllers import scenario_controller
    from ssmm_pin.control.registry import resolve
    from ssmm_pin.scenarios import load_scenario

    resolve("pd")
    scen = load_scenario("circle-disturbance", ["pd.kp_along=123.0"])
    ctrl = scenario_controller(scen, "pd", robot)
    assert ctrl.params.kp_along == 123.0 and ctrl.params.kd_along == 30.0
    assert tomllib.loads(scen.to_toml())["pd"] == {"kp_along": 123.0}  # the run folder records it
    with pytest.raises(ScenarioError, match=r"pd: unknown key 'kp_x'"):
        scenario_controller(load_scenario("circle-disturbance", ["pd.kp_x=1"]), "pd", robot)
    with pytest.raises(ScenarioError, match=r"pd.*PdParams.kp_arm: needs a gain >= 0"):
        scenario_controller(load_scenario("circle-disturbance", ["pd.kp_arm=-1.0"]), "pd", robot)
    with pytest.raises(ScenarioError, match=r"unknown table \[lqr\].*known now"):
        load_scenario("circle-disturbance", ["lqr.gain=1"])
    from ssmm_pin.scenarios.scenario import scenario_from_dict

    recorded = {**tomllib.loads(scen.to_toml()), "elsewhere": {"gain": 1.0}}  # a run of a controller not here
    with pytest.raises(ScenarioError, match=r"unknown table \[elsewhere\]"):
        scenario_from_dict(recorded)
    assert scenario_from_dict(recorded, any_tables=True).tables["elsewhere"] == {"gain": 1.0}  # viewed all the same


@pytest.mark.slow
def test_compared_swept_and_tuned_from_the_cli(outside, tmp_path, capsys):
    """``pd`` (installed) and ``ssmm_outside_demo:hold`` (named as module:factory) beside the PID."""
    cmp = tmp_path / "compare"
    rc = main(
        ["compare", "circle-disturbance", "--duration", "1", "--out", str(cmp), "--html"]
        + ["--controller", "pid", "--controller", "pd", "--controller", "ssmm_outside_demo:hold"]
    )
    assert rc == 0
    rows = list(csv.DictReader((cmp / "metrics.csv").open()))
    assert [r["controller"] for r in rows] == ["pid", "pd", "hold"]
    err = {r["controller"]: float(r["C_zeta_b"]) for r in rows}
    assert err["pd"] < err["hold"]  # it tracks; commanding nothing does not
    assert "| metric | pid | pd | hold |" in (cmp / "report.md").read_text()
    page = (cmp / "animation.html").read_text()
    assert '"pd"' in page and '"hold"' in page  # one robot per controller in the 3D page
    capsys.readouterr()

    sweep = tmp_path / "sweep"
    rc = main(
        ["sweep", "circle-disturbance", "--controller", "pd", "--vary", "pd.kp_along=20:80:2", "--duration", "1"]
        + ["--workers", "1", "--out", str(sweep)]
    )
    assert rc == 0
    rows = list(csv.DictReader((sweep / "results.csv").open()))
    assert [r["status"] for r in rows] == ["ok", "ok"] and {r["controller"] for r in rows} == {"pd"}
    assert rows[0]["C_zeta_b"] != rows[1]["C_zeta_b"]  # the varied gain reached the controller
    assert json.loads((sweep / "summary.json").read_text())["pd"]["runs"] == 2

    tune = tmp_path / "tune"
    rc = main(
        ["tune", "circle-disturbance", "--controller", "pd", "--budget", "4", "--conditions", "1", "--duration", "1"]
        + ["--n-init", "1", "--workers", "1", "--out", str(tune)]
    )
    assert rc == 0
    gains = tomllib.loads((tune / "gains.toml").read_text())
    assert set(gains["pd"]) == {"kp_along", "kp_heading", "kp_arm"} and gains["tune"]["evaluated_in"] == "pd"
    history = list(csv.DictReader((tune / "history.csv").open()))
    assert float(min(r["objective_base"] for r in history)) <= float(history[0]["objective_base"])
    run = tmp_path / "run"
    assert (
        main(
            [
                "run",
                "circle-disturbance",
                "--controller",
                "pd",
                "--duration",
                "0.5",
                "--gains",
                str(tune / "gains.toml"),
                "--out",
                str(run),
            ]
        )
        == 0
    )
    recorded = tomllib.loads((run / "scenario.toml").read_text())["pd"]
    assert recorded["kp_along"] == pytest.approx(gains["pd"]["kp_along"])  # the tuned gains ran
