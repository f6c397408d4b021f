"""The model file ``identify`` writes and ``model.file`` reads (TOML): ``[values]`` (the
prediction model's entries by name), ``[parameters.<name>]`` and ``[fit]``."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING

from ssmm_pin.errors import ScenarioError
from ssmm_pin.identification.knobs import unit

if TYPE_CHECKING:
    from ssmm_pin.identification.fitting import FitResult


#: The first line of a model file (what tells it from a user's file).
HEADER = "# ssmm-pin identify: the prediction model's parameters fitted to logged runs"


def is_model_file(path: str | Path) -> bool:
    """Whether ``path`` is a model file ``ssmm-pin identify`` wrote (its first line is :data:`HEADER`)."""
    try:
        with open(path, "rb") as fh:
            return fh.readline().decode("utf-8", "replace").strip() == HEADER
    except OSError:
        return False


def model_file_text(result: FitResult) -> str:
    """The model file (TOML): ``[values]`` (what ``model.file`` reads), ``[parameters.<name>]``
    (value, standard error, nominal) and ``[fit]``."""
    import tomli_w

    data = {
        "values": result.values,
        "parameters": {
            n: {"value": float(v), "standard_error": float(e), "nominal": float(m), "unit": unit(n)}
            for n, v, e, m in zip(result.names, result.value, result.standard_error, result.nominal)
        },
        "fit": {
            "logs": result.logs,
            "holdout": result.holdout,
            "rollout_steps": result.steps,
            "iterations": result.iterations,
            "residual_rms_before": result.rms_before,
            "residual_rms_after": result.rms_after,
            "errors": result.errors,
        },
    }
    return HEADER + "\n" + tomli_w.dumps(data)


def read_model_file(path: str | Path) -> dict[str, float]:
    """The ``[values]`` of a model file (``ssmm-pin identify --out``): theta entry -> value.

    Raises:
        ScenarioError: missing, not a text file, not TOML, or without a ``[values]`` table of
            finite numbers (the message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"model.file {path}: no such file (write one with `ssmm-pin identify ... --out {path}`)")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise ScenarioError(
            f"model.file {path}: not a text file (a model file is TOML, as `ssmm-pin identify` writes)"
        ) from None
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"model.file {path}: not a readable TOML file ({exc})") from exc
    values = data.get("values")
    if not isinstance(values, dict) or not values:
        raise ScenarioError(f"model.file {path}: no [values] table (name = value), as `ssmm-pin identify` writes")
    for k, v in values.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ScenarioError(f"model.file {path}: [values] {k} = {v!r} is not a finite number")
    return {k: float(v) for k, v in values.items()}
