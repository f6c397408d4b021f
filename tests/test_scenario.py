"""Scenario tables are read into the parameter dataclasses themselves: every NMPC and MuJoCo
setting is a key, in a file and as ``--set``; bad keys and values are named errors; a saved
``scenario.toml`` loads back to the same scenario; the key reference is what the dataclasses say."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import tomli_w

from ssmm_pin.control.nmpc.params import SENSITIVITIES, SOLVERS, WEIGHT_FIELDS, NmpcParams
from ssmm_pin.errors import ScenarioError
from ssmm_pin.plant.mujoco import MujocoParams
from ssmm_pin.scenarios.config import build
from ssmm_pin.scenarios.scenario import available_scenarios, load_scenario, scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
#: A valid value other than the default of each string-valued setting.
OTHER_CHOICE = {
    "solver": SOLVERS[1],
    "qp_solver": "qrqp",
    "sensitivities": SENSITIVITIES[1],
    "passivity": "error",
    "disturbance_model": "input",
}


def other_value(cls, name: str):
    """A valid value of ``cls``' field ``name`` that is not its default (as TOML data)."""
    default = getattr(cls(), name)
    hint = typing.get_type_hints(cls)[name]
    if name in OTHER_CHOICE:
        return OTHER_CHOICE[name]
    if hint is bool:
        return not default
    if hint is int:
        return default + 1
    if hint is float:
        return 1.0 if default == 0 or math.isinf(default) else default * 1.5
    if isinstance(default, tuple):
        return [2 * v + 1 for v in default]
    raise AssertionError(f"{cls.__name__}.{name}: no other value known for {hint}; add one to OTHER_CHOICE")


def toml_value(value) -> str:
    return tomli_w.dumps({"v": value})[4:].strip()


def as_loaded(value):
    return tuple(float(v) for v in value) if isinstance(value, list) else value


NMPC_KEYS = [f.name for f in dataclasses.fields(NmpcParams) if f.name not in ("dt", *WEIGHT_FIELDS)]
NMPC_KEYS += ["disturbance_model"]
MUJOCO_KEYS = [f.name for f in dataclasses.fields(MujocoParams)]


@pytest.mark.parametrize("name", NMPC_KEYS)
def test_every_nmpc_setting_is_a_control_key_in_a_file_and_as_set(name):
    from ssmm_pin.scenarios.sections import ControlSpec

    value = other_value(ControlSpec, name)
    scen = scenario_from_dict({"name": "t", "duration": 1.0, "control": {name: value}})
    assert getattr(scen.control, name) == as_loaded(value) != getattr(ControlSpec(), name)
    over = load_scenario("circle-disturbance", [f"control.{name}={toml_value(value)}"])
    assert getattr(over.control, name) == as_loaded(value)
    assert tomllib.loads(over.to_toml())["control"][name] == value  # the run folder records it
    if name != "disturbance_model":
        assert over.control.nmpc_options()[name] == as_loaded(value)  # and the controller gets it


@pytest.mark.parametrize("mpc", ["nmpc", "rnmpc", "ofnmpc"])
@pytest.mark.parametrize("name", WEIGHT_FIELDS)
def test_every_weight_is_a_key_of_each_mpc_in_a_file_and_as_set_and_reaches_only_that_mpc(name, mpc):
    from ssmm_pin.control.nmpc import NmpcWeights
    from ssmm_pin.scenarios.sections import ControlSpec

    value = other_value(NmpcWeights, name)
    scen = scenario_from_dict({"name": "t", "duration": 1.0, "weights": {mpc: {name: value}}})
    assert getattr(scen.weights.of(mpc), name) == as_loaded(value) != getattr(NmpcWeights(), name)
    over = load_scenario("circle-disturbance", [f"weights.{mpc}.{name}={toml_value(value)}"])
    assert getattr(over.weights.of(mpc), name) == as_loaded(value)
    assert tomllib.loads(over.to_toml())["weights"][mpc][name] == value  # the run folder records it
    others = [m for m in ("nmpc", "rnmpc", "ofnmpc") if m != mpc]
    world = load_scenario("circle-disturbance")  # the others keep the world's (tuned or Table 2's)
    assert all(over.weights.of(m) == world.weights.of(m) for m in others)
    assert name not in ControlSpec().nmpc_options() and name not in tomllib.loads(over.to_toml())["control"]
    # the older spelling, [control] (older run folders), is every MPC's, under its own table
    older = load_scenario("circle-disturbance", [f"control.{name}={toml_value(value)}"])
    assert all(getattr(older.weights.of(m), name) == as_loaded(value) for m in ("nmpc", "rnmpc", "ofnmpc"))
    own = scenario_from_dict(
        {"name": "t", "duration": 1.0, "control": {name: value}, "weights": {mpc: {name: [1.0, 1.0, 1.0]}}}
    )
    assert getattr(own.weights.of(mpc), name) == (1.0, 1.0, 1.0)
    assert all(getattr(own.weights.of(m), name) == as_loaded(value) for m in others)


