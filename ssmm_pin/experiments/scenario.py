"""Scenarios: TOML files loaded into frozen, validated parameters.

A scenario file has a top level (``name``, ``description``, ``duration``) and sections
``[path]``, ``[arm]``, ``[disturbance]``, ``[terrain]`` (with ``[[terrain.patches]]``),
``[contact]``, ``[mismatch]``, ``[timing]``, ``[plant]`` (the world's engine), ``[initial]``, ``[control]`` (the NMPC), ``[pid]``
(:class:`~ssmm_pin.control.PidGains`), ``[adrc]`` (:class:`~ssmm_pin.control.AdrcParams`),
``[offset_free]`` (:class:`~ssmm_pin.control.OffsetFreeParams`), ``[model]`` (what the
controllers predict with, :class:`ModelSpec`), ``[condition]`` (a random disturbed and mismatched
condition, :mod:`ssmm_pin.experiments.conditions`); every key is optional except
``name`` and ``duration``. The ``[pid]`` and ``[adrc]`` tables start from the gains shipped for the
scenario's world (``tuned-pinocchio`` or ``tuned-mujoco``, :func:`world_gains`); the top-level
``gains`` list records which gains files were applied. An unknown key, a wrong type or a bad value is a
:class:`~ssmm_pin.errors.ScenarioError` naming the file and the key.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import tomllib
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import tomli_w

from ssmm_pin.control.adrc import AdrcParams
from ssmm_pin.control.nmpc.params import NmpcParams as _NmpcParams
from ssmm_pin.control.offset_free import OffsetFreeParams
from ssmm_pin.control.pid import PidGains
from ssmm_pin.errors import ScenarioError, SsmmError
from ssmm_pin.experiments.conditions import DRAWN_KEYS, Condition
from ssmm_pin.experiments.conditions import apply as apply_condition
from ssmm_pin.model.variants import PAPER_MISMATCH
from ssmm_pin.plant import ContactParams, Patch, SpeedDisturbance, Terrain
from ssmm_pin.plant.mujoco import MujocoParams as _MujocoParams
from ssmm_pin.reference import ArmSquare

#: The NMPC's defaults, which the scenarios' ``[control]`` section starts from.
_NMPC_DEFAULTS = _NmpcParams()


@dataclass(frozen=True)
class PathSpec:
    """Base path: ``kind`` is circle (radius, speed), lemniscate (length, width, period) or
    square (side, speed, turn_time); lengths [m], speeds [m/s], times [s]."""

    kind: str = "circle"
    radius: float = 15.0
    speed: float = 0.5
    length: float = 30.0
    width: float = 15.0
    period: float = 190.0
    side: float = 20.0
    turn_time: float = 6.0

    def __post_init__(self):
        if self.kind not in ("circle", "lemniscate", "square"):
            raise ScenarioError(f"path.kind: unknown path '{self.kind}' (valid: circle, lemniscate, square)")

    def build(self):
        from ssmm_pin.reference import Circle, Lemniscate, SquarePath

        if self.kind == "circle":
            return Circle(self.radius, self.speed)
        if self.kind == "lemniscate":
            return Lemniscate(self.length, self.width, self.period)
        return SquarePath(self.side, self.speed, self.turn_time)


@dataclass(frozen=True)
class Mismatch:
    """Model mismatch of section 6.3: relative changes applied to the controller's model."""

    enabled: bool = False
    base_mass: float = PAPER_MISMATCH["base_mass"]
    arm_mass: float = PAPER_MISMATCH["arm_mass"]
    base_inertia: float = PAPER_MISMATCH["base_inertia"]
    link1_length: float = PAPER_MISMATCH["link1_length"]

    def __post_init__(self):
        for f in PAPER_MISMATCH:
            if getattr(self, f) <= -1:
                raise ScenarioError(f"mismatch.{f}: a relative change must be > -1, got {getattr(self, f)}")


