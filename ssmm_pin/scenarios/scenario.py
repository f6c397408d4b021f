"""Scenarios: TOML files loaded into frozen, validated parameters.

A scenario file has a top level (``name``, ``description``, ``duration``, ``gains``) and a table
per part it sets, each read by :func:`~ssmm_pin.scenarios.config.build` into that part's own
parameter dataclass: ``[path]``, ``[reference]`` (a trajectory from outside instead of the path,
:class:`~ssmm_pin.scenarios.sections.ReferenceSpec`), ``[arm]``, ``[disturbance]``, ``[terrain]`` (with
``[[terrain.patches]]``), ``[contact]``, ``[mismatch]``, ``[timing]``, ``[plant]`` (the world's
engine, with ``[plant.mujoco]`` :class:`~ssmm_pin.plant.mujoco_world.MujocoParams`),
``[initial]``, ``[control]`` (every :class:`~ssmm_pin.control.NmpcParams` setting but the
weights), ``[weights]`` (each MPC's weights, :class:`~ssmm_pin.scenarios.sections.MpcWeights`),
``[pid]`` (:class:`~ssmm_pin.control.PidGains`), ``[adrc]`` (:class:`~ssmm_pin.control.AdrcParams`),
``[offset_free]`` (:class:`~ssmm_pin.control.OffsetFreeParams`), ``[model]`` (what the
controllers predict with, :class:`~ssmm_pin.scenarios.sections.ModelSpec`), ``[condition]`` (a
random disturbed and mismatched condition, :mod:`ssmm_pin.scenarios.conditions`), and the
table of each controller from outside by its name (:attr:`Scenario.tables`,
:mod:`ssmm_pin.control.registry`); every key is optional except ``name`` and ``duration``. The
``[pid]``, ``[adrc]``, ``[offset_free]`` and ``[weights]`` tables start from the gains shipped
for the scenario's world (``tuned-pinocchio`` or ``tuned-mujoco``,
:func:`~ssmm_pin.scenarios.gains.world_gains`); the top-level ``gains`` list records which
gains files were applied. An unknown key, a wrong type or a bad value is a
:class:`~ssmm_pin.errors.ScenarioError` naming the file and the key.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import tomli_w

from ssmm_pin.control import MPCS
from ssmm_pin.control.adrc import AdrcParams
from ssmm_pin.control.nmpc.params import WEIGHT_FIELDS
from ssmm_pin.control.offset_free import OffsetFreeParams
from ssmm_pin.control.pid import PidGains
from ssmm_pin.errors import ScenarioError
from ssmm_pin.limits import MEMORY_SHARE, memory_bytes
from ssmm_pin.plant import ContactParams, SpeedDisturbance, Terrain
from ssmm_pin.reference import ArmSquare
from ssmm_pin.scenarios.conditions import DRAWN_KEYS, Condition
from ssmm_pin.scenarios.conditions import apply as apply_condition
from ssmm_pin.scenarios.config import build
from ssmm_pin.scenarios.gains import (
    GAIN_SECTIONS,
    available_gains,
    available_scenarios,
    gains_overrides,
    merged_table,
    read_gains,
    scenario_dir,
    world_gains,
)
from ssmm_pin.scenarios.sections import (
    ENGINES,
    ControlSpec,
    Initial,
    Mismatch,
    ModelSpec,
    MpcWeights,
    PathSpec,
    PlantSpec,
    ReferenceSpec,
    Timing,
)

__all__ = [
    "ENGINES",
    "GAIN_SECTIONS",
    "ControlSpec",
    "Initial",
    "Mismatch",
    "ModelSpec",
    "MpcWeights",
    "PathSpec",
    "PlantSpec",
    "ReferenceSpec",
    "Scenario",
    "Timing",
    "available_gains",
    "available_scenarios",
    "gains_overrides",
    "load_scenario",
    "parse_override",
    "read_gains",
    "scenario_dir",
    "scenario_from_dict",
    "world_gains",
]


#: What a run keeps per control step while it runs [bytes] (the rows of its time series as NumPy
#: arrays in lists; about 1.5 kB measured with the paper's robot, rounded up for bigger arms).
BYTES_PER_STEP = 4096


@dataclass(frozen=True)
class Scenario:
    """One experiment: what the world is, what the robot must track, for how long.

    Attributes:
        name: the scenario's name (run folders and reports show it).
        duration: length of the run [s].
        description: one line on what the scenario tests.
        gains: the gains files laid under the ``[pid]``, ``[adrc]``, ``[offset_free]`` and
            ``[weights]`` tables, by shipped name or path (default: the world's,
            ``tuned-pinocchio`` or ``tuned-mujoco``).
        tables: the tables of controllers from outside (:mod:`ssmm_pin.control.registry`), by the
            controller's name, read into its parameters dataclass when it is built.
    """

    derived_keys: ClassVar[dict[str, str]] = {
        "source": "the loader records where the scenario was read from",
        "tables": "a controller from outside reads the top-level table of its own name",
    }

    name: str
    duration: float
    description: str = ""
    path: PathSpec = field(default_factory=PathSpec)
    reference: ReferenceSpec = field(default_factory=ReferenceSpec)
    arm: ArmSquare = field(default_factory=ArmSquare)
    disturbance: SpeedDisturbance = field(default_factory=lambda: SpeedDisturbance(enabled=False))
    terrain: Terrain = field(default_factory=Terrain)
    contact: ContactParams = field(default_factory=ContactParams)
    mismatch: Mismatch = field(default_factory=Mismatch)
    timing: Timing = field(default_factory=Timing)
    plant: PlantSpec = field(default_factory=PlantSpec)
    initial: Initial = field(default_factory=Initial)
    control: ControlSpec = field(default_factory=ControlSpec)
    weights: MpcWeights = field(default_factory=MpcWeights)
    pid: PidGains = field(default_factory=PidGains)
    adrc: AdrcParams = field(default_factory=AdrcParams)
    offset_free: OffsetFreeParams = field(default_factory=OffsetFreeParams)
    model: ModelSpec = field(default_factory=ModelSpec)
    condition: Condition = field(default_factory=Condition)
    gains: tuple[str, ...] = ()
    tables: dict = field(default_factory=dict)
    source: str = ""

    def __post_init__(self):
        where = self.source or "scenario"
        if not (self.duration > 0 and math.isfinite(self.duration)):
            raise ScenarioError(f"{where}: duration must be > 0 s and finite, got {self.duration}")
        if self.duration < self.timing.control_period * (1 - 1e-9):
            raise ScenarioError(
                f"{where}: duration {self.duration:g} s is shorter than one control period "
                f"(timing.control_period = {self.timing.control_period:g} s): a run needs at least one control step"
            )
        steps = self.duration / self.timing.control_period
        need, have = steps * BYTES_PER_STEP, memory_bytes()
        if need > MEMORY_SHARE * have:
            longest = MEMORY_SHARE * have / BYTES_PER_STEP * self.timing.control_period
            raise ScenarioError(
                f"{where}: duration {self.duration:g} s is {steps:.3g} control steps, whose time series "
                f"(~{BYTES_PER_STEP} bytes a step) would need {need / 1e9:.3g} GB of this machine's "
                f"{have / 1e9:.3g} GB; the longest run here is {longest:.4g} s"
            )
        if self.control.dt != self.timing.control_period:  # one fact: the NMPC's interval
            object.__setattr__(self, "control", dataclasses.replace(self.control, dt=self.timing.control_period))

    def to_dict(self) -> dict:
        """The scenario as plain TOML-able data (what was run, overrides applied)."""
        d = dataclasses.asdict(self)
        d.pop("source")
        d.update(d.pop("tables"))
        if not self.reference.active:
            d.pop("reference")
        d["gains"] = list(self.gains)
        for key in ControlSpec.derived_keys:  # dt: timing.control_period; the weights: [weights]
            d["control"].pop(key)
        if not self.condition.active:
            d.pop("condition")
        d["terrain"]["patches"] = [
            {k: v for k, v in p.items() if not (k == "mu" and p["surface"] != "custom")}
            for p in d["terrain"]["patches"]
        ]
        return d

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def nmpc_options(self, controller: str) -> dict:
        """Keyword arguments for the :class:`~ssmm_pin.control.NmpcParams` of the NMPC controller
        ``controller`` ("nmpc", "rnmpc", "ofnmpc"): ``[control]``'s settings and the MPC's own
        weights (``[weights.<mpc>]``)."""
        return {**self.control.nmpc_options(), **self.weights.of(self.control.mpc(controller)).as_dict()}

    def weights_source(self, mpc: str) -> str:
        """Where the weights of the MPC ``mpc`` came from: the last of :attr:`gains` that has a
        ``[weights.<mpc>]`` table (and whether this scenario or ``--set`` changed them after),
        or Table 2's when none has."""
        mine = self.weights.of(mpc)
        for name in reversed(self.gains):
            table = read_gains(name).get("weights", {}).get(mpc)
            if table is not None:
                if build(type(mine), table, name, f"weights.{mpc}") == mine:
                    return f"gains file {name} ([weights.{mpc}])"
                return f"gains file {name} ([weights.{mpc}]), changed by the scenario or --set"
        if mine == type(mine)():
            files = ", ".join(self.gains) or "none"
            return f"Table 2's (the paper's): no gains file of the scenario ({files}) has [weights.{mpc}]"
        return "the scenario's [weights] table or --set (no gains file has its weights)"

    def with_duration(self, duration: float) -> Scenario:
        return dataclasses.replace(self, duration=float(duration))

    def build_reference(self, robot):
        """The whole-body reference: ``[reference]``'s trajectory (checked feasible) or ``[path]``,
        and the arm's trajectory of the ``[reference]`` file or the ``[arm]`` square."""
        from ssmm_pin.reference import ArmReference, Reference

        base, arm = self.reference.build(robot) if self.reference.active else (self.path.build(), None)
        return Reference(path=base, arm=arm if arm is not None else ArmReference.build(robot, self.arm, self.duration))


