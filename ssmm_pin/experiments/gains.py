"""The shipped scenario and gains files, and reading a gains file (``ssmm-pin tune``'s output)."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

import tomli_w

from ssmm_pin.errors import ScenarioError
from ssmm_pin.plant.world import ENGINES

#: Sections a gains file (``ssmm-pin tune``'s output, ``--gains FILE``) may hold.
GAIN_SECTIONS = ("pid", "adrc", "offset_free")


def scenario_dir() -> Path:
    """Folder of the scenarios shipped with ssmm_pin."""
    return Path(str(resources.files("ssmm_pin") / "scenarios"))


def available_scenarios() -> dict[str, Path]:
    """Shipped scenario names and their files."""
    return {p.stem: p for p in sorted(scenario_dir().glob("*.toml"))}


def available_gains() -> dict[str, Path]:
    """Shipped gains files (``scenarios/gains/*.toml``) by name."""
    return {p.stem: p for p in sorted((scenario_dir() / "gains").glob("*.toml"))}


def world_gains(engine: str) -> str:
    """The name of the gains shipped for the world ``engine`` (``ssmm-pin tune`` on that world's
    training conditions): ``tuned-pinocchio`` or ``tuned-mujoco``."""
    if engine not in ENGINES:
        raise ScenarioError(f"plant.engine: unknown engine '{engine}' (valid: {', '.join(ENGINES)})")
    return f"tuned-{engine}"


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
    from ssmm_pin.control.registry import resolved_names

    outside = resolved_names()  # the tables of controllers from outside (tuned by ssmm-pin tune)
    unknown = {k for k in data if k not in GAIN_SECTIONS and not k.startswith("tune") and k not in outside}
    if unknown:
        raise ScenarioError(
            f"--gains {path}: unknown table(s) {sorted(unknown)} (valid: {', '.join(GAIN_SECTIONS)}, and tune records "
            "tune, tune_pid, tune_adrc)"
        )
    return {k: data[k] for k in (*GAIN_SECTIONS, *sorted(outside)) if k in data}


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
