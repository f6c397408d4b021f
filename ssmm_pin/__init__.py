"""ssmm_pin: robust NMPC for skid-steer mobile manipulators, built on Pinocchio.

The closed loop reads as three objects: a :class:`Robot` (URDF -> Pinocchio model, from
:func:`load_robot`), a world (:mod:`ssmm_pin.plant`: what the world does) and a controller
(:func:`make_controller`: what it believes and commands, stepped with a :class:`Measurement` and a
:class:`Reference`), run by :func:`run` on a scenario of :func:`load_scenario`, or compared by
:func:`compare`. The errors are in :mod:`ssmm_pin.errors`; everything else is importable from its
module. Only the model loads with ``import ssmm_pin``; the rest loads on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from ssmm_pin.model import Robot, load_robot

if TYPE_CHECKING:
    from ssmm_pin.closed_loop import run
    from ssmm_pin.control import Command, Controller, make_controller
    from ssmm_pin.plant import Measurement
    from ssmm_pin.reference import Reference, ReferenceLike, Trajectory
    from ssmm_pin.scenarios import load_scenario
    from ssmm_pin.studies.compare import compare

__version__ = "0.1.0"

#: The names loaded on first use, and their modules.
_LAZY = {
    "Command": "ssmm_pin.control",
    "Controller": "ssmm_pin.control",
    "Measurement": "ssmm_pin.plant",
    "Reference": "ssmm_pin.reference",
    "ReferenceLike": "ssmm_pin.reference",
    "Trajectory": "ssmm_pin.reference",
    "compare": "ssmm_pin.studies.compare",
    "load_scenario": "ssmm_pin.scenarios",
    "make_controller": "ssmm_pin.control",
    "run": "ssmm_pin.closed_loop",
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ssmm_pin' has no attribute '{name}'")


__all__ = [
    "Command",
    "Controller",
    "Measurement",
    "Reference",
    "ReferenceLike",
    "Robot",
    "Trajectory",
    "__version__",
    "compare",
    "load_robot",
    "load_scenario",
    "make_controller",
    "run",
]
