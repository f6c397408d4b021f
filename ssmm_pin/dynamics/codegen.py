"""C code generation of CasADi functions, compiled once and cached on disk.

``compiled(functions)`` writes the functions with CasADi's code generator, compiles them with the
system C compiler (``$CC``, default ``cc``) and loads them back with ``casadi.external``. The
shared library is keyed by the functions' serialized content, so each set is compiled once per
machine (:mod:`ssmm_pin.dynamics.cache`: locked while built, least recently used first out). When no compiler works, :class:`~ssmm_pin.errors.CompilationError` says so; callers
may fall back to the interpreted functions (``codegen=False``).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from ssmm_pin.dynamics.cache import cache_root, enforce_limit, entry_lock, log_build, touch
from ssmm_pin.errors import CompilationError

#: Compiler flags. -O2 keeps the compile of large expression graphs within a minute.
CFLAGS = ("-O2", "-fPIC", "-shared", "-march=native")
#: Flags of hand-written kernels (small loops, which -O3 vectorizes).
KERNEL_CFLAGS = ("-O3", "-fPIC", "-shared", "-march=native")
#: Optimization levels tried in turn when the compiler fails (gcc 12 can crash on very large
#: generated files at -O2, e.g. the NMPC of a 6-joint arm).
FALLBACK_LEVELS = ("-O1", "-O0")
#: Generated sources larger than this [bytes] start at -O1: gcc's time at -O2/-O3 grows much
#: faster than the code's speed on very large straight-line code. The NMPCs of the 6-7 DoF arms
#: are 4-7 MB since the plan's passivity rows call the step instead of inlining it (z1: -O3 in
#: 51 s and 0.65 ms per QP today, where its 16 MB source took 115 s at -O1 for 1.28 ms).
LARGE_SOURCE = 10_000_000


def _key(functions: list[ca.Function], flags: tuple[str, ...], sources: tuple[str, ...] = ()) -> str:
    h = hashlib.sha256()
    for f in functions:
        h.update(f.serialize().encode())
    for src in sources:
        h.update(src.encode())
    h.update(" ".join(flags).encode())
    h.update(str(LARGE_SOURCE).encode())  # it decides the level a large source is compiled at
    h.update(ca.__version__.encode())
    return h.hexdigest()[:20]


def compiled(
    functions: list[ca.Function], name: str, flags: tuple[str, ...] = CFLAGS, sources: tuple[str, ...] = ()
) -> dict[str, ca.Function]:
    """Compile ``functions`` into one shared library ``name`` and return them loaded from it.

    Args:
        functions: CasADi functions with distinct names.
        name: a label for the library (its file is ``<cache>/codegen/<name>-<hash>.so``).
        flags: C compiler flags.
        sources: C sources compiled into the same library (the hand-written externals the
            functions call, e.g. :func:`~ssmm_pin.control.nmpc.kernels.condensing_columns`).

    Raises:
        CompilationError: the compiler is missing or fails; the message has its output.
    """
    lib = _library(functions, name, flags, sources)
    loaded = {f.name(): ca.external(f.name(), str(lib)) for f in functions}
    enforce_limit(keep=(lib,))
    return loaded


def compiled_library(functions: list[ca.Function], name: str, flags: tuple[str, ...] = CFLAGS) -> Path:
    """The cached shared library of ``functions`` (as :func:`compiled` builds it), for a program
    that loads it itself (e.g. with ``casadi.external`` in another environment).

    Raises:
        CompilationError: the compiler is missing or fails; the message has its output.
    """
    lib = _library(functions, name, flags, ())
    enforce_limit(keep=(lib,))
    return lib


def _build(functions, name: str, flags: tuple[str, ...], folder: Path, lib: Path, sources=()) -> None:
    """Generate and compile ``functions`` (and the C ``sources``) into ``lib`` (temporary folder,
    then rename)."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise CompilationError(f"no C compiler '{cc}' on PATH (set $CC) to compile {name}")
    with tempfile.TemporaryDirectory(dir=folder, prefix=".tmp-") as tmp:
        files = []
        if functions:
            gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
            for f in functions:
                gen.add(f)
            gen.generate(tmp + os.sep)
            files.append(Path(tmp) / f"{name}.c")
        for i, src in enumerate(sources):
            files.append(Path(tmp) / f"{name}_extra{i}.c")
            files[-1].write_text(src)
        out = Path(tmp) / f"{name}.so"
        levels = [flags] + [tuple(level if f.startswith("-O") else f for f in flags) for level in FALLBACK_LEVELS]
        if files[0].stat().st_size > LARGE_SOURCE:
            levels = levels[1:]
        errors = []
        for attempt in levels:
            proc = subprocess.run(
                [cc, *attempt, *map(str, files), "-o", str(out), "-lm"],
                capture_output=True,
                text=True,
            )
            if proc.returncode == 0:
                break
            errors.append(f"{' '.join(attempt)}: {proc.stderr[-600:]}")
        else:
            raise CompilationError(f"{cc} failed on {name}.c with every flag set: {' | '.join(errors)}")
        os.replace(out, lib)


def compiled_source(source: str, name: str, flags: tuple[str, ...] = KERNEL_CFLAGS) -> Path:
    """The shared library of the C ``source`` (compiled once, cached as ``compiled``'s are).

    Raises:
        CompilationError: the compiler is missing or fails; the message has its output.
    """
    return _library([], name, flags, (source,))


def _library(functions, name: str, flags: tuple[str, ...], sources: tuple[str, ...]) -> Path:
    """The cached library of ``functions`` and ``sources``, built if it is not there yet."""
    folder = cache_root() / "codegen"
    folder.mkdir(parents=True, exist_ok=True)
    lib = folder / f"{name}-{_key(functions, flags, sources)}.so"
    with entry_lock(lib):  # a second process building the same library waits, then loads it
        if not lib.is_file():
            start = time.perf_counter()
            _build(functions, name, flags, folder, lib, sources)
            log_build("codegen", lib.name, time.perf_counter() - start)
    touch(lib)
    return lib


class BufferedFunction:
    """Calls a (compiled) ``casadi.Function`` on preallocated NumPy buffers.

    ``casadi.Function.__call__`` converts every output to a ``DM`` and back, which costs more than
    evaluating small generated functions (milliseconds for a few 100 x 100 outputs). This wrapper
    binds fixed input and output arrays once (``Function.buffer``); :meth:`__call__` copies the
    inputs in, evaluates, and returns the outputs as dense arrays (views, overwritten by the next
    call). Outputs are reshaped column-major, as CasADi stores them; every output must be dense.
    """

    def __init__(self, function: ca.Function):
        for i in range(function.n_out()):
            if not function.sparsity_out(i).is_dense():
                raise CompilationError(f"{function.name()}: output {function.name_out(i)} is sparse; densify it")
        self.function = function
        self._buf, self._trigger = function.buffer()
        self._in = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._out = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buf.set_res(i, memoryview(a))
        self._views = [
            a.reshape(function.size_out(i), order="F") if function.size2_out(i) > 1 else a
            for i, a in enumerate(self._out)
        ]

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        for dst, src in zip(self._in, args):
            np.copyto(dst, np.ravel(src, order="F"))
        self._trigger()
        return self._views
