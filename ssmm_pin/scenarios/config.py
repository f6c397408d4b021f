"""Tables of a parsed TOML file read into frozen dataclasses by the dataclasses' own fields.

One loader for every section of a scenario: a table's keys are the dataclass's field names, each
value is checked against the field's type hint (a number, an integer, true or false, a string, a
list of numbers or strings, a nested table for a nested dataclass, an array of tables for a tuple
of dataclasses) and the dataclass validates the whole. A dataclass may declare, as class
variables, ``key_aliases`` (an accepted older spelling -> the key path it stands for),
``derived_keys`` (a field that is not a key of its own -> the key that sets it) and
``unbounded_keys`` (a number that may be ``inf`` -> what ``inf`` means there). Every number must
be finite (NaN never is; ``inf`` only for an unbounded key). Every error is a
:class:`~ssmm_pin.errors.ScenarioError` naming the source, the key path, the bad value and what
is valid.
"""

from __future__ import annotations

import dataclasses
import math
import typing

from ssmm_pin.errors import ScenarioError, SsmmError


def _fail(source: str, key: str, message: str) -> ScenarioError:
    return ScenarioError(f"{source}: {key}: {message}" if key else f"{source}: {message}")


def _scalar(value, hint, source: str, key: str):
    """``value`` checked as the scalar type ``hint`` (float, int, bool, str, a union or a Literal)."""
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _fail(source, key, f"expected a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(source, key, f"expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise _fail(source, key, f"expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise _fail(source, key, f"expected a string, got {value!r}")
        return value
    if typing.get_origin(hint) is typing.Literal:
        choices = typing.get_args(hint)
        if not any(value == c and type(value) is type(c) for c in choices):
            raise _fail(source, key, f"expected one of {', '.join(map(repr, choices))}, got {value!r}")
        return value
    if hint == bool | str:  # e.g. control.passivity: false or a mode's name
        if not isinstance(value, (bool, str)):
            raise _fail(source, key, f"expected true, false or a string, got {value!r}")
        return value
    raise _fail(source, key, f"unsupported type {hint}")


def element_types(hint) -> tuple | None:
    """The element hints of a tuple hint, one per element, or ``(T, ...)`` for any length; None if
    ``hint`` is no tuple (a bare ``tuple`` is a tuple of numbers)."""
    if hint is tuple:
        return (float, ...)
    if typing.get_origin(hint) is not tuple:
        return None
    return typing.get_args(hint)


def coerce(value, hint, source: str, key: str):
    """``value`` (parsed TOML) as the type ``hint`` of the key path ``key`` of ``source``.

    Raises:
        ScenarioError: the value does not fit the hint.
    """
    if dataclasses.is_dataclass(hint):
        return build(hint, value, source, key)
    args = element_types(hint)
    if args is None:
        return _scalar(value, hint, source, key)
    if not isinstance(value, list):
        what = "an array of tables" if dataclasses.is_dataclass(args[0]) else "a list"
        raise _fail(source, key, f"expected {what}, got {value!r}")
    if len(args) == 2 and args[1] is Ellipsis:
        args = (args[0],) * len(value)
    elif len(args) != len(value):
        raise _fail(source, key, f"expected a list of {len(args)} values, got {value!r}")
    return tuple(coerce(v, h, source, f"{key}[{i}]") for i, (v, h) in enumerate(zip(value, args)))


def _check_finite(value, source: str, key: str, unbounded: str | None) -> None:
    """Refuse NaN anywhere in ``value`` (a number or a tuple of them), and ``inf`` unless the key
    is unbounded (``unbounded``: what ``inf`` means there)."""
    if isinstance(value, tuple):
        for i, v in enumerate(value):
            _check_finite(v, source, f"{key}[{i}]", unbounded)
    elif isinstance(value, float) and not math.isfinite(value):
        if math.isinf(value) and value > 0 and unbounded is not None:
            return
        valid = f"a finite number, or inf ({unbounded})" if unbounded is not None else "a finite number"
        raise _fail(source, key, f"expected {valid}, got {value}")


def keys(cls) -> list[str]:
    """The keys of a table read into ``cls``: its fields, without the ones other keys set."""
    derived = getattr(cls, "derived_keys", {})
    return [f.name for f in dataclasses.fields(cls) if f.init and f.name not in derived]


def _unalias(cls, data: dict, source: str, path: str) -> dict:
    """``data`` with ``cls.key_aliases``' older spellings moved to the key paths they stand for."""
    aliases = getattr(cls, "key_aliases", {})
    out = {k: v for k, v in data.items() if k not in aliases}
    for old, new in aliases.items():
        if old not in data:
            continue
        node = out
        for part in new[:-1]:  # copied on the way down: the caller's tables stay as they were
            child = node.get(part, {})
            if not isinstance(child, dict):
                raise _fail(source, f"{path}.{part}" if path else part, f"expected a table, got {child!r}")
            node[part] = node = dict(child)
        if new[-1] in node:
            raise _fail(source, f"{path}.{old}", f"the same setting as {'.'.join((path, *new))}: give one of them")
        node[new[-1]] = data[old]
    return out


def build(cls, data, source: str, path: str = "", given: dict | None = None):
    """The dataclass ``cls`` from the table ``data`` at the key path ``path`` of ``source``;
    ``given``: values of fields that are no keys (e.g. where the data came from).

    Raises:
        ScenarioError: not a table, an unknown or derived key, a bad value (from the hints or from
            the dataclass's own validation).
    """
    where, given = path or "the top level", given or {}
    if not isinstance(data, dict):
        raise _fail(source, path, f"expected a table, got {data!r}")
    data = _unalias(cls, data, source, path)
    hints = typing.get_type_hints(cls)
    names = [n for n in keys(cls) if n not in given]
    derived = getattr(cls, "derived_keys", {})
    kwargs = dict(given)
    for key, value in data.items():
        at = f"{path}.{key}" if path else key
        if key in derived:
            raise _fail(source, at, f"is not a key of {where}: {derived[key]}")
        if key not in names:
            raise _fail(source, path, f"unknown key '{key}' (valid: {names})")
        kwargs[key] = coerce(value, hints[key], source, at)
        _check_finite(kwargs[key], source, at, getattr(cls, "unbounded_keys", {}).get(key))
    try:
        return cls(**kwargs)
    except SsmmError as exc:  # the dataclass's own validation (a ScenarioError or a ControllerError)
        message = str(exc)
        if path and message.startswith((f"{path}.", f"{path}:")):  # it names the key path itself
            raise _fail(source, "", message) from exc
        raise _fail(source, path, message) from exc
