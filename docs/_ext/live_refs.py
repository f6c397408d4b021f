"""Sphinx extension: a cross-reference to ssmm_pin's own code resolves only when the object exists.

With ``nitpicky = True`` every reference that finds no page warns, and the build runs with ``-W``.
A reference to an ssmm_pin object the manual does not document (a private helper, a module
constant, a re-exported name such as ``ssmm_pin.control.NmpcController``) is looked up in the
package itself: when the object exists it links to the documented entry of the same object, or
else shows as code without a link; when it does not exist (a renamed or removed name) nothing
resolves it and the build fails.
"""

from __future__ import annotations

import importlib
import inspect
import re
import types
from typing import Any

from sphinx import addnodes

#: The Python reference roles this extension resolves.
ROLES = {"class", "func", "meth", "mod", "attr", "data", "exc", "obj"}


class _Field:
    """An attribute of the instances only: a dataclass field, an annotation or ``self.x = ...``."""


def _member(obj: Any, name: str) -> Any:
    if hasattr(obj, name):
        return getattr(obj, name)
    if name in getattr(obj, "__dataclass_fields__", {}) or name in getattr(obj, "__annotations__", {}):
        return _Field()
    if isinstance(obj, type) and re.search(rf"\bself\.{re.escape(name)}\b[\w .,]*=(?!=)", _source(obj)):
        return _Field()
    raise AttributeError(name)


def _source(cls: type) -> str:
    try:
        return inspect.getsource(cls)
    except (OSError, TypeError):
        return ""


def lookup(path: str) -> Any:
    """The object a dotted ssmm_pin path names: the longest importable module, then attributes.

    Raises:
        LookupError: no such module, attribute or field.
    """
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for name in parts[i:]:
                obj = _member(obj, name)
        except AttributeError as exc:
            raise LookupError(path) from exc
        return obj
    raise LookupError(path)


def scopes(node) -> list[str]:
    """The dotted names a reference is written in, innermost first: the object whose docstring
    holds it (and that object's class and defining module, also when autodoc documents it under
    a re-exporting package), then the current ``py:class`` and ``py:module``."""
    out: list[str] = []
    parent = node.parent
    while parent is not None:
        if isinstance(parent, addnodes.desc):
            for sig in parent.findall(addnodes.desc_signature):
                if sig.get("module") and sig.get("fullname"):
                    out += _object_scopes(f"{sig['module']}.{sig['fullname']}")
                break
        parent = parent.parent
    module, cls = node.get("py:module"), node.get("py:class")
    if module and cls:
        out.append(f"{module}.{cls}")
    if module:
        out.append(module)
    return list(dict.fromkeys(out))


def _object_scopes(path: str) -> list[str]:
    try:
        obj = lookup(path)
    except LookupError:
        return [path, path.rpartition(".")[0]]
    name = canonical(obj, path)
    owner = getattr(obj, "__module__", None)
    out = [name] if isinstance(obj, type) else []
    out.append(name.rpartition(".")[0])  # a method's class, a function's module
    if isinstance(owner, str):
        out.append(owner)
    return out


def type_checking_names(module: str) -> dict[str, str]:
    """The names ``module`` imports under ``if TYPE_CHECKING:`` (for its annotations only), as
    name -> dotted path: a type hint written with such a name refers there."""
    import ast

    try:
        mod = importlib.import_module(module)
        source = inspect.getsource(mod)
    except (ImportError, OSError, TypeError):
        return {}
    out: dict[str, str] = {}
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.If) and getattr(node.test, "id", getattr(node.test, "attr", "")) == "TYPE_CHECKING":
            for stmt in node.body:
                if isinstance(stmt, ast.ImportFrom) and stmt.module and stmt.level == 0:
                    out |= {(a.asname or a.name): f"{stmt.module}.{a.name}" for a in stmt.names}
    return out


def candidates(target: str, node) -> list[str]:
    """Where a reference may point, nearest scope first (a bare name also where its scope's
    module imports it for type checking)."""
    target = target.lstrip(".")
    out = [f"{scope}.{target}" for scope in scopes(node)] + [target]
    if "." not in target:
        for scope in scopes(node):
            hinted = type_checking_names(scope).get(target)
            if hinted:
                out.append(hinted)
    return [c for c in dict.fromkeys(out) if c.split(".")[0] == "ssmm_pin"]


def canonical(obj: Any, path: str) -> str:
    """The dotted name under which autodoc documents ``obj`` (its defining module and qualname)."""
    if isinstance(obj, types.ModuleType):
        return obj.__name__
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if isinstance(module, str) and isinstance(qualname, str) and "<locals>" not in qualname:
        return f"{module}.{qualname}"
    return path


def resolve(app, env, node, contnode):
    """``missing-reference`` handler: link or show an existing ssmm_pin object; else let it warn."""
    if node.get("refdomain") != "py" or node.get("reftype") not in ROLES:
        return None
    domain = env.get_domain("py")
    for path in candidates(node["reftarget"], node):
        try:
            obj = lookup(path)
        except LookupError:
            continue
        for name in dict.fromkeys((canonical(obj, path), path)):
            if name in domain.objects or name in domain.modules:
                found = domain.resolve_any_xref(env, node["refdoc"], app.builder, name, node, contnode)
                if found:
                    return found[0][1]
        return contnode
    return None


def setup(app):
    app.connect("missing-reference", resolve)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
