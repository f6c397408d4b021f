"""The shipped scenario and gains files, and reading a gains file (``ssmm-pin tune``'s output)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import tomli_w

from ssmm_pin.errors import ScenarioError
from ssmm_pin.files import read_toml
from ssmm_pin.plant.world import ENGINES

#: Sections a gains file (``ssmm-pin tune``'s output, ``--gains FILE``) may hold: the PID's,
#: the ADRC's and the offset-free observer's gains, and each MPC's weights (``[weights.nmpc]``,
#: ``[weights.rnmpc]``, ``[weights.ofnmpc]``).
GAIN_SECTIONS = ("pid", "adrc", "offset_free", "weights")
#: The shipped gains file of Table 2's NMPC weights (``--gains paper``).
PAPER_GAINS = "paper"


def scenario_dir() -> Path:
    """Folder of the scenarios shipped with ssmm_pin."""
    return Path(str(resources.files("ssmm_pin") / "scenarios"))


def available_scenarios() -> dict[str, Path]:
    """Shipped scenario names and their files.

    Returns:
        Name -> file of every shipped scenario, by name.
    """
    return {p.stem: p for p in sorted(scenario_dir().glob("*.toml"))}


def available_gains() -> dict[str, Path]:
    """Shipped gains files (``scenarios/gains/*.toml``) by name."""
    return {p.stem: p for p in sorted((scenario_dir() / "gains").glob("*.toml"))}


def available_models() -> dict[str, Path]:
    """Shipped identified models (``scenarios/models/*.toml``, ``ssmm-pin identify --excite`` on
    each world) by name: ``mujoco``, ``pinocchio``."""
    return {p.stem: p for p in sorted((scenario_dir() / "models").glob("*.toml"))}


def world_gains(engine: str) -> str:
    """The name of the gains shipped for the world ``engine`` (``ssmm-pin tune`` on that world's
    training conditions): ``tuned-pinocchio`` or ``tuned-mujoco``."""
    if engine not in ENGINES:
        raise ScenarioError(f"plant.engine: unknown engine '{engine}' (valid: {', '.join(ENGINES)})")
    return f"tuned-{engine}"


def merged_table(low: dict, high: dict) -> dict:
    """The table ``low`` with ``high``'s keys over it, nested tables merged key by key (e.g. a
    gains file's ``[weights.rnmpc]`` under a scenario's ``[weights.nmpc]``: both kept)."""
    out = dict(low)
    for key, value in high.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged_table(out[key], value)
        else:
            out[key] = value
    return out


def gains_file(path: str | Path) -> Path:
    """A gains file by path, or by the name of a shipped one (:func:`available_gains`).

    Returns:
        The file's path.

    Raises:
        ScenarioError: neither a file nor a shipped gains name (the message lists those).
    """
    path = Path(path)
    shipped = available_gains()
    if not path.is_file() and str(path) in shipped:
        return shipped[str(path)]
    if not path.exists():
        raise ScenarioError(f"--gains {path}: no such file, nor a shipped gains name ({', '.join(shipped)})")
    return path


def tune_model_file(record: dict) -> str | None:
    """The ``model.file`` a ``[tune_<mpc>]`` record of a gains file predicted with: the last
    ``model.file=`` of its training overrides, as it is written there; None when it has none.

    Returns:
        The value after ``model.file=``, or None.
    """
    files = [o for o in record.get("training", {}).get("overrides", []) if o.startswith("model.file=")]
    return files[-1].split("=", 1)[1] if files else None


def read_gains(path: str | Path) -> dict[str, dict]:
    """The gain tables of a gains file (:data:`GAIN_SECTIONS`; ``ssmm-pin tune``'s output; its
    ``[tune_*]`` tables, how the gains were found, are not read), by path or by the name of a
    shipped one (:func:`available_gains`, e.g. ``hand-tuned``, ``paper``).

    Raises:
        ScenarioError: missing or unreadable file, or another top-level table.
    """
    path = gains_file(path)
    data = read_toml(path, f"--gains {path}", "a gains file")
    from ssmm_pin.control.registry import resolved_names

    outside = resolved_names()  # the tables of controllers from outside (tuned by ssmm-pin tune)
    unknown = {k for k in data if k not in GAIN_SECTIONS and not k.startswith("tune") and k not in outside}
    if unknown:
        raise ScenarioError(
            f"--gains {path}: unknown table(s) {sorted(unknown)} (valid: {', '.join(GAIN_SECTIONS)}, and tune records "
            "tune, tune_pid, tune_adrc...)"
        )
    weights = data.get("weights", {})
    bad = [k for k, v in weights.items() if k not in ("nmpc", "rnmpc", "ofnmpc") or not isinstance(v, dict)]
    if not isinstance(weights, dict) or bad:
        raise ScenarioError(
            f"--gains {path}: [weights] holds a table per MPC, weights.nmpc, weights.rnmpc or weights.ofnmpc; got {bad}"
        )
    return {k: data[k] for k in (*GAIN_SECTIONS, *sorted(outside)) if k in data}


def gains_overrides(path: str | Path) -> list[str]:
    """A gains file as ``--set`` overrides (``pid.along=[...]``, ``weights.nmpc.q_u=[...]``...),
    e.g. for a sweep's workers, which may not see the file."""

    def toml(value: object) -> str:
        if isinstance(value, list):
            return "[" + ", ".join(toml(v) for v in value) + "]"
        return tomli_w.dumps({"v": value})[4:].strip()

    def flat(prefix: str, table: dict) -> list[str]:
        out = []
        for key, value in table.items():
            out += flat(f"{prefix}.{key}", value) if isinstance(value, dict) else [f"{prefix}.{key}={toml(value)}"]
        return out

    return [o for section, table in read_gains(path).items() for o in flat(section, table)]


def tuned_model(path: str | Path, mpcs: tuple[str, ...] = ("nmpc", "rnmpc", "ofnmpc")) -> str | None:
    """The ``model.file`` that the ``[tune_<mpc>]`` records of a gains file (by path or shipped
    name) predicted with, when every record of ``mpcs`` that the file holds names the same one;
    None when none does, or they differ (``tuned-pinocchio`` -> ``"pinocchio"``, the shipped
    model's name; ``paper`` -> None: Table 2's weights were not tuned)."""
    path = gains_file(path)
    data = read_toml(path, f"--gains {path}", "a gains file")
    models = set()
    for mpc in mpcs:
        record = data.get(f"tune_{mpc}")
        if record is None:
            continue
        file = tune_model_file(record)
        models.add(None if file is None else _shipped_model_name(file))
    return models.pop() if len(models) == 1 else None


def _shipped_model_name(value: str) -> str:
    """A tune record's ``model.file``: a shipped model's path in the source tree
    (``ssmm_pin/scenarios/models/pinocchio.toml``) as its name, which resolves wherever the
    package is installed; any other value as it is."""
    path = Path(value)
    if path.parts[-3:-1] == ("scenarios", "models") and path.stem in available_models():
        return path.stem
    return value
