"""Generated C split into translation units that compile in parallel.

CasADi writes a set of functions as one C file: a prelude (macros, helpers, sparsity patterns and
constants), then one ``static int casadi_fN(...)`` per function, then the exported wrappers. In
the NMPC of a 6-7 DoF arm one function, the stage sensitivities (straight-line code of the ABA
Jacobian and the RK4 transfer), is 80 % of the file, and gcc spends superlinear time on it at
-O2/-O3 (175 s at -O3 against 10 s at -O1 for panda's, on a loaded machine) for little speed:
straight-line scalar code needs few of the passes -O1 leaves out (measured in
docs/design/codegen.md).

:func:`split` moves every function of at least :data:`LARGE_FUNCTION` bytes into a unit of its
own, compiled with :data:`LARGE_FUNCTION_FLAGS`; the rest stays in the main unit at the intended
level. A function called across units loses ``static`` and is hidden instead (not exported from
the library). The side units carry the prelude with its helpers made ``static`` and only the
constants their function reads.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

#: A generated function of at least this many bytes of C gets a unit of its own.
LARGE_FUNCTION = 500_000
#: The optimization flags of those units. gcc's time at -O2/-O3 grows much faster than such code's
#: speed. -O1 with strict aliasing, the second scheduling pass and the "expensive" optimizations
#: compiles z1's sensitivities in the time of -O1 and runs as fast as -O3 (plain -O1: 25 % slower;
#: docs/design/codegen.md).
LARGE_FUNCTION_FLAGS = ("-O1", "-fstrict-aliasing", "-fschedule-insns2", "-fexpensive-optimizations")

_ARGS = "(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)"
_DEF = re.compile(r"^static int (casadi_f\d+)" + re.escape(_ARGS) + r" \{$")
_CALL = re.compile(r"\b(casadi_f\d+)\(")
_HELPER = re.compile(r"^(?:casadi_real|casadi_int|void|int|const casadi_int\*|const casadi_real\*) casadi_\w+\(")
_CONSTANT = re.compile(r"^static const casadi_(?:int|real) (casadi_\w+)\[")
_MUTABLE = re.compile(r"^static (?!const )")
_HIDDEN = '__attribute__((visibility("hidden"))) int '


@dataclass(frozen=True)
class Unit:
    """One translation unit: its C source and, for a large function's unit, its optimization flags
    (None: the library's)."""

    source: str
    flags: tuple[str, ...] | None = None
    function: str = ""


def _chunks(lines: list[str]) -> list[tuple[str | None, list[str]]]:
    """The file as (function name, lines) for each ``casadi_fN`` definition, (None, lines) between."""
    chunks: list[tuple[str | None, list[str]]] = []
    other: list[str] = []
    i = 0
    while i < len(lines):
        m = _DEF.match(lines[i])
        if m is None:
            other.append(lines[i])
            i += 1
            continue
        end = lines.index("}", i)
        if other:
            chunks.append((None, other))
            other = []
        chunks.append((m.group(1), lines[i : end + 1]))
        i = end + 1
    if other:
        chunks.append((None, other))
    return chunks


def _side_prelude(prelude: list[str], body: str) -> list[str]:
    """The prelude for a side unit: no exported definitions, helpers ``static``, and only the
    constants ``body`` reads."""
    used = set(re.findall(r"\bcasadi_\w+\b", body))
    out: list[str] = []
    skip_export = drop = False
    for line in prelude:
        if skip_export:
            skip_export = line != "}"
            continue
        if line.startswith("CASADI_SYMBOL_EXPORT"):
            skip_export = not line.rstrip().endswith("}")
            continue
        m = _CONSTANT.match(line)
        if m:
            drop = m.group(1) not in used
        if not drop:
            out.append("static " + line if _HELPER.match(line) else line)
        if drop and line.rstrip().endswith(";"):
            drop = False
    return out


def split(source: str, large: int | None = None) -> list[Unit]:
    """The units of CasADi's generated ``source``: the main one first, then one per function of at
    least ``large`` bytes (none when there is no such function, or the file is not in the layout
    this module knows: then the one unit is ``source`` itself).

    Returns:
        The units, the main one first.
    """
    large = LARGE_FUNCTION if large is None else large
    lines = source.split("\n")
    chunks = _chunks(lines)
    if not chunks or chunks[0][0] is not None or any(_MUTABLE.match(x) for x in chunks[0][1]):
        return [Unit(source)]  # not the layout this module knows, or state a unit would copy
    moved = [(n, c) for n, c in chunks if n and sum(len(x) + 1 for x in c) >= large]
    if not moved:
        return [Unit(source)]
    names = {n for n, _ in moved}
    shared = set(names)
    for n, c in chunks:
        if n:
            callees = set(_CALL.findall("\n".join(c[1:]))) - {n}
            shared |= callees if n in names else callees & names
    protos = [f"{_HIDDEN}{n}{_ARGS};" for n in sorted(shared)]
    main: list[str] = []
    for k, (n, c) in enumerate(chunks):
        if n in names:
            continue
        main += ([f"{_HIDDEN}{n}{_ARGS} {{"] + c[1:]) if n in shared else c
        if k == 0:
            main += protos
    units = [Unit("\n".join(main))]
    prelude = chunks[0][1]
    for n, c in moved:
        body = "\n".join(c)
        text = _side_prelude(prelude, body) + protos + [f"int {n}{_ARGS} {{"] + c[1:]
        units.append(Unit("\n".join(text) + "\n", LARGE_FUNCTION_FLAGS, n))
    return units
