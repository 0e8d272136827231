"""Best-effort line numbers for the keys of a TOML document (``tomllib`` reports none).

Tracks ``[table]`` / ``[[array.of.tables]]`` headers and ``key = value`` lines, including the
keys of single-line inline tables.  Used only to point error messages at a line; the values
themselves always come from ``tomllib``.
"""
from __future__ import annotations

import re

__all__ = ["toml_key_lines"]

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-\.\"' ]+?)\s*=")
_INLINE_KEY = re.compile(r"[{,]\s*([A-Za-z0-9_\-]+)\s*=")


def _split_key(key: str) -> tuple:
    return tuple(part.strip().strip("\"'") for part in key.split("."))


def toml_key_lines(text: str) -> dict[tuple, int]:
    lines: dict[tuple, int] = {(): 1}
    counters: dict[tuple, int] = {}
    table: tuple = ()
    in_multiline = False
    for number, raw in enumerate(text.splitlines(), start=1):
        if raw.count('"""') % 2 == 1 or raw.count("'''") % 2 == 1:
            in_multiline = not in_multiline
            if not in_multiline:
                continue
        if in_multiline:
            continue
        m = _HEADER.match(raw)
        if m:
            names = _split_key(m.group(2))
            if m.group(1) == "[[":
                index = counters.get(names, -1) + 1
                counters[names] = index
                table = names + (index,)
            else:
                # [experiments.units] inside the current array-of-tables element
                table = names
                for arr, idx in counters.items():
                    if names[:len(arr)] == arr:
                        table = arr + (idx,) + names[len(arr):]
            lines.setdefault(table, number)
            continue
        m = _KEY.match(raw)
        if m:
            path = table + _split_key(m.group(1))
            lines.setdefault(path, number)
            rest = raw[m.end():]
            for sub in _INLINE_KEY.finditer(rest):
                lines.setdefault(path + (sub.group(1),), number)
    return lines