@dataclass(frozen=True)
class Timing:
    """``plant_dt`` integration step [s]; ``control_period`` zero-order hold of the controller [s]."""

    plant_dt: float = 0.001
    control_period: float = 0.05

    def __post_init__(self):
        if not (self.plant_dt > 0 and self.control_period > 0):
            raise ScenarioError("timing: plant_dt and control_period must be > 0 s")
        n = round(self.control_period / self.plant_dt)
        if n < 1 or abs(n * self.plant_dt - self.control_period) > 1e-9:
            raise ScenarioError(
                f"timing: control_period {self.control_period} s must be a multiple of plant_dt {self.plant_dt} s"
            )


#: The MuJoCo world's defaults, which the scenarios' ``[plant]`` section starts from.
_MUJOCO_DEFAULTS = _MujocoParams()
_MUJOCO_FIELDS = dataclasses.fields(_MujocoParams)
#: The worlds a scenario can run in (``[plant] engine``).
ENGINES = ("pinocchio", "mujoco")


@dataclass(frozen=True)
class PlantSpec:
    """Which world runs the scenario: ``engine`` "pinocchio" (our plant: Pinocchio's ABA and our
    wheel-terrain law, :class:`~ssmm_pin.plant.Plant`) or "mujoco" (MuJoCo with real wheels,
    :class:`~ssmm_pin.plant.mujoco.MujocoPlant`), and the MuJoCo world's settings:
    ``mujoco_timestep`` [s], ``wheel_mass`` [kg], ``mujoco_impratio``, ``settle_time`` [s],
    ``tyre_stiffness`` [N/m], ``tyre_damping`` [N s/m], ``wheel_rated_speed`` and
    ``wheel_max_speed`` [rad/s] (the drives' torque-speed curve), ``drive_period`` [s]
    (see :class:`~ssmm_pin.plant.mujoco.MujocoParams`)."""

    engine: str = "pinocchio"
    mujoco_timestep: float = _MUJOCO_DEFAULTS.timestep
    wheel_mass: float = _MUJOCO_DEFAULTS.wheel_mass
    mujoco_impratio: float = _MUJOCO_DEFAULTS.impratio
    settle_time: float = _MUJOCO_DEFAULTS.settle_time
    tyre_stiffness: float = _MUJOCO_DEFAULTS.tyre_stiffness
    tyre_damping: float = _MUJOCO_DEFAULTS.tyre_damping
    wheel_rated_speed: float = _MUJOCO_DEFAULTS.wheel_rated_speed
    wheel_max_speed: float = _MUJOCO_DEFAULTS.wheel_max_speed
    drive_period: float = _MUJOCO_DEFAULTS.drive_period

    def __post_init__(self):
        if self.engine not in ENGINES:
            raise ScenarioError(f"plant.engine: unknown engine '{self.engine}' (valid: {', '.join(ENGINES)})")
        self.mujoco_params()  # validated where they are defined

    def mujoco_params(self) -> _MujocoParams:
        """The MuJoCo world's settings (the ``mujoco_`` prefix of a key dropped)."""
        keys = {f.name: f"mujoco_{f.name}" if hasattr(self, f"mujoco_{f.name}") else f.name for f in _MUJOCO_FIELDS}
        return _MujocoParams(**{name: getattr(self, key) for name, key in keys.items()})


