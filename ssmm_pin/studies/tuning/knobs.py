"""The free gains of each tunable controller (:data:`KNOBS`) and how a gain set is read,
changed and passed on as ``--set`` overrides.

A gain set is a dict from a scenario section (``"pid"``, ``"adrc"``, ``"offset_free"``,
``"weights.rnmpc"``...) to that section's frozen dataclass (:func:`start_gains` reads it from a
scenario); a knob is one entry of one field of one section."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ssmm_pin.errors import ScenarioError

#: A gain set: scenario section -> its dataclass.
GainSet = dict


@dataclass(frozen=True)
class Knob:
    """One free gain: ``field`` of the scenario section ``section``'s dataclass (entry ``index``
    of a tuple field), in the channel ``group``, searched in ``[low, high]`` (its ``unit``). A
    controller from outside declares its knobs without a section: they are of its own table."""

    name: str
    field: str
    index: int | None
    group: str
    low: float
    high: float
    unit: str
    section: str = ""


def _in(section: str, *knobs: tuple) -> tuple[Knob, ...]:
    """The knobs ``(name, field, index, group, low, high, unit)`` of the scenario section ``section``."""
    return tuple(Knob(name, f, i, group, lo, hi, unit, section) for name, f, i, group, lo, hi, unit in knobs)


def weight_knobs(mpc: str) -> tuple[Knob, ...]:
    """The NMPC weights an MPC's tune searches (``[weights.<mpc>]``), all of the base: the heading
    position weight, the heading-rate and forward-speed weights and the two base input weights,
    each from 1/10 (states) or 1/100 (inputs) to 10x (states) or 100x (inputs) Table 2's. The
    along-track position weight stays Table 2's 100: it is the cost's unit (the optimum does not
    change when every weight is scaled alike, so one of them is no free gain). The terminal
    weights and the arm's weights stay Table 2's (docs/howto/tuning.md says why)."""
    return _in(
        f"weights.{mpc}",
        ("q_pos.heading", "q_pos", 0, "base", 6.0, 600.0, "1/rad^2"),
        ("q_vel.heading", "q_vel", 0, "base", 0.01, 1.0, "s^2/rad^2"),
        ("q_vel.along", "q_vel", 1, "base", 0.1, 10.0, "s^2/m^2"),
        ("q_u.tau_b", "q_u", 0, "base", 0.001, 10.0, "-"),
        ("q_u.F_b", "q_u", 1, "base", 0.01, 100.0, "-"),
    )


#: The free gains of each tunable controller and their search boxes.
KNOBS: dict[str, tuple[Knob, ...]] = {
    "pid": _in(
        "pid",
        ("heading.kp", "heading", 0, "base", 3.0, 300.0, "N m/rad"),
        ("heading.ki", "heading", 1, "base", 0.1, 100.0, "N m/(rad s)"),
        ("heading.kd", "heading", 2, "base", 0.5, 100.0, "N m s/rad"),
        ("along.kp", "along", 0, "base", 5.0, 500.0, "N/m"),
        ("along.ki", "along", 1, "base", 0.1, 100.0, "N/(m s)"),
        ("along.kd", "along", 2, "base", 1.0, 300.0, "N s/m"),
        ("cross_to_heading", "cross_to_heading", None, "base", 0.05, 3.0, "rad/m"),
        ("arm.kp", "arm", 0, "arm", 1.0, 100.0, "N m/rad"),
        ("arm.ki", "arm", 1, "arm", 0.05, 50.0, "N m/(rad s)"),
        ("arm.kd", "arm", 2, "arm", 0.1, 20.0, "N m s/rad"),
    ),
    "adrc": _in(
        "adrc",
        ("observer_bandwidth.base", "observer_bandwidth", 0, "base", 1.0, 40.0, "rad/s"),
        ("controller_bandwidth.base", "controller_bandwidth", 0, "base", 0.3, 20.0, "rad/s"),
        ("cross_track_gain", "cross_track_gain", None, "base", 0.05, 5.0, "rad/m"),
        ("observer_bandwidth.arm", "observer_bandwidth", 1, "arm", 1.0, 60.0, "rad/s"),
        ("controller_bandwidth.arm", "controller_bandwidth", 1, "arm", 0.5, 30.0, "rad/s"),
    ),
    # the input-disturbance observer of the offset-free NMPC (at most 0.8: its +20 % neighbour
    # stays within the observer's (0, 1])
    "offset_free": _in(
        "offset_free",
        ("gain.base", "gain", 0, "base", 0.02, 0.8, "-"),
        ("gain.arm", "gain", 1, "arm", 0.02, 0.8, "-"),
    ),
}
# Each MPC's weights, with its observer's gains for the R-NMPC (the ADRC) and the offset-free
# NMPC: searched together, group by group (base, then arm).
KNOBS["nmpc"] = weight_knobs("nmpc")
KNOBS["rnmpc"] = weight_knobs("rnmpc") + KNOBS["adrc"]
KNOBS["ofnmpc"] = weight_knobs("ofnmpc") + KNOBS["offset_free"]
#: The closed loop that evaluates each tunable controller's gains.
EVALUATED_BY = {
    "pid": "pid",
    "adrc": "rnmpc",
    "offset_free": "ofnmpc",
    "nmpc": "nmpc",
    "rnmpc": "rnmpc",
    "ofnmpc": "ofnmpc",
}
#: Evaluations per knob of a tune's default budget, and its least: the PID's (200 for 10 knobs).
EVALUATIONS_PER_KNOB, LEAST_BUDGET = 20, 200


def default_budget(controller: str) -> int:
    """The default budget of a tune of ``controller``: the PID's, 200 evaluations, or 20 per knob
    when it has more knobs than the PID."""
    return max(LEAST_BUDGET, EVALUATIONS_PER_KNOB * len(tunable(controller)))


def sections(knobs) -> list[str]:
    """The scenario sections ``knobs`` change, in order."""
    return list(dict.fromkeys(k.section for k in knobs))


def start_gains(controller: str, scenario) -> GainSet:
    """The gain set of ``controller``'s knobs in ``scenario`` (the dataclass of each section; a
    controller from outside: its table read into its dataclass)."""
    if controller not in KNOBS:
        return {section_of(controller): start_params(scenario, controller)}
    out = {}
    for section in sections(tunable(controller)):
        node = scenario
        for part in section.split("."):
            node = getattr(node, part)
        out[section] = node
    return out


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
    return tuple(k if k.section else dataclasses.replace(k, section=entry.name) for k in entry.knobs)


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
    from ssmm_pin.closed_loop.controllers import controller_params
    from ssmm_pin.control.registry import resolve

    return controller_params(scenario, resolve(controller))


def values_of(params: GainSet, knobs) -> np.ndarray:
    """The knobs' current values in the gain set ``params``."""
    out = []
    for k in knobs:
        v = getattr(params[k.section], k.field)
        out.append(float(v if k.index is None else v[k.index]))
    return np.array(out)


