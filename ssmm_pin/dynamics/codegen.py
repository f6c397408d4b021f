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
import tempfile
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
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
from ssmm_pin.dynamics.units import LARGE_FUNCTION, LARGE_FUNCTION_FLAGS, split
from ssmm_pin.errors import CacheRebuildWarning, CompilationError, CompilerInterrupted
from ssmm_pin.interrupts import kill_processes, killed_on_interrupt, temporary_directory

#: Compiler flags. -O2 keeps the compile of large expression graphs within a minute.
CFLAGS = ("-O2", "-fPIC", "-shared", "-march=native")
#: Flags of hand-written kernels (small loops, which -O3 vectorizes).
KERNEL_CFLAGS = ("-O3", "-fPIC", "-shared", "-march=native")
#: Optimization levels tried in turn when the compiler fails (gcc 12 can crash on very large
#: generated files at -O2, e.g. the NMPC of a 6-joint arm).
FALLBACK_LEVELS = ("-O1", "-O0")
#: Generated sources larger than this [bytes] start at -O1: gcc's time at -O2/-O3 grows much
#: faster than the code's speed on very large straight-line code. The NMPCs of the 6-7 DoF arms
#: are 4-7 MB, as the plan's passivity rows call the step instead of inlining it (z1's 5.1 MB
#: source compiles at -O3 in 51 s and runs 0.65 ms per QP; docs/design/codegen.md).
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
    # They decide the level a large source or function is compiled at.
    h.update(f"{LARGE_SOURCE} {LARGE_FUNCTION} {' '.join(LARGE_FUNCTION_FLAGS)}".encode())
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


def _build(
    functions: list[ca.Function],
    name: str,
    flags: tuple[str, ...],
    folder: Path,
    lib: Path,
    sources: tuple[str, ...] = (),
) -> dict:
    """Generate and compile ``functions`` (and the C ``sources``) into ``lib`` (temporary folder,
    then rename); returns its manifest (written beside it).

    Raises:
        CompilationError: no compiler, or it fails at every level.
        CompilerInterrupted: the compiler was killed by a signal (KeyboardInterrupt for SIGINT).
    """
    c_compiler(name)
    # named after the library: the next build of it removes what a build killed outright left
    with temporary_directory(prefix=f"{TMP_PREFIX}{lib.name}-", dir=folder) as tmp:
        return compile_into(write_sources(functions, name, sources, tmp), name, flags, lib)


