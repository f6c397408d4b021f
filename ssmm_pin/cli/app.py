"""The parser of ``ssmm-pin`` (its commands in the order of the help) and the entry point, which
maps the package's errors to exit statuses."""

from __future__ import annotations

import argparse
import sys

from ssmm_pin.cli.common import EXIT_RUN_FAILED
from ssmm_pin.cli.info import register_arms, register_cache, register_info
from ssmm_pin.cli.runs import register_demo, register_run_and_compare, stop_at_the_next_step
from ssmm_pin.cli.studies import register_identify, register_sweep, register_tune
from ssmm_pin.cli.views import register_view
from ssmm_pin.errors import CompilerInterrupted, SimulationError, SsmmError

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
    """Entry point of ``ssmm-pin``."""
    args = build_parser().parse_args(argv)
    args.stop = stop_at_the_next_step() if args.command in ("run", "compare", "demo") else None
    try:
        status = int(args.func(args) or 0)
        from ssmm_pin.dynamics import background

        background.finish()  # a library still compiling in the background: cache it for the next command
        return status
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
        why = str(exc) or "an unfinished run leaves no folder"
        print(f"ssmm-pin: interrupted: {why}", file=sys.stderr)
        return 130
