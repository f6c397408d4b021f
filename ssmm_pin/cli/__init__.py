"""The ``ssmm-pin`` command line: one module per group of commands (:mod:`.info`, :mod:`.runs`,
:mod:`.studies`, :mod:`.views`), assembled by :mod:`.app`."""

from ssmm_pin.cli.app import build_parser, main
from ssmm_pin.cli.common import EXIT_RUN_FAILED

__all__ = ["EXIT_RUN_FAILED", "build_parser", "main"]
