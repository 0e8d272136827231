"""``python -m gyrocal.cli``."""
from . import console_main

console_main()