@dataclass(frozen=True)
class ControlSpec:
    """NMPC settings of the scenario; the defaults are :class:`~ssmm_pin.control.NmpcParams`' own,
    so a run folder's ``scenario.toml`` records the values the controller used.

    Weights: layout of each list: base heading, base along-track, then one value per arm joint;
    the last value repeats for longer arms, so the 3R values (Table 2's by default) carry over to
    any arm and a full list sets every joint. Solver settings: ``solver`` ("rti", "sqp", "ipopt",
    "fatrop", "sqpmethod"), ``qp_solver`` ("proxqp-dense" or a CasADi conic plugin),
    ``sensitivities`` ("frozen", "exact"), ``passivity`` (false, "energy": the constraint of eq.
    10-14, true is read as it; "error": a decrease of the tracking error's storage, with
    ``error_lambda``, ``error_gain``, ``error_lateral``, ``error_penalty``),
    ``horizon`` (N), ``passivity_soc`` (second-order corrections of the active passivity rows per
    QP), ``rti_max_iter`` and ``rti_step_tol`` (when "rti" iterates again). Validated by :class:`~ssmm_pin.control.NmpcParams`.
    """

    q_pos: tuple[float, ...] = _NMPC_DEFAULTS.q_pos
    q_vel: tuple[float, ...] = _NMPC_DEFAULTS.q_vel
    q_u: tuple[float, ...] = _NMPC_DEFAULTS.q_u
    p_n: tuple[float, ...] = _NMPC_DEFAULTS.p_n
    solver: str = _NMPC_DEFAULTS.solver
    qp_solver: str = _NMPC_DEFAULTS.qp_solver
    sensitivities: str = _NMPC_DEFAULTS.sensitivities
    passivity: bool | str = _NMPC_DEFAULTS.passivity
    horizon: int = _NMPC_DEFAULTS.horizon
    passivity_soc: int = _NMPC_DEFAULTS.passivity_soc
    rti_max_iter: int = _NMPC_DEFAULTS.rti_max_iter
    rti_step_tol: float = _NMPC_DEFAULTS.rti_step_tol
    error_lambda: float = _NMPC_DEFAULTS.error_lambda
    error_gain: float = _NMPC_DEFAULTS.error_gain
    error_lateral: float = _NMPC_DEFAULTS.error_lateral
    error_penalty: float = _NMPC_DEFAULTS.error_penalty
    disturbance_model: str = "none"

    def __post_init__(self):
        from ssmm_pin.control import DISTURBANCE_MODELS

        if self.disturbance_model not in DISTURBANCE_MODELS:
            raise ScenarioError(
                f"control.disturbance_model: unknown '{self.disturbance_model}' (valid: {', '.join(DISTURBANCE_MODELS)}: "
                "'input' makes the NMPC predict with an input-disturbance estimate, as 'ofnmpc')"
            )
        for name in ("q_pos", "q_vel", "q_u", "p_n"):
            values = tuple(float(v) for v in getattr(self, name))
            object.__setattr__(self, name, values)
            if len(values) < 3 or min(values) < 0:
                raise ScenarioError(
                    f"{name}: needs >= 3 weights >= 0 (base heading, along, arm...), got {values} "
                    f"(Table 2's: {getattr(_NMPC_DEFAULTS, name)})"
                )
        # The solver settings are validated where they are defined; the passivity mode recorded
        # as NmpcParams reads it (true: "energy").
        object.__setattr__(self, "passivity", _NmpcParams(**self.nmpc_options()).passivity)

    def nmpc_options(self) -> dict:
        """Keyword arguments for :class:`~ssmm_pin.control.NmpcParams`."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "disturbance_model"}


@dataclass(frozen=True)
class ModelSpec:
    """What the controllers predict with: ``file``, a model file of ``ssmm-pin identify``
    (:mod:`ssmm_pin.experiments.identify`; empty: the robot's nominal model), whose values
    replace those entries of the NMPC's and the ADRC's nominal model (data: no recompile). A
    relative path is taken from the working directory."""

    file: str = ""

    def values(self) -> dict[str, float]:
        """The model file's values (empty without a file).

        Raises:
            ScenarioError: the file is missing or not a model file.
        """
        if not self.file:
            return {}
        from ssmm_pin.experiments.identify import read_model_file

        return read_model_file(self.file)


@dataclass(frozen=True)
class Initial:
    """Initial base pose offset from the reference's start: ``offset`` = (dx [m], dy [m], dyaw [rad])."""

    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "offset", tuple(float(v) for v in self.offset))
        if len(self.offset) != 3:
            raise ScenarioError(f"initial.offset: needs (dx, dy, dyaw), got {self.offset}")


