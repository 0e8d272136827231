"""The ``gyrocal`` command line (SPEC §7): ``simulate``, ``calibrate``, ``apply``,
``montecarlo``, ``demo``.  See docs/cli.md; exit codes 0 ok, 1 other, 2 usage, 3 bad input data.
"""
from ._main import (EXIT_BAD_INPUT, EXIT_OK, EXIT_OTHER, EXIT_USAGE, UsageError, build_parser,
                    console_main, main)

__all__ = ["main", "console_main", "build_parser", "UsageError", "EXIT_OK", "EXIT_OTHER", "EXIT_USAGE",
           "EXIT_BAD_INPUT"]
