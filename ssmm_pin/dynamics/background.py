"""Compiled code built in the background: use the functions interpreted now, compiled when ready.

:func:`compiled_later` returns a :class:`Build` of a set of functions. When their library is in
the cache (and no other process is building it) the build is done at once. Otherwise CasADi's C
code is generated at once (in the calling thread: CasADi is not thread-safe) and a thread of this
process compiles it (:func:`~ssmm_pin.dynamics.codegen.compile_into`: gcc in subprocesses, so
the interpreter goes on) under the cache entry's lock: a second process that wants the same
library waits in its own thread, its caller running meanwhile, and then loads the first one's
(one build per library, as with :func:`~ssmm_pin.dynamics.codegen.compiled`). The library is the
one ``compiled`` builds (same key, same entry): a foreground and a background build are
interchangeable. :meth:`Build.functions` loads the compiled functions in the caller's thread.

The caller decides when to switch (e.g. the NMPC at the start of a step,
:meth:`~ssmm_pin.control.nmpc.NmpcController.plan`). :func:`pending` lists the builds still
running in this process and :func:`finish` waits for them with a progress bar, so that a command
that ends early leaves the library in the cache for the next one.
"""

from __future__ import annotations

import shutil
import tempfile
import threading
import time
import warnings
from pathlib import Path

import casadi as ca

from ssmm_pin.dynamics.cache import enforce_limit, entry_lock, entry_lock_now, log_build, touch
from ssmm_pin.dynamics.codegen import CFLAGS, c_compiler, compile_into, library_path, unusable, write_sources
from ssmm_pin.errors import CacheRebuildWarning, CompilationError

_LOCK = threading.Lock()
#: The builds of this process by library, while they run (one per library).
_RUNNING: dict[Path, Build] = {}


class Build:
    """One library of a set of functions, ready or being compiled by a thread of this process.

    Attributes:
        lib: the library's path in the cache.
        names: the functions' names.
        label: what is built, for a progress bar (e.g. ``nmpc_qp_condensed for panda``).
        started: when the build started [s, ``time.perf_counter``].
        built: whether this process compiled it (False: it was in the cache, or another process
            built it while this one waited).
    """

    def __init__(self, lib: Path, names: list[str], label: str):
        self.lib, self.names, self.label = lib, list(names), label
        self.started = time.perf_counter()
        self.built = False
        self._done = threading.Event()
        self._error: BaseException | None = None

    @classmethod
    def ready(cls, lib: Path, names: list[str], label: str) -> Build:
        """A build of a library that is already in the cache.

        Returns:
            The build, already done.
        """
        build = cls(lib, names, label)
        build._done.set()
        return build

    def done(self) -> bool:
        """Whether the build finished (successfully or not); never blocks.

        Returns:
            True once the build has finished.
        """
        return self._done.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until the build finished, at most ``timeout`` [s]; returns :meth:`done`.

        Returns:
            Whether the build has finished.
        """
        return self._done.wait(timeout)

    def status(self) -> str:
        """What is being built and for how long, or that it is done (for a progress bar).

        Returns:
            The text, e.g. for a progress bar's postfix.
        """
        if self.done():
            return f"{self.label}: {'failed' if self._error else 'compiled'}"
        return f"building {self.label} ({time.perf_counter() - self.started:.0f} s)"

    def functions(self) -> dict[str, ca.Function]:
        """The compiled functions by name (waits for the build).

        Returns:
            The functions, by name.

        Raises:
            CompilationError: the build failed (the compiler's message), or its library does not
                load in CasADi.
            CompilerInterrupted, KeyboardInterrupt: the compiler was killed by a signal.
        """
        self.wait()
        if self._error is not None:
            raise self._error
        try:
            return {n: ca.external(n, str(self.lib)) for n in self.names}
        except RuntimeError as exc:
            raise CompilationError(f"the library {self.lib} does not load in CasADi: {exc}") from None

    def _run(
        self, files: list[tuple[Path, tuple[str, ...] | None]], name: str, flags: tuple[str, ...], tmp: Path, cc: str
    ) -> None:
        """The thread: compile under the entry's lock (unless another process built it meanwhile)."""
        try:
            with entry_lock(self.lib):
                if not self.lib.is_file() or unusable(self.lib):
                    start = time.perf_counter()
                    compile_into(files, name, flags, self.lib, cc)
                    log_build("codegen", self.lib.name, time.perf_counter() - start)
                    self.built = True
            touch(self.lib)
            enforce_limit(keep=(self.lib,))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread by functions()
            self._error = exc
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
            with _LOCK:
                _RUNNING.pop(self.lib, None)
            self._done.set()


def compiled_later(
    functions: list[ca.Function],
    name: str,
    flags: tuple[str, ...] = CFLAGS,
    sources: tuple[str, ...] = (),
    label: str = "",
) -> Build:
    """The :class:`Build` of ``functions`` into the library ``name`` (arguments as
    :func:`~ssmm_pin.dynamics.codegen.compiled`): done at once when the library is in the cache,
    else compiled by a thread of this process (one per library: a second call while it runs gets
    the same build). A compiler that fails is a failed build (:meth:`Build.functions` raises its
    :class:`~ssmm_pin.errors.CompilationError`).

    Returns:
        The build (:meth:`Build.functions` gives the compiled functions once it is done).

    Raises:
        CompilationError: there is no C compiler (``$CC``, default ``cc``) on the PATH.
    """
    lib = library_path(functions, name, flags, sources)
    cc = c_compiler(name)
    names = [f.name() for f in functions]
    label = label or name
    with _LOCK:
        if lib in _RUNNING:
            return _RUNNING[lib]
    why = "new"
    if lib.is_file():
        with entry_lock_now(lib) as free:
            why = (unusable(lib) if free else None) or ""
            if free and not why:
                touch(lib)
                return Build.ready(lib, names, label)
    if why and why != "new":
        warnings.warn(f"cache entry {lib}: {why}; rebuilding it", CacheRebuildWarning, stacklevel=2)
    tmp = Path(tempfile.mkdtemp(dir=lib.parent, prefix=".tmp-"))
    try:
        files = write_sources(functions, name, sources, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    build = Build(lib, names, label)
    with _LOCK:
        _RUNNING[lib] = build
    threading.Thread(target=build._run, args=(files, name, flags, tmp, cc), name=f"build {name}", daemon=False).start()
    return build


def pending() -> list[Build]:
    """The builds still running in this process.

    Returns:
        The running builds, in the order they started.
    """
    with _LOCK:
        return list(_RUNNING.values())


def finish(progress: bool | None = None) -> None:
    """Wait for the builds still running in this process (so that their libraries are cached),
    with a progress bar that names them (``progress``: True, False, or None for a terminal only);
    their errors are not raised (the callers that wanted the code already ran without it)."""
    builds = pending()
    if not builds:
        return
    from tqdm import tqdm

    with tqdm(
        total=len(builds),
        desc="finishing builds",
        unit="library",
        disable=None if progress is None else not progress,
        leave=False,
    ) as bar:
        for build in builds:
            bar.set_postfix_str(build.label)
            while not build.wait(0.5):
                bar.set_postfix_str(build.status())
            bar.update(1)
