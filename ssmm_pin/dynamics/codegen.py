"""C code generation of CasADi functions, compiled once and cached on disk.

``compiled(functions)`` writes the functions with CasADi's code generator, compiles them with the
system C compiler (``$CC``, default ``cc``) and loads them back with ``casadi.external``. The
shared library is keyed by the functions' serialized content, so each set is compiled once per
machine (:mod:`ssmm_pin.dynamics.cache`: locked while built, least recently used first out). When no compiler works, :class:`~ssmm_pin.errors.CompilationError` says so; callers
may fall back to the interpreted functions (``codegen=False``).

The cache heals itself. A compiler that exits with an error is retried at the lower levels of
:data:`FALLBACK_LEVELS`, and the level a library was built at is recorded in its manifest
(``ssmm-pin cache info`` lists the fallback builds); such a library is built again at the intended
level once :data:`FALLBACK_RETRY_S` have passed or the compiler changed. A compiler killed by a
signal is an interrupt, not a failure: :class:`~ssmm_pin.errors.CompilerInterrupted` (or
``KeyboardInterrupt`` for SIGINT), and nothing is cached. An entry whose library does not match
its manifest's checksum, does not load, has no manifest, or was built by another compiler is
rebuilt with a :class:`~ssmm_pin.errors.CacheRebuildWarning` that names it.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import signal
import subprocess
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from ssmm_pin.dynamics.cache import (
    cache_root,
    enforce_limit,
    entry_lock,
    file_sha256,
    log_build,
    read_manifest,
    touch,
    write_manifest,
)
from ssmm_pin.errors import CacheRebuildWarning, CompilationError, CompilerInterrupted
from ssmm_pin.interrupts import run_process, temporary_directory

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
#: Prefix of a build's temporary folder in the cache (``.tmp-<library>-<random>``).
TMP_PREFIX = ".tmp-"
#: A library built at a fallback level is built again at the intended level this long after its
#: build [s] (sooner when the compiler changed): the failure may have been a passing one.
FALLBACK_RETRY_S = 24 * 3600.0


@functools.cache
def compiler_id(cc: str) -> str:
    """The first line of ``cc --version`` (the compiler and its version), or ``cc`` itself."""
    try:
        proc = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return cc
    lines = proc.stdout.strip().splitlines()
    return lines[0] if proc.returncode == 0 and lines else cc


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
    try:
        loaded = {f.name(): ca.external(f.name(), str(lib)) for f in functions}
    except RuntimeError as exc:  # it loads but CasADi cannot use it: build it once more
        warnings.warn(f"cache entry {lib}: CasADi cannot load it ({exc}); rebuilding it", CacheRebuildWarning, 2)
        with entry_lock(lib):
            lib.unlink(missing_ok=True)
        lib = _library(functions, name, flags, sources)
        try:
            loaded = {f.name(): ca.external(f.name(), str(lib)) for f in functions}
        except RuntimeError as again:
            raise CompilationError(f"the library {lib}, just rebuilt, does not load in CasADi: {again}") from None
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


def _level(flags: tuple[str, ...]) -> str:
    return next((f for f in flags if f.startswith("-O")), "-O0")


def _build(functions, name: str, flags: tuple[str, ...], folder: Path, lib: Path, sources=()) -> dict:
    """Generate and compile ``functions`` (and the C ``sources``) into ``lib`` (temporary folder,
    then rename); returns its manifest (written beside it).

    Raises:
        CompilationError: no compiler, or it fails at every level.
        CompilerInterrupted: the compiler was killed by a signal (KeyboardInterrupt for SIGINT).
    """
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise CompilationError(f"no C compiler '{cc}' on PATH (set $CC) to compile {name}")
    with temporary_directory(prefix=f"{TMP_PREFIX}{lib.name}-", dir=folder) as tmp_path:
        tmp = str(tmp_path)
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
            # TMPDIR: the compiler's own temporary files (cc1's assembly) go with the build's
            # folder, so that a compiler killed on an interrupt leaves none in /tmp
            proc = run_process(
                [cc, *attempt, *map(str, files), "-o", str(out), "-lm"], env={**os.environ, "TMPDIR": tmp}
            )
            if proc.returncode == 0 and out.is_file():
                break
            if proc.returncode == 0:  # a compiler that reports success must have written the library
                errors.append(f"{' '.join(attempt)}: exited 0 but wrote no {out.name}")
                continue
            if proc.returncode < 0:  # killed: an interrupt, not a reason to try a lower level
                sig = signal.Signals(-proc.returncode)
                msg = f"{cc} was killed by {sig.name} while compiling {lib.name}; nothing was cached, run again"
                if sig == signal.SIGINT:
                    raise KeyboardInterrupt(msg)
                raise CompilerInterrupted(msg, int(sig))
            errors.append(f"{' '.join(attempt)}: {proc.stderr[-600:]}")
        else:
            raise CompilationError(f"{cc} failed on {name}.c with every flag set: {' | '.join(errors)}")
        manifest = {
            "level": _level(attempt),
            "intended": _level(levels[0]),
            "failed": errors,
            "compiler": compiler_id(cc),
            "casadi": ca.__version__,
            "sha256": file_sha256(out),
            "built": time.time(),
        }
        os.replace(out, lib)
        write_manifest(lib, manifest)
        return manifest


def _loads(lib: Path) -> str | None:
    """None when the library loads, else why not."""
    try:
        handle = ctypes.CDLL(str(lib), mode=os.RTLD_LOCAL | os.RTLD_NOW)
    except OSError as exc:
        return str(exc)
    del handle  # the mapping stays until the process ends or the library is unloaded; harmless
    return None


def unusable(lib: Path) -> str | None:
    """Why the cached library ``lib`` must be rebuilt, or None when it can be used as it is.

    It must be when it has no readable manifest, its checksum differs from its manifest's, it was
    built by another compiler or CasADi, it was built at a fallback level more than
    :data:`FALLBACK_RETRY_S` ago, or it does not load.
    """
    manifest = read_manifest(lib)
    if manifest is None:
        return "it has no manifest (built by an older ssmm_pin, or its build was interrupted)"
    if file_sha256(lib) != manifest.get("sha256"):
        return "its library does not match its manifest's checksum (truncated or overwritten)"
    cc = compiler_id(os.environ.get("CC", "cc"))
    if manifest.get("compiler") != cc:
        return f"it was built by {manifest.get('compiler')!r}, the compiler now is {cc!r}"
    if manifest.get("casadi") != ca.__version__:
        return f"it was built with CasADi {manifest.get('casadi')}, this is {ca.__version__}"
    level, intended = manifest.get("level"), manifest.get("intended")
    if level != intended and time.time() - float(manifest.get("built", 0.0)) > FALLBACK_RETRY_S:
        return f"it was built at the fallback level {level}; retrying {intended}"
    why = _loads(lib)
    if why:
        return f"it does not load ({why})"
    return None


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
        why = unusable(lib) if lib.is_file() else "new"
        for stale in folder.glob(f"{TMP_PREFIX}{lib.name}-*"):  # of a build killed outright (SIGKILL)
            shutil.rmtree(stale, ignore_errors=True)  # no other build of it runs: this one holds its lock
        if why:
            if why != "new":
                warnings.warn(f"cache entry {lib}: {why}; rebuilding it", CacheRebuildWarning, stacklevel=3)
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
            self._buf.set_arg(i, a.data)
        for i, a in enumerate(self._out):
            self._buf.set_res(i, a.data)
        self._views = [
            a.reshape(function.size_out(i), order="F") if function.size2_out(i) > 1 else a
            for i, a in enumerate(self._out)
        ]

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        for dst, src in zip(self._in, args):
            np.copyto(dst, np.ravel(src, order="F"))
        self._trigger()
        return self._views