def with_values(params: GainSet, knobs, values) -> GainSet:
    """``params`` with the knobs set to ``values`` (new frozen dataclasses)."""
    changes: dict = {}
    for k, v in zip(knobs, values):
        mine = changes.setdefault(k.section, {})
        if k.index is None:
            mine[k.field] = float(v)
        else:
            cur = list(mine.get(k.field, getattr(params[k.section], k.field)))
            cur[k.index] = float(v)
            mine[k.field] = tuple(cur)
    return {s: dataclasses.replace(p, **changes[s]) if s in changes else p for s, p in params.items()}


def tuned_tables(controller: str, params: GainSet) -> dict:
    """The tunable fields of ``params`` as a gains file's tables (``{"pid": {...}}``, ``{"weights":
    {"rnmpc": {...}}, "adrc": {...}}``)."""
    out: dict = {}
    for k in tunable(controller):
        node = out
        for part in k.section.split("."):
            node = node.setdefault(part, {})
        v = getattr(params[k.section], k.field)
        node[k.field] = list(v) if isinstance(v, tuple) else v
    return out


def params_overrides(controller: str, params: GainSet) -> list[str]:
    """The tunable fields of ``params`` as ``--set`` overrides of their sections."""
    out = []
    for section, f in sorted({(k.section, k.field) for k in tunable(controller)}):
        v = getattr(params[section], f)
        out.append(
            f"{section}.{f}="
            + (f"[{', '.join(repr(float(x)) for x in v)}]" if isinstance(v, tuple) else repr(float(v)))
        )
    return out
