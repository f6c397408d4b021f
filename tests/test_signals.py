"""SIGINT and SIGTERM stop ``ssmm-pin run`` within 2 s in every stage (set-up, symbolic
generation, CasADi's code generation, the C compiler, the simulation, the save), with exit 130
or 143, and leave no run folder, no partial cache entry and no program running.

Each test starts the command in its own session, polls (against a generous deadline) until it is
in the stage, sends the signal (SIGINT to the process group, as Ctrl-C in a terminal; SIGTERM to
the process, as a supervisor or ``timeout``), and polls until the process, its descendants and
the programs it started are gone. A stage that is too short to catch is made long: a compiler or
generator that never finishes (``$CC``, ``$SSMM_PIN_SYMGEN``), or the stage's own work repeated
without end (``prelude``).
"""

import contextlib
import signal
from pathlib import Path

import pytest
from proctools import ASSEMBLY, STOP_WITHIN, cli, recorded_pids, slow_compiler, slow_generator, start, stop, wait_for

RUN = ("run", "circle-disturbance", "--controller", "pid")

#: Repeats the stage's own work without end once it is reached, after touching the file MARK.
_REPEATED = """
import pathlib
import {module} as _m
_once = _m.{name}
def _forever(*args, **kwargs):
    pathlib.Path({mark!r}).touch()
    while True:
        _once(*args, **kwargs)
_m.{name} = _forever
"""


def _repeated(module: str, name: str, mark: Path) -> str:
    return _REPEATED.format(module=module, name=name, mark=str(mark))


def _stopped(tmp_path, sig, proc, log, also=()):
    """The stop's checks: gone within STOP_WITHIN, 128 + signal, said so, no run folder."""
    running = stop(proc, sig, also=also)
    text = log.read_text()
    assert not running, f"still running {STOP_WITHIN} s after {signal.Signals(sig).name}: {running}\n{text}"
    assert proc.returncode == 128 + sig, text
    assert "ssmm-pin: interrupted" in text and "Traceback" not in text, text
    assert not (tmp_path / "out").exists()
    assert not [p.name for p in tmp_path.glob(".out*")]  # no temporary run folder beside it


def _cache_holds_only_locks(cache: Path, part: str) -> None:
    left = sorted(p.name for p in (cache / part).iterdir() if p.name != "build.log")
    assert all(n.endswith(".lock") for n in left), left  # no partial entry, no temporary folder


#: What the work had built, slow to free (as a large NMPC's expression graphs are: 10 s at
#: horizon 1000); an interrupted command ends without freeing it.
_SLOW_TO_FREE = """
import time
class _Built:
    def __del__(self):
        time.sleep(60)
_built = _Built()
"""


@pytest.mark.slow
def test_a_signal_stops_the_set_up(tmp_path):
    """In the arm's inverse kinematics (the reference's set-up, before the run's world exists),
    with something built that takes a minute to free."""
    mark = tmp_path / "in-ik"
    log = tmp_path / "log.txt"
    prelude = _SLOW_TO_FREE + _repeated("ssmm_pin.reference.arm", "solve_ik", mark)
    proc = start(cli(*RUN, "--out", str(tmp_path / "out"), prelude=prelude), log)
    wait_for(proc, mark.exists, log, "the inverse kinematics")
    _stopped(tmp_path, signal.SIGTERM, proc, log)


#: A program of a stage, made never to finish: (the cache part it writes, the variable that
#: chooses it, the fake, where its partial output shows).
PROGRAMS = {
    "ssmm-symgen": ("symbolic", "SSMM_PIN_SYMGEN", slow_generator, ".*/aba.casadi"),
    "the C compiler": ("codegen", "CC", slow_compiler, f".tmp-*/{ASSEMBLY}"),  # its TMPDIR is there
}


@pytest.mark.parametrize(
    ("program", "sig"),
    [("ssmm-symgen", signal.SIGINT), ("the C compiler", signal.SIGINT), ("the C compiler", signal.SIGTERM)],
)
@pytest.mark.slow
def test_a_signal_kills_the_stages_program_and_removes_its_partial_output(tmp_path, monkeypatch, program, sig):
    """The symbolic generation's ``ssmm-symgen``, or the compile's C compiler, and their child
    (gcc's cc1) killed, their partial output removed: the cache part holds only the lock."""
    part, variable, fake, partial = PROGRAMS[program]
    cache, pids, log = tmp_path / "cache", tmp_path / "program.pids", tmp_path / "log.txt"
    monkeypatch.setenv("SSMM_PIN_CACHE", str(cache))
    monkeypatch.setenv(variable, fake(tmp_path, pids))
    proc = start(cli(*RUN, "--out", str(tmp_path / "out")), log)
    wait_for(proc, lambda: len(recorded_pids(pids)) >= 2, log, program)  # the program and its child run
    assert list((cache / part).glob(partial))  # its partial output is there
    _stopped(tmp_path, sig, proc, log, also=recorded_pids(pids))
    _cache_holds_only_locks(cache, part)