def _engine(data: dict) -> str | None:
    """The engine ``data`` (a parsed scenario) names, None if it names no valid one."""
    plant = data.get("plant", {})
    engine = plant.get("engine", "pinocchio") if isinstance(plant, dict) else None
    return engine if engine in ENGINES else None


def _apply_gains(data: dict, source: str) -> tuple[str, ...]:
    """Pop ``data``'s ``gains`` list (default: its world's shipped gains) and lay each file's
    tables under ``data``'s own; the list applied."""
    gains = data.pop("gains", None)
    if gains is None:
        engine = _engine(data)
        gains = [world_gains(engine)] if engine else []
    if not (isinstance(gains, list) and all(isinstance(g, str) for g in gains)):
        raise ScenarioError(f"{source}: gains: expected a list of gains file names or paths, got {gains!r}")
    for gains_file in gains:  # under the file's own [pid] / [adrc] / [weights] tables
        for section, table in read_gains(gains_file).items():
            if not isinstance(data.get(section, {}), dict):
                raise ScenarioError(f"{source}: {section}: expected a table, got {data[section]!r}")
            data[section] = merged_table(table, data.get(section, {}))
    return tuple(gains)


def _older_weights(data: dict, source: str) -> None:
    """Move ``[control]``'s weight keys (their older spelling, one set for every MPC, as older run
    folders hold them) to every MPC's ``[weights.<mpc>]`` table, under what that table sets."""
    control = data.get("control")
    if not isinstance(control, dict):
        return
    older = {k: control.pop(k) for k in WEIGHT_FIELDS if k in control}
    if not older:
        return
    weights = data.setdefault("weights", {})
    if not isinstance(weights, dict):
        raise ScenarioError(f"{source}: weights: expected a table, got {weights!r}")
    for mpc in MPCS:
        table = weights.setdefault(mpc, {})
        if isinstance(table, dict):
            weights[mpc] = {**older, **table}