#: What a run keeps per control step while it runs [bytes] (the rows of its time series as NumPy
#: arrays in lists; about 1.5 kB measured with the paper's robot, rounded up for bigger arms).
BYTES_PER_STEP = 4096
#: A run may use at most this share of the machine's memory for its time series [-].
MEMORY_SHARE = 0.5


def memory_bytes() -> int:
    """The machine's physical memory [bytes]."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


@dataclass(frozen=True)
class Scenario:
    """One experiment: what the world is, what the robot must track, for how long."""

    name: str
    duration: float
    description: str = ""
    path: PathSpec = field(default_factory=PathSpec)
    arm: ArmSquare = field(default_factory=ArmSquare)
    disturbance: SpeedDisturbance = field(default_factory=lambda: SpeedDisturbance(enabled=False))
    terrain: Terrain = field(default_factory=Terrain)
    contact: ContactParams = field(default_factory=ContactParams)
    mismatch: Mismatch = field(default_factory=Mismatch)
    timing: Timing = field(default_factory=Timing)
    plant: PlantSpec = field(default_factory=PlantSpec)
    initial: Initial = field(default_factory=Initial)
    control: ControlSpec = field(default_factory=ControlSpec)
    pid: PidGains = field(default_factory=PidGains)
    adrc: AdrcParams = field(default_factory=AdrcParams)
    offset_free: OffsetFreeParams = field(default_factory=OffsetFreeParams)
    model: ModelSpec = field(default_factory=ModelSpec)
    condition: Condition = field(default_factory=Condition)
    gains: tuple[str, ...] = ()
    source: str = ""

    def __post_init__(self):
        where = self.source or "scenario"
        if not (self.duration > 0 and math.isfinite(self.duration)):
            raise ScenarioError(f"{where}: duration must be > 0 s and finite, got {self.duration}")
        steps = self.duration / self.timing.control_period
        need, have = steps * BYTES_PER_STEP, memory_bytes()
        if need > MEMORY_SHARE * have:
            longest = MEMORY_SHARE * have / BYTES_PER_STEP * self.timing.control_period
            raise ScenarioError(
                f"{where}: duration {self.duration:g} s is {steps:.3g} control steps, whose time series "
                f"(~{BYTES_PER_STEP} bytes a step) would need {need / 1e9:.3g} GB of this machine's "
                f"{have / 1e9:.3g} GB; the longest run here is {longest:.4g} s"
            )

    def to_dict(self) -> dict:
        """The scenario as plain TOML-able data (what was run, overrides applied)."""
        d = dataclasses.asdict(self)
        d.pop("source")
        d["gains"] = list(self.gains)
        if not self.condition.active:
            d.pop("condition")
        d["terrain"]["patches"] = [
            {k: v for k, v in p.items() if not (k == "mu" and p["surface"] != "custom")}
            for p in d["terrain"]["patches"]
        ]
        return d

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def with_duration(self, duration: float) -> Scenario:
        return dataclasses.replace(self, duration=float(duration))

    def build_reference(self, robot):
        from ssmm_pin.reference import ArmReference, Reference

        return Reference(path=self.path.build(), arm=ArmReference.build(robot, self.arm, self.duration))


_SECTIONS = {
    "path": PathSpec,
    "arm": ArmSquare,
    "disturbance": SpeedDisturbance,
    "contact": ContactParams,
    "mismatch": Mismatch,
    "timing": Timing,
    "plant": PlantSpec,
    "initial": Initial,
    "control": ControlSpec,
    "pid": PidGains,
    "adrc": AdrcParams,
    "offset_free": OffsetFreeParams,
    "model": ModelSpec,
    "condition": Condition,
}
#: Sections a gains file (``ssmm-pin tune``'s output, ``--gains FILE``) may hold.
GAIN_SECTIONS = ("pid", "adrc", "offset_free")


def _coerce(value, hint, where: str):
    origin = typing.get_origin(hint)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: expected a string, got {value!r}")
        return value
    if hint == bool | str:  # e.g. control.passivity: false or a mode's name
        if not isinstance(value, (bool, str)):
            raise ScenarioError(f"{where}: expected true, false or a string, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list):
            raise ScenarioError(f"{where}: expected a list of numbers, got {value!r}")
        return tuple(_coerce(v, float, f"{where}[{i}]") for i, v in enumerate(value))
    raise ScenarioError(f"{where}: unsupported type {hint}")


def _build(cls, data: dict, where: str, skip=()):
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: expected a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.name not in skip]
    kwargs = {}
    for key, value in data.items():
        if key not in names:
            raise ScenarioError(f"{where}: unknown key '{key}' (valid: {names})")
        kwargs[key] = _coerce(value, hints[key], f"{where}.{key}")
    try:
        return cls(**kwargs)
    except SsmmError as exc:
        raise ScenarioError(f"{where}: {exc}") from exc


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Validate ``data`` (parsed TOML) into a :class:`Scenario`; ``source`` names it in errors."""
    data = copy.deepcopy(data)
    top = {}
    for key in ("name", "description", "duration"):
        if key in data:
            top[key] = _coerce(data.pop(key), float if key == "duration" else str, f"{source}: {key}")
    for key in ("name", "duration"):
        if key not in top:
            raise ScenarioError(f"{source}: missing required key '{key}'")
    gains = data.pop("gains", None)
    if gains is None:
        plant = data.get("plant", {})
        engine = plant.get("engine", "pinocchio") if isinstance(plant, dict) else None
        gains = [world_gains(engine)] if engine in ENGINES else []
    if not (isinstance(gains, list) and all(isinstance(g, str) for g in gains)):
        raise ScenarioError(f"{source}: gains: expected a list of gains file names or paths, got {gains!r}")
    for gains_file in gains:  # under the file's own [pid] / [adrc] tables
        for section, table in read_gains(gains_file).items():
            if not isinstance(data.get(section, {}), dict):
                raise ScenarioError(f"{source}: {section}: expected a table, got {data[section]!r}")
            data[section] = {**table, **data.get(section, {})}
    top["gains"] = tuple(gains)
    if "condition" in data:
        condition = _build(Condition, data["condition"], f"{source}: condition")
        if condition.active:
            data = apply_condition(data, condition, source)
    sections = {}
    for key, value in data.items():
        if key == "terrain":
            if not isinstance(value, dict):
                raise ScenarioError(f"{source}: terrain: expected a table")
            value = dict(value)
            patches = value.pop("patches", [])
            if not isinstance(patches, list):
                raise ScenarioError(f"{source}: terrain.patches: expected an array of tables")
            built = []
            for i, p in enumerate(patches):
                built.append(_build(Patch, p, f"{source}: terrain.patches[{i}]"))
            terrain = _build(Terrain, value, f"{source}: terrain", skip=("patches",))
            sections["terrain"] = dataclasses.replace(terrain, patches=tuple(built))
        elif key in _SECTIONS:
            sections[key] = _build(_SECTIONS[key], value, f"{source}: {key}")
        else:
            raise ScenarioError(
                f"{source}: unknown key '{key}' (valid: name, description, duration, "
                f"{', '.join(['terrain', *_SECTIONS])})"
            )
    try:
        return Scenario(**top, **sections, source=source)
    except SsmmError as exc:
        raise ScenarioError(f"{source}: {exc}") from exc


