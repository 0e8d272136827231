"""The exact CSV scanner: the header row, and every data row checked with its line.

Two jobs, one set of rules (RFC 4180 quoting, one record per physical line):

* the **error path** of the fast pyarrow reader (``_csvarrow``): when pyarrow reports any
  problem, or anything it did not check (a blank line inside the data, a quoted value that
  spans lines, CR-only line ends), the file is scanned again here from the top, and the first
  problem is raised as ``FILE:LINE: problem``;
* the **fallback reader** when pyarrow is not installed (slower, same numbers).

Memory is bounded whatever the file holds: a line is read with a length limit
(:data:`MAX_LINE_BYTES`), and every value quoted in a message is shortened (:func:`show`).
Numbers are plain ASCII decimal notation (the syntax pyarrow reads): ``1_000`` or non-ASCII
digits, which Python's ``float`` would take, are refused at their line.
"""
from __future__ import annotations

import csv
import re
from typing import Iterator, Sequence

import numpy as np

from .errors import MESSAGE_VALUE_CHARS, FileFormatError

__all__ = ["MAX_LINE_BYTES", "MAX_COLUMNS", "NUMBER", "show", "read_header", "scan_rows", "cell_problem",
           "parse_numbers"]

#: Longest line accepted (bytes, line end included); pyarrow's block size is the same, so a
#: row always fits in one of its blocks.
MAX_LINE_BYTES = 1 << 20

#: A number as pyarrow's CSV reader reads it: ASCII digits, optional sign, point, exponent,
#: ``inf``/``infinity``/``nan`` in any case, surrounded by spaces or tabs.
NUMBER = re.compile(r"[ \t]*[+-]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
                    r"|(?i:inf(?:inity)?|nan))[ \t]*", re.ASCII)


#: Most columns accepted in a header: a log needs six; pyarrow keeps per-column state, so a
#: 1 MiB header of 300 000 short names would take gigabytes.
MAX_COLUMNS = 10000


def show(text: str) -> str:
    """``repr`` of a value for a message, cut at :data:`errors.MESSAGE_VALUE_CHARS` (a hostile
    file can hold a megabyte in one cell)."""
    if len(text) > MESSAGE_VALUE_CHARS:
        return repr(text[:MESSAGE_VALUE_CHARS]) + f"... ({len(text)} characters)"
    return repr(text)


def _decode(path, raw: bytes, lineno: int) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise FileFormatError(path, lineno, "not UTF-8 text") from None


def _read_line(path, fh, lineno: int) -> bytes:
    """One physical line (``\\n`` included when present), refusing lines over the limit and
    CR-only line ends, so neither a NUL-filled file nor a classic-Mac CSV is held whole."""
    raw = fh.readline(MAX_LINE_BYTES + 1)
    if len(raw) > MAX_LINE_BYTES:
        hint = ("; its line ends are CR only (use LF or CR LF)" if b"\r" in raw
                else "; this is not a text log")
        raise FileFormatError(path, lineno, f"line longer than {MAX_LINE_BYTES} bytes{hint}")
    body = raw.rstrip(b"\n")
    if body.endswith(b"\r"):
        body = body[:-1]
    if b"\r" in body:
        raise FileFormatError(path, lineno, "carriage return inside the line: line ends must be "
                                            "LF or CR LF, not CR only")
    return raw


def _split(path, text: str, lineno: int) -> list:
    try:
        return next(csv.reader([text], strict=True))
    except StopIteration:
        return [""]
    except csv.Error as err:
        msg = str(err)
        if "end of data" in msg or "newline" in msg:
            raise FileFormatError(path, lineno, "unterminated quoted value (a quoted value "
                                                "may not span lines)") from None
        raise FileFormatError(path, lineno, f"malformed CSV quoting: {msg}") from None


def read_header(path, fh) -> list:
    """Read and split line 1 (BOM and surrounding quotes/spaces removed from the names)."""
    first = _read_line(path, fh, 1)
    if not first:
        raise FileFormatError(path, 1, "empty file: no header row")
    header = _decode(path, first, 1)
    if header.startswith("\ufeff"):
        header = header[1:]
    header = header.rstrip("\r\n")
    if not header.strip():
        raise FileFormatError(path, 1, "empty header row")
    names = [c.strip().strip('"').strip("'").strip() for c in _split(path, header, 1)]
    if len(names) > MAX_COLUMNS:
        raise FileFormatError(path, 1, f"{len(names)} columns in the header; a log may have at "
                                       f"most {MAX_COLUMNS}")
    return names


def cell_problem(name: str, cell: str) -> str:
    """The message for a cell of a numeric column that is not a number."""
    if not cell.strip():
        return f"empty value in column {name!r}"
    hint = ""
    if "_" in cell or not cell.isascii():
        hint = " (only plain ASCII decimal numbers are read: no '_', no non-ASCII digits)"
    return f"column {name!r}: cannot read {show(cell.strip())} as a number{hint}"


def parse_numbers(path, name: str, cells: Sequence[str], first_line: int | None) -> np.ndarray:
    """float64 of checked cells; the first bad one is a FileFormatError at its line."""
    match = NUMBER.fullmatch
    for i, s in enumerate(cells):
        if match(s) is None:
            raise FileFormatError(path, None if first_line is None else first_line + i,
                                  cell_problem(name, s))
    return np.array(cells, dtype=np.float64) if len(cells) else np.empty(0)


def scan_rows(path, fh, names: Sequence[str], numeric: Sequence[str], chunk_rows: int,
              stop_row: int | None = None) -> Iterator[tuple]:
    """Data rows after the header (``fh`` positioned after line 1), in blocks of at most
    ``chunk_rows``: ``(start_row, first_line, {name: float64 array | list of str})``.
    ``numeric`` columns are checked and converted.  Stops after ``stop_row`` rows if given.
    Raises the first problem as FileFormatError at its line."""
    ncol = len(names)
    num_idx = [(names.index(c), c) for c in numeric]
    rows: list = []
    block_line, start, lineno, blank_at = 2, 0, 1, None

    def block():
        cols = {}
        for j, name in enumerate(names):
            cells = [r[j] for r in rows]
            cols[name] = cells
        for j, name in num_idx:
            cols[name] = parse_numbers(path, name, cols[name], block_line)
        return start, block_line, cols

    while True:
        raw = _read_line(path, fh, lineno + 1)
        if not raw:
            break
        lineno += 1
        text = _decode(path, raw, lineno)
        terminated = text.endswith("\n")
        text = text.rstrip("\r\n")
        if not text.strip():
            if blank_at is None:
                blank_at = lineno
            continue
        if blank_at is not None:
            raise FileFormatError(path, blank_at, "blank line inside the data")
        cells = _split(path, text, lineno)
        if len(cells) != ncol:
            if not terminated:
                raise FileFormatError(path, lineno, f"truncated file: the last line has "
                                                    f"{len(cells)} of {ncol} fields")
            shown = ", ".join(names)
            if len(shown) > 200:
                shown = shown[:200] + "..."
            raise FileFormatError(path, lineno, f"expected {ncol} fields ({shown}), "
                                                f"found {len(cells)}")
        rows.append(cells)
        if len(rows) >= chunk_rows:
            yield block()
            start += len(rows)
            block_line = lineno + 1
            rows = []
        if stop_row is not None and start + len(rows) >= stop_row:
            break
    if start == 0 and not rows and stop_row is None:
        raise FileFormatError(path, lineno + 1, "no data rows after the header")
    if rows:
        yield block()