def scenario_from_dict(data: dict, source: str = "<dict>", any_tables: bool = False) -> Scenario:
    """Validate ``data`` (parsed TOML) into a :class:`Scenario`; ``source`` names it in errors.
    ``any_tables``: keep every unknown top-level table as a controller's (a recorded run of a
    controller from outside is viewed where that controller is not installed)."""
    data = copy.deepcopy(data)
    for key in ("name", "duration"):
        if key not in data:
            raise ScenarioError(f"{source}: missing required key '{key}'")
    _older_weights(data, source)
    gains = _apply_gains(data, source)
    tables = _controller_tables(data, source, any_tables)
    if "condition" in data:
        condition = build(Condition, data["condition"], source, "condition")
        if condition.active:
            data = apply_condition(data, condition, source)
    return build(Scenario, data, source, given={"gains": gains, "source": source, "tables": tables})


def _controller_tables(data: dict, source: str, any_tables: bool = False) -> dict[str, dict]:
    """Pop the top-level tables of controllers from outside (their names: installed, or resolved in
    this process, :func:`~ssmm_pin.control.registry.resolved_names`); another unknown table is an
    error that says what is valid."""
    from ssmm_pin.control.registry import resolved_names
    from ssmm_pin.scenarios.config import keys

    known = resolved_names()
    sections = keys(Scenario)
    tables = {
        k: data.pop(k)
        for k in list(data)
        if (any_tables or k in known) and k not in sections and isinstance(data[k], dict)
    }
    for k, v in data.items():
        if isinstance(v, dict) and k not in sections:
            raise ScenarioError(
                f"{source}: unknown table [{k}] (valid: {[s for s in sections if s not in ('name', 'duration')]}, "
                f"or the table of a controller from outside: known now {sorted(known) or 'none'}; name one by "
                "--controller module:factory, or install it under the entry point group ssmm_pin.controllers)"
            )
    return tables


