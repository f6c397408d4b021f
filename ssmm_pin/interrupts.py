"""SIGINT and SIGTERM stop the work at once, whatever stage it is in, and leave nothing behind.

- :func:`handled_signals` (around each CLI command): each signal raises
  :class:`~ssmm_pin.errors.Interrupted` in the main thread, wherever it is (loading a URDF,
  waiting for the C compiler, in a closed loop, saving), as Ctrl-C's ``KeyboardInterrupt``
  does, and sets the returned :class:`StopRequest`, which a closed loop also reads at each
  control step (an exception raised inside CasADi's C code can surface as a ``SystemError``;
  the loop then still stops). An interrupt that CasADi's Python layer catches and drops (it has
  bare ``except:`` clauses) is sent again until one propagates, only while its block is open; a
  signal that comes as the block closes only sets the request, and the block waits for the
  handler of one sent again before it closed, so that the previous handlers never receive it.
  The ``finally`` blocks and context managers on the way out remove what the work had half
  written (temporary folders, a compiler's output).
- :func:`run_process`: a program (the C compiler, ``ssmm-symgen``) in a process group of its own,
  so that its whole group (gcc's ``cc1``, ``as`` and ``ld`` too) is killed when the waiting
  thread is interrupted; a Ctrl-C in the terminal then reaches this process only.
- :func:`exit_at_signal` (the SIGTERM of a sweep's or a tune's worker): kill the process groups
  :func:`run_process` has running, remove the paths registered with :func:`removed_at_exit`,
  and end the process with ``128 + signal`` at once. A pool worker that raised instead would
  return the interrupt as its run's result and take the next run; a Dask worker runs its task
  in another thread than the one a signal interrupts.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import FrameType

from ssmm_pin.errors import Interrupted

#: The signals that stop the work: Ctrl-C, and a supervisor's (or ``timeout``'s) request.
SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: Process groups of running :func:`run_process` programs (their leaders' pids).
_GROUPS: set[int] = set()
#: Paths removed by :func:`exit_at_signal` (temporary outputs of the work in hand).
_TEMPORARIES: set[Path] = set()
#: The stop request of the :func:`handled_signals` block whose handlers are installed now (None:
#: none): a lost interrupt is sent again only while the block it came from is still open.
_ACTIVE: list[StopRequest] = []
#: Held while a lost interrupt is sent again and while a block closes: a signal sent again never
#: reaches the handlers the block put back.
_RESEND_LOCK = threading.Lock()


class StopRequest(threading.Event):
    """An event set by the handlers of :func:`handled_signals`; ``signal`` is the last signal's number
    (None: none came)."""

    signal: int | None = None
    #: Whether its block is closing: a signal then only sets the request (raised there, it would
    #: leave the previous handlers not put back).
    closing: bool = False
    #: Whether a lost interrupt's signal was sent again and its handler has not run yet.
    resent: bool = False


def interrupt_message(signum: int) -> str:
    """What an interrupt by ``signum`` did (the CLI's message)."""
    return f"{signal.Signals(signum).name}: stopped; an unfinished run leaves no folder and no partial cache entry"


#: Packages whose Python code catches every exception in places (CasADi's ``casadi.py`` has bare
#: ``except:`` clauses, and its SWIG layer clears errors while it converts arguments).
_SWALLOWING = ("casadi",)
#: How often a lost interrupt's sender checks that the main thread is ready for it again [s].
REDELIVER_POLL = 0.0005
#: How long a closing block waits for the handler of a signal sent again before it closed [s]
#: (the signal reaches the main thread at once; this bounds the wait, it is not a delay).
REDELIVER_WAIT = 2.0


def _frame_module(frame: FrameType) -> str:
    return str(frame.f_globals.get("__name__", "")).partition(".")[0]


def _open(stop: StopRequest, signum: int) -> bool:
    """Whether the block of ``stop`` is still open with its handler of ``signum`` installed."""
    return bool(_ACTIVE) and _ACTIVE[-1] is stop and getattr(signal.getsignal(signum), "stop", None) is stop


def _delivered_again_if_lost(signum: int, stop: StopRequest) -> None:
    """Called when an :class:`~ssmm_pin.errors.Interrupted` of ``signum`` is freed: when that
    happens in the code of :data:`_SWALLOWING` (it caught the interrupt and dropped it, where a
    handled interrupt is freed in the code that handled it), the signal is sent to the main thread
    once more (:func:`_send_again`); its handler raises again, until one interrupt propagates.
    An interrupt freed after its block closed (a traceback kept by a caller, collected later) is
    sent no more: outside the block the signal's own handler would end the process."""
    if not _open(stop, signum):
        return
    frame: FrameType | None = sys._getframe(1)
    while frame is not None and _frame_module(frame) == "weakref":  # weakref.finalize's own frames
        frame = frame.f_back
    if frame is not None and _frame_module(frame) in _SWALLOWING:
        threading.Thread(target=_send_again, args=(signum, stop), name="ssmm-pin-interrupt", daemon=True).start()


def _send_again(signum: int, stop: StopRequest) -> None:
    """Send ``signum`` to the main thread once it is out of :func:`_delivered_again_if_lost` (a
    finalizer, where the handler's exception would only be printed and dropped), while the block
    of ``stop`` is open and ``stop`` still set: a closed loop that took the request cleared it and
    raised its own interrupt, which a second one would interrupt on its way out."""
    main = threading.main_thread().ident
    while True:
        frame = sys._current_frames().get(main)  # type: ignore[arg-type]
        while frame is not None and frame.f_code is not _delivered_again_if_lost.__code__:
            frame = frame.f_back
        if frame is None:
            break
        time.sleep(REDELIVER_POLL)
    with _RESEND_LOCK:
        if (
            main is not None
            and threading.main_thread().is_alive()
            and _open(stop, signum)
            and stop.is_set()
            and not stop.closing
        ):
            stop.resent = True
            signal.pthread_kill(main, signum)


def _interrupt(signum: int, stop: StopRequest) -> Interrupted:
    """The interrupt of ``signum`` in the block of ``stop``, watched (:func:`_delivered_again_if_lost`)."""
    exc = Interrupted(interrupt_message(signum), signum)
    weakref.finalize(exc, _delivered_again_if_lost, signum, stop)
    return exc


def _install(stop: StopRequest) -> None:
    def handler(signum: int, frame: FrameType | None) -> None:
        stop.signal = signum
        stop.resent = False
        stop.set()
        if not stop.closing:
            raise _interrupt(signum, stop)  # no local name: the handler's frame does not keep it alive

    handler.stop = stop  # type: ignore[attr-defined]  # marks ours (see handled_signals)
    for sig in SIGNALS:
        signal.signal(sig, handler)


@contextlib.contextmanager
def handled_signals() -> Iterator[StopRequest]:
    """Within: each of :data:`SIGNALS` raises :class:`~ssmm_pin.errors.Interrupted`
    (``exit_status`` 130 for SIGINT, 143 for SIGTERM) in the main thread, and sets the yielded
    :class:`StopRequest` with its number; the previous handlers come back after (a signal that
    comes while they are put back only sets the request). Within another
    such block, or outside the main thread (where no handler can be set), the handlers stay as
    they are (the yielded request is then the outer block's, or one no signal sets)."""
    if threading.current_thread() is not threading.main_thread():
        yield StopRequest()
        return
    previous = {sig: signal.getsignal(sig) for sig in SIGNALS}
    outer = getattr(previous[signal.SIGINT], "stop", None)
    if outer is not None and all(getattr(h, "stop", None) is outer for h in previous.values()):
        yield outer
        return
    stop = StopRequest()
    _install(stop)
    _ACTIVE.append(stop)
    try:
        yield stop
    finally:
        _close(stop, previous)


def _close(stop: StopRequest, previous: dict) -> None:
    """Put ``previous`` back in place of the handlers of ``stop``'s block. A signal that comes while
    it closes only sets ``stop``; one sent again (:func:`_send_again`) before the block closed is
    waited for, so that it reaches the block's handler, not the previous one."""
    stop.closing = True  # first: from here on no signal raises, not even in the lock's wait
    with _RESEND_LOCK:  # no signal is sent again after this
        _ACTIVE.remove(stop)
    deadline = time.monotonic() + REDELIVER_WAIT
    while stop.resent and time.monotonic() < deadline:
        time.sleep(REDELIVER_POLL)  # the signal interrupts the sleep; its handler clears ``resent``
    for sig, h in previous.items():
        signal.signal(sig, h)


def interrupt_signal(exc: BaseException) -> int:
    """The signal an interrupt came from: ``exc.signal`` for :class:`Interrupted`, else SIGINT
    (a plain ``KeyboardInterrupt`` is Ctrl-C's)."""
    return int(getattr(exc, "signal", signal.SIGINT))


def _kill_group(pgid: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, signal.SIGKILL)


def run_process(args: Sequence[str], env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run ``args`` to its end (its output captured as text) in a process group of its own;
    an exception in the waiting thread (:class:`~ssmm_pin.errors.Interrupted`) kills the whole
    group, reaps it and is raised on."""
    proc = subprocess.Popen(
        list(args),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        process_group=0,
    )
    with killed_on_interrupt(proc):
        out, err = proc.communicate()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@contextlib.contextmanager
def killed_on_interrupt(proc: subprocess.Popen) -> Iterator[subprocess.Popen]:
    """Within: ``proc`` (started with ``process_group=0``) is one of the running programs that
    :func:`kill_processes` and :func:`clean_up` kill with their group, and an exception in the
    waiting thread kills its group and reaps it."""
    _GROUPS.add(proc.pid)
    try:
        yield proc
    except BaseException:
        _kill_group(proc.pid)
        proc.wait()
        raise
    finally:
        _GROUPS.discard(proc.pid)


def kill_processes() -> None:
    """Kill the process groups of the programs running now (:func:`run_process`,
    :func:`killed_on_interrupt`), in any thread: a build in the background, units side by side."""
    for pgid in list(_GROUPS):
        _kill_group(pgid)


@contextlib.contextmanager
def removed_at_exit(path: str | Path) -> Iterator[Path]:
    """Within: :func:`exit_at_signal` removes ``path`` (a temporary output) before it exits."""
    path = Path(path)
    _TEMPORARIES.add(path)
    try:
        yield path
    finally:
        _TEMPORARIES.discard(path)


@contextlib.contextmanager
def temporary_directory(prefix: str = "ssmm-", dir: str | Path | None = None) -> Iterator[Path]:
    """A temporary folder, removed at the end, on an exception and by :func:`exit_at_signal`."""
    with tempfile.TemporaryDirectory(prefix=prefix, dir=dir) as tmp, removed_at_exit(tmp) as path:
        yield path


def clean_up() -> None:
    """Kill the running programs' process groups and remove the registered temporary paths."""
    kill_processes()
    for path in list(_TEMPORARIES):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                path.unlink()


def exit_at_signal(signum: int, frame: FrameType | None = None) -> None:
    """A worker's signal handler: :func:`clean_up`, then end the process with ``128 + signum``
    (at once: no ``finally`` block, no ``atexit`` handler runs)."""
    clean_up()
    os._exit(128 + signum)
