"""Nothing a user had is lost, and every input is checked before any work: ``--out`` of every
command, NaN and inf, durations, the NMPC's size, model files; and a fuzz pass of ``--set`` over
every scenario key."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import re
import resource
import stat
import subprocess
import sys
import typing
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ssmm_pin.cli import main
from ssmm_pin.closed_loop import Result
from ssmm_pin.errors import ControllerError, OutputFolderError, ScenarioError
from ssmm_pin.files import MARKER, atomic_folder, output_file, output_folder
from ssmm_pin.scenarios import load_scenario
from ssmm_pin.viz.meshcat import is_page

ROOT = Path(__file__).resolve().parents[1]


def _user_folder(path: Path) -> Path:
    """A folder of a user's files: ``notes.txt`` and ``sub/data.csv``."""
    (path / "sub").mkdir(parents=True)
    (path / "notes.txt").write_text("my notes\n")
    (path / "sub" / "data.csv").write_text("a,b\n1,2\n")
    return path


def _intact(path: Path) -> bool:
    return (path / "notes.txt").read_text() == "my notes\n" and (path / "sub" / "data.csv").read_text() == "a,b\n1,2\n"


#: Every command that takes ``--out``, cut short (each is refused before it runs anything).
COMMANDS = {
    "run": ["run", "circle-disturbance", "--controller", "pid", "--duration", "0.2"],
    "compare": ["compare", "circle-disturbance", "--duration", "0.2"],
    "demo": ["demo", "--duration", "0.2"],
    "sweep": [
        "sweep",
        "circle-disturbance",
        "--controller",
        "pid",
        "--vary",
        "terrain.mu=0.5:0.7:2",
        "--duration",
        "0.2",
    ],
    "tune": [
        "tune",
        "circle-disturbance",
        "--controller",
        "pid",
        "--budget",
        "1",
        "--conditions",
        "1",
        "--duration",
        "0.2",
    ],
    "identify": ["identify", "--excite", "--excite-duration", "2"],
}


