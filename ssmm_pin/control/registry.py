"""Controllers from outside the package: found by name, built like the shipped ones.

A controller from another package is named in one of two ways:

- an entry point of the group :data:`ENTRY_POINT_GROUP` (``ssmm_pin.controllers``), whose name is
  the controller's name and whose value is ``module:factory`` (``pyproject.toml``:
  ``[project.entry-points."ssmm_pin.controllers"] lqr = "my_pkg.control:lqr"``);
- ``module:factory`` itself (``--controller my_pkg.control:lqr``), whose name is the factory's
  (``lqr``).

A factory is called as ``factory(robot, period)`` (the robot model it predicts with, the control
period [s]) and returns a :class:`~ssmm_pin.control.base.Controller`. A factory may take a third
parameter annotated with a frozen dataclass: its parameters, filled from the scenario's table of
the controller's name (``[lqr]``, ``--set lqr.gain=2``) and validated by the dataclass. A
parameters dataclass that declares ``knobs`` (a class variable, a tuple of
:class:`~ssmm_pin.studies.tuning.Knob`: name, field, index, group, box, unit) makes the
controller tunable by ``ssmm-pin tune``.

Every name that resolves is remembered in this process (:func:`resolved_names`), so that a
scenario loaded after it may hold its table.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import sys
import typing
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata

from ssmm_pin.control.base import Controller
from ssmm_pin.errors import ControllerError, ControllerFactoryError, ControllerNotFoundError

__all__ = [
    "ENTRY_POINT_GROUP",
    "SHIPPED",
    "ControllerEntry",
    "controller_entry",
    "installed_controllers",
    "known_controllers",
    "resolve",
    "resolved_names",
]

#: The entry point group a package registers its controllers in.
ENTRY_POINT_GROUP = "ssmm_pin.controllers"
#: The controllers shipped with ssmm_pin.
SHIPPED = ("pid", "nmpc", "rnmpc", "ofnmpc")
#: Names that are sections of a scenario already: a controller from outside cannot take them.
RESERVED = (
    "path", "reference", "arm", "disturbance", "terrain", "contact", "mismatch", "timing", "plant", "initial",
    "control", "pid", "adrc", "offset_free", "model", "condition", "name", "duration", "description", "gains",
)  # fmt: skip


@dataclass(frozen=True)
class ControllerEntry:
    """A controller from outside, resolved.

    Attributes:
        name: its name (the scenario table it reads, its run folder, its label).
        spec: how it was named: an entry point's name or ``module:factory`` (what a sweep's or a
            tune's worker resolves again).
        factory: ``factory(robot, period[, params]) -> Controller``.
        params_class: the frozen dataclass of its parameters, or ``None``.
    """

    name: str
    spec: str
    factory: Callable
    params_class: type | None = None

    @property
    def knobs(self) -> tuple:
        """The knobs its parameters declare (empty: not tunable)."""
        return tuple(getattr(self.params_class, "knobs", ()) or ())

    def build(self, robot, period: float, params=None) -> Controller:
        """The controller for ``robot`` at the control period ``period`` [s], with ``params`` (an
        instance of :attr:`params_class`; default: its defaults).

        Raises:
            ControllerFactoryError: the factory raised, or returned no Controller.
        """
        args: tuple = (robot, period)
        if self.params_class is not None:
            args += (self.params_class() if params is None else params,)
        try:
            ctrl = self.factory(*args)
        except ControllerError:
            raise
        except Exception as exc:  # noqa: BLE001 (a user's factory: any failure is named, with its cause)
            raise ControllerFactoryError(
                f"controller '{self.name}' ({self.spec}): its factory failed: {type(exc).__name__}: {exc}"
            ) from exc
        if not isinstance(ctrl, Controller):
            raise ControllerFactoryError(
                f"controller '{self.name}' ({self.spec}): its factory returned {type(ctrl).__name__}, "
                "not a ssmm_pin.control.Controller (reset() and step(t, measurement, reference) -> Command)"
            )
        ctrl.name = self.name  # runs, folders, reports and figures know it by the name it was given
        return ctrl


#: The controllers resolved in this process, by name.
_RESOLVED: dict[str, ControllerEntry] = {}


#: The last scan of the entry points, by the ``sys.path`` it was made on.
_INSTALLED: dict[tuple[str, ...], dict[str, str]] = {}


def installed_controllers() -> dict[str, str]:
    """The controllers installed packages register (entry point name -> ``module:factory``),
    scanned again when ``sys.path`` changes."""
    key = tuple(sys.path)
    if key not in _INSTALLED:
        _INSTALLED.clear()
        _INSTALLED[key] = {ep.name: ep.value for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}
    return dict(_INSTALLED[key])


def known_controllers() -> list[str]:
    """Every name a controller can be given by now: the shipped ones, the installed ones and the
    ``module:factory`` ones resolved in this process."""
    return list(dict.fromkeys([*SHIPPED, *installed_controllers(), *_RESOLVED]))


def resolved_names() -> set[str]:
    """The names of the controllers from outside known now (installed, or resolved here)."""
    return set(installed_controllers()) | set(_RESOLVED)


def _valid() -> str:
    installed = installed_controllers()
    text = f"shipped: {', '.join(SHIPPED)}"
    text += f"; installed: {', '.join(f'{n} ({v})' for n, v in installed.items())}" if installed else ""
    return text + "; or a controller of your own as module:factory"


def _params_class(factory: Callable, spec: str) -> type | None:
    """The parameters dataclass of ``factory``'s third parameter, or ``None`` (two parameters)."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError) as exc:
        raise ControllerFactoryError(f"controller {spec}: cannot read the factory's signature ({exc})") from exc
    params = [p for p in sig.parameters.values() if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if len(params) < 2:
        raise ControllerFactoryError(
            f"controller {spec}: a factory takes (robot, period[, params]), this one takes {sig}"
        )
    if len(params) == 2:
        return None
    try:
        hints = typing.get_type_hints(factory)
    except Exception as exc:  # noqa: BLE001 (an unresolvable annotation of a user's factory)
        raise ControllerFactoryError(f"controller {spec}: cannot read its annotations ({exc})") from exc
    hint = hints.get(params[2].name)
    if not (inspect.isclass(hint) and dataclasses.is_dataclass(hint)):
        raise ControllerFactoryError(
            f"controller {spec}: its third parameter '{params[2].name}' must be annotated with its parameters "
            f"dataclass, got {hint!r}"
        )
    if not hint.__dataclass_params__.frozen:  # type: ignore[attr-defined]
        raise ControllerFactoryError(f"controller {spec}: its parameters {hint.__name__} must be a frozen dataclass")
    return hint


def controller_entry(factory: Callable, name: str | None = None, spec: str | None = None) -> ControllerEntry:
    """A factory as a controller entry (``name``: default the factory's ``__name__``), remembered
    in this process so that a scenario loaded later may hold its table.

    Raises:
        ControllerError: the name is a scenario section or a shipped controller's.
        ControllerFactoryError: ``factory`` is no factory (see the module docstring).
    """
    name = name or str(getattr(factory, "__name__", ""))
    spec = spec or f"{getattr(factory, '__module__', '?')}:{name}"
    if not callable(factory):
        raise ControllerFactoryError(f"controller {spec}: {factory!r} is not callable")
    if not name.isidentifier() or name in RESERVED or name in SHIPPED:
        raise ControllerError(
            f"controller {spec}: its name '{name}' is taken (a shipped controller or a scenario section: "
            f"{', '.join(RESERVED)}); name it otherwise"
        )
    entry = ControllerEntry(name=name, spec=spec, factory=factory, params_class=_params_class(factory, spec))
    _RESOLVED[name] = entry
    return entry


def _import_factory(spec: str, what: str) -> Callable:
    module_name, _, attr = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ControllerNotFoundError(
            f"controller '{what}': cannot import module '{module_name}' ({exc}) (valid: {_valid()})"
        ) from exc
    try:
        return getattr(module, attr)
    except AttributeError:
        raise ControllerNotFoundError(
            f"controller '{what}': module '{module_name}' has no '{attr}' (valid: {_valid()})"
        ) from None


def resolve(name: str) -> ControllerEntry:
    """The controller from outside named ``name``: an installed one (entry point), one resolved
    before in this process, or ``module:factory``.

    Raises:
        ControllerNotFoundError: nothing of that name (the message lists what is valid), e.g. a
            shipped name (built by :func:`~ssmm_pin.control.make_controller`, not here).
        ControllerFactoryError: it names something that is not a factory.
    """
    installed = installed_controllers()
    cached = _RESOLVED.get(name)
    if name in installed:  # an installed name is the installed controller
        if cached is not None and cached.spec == name:
            return cached
        factory = _import_factory(installed[name], f"{name} = {installed[name]}")
        return controller_entry(factory, name=name, spec=name)
    if cached is not None:
        return cached
    module_name, colon, attr = name.partition(":")
    if not colon or not module_name or not attr.isidentifier():
        raise ControllerNotFoundError(f"unknown controller '{name}' (valid: {_valid()})")
    return controller_entry(_import_factory(name, name), name=attr, spec=name)