@pytest.mark.slow
def test_a_signal_stops_casadis_code_generation(tmp_path, monkeypatch):
    cache, mark, log = tmp_path / "cache", tmp_path / "generating", tmp_path / "log.txt"
    monkeypatch.setenv("SSMM_PIN_CACHE", str(cache))
    prelude = _repeated("casadi", "CodeGenerator.generate", mark)
    proc = start(cli(*RUN, "--out", str(tmp_path / "out"), prelude=prelude), log)
    wait_for(proc, lambda: mark.exists() and list((cache / "codegen").glob(".tmp-*/*.c")), log, "code generation")
    _stopped(tmp_path, signal.SIGTERM, proc, log)
    _cache_holds_only_locks(cache, "codegen")


@pytest.mark.parametrize(
    ("controller", "sig"), [("pid", signal.SIGINT), ("pid", signal.SIGTERM), ("nmpc", signal.SIGTERM)]
)
@pytest.mark.slow
def test_a_signal_stops_the_simulation(tmp_path, controller, sig):
    """The closed loop of the PID, and of the NMPC (its steps in CasADi's code)."""
    log = tmp_path / "log.txt"
    argv = ("run", "circle-disturbance", "--controller", controller, "--duration", "600")
    proc = start(cli(*argv, "--out", str(tmp_path / "out")), log)
    wait_for(proc, lambda: "step/s" in log.read_text(), log, "the closed loop")  # its progress bar
    _stopped(tmp_path, sig, proc, log)


@pytest.mark.parametrize(
    ("module", "name", "sig"),
    [("numpy", "savez_compressed", signal.SIGTERM), ("ssmm_pin.viz.figures", "tracking_figure", signal.SIGINT)],
    ids=["time-series", "figure"],
)
@pytest.mark.slow
def test_a_signal_stops_the_save_and_leaves_no_half_written_folder(tmp_path, module, name, sig):
    """In the time series' compression, or in the run's figure (drawn into the folder before it
    is renamed into place): no run folder at all."""
    mark, log = tmp_path / "saving", tmp_path / "log.txt"
    prelude = _repeated(module, name, mark)
    proc = start(cli(*RUN, "--duration", "1", "--out", str(tmp_path / "out"), prelude=prelude), log)
    wait_for(proc, lambda: mark.exists() and list(tmp_path.glob(".out-*/timeseries.npz")), log, "the save")
    _stopped(tmp_path, sig, proc, log)


def test_handled_signals_raise_interrupted_set_the_request_and_restore_the_handlers():
    """In-process: SIGTERM within the block raises ``Interrupted`` (143) and sets the request; a
    nested block keeps the outer handlers; the previous handlers come back after."""
    import os
    import time

    from ssmm_pin.errors import Interrupted
    from ssmm_pin.interrupts import handled_signals

    before = signal.getsignal(signal.SIGTERM)
    with handled_signals() as stop:
        with handled_signals() as inner:
            assert inner is stop
        with pytest.raises(Interrupted, match="SIGTERM: stopped") as info:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5.0)  # not reached: the handler raises as os.kill returns
        assert info.value.exit_status == 143 and stop.is_set() and stop.signal == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before


def test_an_interrupt_that_casadi_drops_is_delivered_again():
    """CasADi's Python layer catches every exception in places (bare ``except:``), so a signal
    that lands there while the main thread builds expressions was lost about one time in three;
    it is sent again until an interrupt propagates. Twenty signals at different instants of a
    tight loop of CasADi operations: each one stops it."""
    import os
    import threading
    import time

    import casadi as ca

    from ssmm_pin.errors import Interrupted
    from ssmm_pin.interrupts import handled_signals

    late = []
    for trial in range(20):
        with handled_signals() as stop:
            sender = threading.Timer(0.01 + 0.0013 * trial, os.kill, (os.getpid(), signal.SIGTERM))
            try:  # the signal can land once the sender runs: in its start() too, on a loaded machine
                sender.start()
                start = time.monotonic()
                while time.monotonic() - start < 0.5 + STOP_WITHIN:
                    ca.vertcat(ca.SX.sym("z", 3) * 2, 1.0)
            except Interrupted as exc:
                assert exc.signal == signal.SIGTERM
            else:
                late.append(trial)
                with contextlib.suppress(Interrupted):  # a late signal lands in its own block
                    sender.join()
                    deadline = time.monotonic() + STOP_WITHIN
                    while not stop.is_set() and time.monotonic() < deadline:
                        time.sleep(0.01)
    assert not late, f"signals not delivered within {STOP_WITHIN} s in trials {late}"