@pytest.mark.parametrize("name", MUJOCO_KEYS)
def test_every_mujoco_setting_is_a_plant_mujoco_key_in_a_file_and_as_set(name):
    value = other_value(MujocoParams, name)
    if name == "wheel_rated_speed":  # stays below the max speed
        value = MujocoParams().wheel_max_speed / 1.5
    scen = scenario_from_dict({"name": "t", "duration": 1.0, "plant": {"mujoco": {name: value}}})
    assert getattr(scen.plant.mujoco, name) == value != getattr(MujocoParams(), name)
    over = load_scenario("circle-disturbance", ["plant.engine=mujoco", f"plant.mujoco.{name}={toml_value(value)}"])
    assert getattr(over.plant.mujoco_params(), name) == value
    assert tomllib.loads(over.to_toml())["plant"]["mujoco"][name] == value


def test_the_flat_plant_spelling_of_older_run_folders_is_read_as_plant_mujoco():
    flat = {"engine": "mujoco", "mujoco_timestep": 0.002, "mujoco_impratio": 5.0, "wheel_mass": 0.7}
    scen = scenario_from_dict({"name": "t", "duration": 1.0, "plant": flat})
    assert (scen.plant.mujoco.timestep, scen.plant.mujoco.impratio, scen.plant.mujoco.wheel_mass) == (0.002, 5.0, 0.7)
    with pytest.raises(ScenarioError, match=r"plant.wheel_mass: the same setting as plant.mujoco.wheel_mass"):
        scenario_from_dict({"name": "t", "duration": 1.0, "plant": {"wheel_mass": 0.7, "mujoco": {"wheel_mass": 0.6}}})


def test_the_nmpc_interval_is_the_control_period_not_a_key_of_its_own():
    scen = load_scenario("circle-disturbance", ["timing.control_period=0.1"])
    assert scen.control.dt == 0.1 and "dt" not in tomllib.loads(scen.to_toml())["control"]
    with pytest.raises(ScenarioError, match=r"control.dt: is not a key of control: .*timing.control_period"):
        load_scenario("circle-disturbance", ["control.dt=0.1"])


@pytest.mark.parametrize(
    ("override", "pattern"),
    [
        ("control.horizn=3", r"control: unknown key 'horizn' \(valid: \['horizon'"),
        ("plant.mujoco.tyre=3", r"plant.mujoco: unknown key 'tyre' \(valid: \['timestep'"),
        ("plant.mujoco=3", r"plant.mujoco: expected a table, got 3"),
        ("control.horizon=big", r"control.horizon: expected an integer, got 'big'"),
        ("control.codegen=1", r"control.codegen: expected true or false, got 1"),
        ("weights.nmpc.q_u=[1.0, 'a', 2.0]", r"weights.nmpc.q_u\[1\]: expected a number, got 'a'"),
        ("control.passivity=3", r"control.passivity: expected true, false or a string, got 3"),
        ("control.passivity=lyapunov", r"control: nmpc.passivity: unknown mode 'lyapunov' \(valid: false"),
        ("control.sqp_tol=0.0", r"control: nmpc: need max_iter >= 1 and sqp_tol > 0"),
        ("weights.ofnmpc.p_n_vel=[1.0]", r"weights.ofnmpc: p_n_vel: needs >= 3 finite weights >= 0"),
        ("control.time_limit=0.0", r"control: nmpc.time_limit: needs a time > 0 s \(inf: no limit\), got 0.0"),
        ("control.disturbance_model=output", r"control.disturbance_model: unknown 'output' \(valid: none, input"),
        ("plant.mujoco.timestep=0.5", r"plant.mujoco: .*needs 0 < dt <= 0.01 s, got 0.5"),
        ("plant.mujoco.wheel_rated_speed=50.0", r"plant.mujoco: .*need 0 < rated < max"),
        ("initial.offset=[1.0, 2.0]", r"initial.offset: expected a list of 3 values, got \[1.0, 2.0\]"),
    ],
)
def test_unknown_keys_and_bad_values_are_named_errors(override, pattern):
    with pytest.raises(ScenarioError, match=pattern) as err:
        load_scenario("circle-disturbance", [override])
    assert "circle-disturbance.toml" in str(err.value)