def parse_override(text: str) -> tuple[list[str], object]:
    """``KEY=VALUE`` (dotted key, TOML value; a bare word is a string) -> (key path, value)."""
    if "=" not in text:
        raise ScenarioError(f"--set {text!r}: expected KEY=VALUE, e.g. disturbance.angular_amplitude=0.2")
    key, raw = text.split("=", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.strip().split("."), value


def _with_overrides(data: dict, overrides) -> dict:
    """A copy of ``data`` with the ``KEY=VALUE`` overrides set."""
    data = copy.deepcopy(data)
    for text in overrides:
        keys, value = parse_override(text)
        node = data
        for k in keys[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise ScenarioError(f"--set {text!r}: '{k}' is not a section")
        node[keys[-1]] = value
    return data


def load_scenario(
    name_or_path: str | Path, overrides: Sequence[str] = (), gains: Sequence[str | Path] = ()
) -> Scenario:
    """Load a shipped scenario by name or any scenario TOML by path, with the ``[pid]`` /
    ``[adrc]`` tables of the ``gains`` files (see :func:`read_gains`) over the file's, and then
    ``KEY=VALUE`` overrides.

    Raises:
        ScenarioError: unknown name (lists the shipped ones), unreadable file, bad key or value.
    """
    path = Path(name_or_path)
    shipped = available_scenarios()
    if str(name_or_path) in shipped:
        path = shipped[str(name_or_path)]
    elif not path.is_file():
        raise ScenarioError(
            f"unknown scenario '{name_or_path}': neither a shipped scenario ({', '.join(shipped)}) nor a file"
        )
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read it ({exc})") from exc
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not a text file (a scenario is TOML)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from exc
    for gains_file in gains:
        for section, table in read_gains(gains_file).items():
            data[section] = merged_table(data.get(section, {}), table)
    merged = _with_overrides(data, overrides)
    condition = merged.get("condition")
    if isinstance(condition, dict) and condition.get("seed", -1) != -1:
        # The draw replaces the file's own values of the drawn keys (for the kind and engine the
        # overrides leave); an override of a drawn key is an error (scenario_from_dict, strict).
        drawn = apply_condition(
            copy.deepcopy(merged), build(Condition, condition, str(path), "condition"), str(path), strict=False
        )
        for section in DRAWN_KEYS:
            data.setdefault(section, {}).update(
                {k: drawn[section][k] for k in DRAWN_KEYS[section] if k in drawn[section]}
            )
        merged = _with_overrides(data, overrides)
    data = merged
    if gains:
        engine = _engine(data)
        defaults = [world_gains(engine)] if engine else []
        data["gains"] = [*data.get("gains", defaults), *map(str, gains)]
    source = str(path) + "".join(f" (with --gains {g})" for g in gains)
    source += f" (with --set {', '.join(overrides)})" if overrides else ""
    return scenario_from_dict(data, source)