def test_an_interrupt_freed_in_casadi_after_its_block_closed_is_not_sent_again(monkeypatch):
    """An interrupt kept by a caller (a traceback) and collected later, while CasADi's code runs,
    must not be sent again: outside its block the signal's own handler would end the process (a
    SIGTERM then killed the test session)."""
    import threading

    from ssmm_pin.interrupts import _interrupt, handled_signals

    started = []
    monkeypatch.setattr(threading, "Thread", lambda *a, **k: started.append(k) or pytest.fail("sent again"))
    with handled_signals() as stop:
        kept = _interrupt(signal.SIGTERM, stop)
    freed_in_casadi = {"__name__": "casadi.casadi", "kept": kept}
    del kept
    exec("kept = None", freed_in_casadi)  # the last reference dropped in a frame of CasADi's module
    assert started == []


def test_an_interrupt_sent_again_as_its_block_closes_leaves_the_handlers_restored(monkeypatch):
    """A lost interrupt's signal, sent again just as its block closes (the main thread waits in the
    block's close for the sender's lock), is taken by the block: no ``Interrupted`` escapes from
    the close, the previous handlers are all back, and none of them receives the signal."""
    import inspect
    import sys
    import threading
    import time

    from ssmm_pin import interrupts
    from ssmm_pin.errors import Interrupted

    monkeypatch.setattr(interrupts, "_ACTIVE", [])  # a failed close leaves no block open for later tests
    outside = {sig: signal.getsignal(sig) for sig in interrupts.SIGNALS}
    received = []
    signal.signal(signal.SIGTERM, lambda signum, frame: received.append(signum))
    before = {sig: signal.getsignal(sig) for sig in interrupts.SIGNALS}
    code = interrupts.handled_signals.__wrapped__.__code__
    lines, first = inspect.getsourcelines(interrupts.handled_signals.__wrapped__)
    after_body = first + next(i for i, line in enumerate(lines) if line.strip() == "yield stop")
    main = threading.main_thread().ident
    body_done, seen_closing = threading.Event(), []
    real_kill = signal.pthread_kill

    def kill_as_the_block_closes(thread_id, signum):
        """The sender, holding its lock: waits until the main thread is in the block's close."""
        assert body_done.wait(60)
        deadline = time.monotonic() + 60
        while not closing() and time.monotonic() < deadline:
            time.sleep(0.001)
        seen_closing.append(closing())
        real_kill(thread_id, signum)

    def closing() -> bool:
        frame = sys._current_frames().get(main)
        while frame is not None and not (frame.f_code is code and frame.f_lineno > after_body):
            frame = frame.f_back
        return frame is not None

    monkeypatch.setattr(signal, "pthread_kill", kill_as_the_block_closes)
    escaped = None
    try:
        with interrupts.handled_signals() as stop:
            stop.signal = signal.SIGTERM
            stop.set()  # an interrupt came, and was lost
            sender = threading.Thread(target=interrupts._send_again, args=(signal.SIGTERM, stop))
            sender.start()
            body_done.set()
    except Interrupted as exc:
        escaped = exc
    finally:
        sender.join(60)
        restored = {sig: signal.getsignal(sig) for sig in interrupts.SIGNALS}
        for sig, handler in outside.items():
            signal.signal(sig, handler)
    assert escaped is None, f"raised by the block's close: {escaped!r}"
    assert not sender.is_alive() and seen_closing == [True]
    assert restored == before
    assert interrupts._ACTIVE == []
    assert received == []


def test_a_stop_request_the_work_took_is_not_sent_again(monkeypatch):
    """A closed loop that took the stop request (it cleared it and raised its own interrupt) gets
    no second signal on that interrupt's way out; a request still set is sent again."""
    from ssmm_pin import interrupts

    sent = []
    monkeypatch.setattr(signal, "pthread_kill", lambda thread_id, signum: sent.append(signum))
    with interrupts.handled_signals() as stop:
        stop.signal = signal.SIGTERM
        stop.set()
        stop.clear()  # what the closed loop does before it raises
        interrupts._send_again(signal.SIGTERM, stop)
        assert sent == []
        stop.set()
        interrupts._send_again(signal.SIGTERM, stop)
        assert sent == [signal.SIGTERM]
        stop.resent = False  # the fake sent nothing that the block's close would wait for
