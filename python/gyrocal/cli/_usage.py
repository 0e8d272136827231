"""The exit-code contract of the ``gyrocal`` command and the usage error, in a module of
their own so the subcommands can raise UsageError without importing the dispatcher
(``_main``, which imports them back)."""
from __future__ import annotations

__all__ = ["UsageError", "EXIT_OK", "EXIT_OTHER", "EXIT_USAGE", "EXIT_BAD_INPUT"]

EXIT_OK = 0
EXIT_OTHER = 1
EXIT_USAGE = 2
EXIT_BAD_INPUT = 3


class UsageError(Exception):
    """A command-line value that argparse could not check itself (exit code 2)."""
