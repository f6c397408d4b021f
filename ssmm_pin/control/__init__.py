"""Controllers sharing one contract: PID, NMPC, ADRC compensation, R-NMPC, offset-free NMPC."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from ssmm_pin.control.adrc import AdrcCompensator, AdrcParams, RobustNmpcController, fal
from ssmm_pin.control.base import Command, Controller, StepStats, tracking_errors
from ssmm_pin.control.nmpc import NmpcController, NmpcParams
from ssmm_pin.control.nmpc.params import WEIGHT_FIELDS
from ssmm_pin.control.offset_free import InputDisturbanceObserver, OffsetFreeNmpc, OffsetFreeParams
from ssmm_pin.control.pid import PidController, PidGains
from ssmm_pin.control.registry import SHIPPED, resolve
from ssmm_pin.errors import ControllerError
from ssmm_pin.plant.world import ENGINES

#: ``control.disturbance_model``: "none" (the plain NMPC) or "input" (offset-free, as "ofnmpc").
DISTURBANCE_MODELS = ("none", "input")
CONTROLLERS = SHIPPED
#: The controllers built on the NMPC, each with its own weights (a gains file's
#: ``[weights.<name>]``).
MPCS = ("nmpc", "rnmpc", "ofnmpc")
#: ``make_controller(gains=...)``'s name of no file: the dataclasses' defaults (Table 2's NMPC
#: weights and ADRC scales, the hand-placed PID and ADRC bandwidths).
PAPER_GAINS = "paper"
#: The worlds whose tuned gains ``make_controller(world=...)`` starts from.
WORLDS = ENGINES


def _gain_tables(world: str, gains) -> dict[str, dict]:
    """The gains tables ``make_controller`` builds from: none for "paper", else the gains file
    ``gains`` (a shipped name, e.g. "hand-tuned", or a path; default: ``world``'s tuned ones)."""
    from ssmm_pin.scenarios.gains import read_gains, world_gains

    if world not in WORLDS:
        raise ControllerError(f"make_controller: unknown world '{world}' (valid: {', '.join(WORLDS)})")
    if gains == PAPER_GAINS:
        return {}
    return read_gains(world_gains(world) if gains is None else gains)


def _from_table(cls, table: dict, where: str):
    """``cls(**table)``, a key it does not have named."""
    unknown = sorted(set(table) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise ControllerError(f"{where}: unknown key(s) {unknown} of {cls.__name__}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in table.items()})


def make_controller(
    name: str,
    robot,
    period: float = 0.05,
    *,
    world: str = "pinocchio",
    gains: str | Path | None = None,
    pid: PidGains | None = None,
    adrc: AdrcParams | None = None,
    offset_free: OffsetFreeParams | None = None,
    params=None,
    model_values: dict | None = None,
    disturbance_model: str = "none",
    **nmpc_options,
) -> Controller:
    """The controller ``name`` for the robot model it predicts with, at the control period
    ``period`` [s], with the gains tuned for ``world`` ("pinocchio", our plant, or "mujoco"): what
    ``ssmm-pin run`` uses there.

    Args:
        name: "pid", "nmpc", "rnmpc" (NMPC + ADRC), "ofnmpc" (offset-free NMPC), or a controller
            from outside (an installed entry point's name, or ``module:factory``:
            :mod:`ssmm_pin.control.registry`).
        world: whose tuned gains (``tuned-<world>``) the gains not given here come from.
        gains: instead of the world's: "paper" (the dataclasses' defaults: Table 2's NMPC weights
            and ADRC scales, hand-placed PID and ADRC bandwidths), "hand-tuned" (the shipped file)
            or a gains file of ``ssmm-pin tune``. An MPC's weights come from the file's
            ``[weights.<name>]`` (``[weights.ofnmpc]`` for "nmpc" with ``disturbance_model``
            "input"), Table 2's where it has none; ``nmpc_options`` go over them.
        pid, adrc, offset_free: the PID's gains, the ADRC's (in "rnmpc") and the offset-free
            observer's (in "ofnmpc"), over the gains file's.
        params: a controller from outside: its parameters dataclass (default: its defaults).
        model_values: entries of the prediction model's ``theta`` to predict with (e.g. an
            identified model; the NMPC's and the ADRC's nominal model).
        disturbance_model: "input" makes "nmpc" the offset-free one.
        nmpc_options: :class:`NmpcParams` fields (not ``dt``: it is ``period``).

    Every shipped controller's ``step`` runs BLAS on one thread, warns
    (:class:`~ssmm_pin.errors.StepTimingWarning`) when ``t`` does not advance by ``period``, and
    takes a :class:`~ssmm_pin.plant.Measurement` built from any state estimate.

    Raises:
        ControllerNotFoundError: unknown name (lists the valid ones).
        ControllerError: an unknown world, a bad gains table or value.
        ScenarioError: a gains file that does not exist or does not read.
    """
    if name not in SHIPPED:
        return resolve(name).build(robot, period, params)
    if name == "pid":
        if pid is None:
            pid = _from_table(PidGains, _gain_tables(world, gains).get("pid", {}), "gains [pid]")
        return PidController(robot, pid, period=period)
    if disturbance_model not in DISTURBANCE_MODELS:
        raise ControllerError(
            f"control.disturbance_model: unknown '{disturbance_model}' (valid: {', '.join(DISTURBANCE_MODELS)})"
        )
    tables = _gain_tables(world, gains)
    mpc = "ofnmpc" if name == "nmpc" and disturbance_model == "input" else name
    # the MPC's weights a gains file holds ([weights.<mpc>]: tuned ones), under the given ones
    weights = tables.get("weights", {}).get(mpc, {})
    unknown = sorted(set(weights) - set(WEIGHT_FIELDS))
    if unknown:
        raise ControllerError(f"gains [weights.{mpc}]: unknown key(s) {unknown} (valid: {', '.join(WEIGHT_FIELDS)})")
    nmpc_options = {**weights, **nmpc_options}
    settings: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in nmpc_options.items()}
    nmpc = NmpcParams(dt=period, **settings)
    if name == "ofnmpc" or (name == "nmpc" and disturbance_model == "input"):
        if offset_free is None:
            offset_free = _from_table(OffsetFreeParams, tables.get("offset_free", {}), "gains [offset_free]")
        return OffsetFreeNmpc(robot, nmpc, offset_free, model_values=model_values)
    if name == "nmpc":
        return NmpcController(robot, nmpc, model_values=model_values)
    if adrc is None:
        adrc = _from_table(AdrcParams, tables.get("adrc", {}), "gains [adrc]")
    return RobustNmpcController(robot, nmpc, adrc, model_values=model_values)


__all__ = [
    "CONTROLLERS",
    "DISTURBANCE_MODELS",
    "MPCS",
    "PAPER_GAINS",
    "WORLDS",
    "InputDisturbanceObserver",
    "OffsetFreeNmpc",
    "OffsetFreeParams",
    "AdrcCompensator",
    "AdrcParams",
    "Command",
    "Controller",
    "NmpcController",
    "NmpcParams",
    "PidController",
    "PidGains",
    "RobustNmpcController",
    "StepStats",
    "fal",
    "make_controller",
    "tracking_errors",
]
