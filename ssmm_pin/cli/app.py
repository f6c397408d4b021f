"""The parser of ``ssmm-pin`` (its commands in the order of the help) and the entry point, which
maps the package's errors to exit statuses."""

from __future__ import annotations

import argparse
import sys

from ssmm_pin.cli.common import EXIT_RUN_FAILED
from ssmm_pin.cli.info import register_arms, register_cache, register_info
from ssmm_pin.cli.runs import register_demo, register_run_and_compare
from ssmm_pin.cli.studies import register_identify, register_sweep, register_tune
from ssmm_pin.cli.views import register_view
from ssmm_pin.errors import CompilerInterrupted, SimulationError, SsmmError
from ssmm_pin.interrupts import handled_signals, interrupt_message, interrupt_signal, kill_processes

#: The parser's description (``ssmm-pin --help``).
DESCRIPTION = "The ``ssmm-pin`` command line."


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ssmm-pin``."""
    parser = argparse.ArgumentParser(prog="ssmm-pin", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True)
    for register in (
        register_info,
        register_run_and_compare,
        register_sweep,
        register_view,
        register_tune,
        register_identify,
        register_arms,
        register_cache,
        register_demo,
    ):
        register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ssmm-pin``: SIGINT and SIGTERM stop every command at once, in any stage
    (:func:`ssmm_pin.interrupts.handled_signals`; exit 130 and 143).

    Called as the program (no ``argv``), an interrupted command then ends the process at once: what
    it had built is not torn down (a large NMPC's expression graphs take seconds to free: 10 s at
    horizon 1000), and what it had half written is removed already, on the way out of the work.
    """
    status, interrupt = _run(argv)
    if interrupt is not None and argv is None:
        _exit_now(status)  # the interrupt, held here, holds the frames of the work: nothing is freed
    return status


def _run(argv: list[str] | None) -> tuple[int, BaseException | None]:
    """The command's exit status, and the interrupt that stopped it (None: none did)."""
    with handled_signals() as stop:
        args = build_parser().parse_args(argv)
        args.stop = stop
        try:
            status = int(args.func(args) or 0)
            from ssmm_pin.dynamics import background

            background.finish()  # a library still compiling in the background: cache it for the next command
            return status, None
        except SimulationError as exc:
            print(f"ssmm-pin: run failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            return EXIT_RUN_FAILED, None
        except CompilerInterrupted as exc:
            print(f"ssmm-pin: interrupted: {exc}", file=sys.stderr)
            return 128 + exc.signal, None
        except SsmmError as exc:
            print(f"ssmm-pin: error: {type(exc).__name__}: {exc}", file=sys.stderr)
            return exc.exit_status, None  # 2 for bad input; 1 for an environment that cannot do the work
        except KeyboardInterrupt as exc:
            kill_processes()  # compilers of a build in the background: they are not waited for
            return _interrupted(str(exc), interrupt_signal(exc)), exc
        except SystemError as exc:  # an interrupt raised inside C code (CasADi's, NumPy's) can surface so
            if stop.signal is None:
                raise
            kill_processes()
            return _interrupted("", stop.signal), exc


def _exit_now(status: int) -> None:
    """End the process with ``status`` now, its output flushed (no teardown of its objects)."""
    import logging
    import os

    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    logging.shutdown()
    os._exit(status)


def _interrupted(why: str, sig: int) -> int:
    """Say that the command was interrupted (why, or which signal); returns ``128 + sig``."""
    print(f"ssmm-pin: interrupted: {why or interrupt_message(sig)}", file=sys.stderr)
    return 128 + sig