def scenario_dir() -> Path:
    """Folder of the scenarios shipped with ssmm_pin."""
    return Path(str(resources.files("ssmm_pin") / "scenarios"))


def available_gains() -> dict[str, Path]:
    """Shipped gains files (``scenarios/gains/*.toml``) by name."""
    return {p.stem: p for p in sorted((scenario_dir() / "gains").glob("*.toml"))}


def world_gains(engine: str) -> str:
    """The name of the gains shipped for the world ``engine`` (``ssmm-pin tune`` on that world's
    training conditions): ``tuned-pinocchio`` or ``tuned-mujoco``."""
    if engine not in ENGINES:
        raise ScenarioError(f"plant.engine: unknown engine '{engine}' (valid: {', '.join(ENGINES)})")
    return f"tuned-{engine}"


def available_scenarios() -> dict[str, Path]:
    """Shipped scenario names and their files."""
    return {p.stem: p for p in sorted(scenario_dir().glob("*.toml"))}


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


def read_gains(path: str | Path) -> dict[str, dict]:
    """The ``[pid]`` / ``[adrc]`` tables of a gains file (``ssmm-pin tune``'s output; its
    ``[tune]`` tables, how the gains were found, are not read), by path or by the name of a
    shipped one (:func:`available_gains`, e.g. ``hand-tuned``).

    Raises:
        ScenarioError: missing or unreadable file, or another top-level table.
    """
    path = Path(path)
    shipped = available_gains()
    if not path.is_file() and str(path) in shipped:
        path = shipped[str(path)]
    elif not path.exists():
        raise ScenarioError(f"--gains {path}: no such file, nor a shipped gains name ({', '.join(shipped)})")
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ScenarioError(f"--gains {path}: cannot read it ({exc})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"--gains {path}: not valid TOML ({exc})") from exc
    unknown = {k for k in data if k not in GAIN_SECTIONS and not k.startswith("tune")}
    if unknown:
        raise ScenarioError(
            f"--gains {path}: unknown table(s) {sorted(unknown)} (valid: {', '.join(GAIN_SECTIONS)}, and tune records "
            "tune, tune_pid, tune_adrc)"
        )
    return {k: data[k] for k in GAIN_SECTIONS if k in data}


def gains_overrides(path: str | Path) -> list[str]:
    """A gains file as ``--set`` overrides (``pid.along=[...]``...), e.g. for a sweep's workers,
    which may not see the file."""

    def toml(value) -> str:
        if isinstance(value, list):
            return "[" + ", ".join(toml(v) for v in value) + "]"
        return tomli_w.dumps({"v": value})[4:].strip()

    return [
        f"{section}.{key}={toml(value)}" for section, table in read_gains(path).items() for key, value in table.items()
    ]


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


def load_scenario(name_or_path: str | Path, overrides: list[str] = (), gains: list[str | Path] = ()) -> Scenario:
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
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from exc
    for gains_file in gains:
        for section, table in read_gains(gains_file).items():
            data[section] = {**data.get(section, {}), **table}
    merged = _with_overrides(data, overrides)
    condition = merged.get("condition")
    if isinstance(condition, dict) and condition.get("seed", -1) != -1:
        # The draw replaces the file's own values of the drawn keys (for the kind and engine the
        # overrides leave); an override of a drawn key is an error (scenario_from_dict, strict).
        drawn = apply_condition(
            copy.deepcopy(merged), _build(Condition, condition, f"{path}: condition"), str(path), strict=False
        )
        for section in DRAWN_KEYS:
            data.setdefault(section, {}).update(
                {k: drawn[section][k] for k in DRAWN_KEYS[section] if k in drawn[section]}
            )
        merged = _with_overrides(data, overrides)
    data = merged
    if gains:
        plant = data.get("plant", {})
        engine = plant.get("engine", "pinocchio") if isinstance(plant, dict) else "pinocchio"
        data["gains"] = [*data.get("gains", [world_gains(engine)] if engine in ENGINES else []), *map(str, gains)]
    source = str(path) + "".join(f" (with --gains {g})" for g in gains)
    source += f" (with --set {', '.join(overrides)})" if overrides else ""
    return scenario_from_dict(data, source)
