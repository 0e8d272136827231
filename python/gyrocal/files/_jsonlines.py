"""JSON decoding that remembers the line of every value, for ``FILE:LINE: problem`` messages.

The standard library decoder is used unchanged; only its object and array parsers are wrapped
(through ``json.scanner.py_make_scanner``) to record where each member starts.  Duplicate
object keys are rejected (a silently dropped duplicate is how calibration files go wrong).
"""
from __future__ import annotations

import bisect
import json
import json.decoder
import json.scanner

__all__ = ["loads_with_lines", "DuplicateKeyError", "nesting_too_deep"]


class DuplicateKeyError(ValueError):
    def __init__(self, key: str, line: int) -> None:
        super().__init__(f"duplicate key {key!r}")
        self.key = key
        self.line = line


class _Context:
    """The attributes ``py_make_scanner`` reads from a decoder."""

    def __init__(self, text: str) -> None:
        self._newlines = [i for i, ch in enumerate(text) if ch == "\n"]
        self.strict = True
        self.object_hook = None
        self.object_pairs_hook = None
        self.parse_float = float
        self.parse_int = int
        self.parse_constant = json.decoder._CONSTANTS.__getitem__
        self.parse_string = json.decoder.scanstring
        self.memo = {}
        self.objects: dict[int, tuple[int, dict[str, int]]] = {}
        self.arrays: dict[int, tuple[int, list[int]]] = {}
        self._keep: list = []  # keep every container alive so that ids stay unique
        self.parse_object = self._parse_object
        self.parse_array = self._parse_array
        self.scan_once = json.scanner.py_make_scanner(self)

    def line(self, pos: int) -> int:
        return bisect.bisect_left(self._newlines, pos) + 1

    def _parse_object(self, s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo):
        starts: list[int] = []

        def scan(string, idx):
            starts.append(idx)
            return scan_once(string, idx)

        pairs, end = json.decoder.JSONObject(s_and_end, strict, scan, None, list, memo)
        obj: dict = {}
        lines: dict[str, int] = {}
        for (key, value), pos in zip(pairs, starts):
            if key in obj:
                raise DuplicateKeyError(key, self.line(pos))
            obj[key] = value
            lines[key] = self.line(pos)
        self.objects[id(obj)] = (self.line(s_and_end[1] - 1), lines)
        self._keep.append(obj)
        return obj, end

    def _parse_array(self, s_and_end, scan_once):
        starts: list[int] = []

        def scan(string, idx):
            starts.append(idx)
            return scan_once(string, idx)

        arr, end = json.decoder.JSONArray(s_and_end, scan)
        self.arrays[id(arr)] = (self.line(s_and_end[1] - 1), [self.line(p) for p in starts])
        self._keep.append(arr)
        return arr, end


def loads_with_lines(text: str):
    """Decode ``text``; return ``(value, lines)`` where ``lines`` maps key paths (tuples of
    object keys and array indices, ``()`` for the root) to 1-based line numbers.

    Raises ``json.JSONDecodeError`` (with ``lineno``) or :class:`DuplicateKeyError`."""
    ctx = _Context(text)
    idx = json.decoder.WHITESPACE.match(text, 0).end()
    try:
        value, end = ctx.scan_once(text, idx)
    except StopIteration as err:
        raise json.JSONDecodeError("Expecting value", text, err.value) from None
    end = json.decoder.WHITESPACE.match(text, end).end()
    if end != len(text):
        raise json.JSONDecodeError("Extra data", text, end)
    lines: dict[tuple, int] = {(): ctx.line(idx)}

    def walk(node, path):
        if isinstance(node, dict) and id(node) in ctx.objects:
            start, keys = ctx.objects[id(node)]
            lines[path] = start
            for k, v in node.items():
                lines[path + (k,)] = keys[k]
                walk(v, path + (k,))
        elif isinstance(node, list) and id(node) in ctx.arrays:
            start, elems = ctx.arrays[id(node)]
            lines.setdefault(path, start)
            for i, v in enumerate(node):
                lines[path + (i,)] = elems[i]
                walk(v, path + (i,))

    walk(value, ())
    return value, lines


def nesting_too_deep(text: str, limit: int) -> int | None:
    """Line where brackets/braces first nest deeper than ``limit`` (outside quoted
    strings, JSON and TOML alike), else None.  Checked before parsing, because both
    parsers recurse once per level and would fail with a RecursionError deep down."""
    if text.count("[") + text.count("{") <= limit:
        return None
    depth = 0
    quote = None
    escaped = False
    comment = False
    line = 1
    for ch in text:
        if ch == "\n":
            line += 1
            comment = False
            continue
        if comment:
            continue
        if quote is not None:
            if escaped:
                escaped = False
            elif ch == "\\" and quote == '"':
                escaped = True
            elif ch == quote:
                quote = None
            continue
        if ch in "\"'":
            quote = ch
        elif ch == "#":    # a TOML comment (invalid JSON anyway)
            comment = True
        elif ch in "[{":
            depth += 1
            if depth > limit:
                return line
        elif ch in "]}":
            depth = max(0, depth - 1)
    return None
