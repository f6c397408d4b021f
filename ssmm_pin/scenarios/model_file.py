"""The model file ``model.file`` reads and ``identify`` writes (TOML): ``[values]`` (the
prediction model's entries by name), ``[parameters.<name>]`` and ``[fit]``. Its writer is
:func:`~ssmm_pin.identification.workflow.model_file_text`."""

from __future__ import annotations

import math
from pathlib import Path

from ssmm_pin.errors import ScenarioError
from ssmm_pin.files import read_toml

#: The first line of a model file (what tells it from a user's file).
HEADER = "# ssmm-pin identify: the prediction model's parameters fitted to logged runs"


def is_model_file(path: str | Path) -> bool:
    """Whether ``path`` is a model file ``ssmm-pin identify`` wrote (its first line is :data:`HEADER`)."""
    try:
        with open(path, "rb") as fh:
            return fh.readline().decode("utf-8", "replace").strip() == HEADER
    except OSError:
        return False


def read_model_file(path: str | Path) -> dict[str, float]:
    """The ``[values]`` of a model file (``ssmm-pin identify --out``): theta entry -> value.

    Raises:
        ScenarioError: missing, not a text file, not TOML, or without a ``[values]`` table of
            finite numbers (the message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"model.file {path}: no such file (write one with `ssmm-pin identify ... --out {path}`)")
    data = read_toml(path, f"model.file {path}", "a model file, as `ssmm-pin identify` writes,")
    values = data.get("values")
    if not isinstance(values, dict) or not values:
        raise ScenarioError(f"model.file {path}: no [values] table (name = value), as `ssmm-pin identify` writes")
    for k, v in values.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ScenarioError(f"model.file {path}: [values] {k} = {v!r} is not a finite number")
    return {k: float(v) for k, v in values.items()}