@pytest.fixture()
def no_runs(monkeypatch, tmp_path):
    """Fail the test if a closed loop starts (in ``tmp_path``: a default ``runs/`` would go there)."""
    from ssmm_pin.closed_loop import runner

    monkeypatch.chdir(tmp_path)

    def refuse(*args, **kwargs):
        raise AssertionError("a run started")

    monkeypatch.setattr(runner._ClosedLoop, "run", refuse)


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("target", ["folder of user files", "user file"])
def test_a_users_files_survive_every_command_that_takes_out(command, target, tmp_path, capsys, no_runs):
    if target == "user file":
        out = tmp_path / "notes.txt"
        out.write_text("my notes\n")
    else:
        out = _user_folder(tmp_path / "mine")
    rc = main([*COMMANDS[command], "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "OutputFolderError" in err and str(out) in err and "Traceback" not in err, err
    assert out.read_text() == "my notes\n" if target == "user file" else _intact(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # nothing beside it, nothing hidden


def test_overwrite_never_replaces_a_users_folder(tmp_path, capsys, no_runs):
    out = _user_folder(tmp_path / "mine")
    assert main([*COMMANDS["run"], "--out", str(out), "--overwrite"]) == 2
    assert _intact(out) and "not ssmm-pin's output" in capsys.readouterr().err


def test_view_html_never_overwrites_a_users_file_and_keeps_an_earlier_page(tmp_path, capsys, no_runs):
    from ssmm_pin.viz.meshcat import PAGE_MARK

    mine = tmp_path / "page.html"
    mine.write_text("<html>my page</html>")
    # Refused before the run folder is even read (it does not exist).
    assert main(["view", str(tmp_path / "no-run"), "--html", str(mine), "--overwrite"]) == 2
    err = capsys.readouterr().err
    assert "OutputFolderError" in err and str(mine) in err and mine.read_text() == "<html>my page</html>"
    ours = tmp_path / "ours.html"
    ours.write_text(f"<html><body>{PAGE_MARK}</body></html>")
    assert output_file(ours, is_page) == tmp_path / "ours.1.html"  # kept; the new page beside it
    assert output_file(ours, is_page, overwrite=True) == ours


def test_an_empty_folder_is_a_fine_out(tmp_path):
    (tmp_path / "empty").mkdir()
    assert output_folder(tmp_path / "empty", "run") == tmp_path / "empty"


def _mu(folder: Path) -> float:
    """The friction coefficient the run in ``folder`` had under its wheels."""
    return float(np.unique(Result.load(folder)["mu"])[0])


def test_an_earlier_output_goes_to_the_next_free_name_unless_overwrite(tmp_path, capsys):
    earlier = tmp_path / "out"
    earlier.mkdir()
    (earlier / MARKER).write_text("comparison\n")
    (tmp_path / "out.1").mkdir()  # empty: free
    assert output_folder(earlier, "comparison") == tmp_path / "out.1"
    assert f"{earlier} holds an earlier comparison: writing to {earlier}.1" in capsys.readouterr().err
    (tmp_path / "out.1" / "x").write_text("")
    assert output_folder(earlier, "comparison") == tmp_path / "out.2"
    assert output_folder(earlier, "comparison", overwrite=True) == earlier
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "out.1"]


@pytest.mark.slow
def test_an_earlier_run_goes_to_the_next_free_name_and_overwrite_replaces_it(tmp_path, capsys):
    out = tmp_path / "run"
    for mu, extra in ((0.5, []), (0.6, []), (0.4, ["--overwrite"])):
        assert main([*COMMANDS["run"], "--set", f"terrain.mu={mu}", "--out", str(out), *extra]) == 0
    err = capsys.readouterr().err
    assert f"writing to {out}.1" in err
    assert _mu(out) == 0.4 and _mu(tmp_path / "run.1") == 0.6  # the second run kept, the first replaced
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "run.1"]  # no hidden leftovers
    assert (out / MARKER).read_text().strip() == "run"
    made = tmp_path / "made"
    made.mkdir()
    assert stat.S_IMODE(out.stat().st_mode) == stat.S_IMODE(made.stat().st_mode)  # the umask's mode, as mkdir


@pytest.mark.slow
def test_demo_twice_keeps_the_first_comparison(tmp_path, capsys):
    """A second demo goes beside the first. The demo's MPCs predict with the identified model
    their shipped weights were tuned with (the run folders keep it), ``--nominal`` with none."""
    out = tmp_path / "demo"
    for extra in ([], ["--nominal"]):
        assert main(["demo", "--duration", "0.2", "--out", str(out), *extra]) == 0
    assert f"writing to {out}.1" in capsys.readouterr().err
    for folder in (out, tmp_path / "demo.1"):
        assert (folder / "report.md").is_file() and Result.load(folder / "rnmpc").metrics["steps"] == 4
        assert (folder / MARKER).read_text().strip() == "comparison"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo", "demo.1"]
    tuned, nominal = (json.loads((f / "nmpc" / "metadata.json").read_text()) for f in (out, tmp_path / "demo.1"))
    assert Path(tuned["model_file"]).name == "pinocchio.toml" and (out / "nmpc" / "pinocchio.toml").is_file()
    assert nominal.get("model_file") is None and not (tmp_path / "demo.1" / "nmpc" / "pinocchio.toml").exists()


def test_save_and_atomic_folder_never_rename_a_users_folder_away(tmp_path):
    mine = _user_folder(tmp_path / "mine")
    plain = tmp_path / "plain"
    plain.write_text("x")
    for target in (mine, plain):
        with pytest.raises(OutputFolderError, match=str(target)):
            Result(series={"t": np.zeros(1)}, metrics={}, metadata={}).save(target)
        with pytest.raises(OutputFolderError), atomic_folder(target) as tmp:
            (tmp / "new.txt").write_text("new")
    assert _intact(mine) and plain.read_text() == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "plain"]  # no hidden .mine-PID-...-old


