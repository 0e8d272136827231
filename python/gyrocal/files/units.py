"""Units accepted at the file boundary (SPEC §6) and their factors to SI.

Everything inside gyrocal is SI (s, rad, rad/s); conversion happens only when a file is read
or written, and every unit is named explicitly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .._names import ARCSEC  # re-exported here; defined once in gyrocal._names

__all__ = ["Units", "TIME_UNITS", "ANGLE_UNITS", "RATE_UNITS", "SI_UNITS", "ARCSEC"]

_DEG = math.pi / 180.0

#: unit name -> factor to SI (value_SI = value * factor)
TIME_UNITS = {"s": 1.0}
ANGLE_UNITS = {"rad": 1.0, "deg": _DEG, "arcsec": ARCSEC}
RATE_UNITS = {"rad/s": 1.0, "deg/s": _DEG, "deg/h": _DEG / 3600.0}

_TABLES = {"time": TIME_UNITS, "angle": ANGLE_UNITS, "rate": RATE_UNITS}


@dataclass(frozen=True)
class Units:
    """Units of a log's columns: ``t`` in ``time``, ``dither``/``dither_cmd`` in ``angle``,
    ``gx``/``gy``/``gz`` in ``rate``.  Constructing with an unknown unit raises ``ValueError``
    naming the quantity and the accepted names."""

    time: str = "s"
    angle: str = "rad"
    rate: str = "rad/s"

    def __post_init__(self) -> None:
        for quantity, table in _TABLES.items():
            name = getattr(self, quantity)
            if not isinstance(name, str) or name not in table:
                raise ValueError(f"unknown {quantity} unit {name!r} (use {', '.join(table)})")

    @property
    def time_factor(self) -> float:
        return TIME_UNITS[self.time]

    @property
    def angle_factor(self) -> float:
        return ANGLE_UNITS[self.angle]

    @property
    def rate_factor(self) -> float:
        return RATE_UNITS[self.rate]

    def replace(self, **changes: str) -> "Units":
        d = {"time": self.time, "angle": self.angle, "rate": self.rate}
        d.update(changes)
        return Units(**d)

    def to_dict(self) -> dict:
        return {"time": self.time, "angle": self.angle, "rate": self.rate}

    def column_factor(self, column: str) -> float:
        """SI factor of a standard log column (1.0 for any other column)."""
        if column == "t":
            return self.time_factor
        if column in ("dither", "dither_cmd"):
            return self.angle_factor
        if column in ("gx", "gy", "gz"):
            return self.rate_factor
        return 1.0


SI_UNITS = Units()


def unit_factor(name: str) -> float:
    """SI factor of any angle or rate unit name (``rad``, ``deg/h``, ...)."""
    for table in (ANGLE_UNITS, RATE_UNITS, TIME_UNITS):
        if name in table:
            return table[name]
    raise ValueError(f"unknown unit {name!r}")
