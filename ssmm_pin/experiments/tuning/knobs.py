"""The free gains of each tunable controller (:data:`KNOBS`) and how a gain set is read,
changed and passed on as ``--set`` overrides."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ssmm_pin.control import AdrcParams, OffsetFreeParams, PidGains
from ssmm_pin.errors import ScenarioError


@dataclass(frozen=True)
class Knob:
    """One free gain: ``field`` of the gains dataclass (entry ``index`` of a tuple field), in the
    channel ``group``, searched in ``[low, high]`` (its ``unit``)."""

    name: str
    field: str
    index: int | None
    group: str
    low: float
    high: float
    unit: str


#: The free gains of each tunable controller and their search boxes.
KNOBS: dict[str, tuple[Knob, ...]] = {
    "pid": (
        Knob("heading.kp", "heading", 0, "base", 3.0, 300.0, "N m/rad"),
        Knob("heading.ki", "heading", 1, "base", 0.1, 100.0, "N m/(rad s)"),
        Knob("heading.kd", "heading", 2, "base", 0.5, 100.0, "N m s/rad"),
        Knob("along.kp", "along", 0, "base", 5.0, 500.0, "N/m"),
        Knob("along.ki", "along", 1, "base", 0.1, 100.0, "N/(m s)"),
        Knob("along.kd", "along", 2, "base", 1.0, 300.0, "N s/m"),
        Knob("cross_to_heading", "cross_to_heading", None, "base", 0.05, 3.0, "rad/m"),
        Knob("arm.kp", "arm", 0, "arm", 1.0, 100.0, "N m/rad"),
        Knob("arm.ki", "arm", 1, "arm", 0.05, 50.0, "N m/(rad s)"),
        Knob("arm.kd", "arm", 2, "arm", 0.1, 20.0, "N m s/rad"),
    ),
    "adrc": (
        Knob("observer_bandwidth.base", "observer_bandwidth", 0, "base", 1.0, 40.0, "rad/s"),
        Knob("controller_bandwidth.base", "controller_bandwidth", 0, "base", 0.3, 20.0, "rad/s"),
        Knob("cross_track_gain", "cross_track_gain", None, "base", 0.05, 5.0, "rad/m"),
        Knob("observer_bandwidth.arm", "observer_bandwidth", 1, "arm", 1.0, 60.0, "rad/s"),
        Knob("controller_bandwidth.arm", "controller_bandwidth", 1, "arm", 0.5, 30.0, "rad/s"),
    ),
}
KNOBS["offset_free"] = (  # the input-disturbance observer of the offset-free NMPC (at most 0.8: its
    # +20 % neighbour stays within the observer's (0, 1])
    Knob("gain.base", "gain", 0, "base", 0.02, 0.8, "-"),
    Knob("gain.arm", "gain", 1, "arm", 0.02, 0.8, "-"),
)
#: The gains dataclass of each tunable controller and the closed loop that evaluates it.
GAINS_CLASS = {"pid": PidGains, "adrc": AdrcParams, "offset_free": OffsetFreeParams}
EVALUATED_BY = {"pid": "pid", "adrc": "rnmpc", "offset_free": "ofnmpc"}


def tunable(controller: str) -> tuple[Knob, ...]:
    """The knobs of ``controller``: a shipped gains section's (:data:`KNOBS`), or those a
    controller from outside declares on its parameters dataclass (``knobs``); a named error for
    another name."""
    if controller in KNOBS:
        return KNOBS[controller]
    if ":" not in controller and controller not in _outside():
        raise ScenarioError(
            f"tune: unknown controller '{controller}' (tunable: {', '.join(KNOBS)}, a controller from outside "
            f"whose parameters declare knobs: installed {sorted(_outside()) or 'none'}, or module:factory)"
        )
    from ssmm_pin.control.registry import resolve

    entry = resolve(controller)
    if not entry.knobs or not all(isinstance(k, Knob) for k in entry.knobs):
        raise ScenarioError(
            f"tune: controller '{entry.name}' ({entry.spec}) is not tunable: its parameters "
            f"({entry.params_class.__name__ if entry.params_class else 'none'}) declare no knobs, a class "
            "variable knobs = (Knob(name, field, index, group, low, high, unit), ...)"
        )
    return entry.knobs


def _outside() -> set[str]:
    from ssmm_pin.control.registry import resolved_names

    return resolved_names()


def section_of(controller: str) -> str:
    """The scenario table ``controller``'s gains live in (a controller from outside: its name)."""
    if controller in KNOBS:
        return controller
    from ssmm_pin.control.registry import resolve

    return resolve(controller).name


def evaluated_by(controller: str) -> str:
    """The controller whose closed loop evaluates ``controller``'s gains (one from outside: itself)."""
    return EVALUATED_BY.get(controller, controller)


def start_params(scenario, controller: str):
    """``controller``'s gains in ``scenario`` (its table read into its dataclass)."""
    if controller in KNOBS:
        return getattr(scenario, controller)
    from ssmm_pin.control.registry import resolve
    from ssmm_pin.experiments.controllers import controller_params

    return controller_params(scenario, resolve(controller))


def values_of(params, knobs) -> np.ndarray:
    """The knobs' current values in ``params``."""
    out = []
    for k in knobs:
        v = getattr(params, k.field)
        out.append(float(v if k.index is None else v[k.index]))
    return np.array(out)


def with_values(params, knobs, values):
    """``params`` with the knobs set to ``values`` (a new frozen dataclass)."""
    changes: dict = {}
    for k, v in zip(knobs, values):
        if k.index is None:
            changes[k.field] = float(v)
        else:
            cur = list(changes.get(k.field, getattr(params, k.field)))
            cur[k.index] = float(v)
            changes[k.field] = tuple(cur)
    return dataclasses.replace(params, **changes)


def params_overrides(controller: str, params) -> list[str]:
    """The tunable fields of ``params`` as ``--set`` overrides of the section ``controller``."""
    out = []
    for f in sorted({k.field for k in tunable(controller)}):
        v = getattr(params, f)
        out.append(
            f"{section_of(controller)}.{f}="
            + (f"[{', '.join(repr(float(x)) for x in v)}]" if isinstance(v, tuple) else repr(float(v)))
        )
    return out