def test_a_run_folder_gets_the_mode_mkdir_gives(tmp_path):
    folder = Result(series={"t": np.zeros(1)}, metrics={}, metadata={}).save(tmp_path / "run")
    (tmp_path / "made").mkdir()
    assert stat.S_IMODE(folder.stat().st_mode) == stat.S_IMODE((tmp_path / "made").stat().st_mode)


def test_a_sweep_grid_has_its_values_as_given():
    from ssmm_pin.studies.sweep import SweepSpec

    spec = SweepSpec(scenario="circle-disturbance", controllers=("pid",), vary={"terrain.mu": (0.3, 0.9, 5)})
    assert [p["values"]["terrain.mu"] for p in spec.points()] == [0.3, 0.45, 0.6, 0.75, 0.9]  # not 0.6000000000000001


def test_an_error_names_its_key_once():
    with pytest.raises(ScenarioError, match=r": terrain\.mu: must be a finite number > 0, got -1\.0$") as info:
        load_scenario("circle-disturbance", ["terrain.mu=-1"])
    assert "terrain: terrain" not in str(info.value)


def test_an_interrupt_before_any_run_speaks_of_no_server(capsys, monkeypatch, tmp_path):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("ssmm_pin.closed_loop.checks.check_inputs", interrupted)
    assert main([*COMMANDS["run"], "--out", str(tmp_path / "r")]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "server" not in err and not (tmp_path / "r").exists()


def test_a_sweep_goes_on_in_its_own_folder_and_another_spec_goes_beside(tmp_path):
    from ssmm_pin.studies.sweep import SweepSpec, resumes

    spec = SweepSpec(scenario="circle-disturbance", controllers=("pid",), vary={"terrain.mu": (0.5, 0.7, 2)})
    other = dataclasses.replace(spec, seed=1, samples=2)
    folder = tmp_path / "sweep"
    folder.mkdir()
    (folder / MARKER).write_text("sweep\n")
    (folder / "sweep.json").write_text(json.dumps(spec.as_dict()))
    assert resumes(folder, spec) and not resumes(folder, other)
    assert output_folder(folder, "sweep", resume=lambda f: resumes(f, spec)) == folder
    assert output_folder(folder, "sweep", resume=lambda f: resumes(f, other)) == tmp_path / "sweep.1"
    assert output_folder(folder, "sweep", overwrite=True, resume=lambda f: resumes(f, other)) == folder


def test_identify_keeps_a_users_file_and_an_earlier_model_file(tmp_path):
    from ssmm_pin.scenarios.model_file import HEADER, is_model_file

    mine = tmp_path / "model.toml"
    mine.write_text("[values]\nmine = 1.0\n")
    with pytest.raises(OutputFolderError, match="not one ssmm-pin wrote"):
        output_file(mine, is_model_file, companions=(".png",))
    ours = tmp_path / "fit.toml"
    ours.write_text(HEADER + "\n[values]\nx = 1.0\n")
    (tmp_path / "fit.1.png").write_text("a user's figure")  # taken: the next free name skips it
    assert output_file(ours, is_model_file, companions=(".png",)) == tmp_path / "fit.2.toml"
    assert output_file(ours, is_model_file, overwrite=True, companions=(".png",)) == ours
    (tmp_path / "new.png").write_text("a user's figure")
    with pytest.raises(OutputFolderError, match="new.png exists"):
        output_file(tmp_path / "new.toml", is_model_file, companions=(".png",))


def test_identify_excite_keeps_a_users_folder_where_its_logs_would_go(tmp_path, capsys, no_runs):
    mine = _user_folder(tmp_path / "model-excitation" / "fit")
    assert main([*COMMANDS["identify"], "--out", str(tmp_path / "model.toml")]) == 2
    assert str(mine) in capsys.readouterr().err and _intact(mine)


@pytest.mark.parametrize(
    "command, named",
    [
        (["sweep", "circle-disturbance", "--vary", "terrain.mu=0.5:0.7:2", "--samples", "0"], "--samples needs >= 1"),
        (["sweep", "circle-disturbance", "--vary", "terrain.mu=0.5:0.7:2", "--workers", "0"], "--workers needs >= 1"),
        (["sweep", "circle-disturbance", "--vary", "terrain.mu=nan:0.7:2"], "terrain.mu: expected a finite number"),
        (["identify", "--excite", "--steps", "0", "--out", "m.toml"], "--steps and --stride need >= 1"),
        (["identify", "--excite", "--excite-duration", "0.2", "--out", "m.toml"], "give at least 2 s"),
    ],
)
def test_a_commands_own_options_are_checked_before_it_runs(command, named, capsys, no_runs):
    assert main(command) == 2
    assert named in capsys.readouterr().err


def _read_only(folder: Path) -> bool:
    """Make ``folder`` read-only (``chattr +i`` for root, who ignores permissions); whether it is."""
    if os.geteuid() == 0:
        subprocess.run(["chattr", "+i", str(folder)], check=False, capture_output=True)
    else:
        folder.chmod(0o555)
    try:
        (folder / "probe").mkdir()
    except OSError:
        return True
    (folder / "probe").rmdir()
    return False


def _writable(folder: Path) -> None:
    if os.geteuid() == 0:
        subprocess.run(["chattr", "-i", str(folder)], check=False, capture_output=True)
    folder.chmod(0o755)


def test_an_unwritable_out_is_refused_before_the_run(tmp_path, capsys, no_runs):
    parent = tmp_path / "ro"
    parent.mkdir()
    if not _read_only(parent):
        _writable(parent)
        pytest.skip("no way to make a read-only folder here (chattr +i or permissions)")
    try:
        for command in ("run", "sweep"):
            rc = main([*COMMANDS[command], "--out", str(parent / "out")])
            err = capsys.readouterr().err
            assert rc == 2 and "cannot write in" in err and str(parent) in err, err
    finally:
        _writable(parent)
    assert list(parent.iterdir()) == []


@pytest.mark.parametrize(
    "override, named",
    [
        ("disturbance.angular_amplitude=nan", "disturbance.angular_amplitude: expected a finite number, got nan"),
        ("terrain.mu=inf", "terrain.mu: expected a finite number, got inf"),
        ("weights.nmpc.q_pos=[1.0, 2.0, nan]", "weights.nmpc.q_pos[2]: expected a finite number, got nan"),
        ("control.rti_step_tol=nan", "control.rti_step_tol: expected a finite number, or inf"),
        ("control.error_penalty=-inf", "control.error_penalty: expected a finite number, or inf (a hard row)"),
    ],
)
def test_nan_and_inf_are_refused_with_the_key_and_value(override, named, capsys, no_runs):
    assert main([*COMMANDS["run"], "--set", override]) == 2
    err = capsys.readouterr().err
    assert named in err and "Traceback" not in err


def test_inf_is_a_value_only_where_it_means_something():
    scen = load_scenario("circle-disturbance", ["control.error_penalty=inf", "control.rti_step_tol=inf"])
    assert scen.control.error_penalty == scen.control.rti_step_tol == float("inf")


@pytest.mark.parametrize("duration", ["1e-9", "0.02", "0.049"])
def test_a_duration_shorter_than_one_control_period_is_refused(duration, capsys, no_runs):
    assert main([*COMMANDS["run"][:-2], "--duration", duration]) == 2
    err = capsys.readouterr().err
    assert "shorter than one control period" in err and "Traceback" not in err


def test_a_horizon_too_large_for_the_memory_is_refused_with_its_estimate(tmp_path, capsys, no_runs, monkeypatch):
    from ssmm_pin.control.nmpc import controller

    monkeypatch.setattr(controller, "Ocp", None)  # nothing of the NMPC may be built
    out = tmp_path / "out"
    assert main(["run", "circle-disturbance", "--set", "control.horizon=5000", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "ControllerError: control.horizon: 5000 intervals of 2 RK4 substeps for 13 states and 5 inputs" in err
    assert "would need about 208 GB" in err and "more than the limit of" in err and not out.exists()


def test_the_limit_is_the_estimate_against_the_given_memory():
    from ssmm_pin.control.nmpc.params import NmpcParams, check_problem_size, problem_bytes

    check_problem_size(NmpcParams(horizon=20), 13, 5, limit=1e9)
    with pytest.raises(ControllerError, match=r"longest horizon here is (\d+)") as info:
        check_problem_size(NmpcParams(horizon=400), 13, 5, limit=1e9)
    longest = int(info.value.args[0].rsplit(" ", 1)[1])
    assert problem_bytes(longest, 13, 5, 2) <= 1e9 < problem_bytes(longest + 1, 13, 5, 2)
    with pytest.raises(ScenarioError, match=r"1 <= substeps <= 100; got .* substeps=1000000"):
        load_scenario("circle-disturbance", ["control.substeps=1000000"])


@pytest.mark.parametrize(
    "override",
    [
        "control.max_iter=1001",
        "control.rti_max_iter=51",
        "control.passivity_soc=101",
        "adrc.substeps=1001",
        "control.substeps=101",
    ],
)
def test_counts_that_would_let_a_step_run_away_have_a_top(override):
    key, value = override.split("=")
    with pytest.raises(ScenarioError, match=rf"{key.split('.')[1]}.*{value}"):
        load_scenario("circle-disturbance", [override])
    load_scenario("circle-disturbance", [f"{key}={int(value) - 1}"])  # the top itself is a value


MEASURE = """
import sys
from ssmm_pin import load_robot
from ssmm_pin.control.nmpc import NmpcController, NmpcParams

def status(key):
    return int(next(line for line in open("/proc/self/status") if line.startswith(key)).split()[1]) * 1024

robot = load_robot()
NmpcController(robot, NmpcParams(horizon=10, codegen=False))  # everything but the horizon's graphs loaded
before = status("VmRSS:")
open("/proc/self/clear_refs", "w").write("5")  # the peak (VmHWM) restarts from here
NmpcController(robot, NmpcParams(horizon=int(sys.argv[1]), substeps=int(sys.argv[2]), codegen=False))
print(status("VmHWM:") - before)
"""


@pytest.mark.slow
def test_the_memory_estimate_is_above_what_building_the_nmpc_takes():
    """Beyond what a horizon of 10 needs, building the NMPC takes less memory than the estimate
    says (and more than a quarter of it: conservative, not absurd)."""
    from ssmm_pin.control.nmpc.params import problem_bytes

    for horizon, substeps in ((160, 2), (320, 2), (20, 40)):
        args = [sys.executable, "-c", MEASURE, str(horizon), str(substeps)]
        used = int(subprocess.run(args, capture_output=True, text=True, check=True).stdout)
        estimated = problem_bytes(horizon, 13, 5, substeps) - problem_bytes(10, 13, 5, 2)
        assert used < estimated < 4 * used, (horizon, substeps, used, estimated)


@pytest.mark.parametrize(
    "content, named",
    [
        (b"\x00\x01\xff\xfe not text", "not a text file"),
        (b"values = 3\n", "no [values] table"),
        (b"[values]\n[values.x]\ny = 1\n", "[values] x = {'y': 1} is not a finite number"),
        (b'[values]\n"ground.mu" = nan\n', "[values] ground.mu = nan is not a finite number"),
        (b"[values]\nnot_a_parameter = 1.0\n", "'not_a_parameter' is not a parameter of this robot's prediction model"),
        (b"[values\n", "not valid TOML"),
    ],
)
def test_a_bad_model_file_exits_2_with_the_file_named(content, named, tmp_path, capsys, no_runs):
    path = tmp_path / "model.toml"
    path.write_bytes(content)
    assert main(["run", "circle-disturbance", "--set", f"model.file={path}", "--check"]) == 2
    err = capsys.readouterr().err
    assert f"model.file {path}: " in err and named in err and "Traceback" not in err, err


@pytest.mark.parametrize("where", ["scenario", "--gains"])
def test_a_binary_scenario_or_gains_file_exits_2_with_the_file_named(where, tmp_path, capsys, no_runs):
    path = tmp_path / "bad.toml"
    path.write_bytes(b"\x00\x01\xff\xfe not text")
    args = [str(path)] if where == "scenario" else ["circle-disturbance", "--gains", str(path)]
    assert main(["run", *args, "--check"]) == 2
    err = capsys.readouterr().err
    assert f"{path}: not a text file" in err and "Traceback" not in err


def test_check_runs_nothing_and_says_so(tmp_path, capsys, no_runs):
    assert main(["compare", "circle-disturbance", "--check", "--out", str(tmp_path / "c")]) == 0
    assert "nothing was run" in capsys.readouterr().out and not (tmp_path / "c").exists()


# ---------------------------------------------------------------- the fuzz pass over every key


def _scenario_keys() -> list[tuple[str, type, object]]:
    """Every key of a scenario file as (key path, its type hint, a valid value of the table it is
    in), from the dataclasses as scripts/gen_key_reference.py enumerates them."""
    spec = importlib.util.spec_from_file_location("gen_key_reference", ROOT / "scripts" / "gen_key_reference.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    from ssmm_pin.scenarios.config import element_types, keys

    out = []
    for path, heading, cls in gen.tables():
        hints = typing.get_type_hints(cls)
        for name in keys(cls):
            hint, args = hints[name], element_types(hints[name])
            if dataclasses.is_dataclass(hint) or (args and dataclasses.is_dataclass(args[0])):
                continue  # a table of its own: its keys are listed with it
            out.append((f"{path}.{name}" if path else name, hint, heading))
    return out


KEYS = _scenario_keys()
#: Values a user might type, as TOML text after ``KEY=`` (a bare word is read as a string).
SPECIAL = [
    "nan", "inf", "-inf", "+nan", "1e309", "-1e309", "1e300", "-1e300", "1e-300", "0", "-0.0", "-1", "-1.5",
    "9223372036854775807", "-9223372036854775808", "123456789012345678901234567890", "''", "", " ", "[]",
    "[nan]", "[1e300, 1e300, 1e300]", "[-1, -1, -1]", "[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]", "true", "false",
    "{}", "{a = 1}", "'☃ 🤖 ü'", "ünïcödé", "'\\u0000'", "[[1]]", "'nan'", "0x10", "1979-05-27",
]  # fmt: skip
VALUES = st.one_of(
    st.sampled_from(SPECIAL),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-(2**70), max_value=2**70).map(str),
    st.lists(st.floats(allow_nan=True, allow_infinity=True).map(repr), max_size=6).map(lambda v: f"[{', '.join(v)}]"),
    st.text(max_size=12),
)
#: Patches are an array of tables: each of their keys is set in a patch that is valid otherwise.
PATCH = {"name": "'p'", "surface": "'custom'", "center": "[0.0, 0.0]", "size": "[1.0, 1.0]", "mu": "0.5"}


def _override(key: str, raw: str) -> tuple[str, str]:
    """The ``--set`` text for ``key`` = ``raw`` and the key path the error must name."""
    if key.startswith("terrain.patches."):
        field = key.rsplit(".", 1)[1]
        table = ", ".join(f"{k} = {raw if k == field else v}" for k, v in PATCH.items())
        return f"terrain.patches=[{{{table}}}]", "terrain.patches"
    return f"{key}={raw}", key


def _names(message: str, key: str) -> bool:
    """Whether ``message`` names ``key``: its path, or its table's path and its name."""
    table, _, name = key.rpartition(".")
    return key in message or (name in message and (not table or table in message))


@pytest.fixture(scope="module")
def quick_reach():
    """The arm square's refusal without its slow search for a centre the arm would reach (the
    search is tests/test_arms.py's)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("ssmm_pin.reference.arm.reachable_center", lambda robot, square, seed=0: None)
        yield


@pytest.mark.slow  # each key's 15 examples take about 0.3 s: all of them, about 40 s
@pytest.mark.parametrize("key", [k for k, *_ in KEYS])
@settings(
    max_examples=8,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(raw=VALUES)
@example(raw="nan")  # each kind for every key, and 8 drawn values on top
@example(raw="-inf")
@example(raw="1e300")
@example(raw="-1")
@example(raw="")
@example(raw="'☃ ü'")
@example(raw="[true, 'x']")
def test_fuzz_every_scenario_key_is_refused_with_its_name_or_accepted(key, raw, tmp_path, capsys, quick_reach):
    """``ssmm-pin run --check`` with ``--set KEY=VALUE``: exit 2 with a message naming the key,
    or 0 (a valid value: the inputs checked, nothing run); never a traceback, and within bounded
    memory (no value makes the check allocate a problem)."""
    override, named = _override(key, raw)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    rc = main(
        [
            "run",
            "circle-disturbance",
            "--controller",
            "rnmpc",
            "--set",
            override,
            "--check",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err
    assert rc in (0, 2), (override, rc, err)
    assert "Traceback" not in err
    if rc == 2:
        assert err.startswith("ssmm-pin: error: ") and _names(err, named), (override, err)
    else:
        load_scenario("circle-disturbance", [override])  # accepted: a valid scenario
    assert (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) * 1024 < 1e9
    assert not (tmp_path / "o").exists()


def test_the_fuzz_covers_every_key_of_the_reference():
    reference = (ROOT / "docs" / "reference" / "scenario-keys.md").read_text()
    assert len(KEYS) > 100 and all(f"| `{key.rsplit('.', 1)[-1]}` |" in reference for key, *_ in KEYS)
    with pytest.raises(ScenarioError):
        load_scenario("circle-disturbance", [_override("terrain.patches.mu", "nan")[0]])


def test_tables_are_written_whole_in_their_columns_and_read_back(tmp_path):
    from ssmm_pin.files import read_csv, write_csv

    path = tmp_path / "out" / "t.csv"
    assert read_csv(path) == []  # no table yet: no rows
    write_csv(path, [{"b": 2, "a": 1, "extra": 9}, {"a": 3}], ["a", "b"])
    assert path.read_bytes() == b"a,b\r\n1,2\r\n3,\r\n"  # csv's own line ends; a missing value is empty
    assert read_csv(path) == [{"a": "1", "b": "2"}, {"a": "3", "b": ""}]
    assert [p.name for p in path.parent.iterdir()] == ["t.csv"]  # no temporary file left


@pytest.mark.parametrize(
    "content, named",
    [(b"\xff\xfe not text", "not a text file (a thing is TOML)"), (b"[a\n", "not valid TOML (")],
)
def test_a_toml_file_that_cannot_be_read_is_a_named_scenario_error(content, named, tmp_path):
    from ssmm_pin.errors import ScenarioError
    from ssmm_pin.files import read_toml

    path = tmp_path / "x.toml"
    path.write_bytes(content)
    with pytest.raises(ScenarioError, match=rf"^--thing {path}: {re.escape(named)}"):
        read_toml(path, f"--thing {path}", "a thing")
    with pytest.raises(ScenarioError, match=rf"^--thing {tmp_path}: cannot read it \(\[Errno 21\] Is a directory"):
        read_toml(tmp_path, f"--thing {tmp_path}", "a thing")
    path.write_text('[a]\nb = "c"\n')
    assert read_toml(path, "x", "a thing") == {"a": {"b": "c"}}
