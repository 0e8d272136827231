"""``python -m gyrocal.cli``."""
import sys

from . import main

sys.exit(main())
