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
from ssmm_pin.interrupts import handled_signals, interrupt_message, interrupt_signal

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
    (:func:`ssmm_pin.interrupts.handled_signals`; exit 130 and 143)."""
    with handled_signals() as stop:
        args = build_parser().parse_args(argv)
        args.stop = stop
        try:
            return int(args.func(args) or 0)
        except SimulationError as exc:
            print(f"ssmm-pin: run failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            return EXIT_RUN_FAILED
        except CompilerInterrupted as exc:
            print(f"ssmm-pin: interrupted: {exc}", file=sys.stderr)
            return 128 + exc.signal
        except SsmmError as exc:
            print(f"ssmm-pin: error: {type(exc).__name__}: {exc}", file=sys.stderr)
            return exc.exit_status  # 2 for bad input; 1 for an environment that cannot do the work
        except KeyboardInterrupt as exc:
            return _interrupted(str(exc), interrupt_signal(exc))
        except SystemError:  # an interrupt raised inside C code (CasADi's, NumPy's) can surface so
            if stop.signal is None:
                raise
            return _interrupted("", stop.signal)


def _interrupted(why: str, sig: int) -> int:
    """Say that the command was interrupted (why, or which signal); returns ``128 + sig``."""
    print(f"ssmm-pin: interrupted: {why or interrupt_message(sig)}", file=sys.stderr)
    return 128 + sig