def _same(a, b) -> bool:
    return dataclasses.replace(a, source="") == dataclasses.replace(b, source="")


@pytest.mark.parametrize("name", sorted(available_scenarios()))
def test_a_saved_scenario_toml_loads_back_to_the_same_scenario(name):
    scen = load_scenario(name)
    again = scenario_from_dict(tomllib.loads(scen.to_toml()), "scenario.toml")
    assert _same(again, scen) and again.to_toml() == scen.to_toml()


def test_a_saved_scenario_with_every_kind_of_override_loads_back_the_same():
    sets = [
        "control.solver=sqp",
        "control.passivity=false",
        "control.error_penalty=inf",
        "weights.rnmpc.p_n_vel=[0.5, 0.5, 0.1]",
        "plant.engine=mujoco",
        "plant.mujoco.tyre_stiffness=0.0",
        "timing.control_period=0.1",
        "condition.seed=3",
    ]
    scen = load_scenario("square-mismatch", sets, gains=["hand-tuned"])
    again = scenario_from_dict(tomllib.loads(scen.to_toml()), "scenario.toml")
    assert _same(again, scen) and again.control.dt == 0.1 and again.control.passivity is False
    assert math.isinf(again.control.error_penalty) and again.gains == ("tuned-mujoco", "hand-tuned")


@dataclass(frozen=True)
class _Leaf:
    mode: typing.Literal["a", "b"] = "a"
    flag: bool | str = False


@dataclass(frozen=True)
class _Node:
    leaf: _Leaf = field(default_factory=_Leaf)
    leaves: tuple[_Leaf, ...] = ()
    pair: tuple[float, float] = (0.0, 0.0)
    names: tuple[str, ...] = ()


def test_the_loader_reads_nested_tables_arrays_of_tables_literals_and_fixed_lists():
    node = build(_Node, {"leaf": {"mode": "b"}, "leaves": [{"flag": "x"}, {}], "pair": [1, 2], "names": ["p"]}, "t")
    assert node == _Node(_Leaf("b"), (_Leaf(flag="x"), _Leaf()), (1.0, 2.0), ("p",))
    assert isinstance(node.pair[0], float)
    for data, pattern in (
        ({"leaf": {"mode": "c"}}, r"t: leaf.mode: expected one of 'a', 'b', got 'c'"),
        ({"leaves": [{}, {"mood": "a"}]}, r"t: leaves\[1\]: unknown key 'mood'"),
        ({"leaves": {}}, r"t: leaves: expected an array of tables"),
        ({"names": [1]}, r"t: names\[0\]: expected a string, got 1"),
    ):
        with pytest.raises(ScenarioError, match=pattern):
            build(_Node, data, "t")


def test_the_key_reference_is_what_the_dataclasses_say():
    """docs/reference/scenario-keys.md and the summary of docs/concepts/scenarios.md are
    generated from the dataclasses; a field added, renamed or re-documented without running
    ``python scripts/gen_key_reference.py`` fails here."""
    spec = importlib.util.spec_from_file_location("gen_key_reference", ROOT / "scripts" / "gen_key_reference.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    for page, text in gen.generated().items():
        assert page.read_text() == text, (
            f"{page.relative_to(ROOT)} is out of date: run python scripts/gen_key_reference.py"
        )
    full = (ROOT / "docs/reference/scenario-keys.md").read_text()
    for name in [*NMPC_KEYS, *MUJOCO_KEYS]:
        assert f"| `{name}` |" in full, name
    assert "## `[plant.mujoco]`" in full and "## `[[terrain.patches]]`" in full


def test_the_cli_refuses_a_bad_plant_mujoco_key_by_name(tmp_path, capsys):
    from ssmm_pin.cli import main

    out = tmp_path / "run"
    assert (
        main(["run", "circle-disturbance", "--controller", "pid", "--out", str(out), "--set", "plant.mujoco.tyre=1"])
        == 2
    )
    assert "plant.mujoco: unknown key 'tyre'" in capsys.readouterr().err and not out.exists()


def test_the_loader_leaves_the_callers_tables_as_they_were():
    data = {"engine": "mujoco", "wheel_mass": 0.7, "mujoco": {"timestep": 0.002}}
    from ssmm_pin.scenarios.sections import PlantSpec

    plant = build(PlantSpec, data, "t", "plant")
    assert (plant.mujoco.wheel_mass, plant.mujoco.timestep) == (0.7, 0.002)
    assert data == {"engine": "mujoco", "wheel_mass": 0.7, "mujoco": {"timestep": 0.002}}
