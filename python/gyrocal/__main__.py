"""``python -m gyrocal``: the ``gyrocal`` command line (same as the console script)."""
import sys

from .cli import main

sys.exit(main())