def c_compiler(name: str) -> str:
    """The C compiler (``$CC``, default ``cc``), or :class:`CompilationError` when it is missing."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise CompilationError(f"no C compiler '{cc}' on PATH (set $CC) to compile {name}")
    return cc


def write_sources(
    functions: list[ca.Function], name: str, sources: tuple[str, ...], tmp: Path
) -> list[tuple[Path, tuple[str, ...] | None]]:
    """The C files of a library in ``tmp``: CasADi's code of ``functions`` split into units
    (:func:`~ssmm_pin.dynamics.units.split`), then the hand-written ``sources``; each with the
    optimization flags its unit is compiled with (None: the library's)."""
    files: list[tuple[Path, tuple[str, ...] | None]] = []
    if functions:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in functions:
            gen.add(f)
        gen.generate(str(tmp) + os.sep)
        main = tmp / f"{name}.c"
        parts = split(main.read_text())
        if len(parts) > 1:
            main.write_text(parts[0].source)
        files.append((main, None))
        for i, unit in enumerate(parts[1:]):
            files.append((tmp / f"{name}_unit{i}.c", unit.flags))
            files[-1][0].write_text(unit.source)
    for i, src in enumerate(sources):
        files.append((tmp / f"{name}_extra{i}.c", None))
        files[-1][0].write_text(src)
    return files


def _with_level(flags: tuple[str, ...], level: str) -> tuple[str, ...]:
    return tuple(level if f.startswith("-O") else f for f in flags)


def _levels(flags: tuple[str, ...], path: Path, optimization: tuple[str, ...] | None = None) -> list[tuple[str, ...]]:
    """The flag sets to try on ``path`` in turn: ``flags`` (their optimization flags replaced by
    ``optimization`` when given), then at the lower :data:`FALLBACK_LEVELS`; a source above
    :data:`LARGE_SOURCE` starts at the first of these."""
    start = flags
    if optimization:
        start = tuple(f for f in flags if not f.startswith("-O")) + tuple(optimization)
    lower = [_with_level(flags, x) for x in FALLBACK_LEVELS if x < _level(start)]
    levels = [start] + [x for x in lower if x != start]
    if path.stat().st_size > LARGE_SOURCE and len(levels) > 1:
        levels = levels[1:]
    return levels


def _run_compiler(cc: str, command: list[str], out: Path, lib: Path) -> tuple[str | None, float]:
    """Run one compiler ``command`` that writes ``out``: (None when it did, else why not; the CPU
    seconds of the compiler and its children).

    Raises:
        CompilerInterrupted: the compiler was killed by a signal (KeyboardInterrupt for SIGINT).
    """
    with tempfile.TemporaryFile("w+") as err:
        # In a process group of its own (killed whole on an interrupt: cc and its cc1); TMPDIR:
        # its own temporary files (cc1's assembly) go with the build's folder, not /tmp.
        proc = subprocess.Popen(
            [cc, *command],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err,
            text=True,
            env={**os.environ, "TMPDIR": str(out.parent)},
            process_group=0,
        )
        with killed_on_interrupt(proc):  # wait4: the compiler's own resource usage
            _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        stderr = err.read()
    cpu = usage.ru_utime + usage.ru_stime
    if proc.returncode == 0 and out.is_file():
        return None, cpu
    if proc.returncode == 0:  # a compiler that reports success must have written its output
        return "exited 0 but wrote no " + out.name, cpu
    if proc.returncode < 0:  # killed: an interrupt, not a reason to try a lower level
        sig = signal.Signals(-proc.returncode)
        msg = f"{cc} was killed by {sig.name} while compiling {lib.name}; nothing was cached, run again"
        if sig == signal.SIGINT:
            raise KeyboardInterrupt(msg)
        raise CompilerInterrupted(msg, int(sig))
    return stderr[-600:], cpu


def _compile_unit(
    cc: str, path: Path, levels: list[tuple[str, ...]], lib: Path, obj: Path | None
) -> tuple[str, list, float, float]:
    """Compile ``path`` (to the object ``obj``, or with the rest of a one-file library to ``lib``'s
    temporary ``.so`` when ``obj`` is None) at the first of ``levels`` that works: (its level, the
    failures before it, the seconds it took and the compiler's CPU seconds).

    Raises:
        CompilationError: it fails at every level.
        CompilerInterrupted: the compiler was killed by a signal (KeyboardInterrupt for SIGINT).
    """
    errors: list[str] = []
    start, cpu = time.perf_counter(), 0.0
    for attempt in levels:
        if obj is None:
            out = path.with_suffix(".so")
            command = [*attempt, str(path), "-o", str(out), "-lm"]
        else:
            out = obj
            command = [*(f for f in attempt if f != "-shared"), "-c", str(path), "-o", str(obj)]
        why, used = _run_compiler(cc, command, out, lib)
        cpu += used
        if why is None:
            return _level(attempt), errors, round(time.perf_counter() - start, 2), round(cpu, 2)
        errors.append(f"{' '.join(attempt)}: {why}")
    raise CompilationError(f"{cc} failed on {path.name} with every flag set: {' | '.join(errors)}")


def compile_into(
    files: list[tuple[Path, tuple[str, ...] | None]],
    name: str,
    flags: tuple[str, ...],
    lib: Path,
    cc: str | None = None,
) -> dict:
    """Compile the C ``files`` (:func:`write_sources`) into ``lib`` with ``cc`` (default
    :func:`c_compiler`) and write its manifest: one compiler call for one file, else one per
    file, :func:`build_jobs` at once, then a link."""
    cc = cc or c_compiler(name)
    tmp = files[0][0].parent
    out = tmp / f"{name}.so"
    start = time.perf_counter()
    if len(files) == 1:
        path = files[0][0]
        levels = _levels(flags, path)
        level, errors, seconds, cpu = _compile_unit(cc, path, levels, lib, None)
        os.replace(path.with_suffix(".so"), out)
        intended = _level(levels[0])
        units = [{"file": path.name, "level": level, "seconds": seconds, "cpu_s": cpu}]
    else:
        with ThreadPoolExecutor(max_workers=build_jobs()) as pool:  # the largest units first
            order = sorted(range(len(files)), key=lambda i: -files[i][0].stat().st_size)
            jobs = {
                i: pool.submit(_compile_unit, cc, path, _levels(flags, path, opt), lib, path.with_suffix(".o"))
                for i in order
                for path, opt in [files[i]]
            }
            try:
                results = [jobs[i].result() for i in range(len(files))]
            except (KeyboardInterrupt, CompilerInterrupted):  # the other units' compilers go too
                kill_processes()
                raise
        errors = [e for r in results for e in r[1]]
        units = [
            {"file": p.name, "level": lvl, "seconds": sec, "cpu_s": cpu}
            for (p, _), (lvl, _, sec, cpu) in zip(files, results)
        ]
        intended = _level(flags)
        level = min([r[0] for r in results if r[1]], default=intended)
        link = [*(f for f in flags if not f.startswith("-O")), *(str(p.with_suffix(".o")) for p, _ in files)]
        why, _ = _run_compiler(cc, [*link, "-o", str(out), "-lm"], out, lib)
        if why is not None:
            raise CompilationError(f"{cc} failed to link {name} from {len(files)} units: {why}")
    manifest = {
        "level": level,
        "intended": intended,
        "failed": errors,
        "units": units,
        "compiler": compiler_id(cc),
        "casadi": ca.__version__,
        "sha256": file_sha256(out),
        "built": time.time(),
        "seconds": round(time.perf_counter() - start, 2),
    }
    os.replace(out, lib)
    write_manifest(lib, manifest)
    return manifest


def build_jobs() -> int:
    """How many compiler processes a build runs at once: the cores this process may use."""
    return max(1, len(os.sched_getaffinity(0)))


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


def library_path(
    functions: list[ca.Function], name: str, flags: tuple[str, ...] = CFLAGS, sources: tuple[str, ...] = ()
) -> Path:
    """Where the cached library of ``functions`` and ``sources`` is (or will be)."""
    folder = cache_root() / "codegen"
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"{name}-{_key(functions, flags, sources)}.so"


def _library(functions: list[ca.Function], name: str, flags: tuple[str, ...], sources: tuple[str, ...]) -> Path:
    """The cached library of ``functions`` and ``sources``, built if it is not there yet."""
    lib = library_path(functions, name, flags, sources)
    folder = lib.parent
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
        self._check(function)
        self._in = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._out = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._bind(function)
        self._views = [
            a.reshape(function.size_out(i), order="F") if function.size2_out(i) > 1 else a
            for i, a in enumerate(self._out)
        ]

    @staticmethod
    def _check(function: ca.Function) -> None:
        for i in range(function.n_out()):
            if not function.sparsity_out(i).is_dense():
                raise CompilationError(f"{function.name()}: output {function.name_out(i)} is sparse; densify it")

    def _bind(self, function: ca.Function) -> None:
        self.function = function
        self._buf, self._trigger = function.buffer()
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, a.data)
        for i, a in enumerate(self._out):
            self._buf.set_res(i, a.data)

    def rebind(self, function: ca.Function) -> None:
        """Evaluate ``function`` from now on, on the same buffers (e.g. the compiled twin of an
        interpreted function, once built): it must have the same inputs' and outputs' sparsity.

        Raises:
            CompilationError: ``function`` has other shapes or sparsity.
        """
        old = self.function
        same = function.n_in() == old.n_in() and function.n_out() == old.n_out()
        same = same and all(function.sparsity_in(i) == old.sparsity_in(i) for i in range(old.n_in()))
        same = same and all(function.sparsity_out(i) == old.sparsity_out(i) for i in range(old.n_out()))
        if not same:
            raise CompilationError(f"{function.name()}: its inputs or outputs differ from {old.name()}'s")
        self._bind(function)

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        self.set_inputs(0, *args)
        self._trigger()
        return self._views

    def set_inputs(self, first: int, *args: np.ndarray) -> None:
        """Copy ``args`` into the inputs ``first, first + 1, ...``; they stay until overwritten, so
        that inputs fixed over several evaluations are copied once (:meth:`evaluate`)."""
        for dst, src in zip(self._in[first:], args):
            np.copyto(dst, np.ravel(src, order="F"))

    def evaluate(self) -> list[np.ndarray]:
        """The outputs at the inputs as they are (:meth:`set_inputs`): views, as :meth:`__call__`'s."""
        self._trigger()
        return self._views
