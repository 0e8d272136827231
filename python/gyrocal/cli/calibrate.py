"""``gyrocal calibrate``: session manifest -> calibration file + short report."""
from __future__ import annotations

import sys

__all__ = ["run"]


class _ExperimentBar:
    """Progress over the experiments, on stderr, only when it is a terminal."""

    def __init__(self, total: int) -> None:
        from .progress import ProgressBar

        self._bar = ProgressBar(total, label="calibrate", stream=sys.stderr)
        self._bar.__enter__()
        self._done = -1

    def step(self, name: str) -> None:
        self._done += 1
        self._bar.label = f"calibrate {name}"
        if self._done:
            self._bar.update(self._done)

    def close(self) -> None:
        self._bar.update(self._bar.total)
        self._bar.close()


def _progress_bar(manifest):
    try:
        if not sys.stderr.isatty():
            return None
        from ..files import load_manifest
        return _ExperimentBar(len(load_manifest(manifest).experiments))
    except Exception:  # noqa: BLE001 - the real load below reports any problem
        return None


def run(args) -> int:
    from ..calibration import calibrate
    from ..files import check_writable

    check_writable(args.output, args.force)          # fail before the work, not after
    columns = None
    if getattr(args, "columns", None):
        from ..files import parse_columns_option
        from ._usage import UsageError
        try:
            columns = parse_columns_option(args.columns)
        except ValueError as err:
            raise UsageError(str(err)) from None
    bar = _progress_bar(args.manifest)
    try:
        cal = calibrate(args.manifest, method=args.method, require_all=args.require_all,
                        chunk_rows=args.chunk_rows, columns=columns,
                        progress=None if bar is None else bar.step)
    finally:
        if bar is not None:
            bar.close()
    path = cal.save(args.output, force=args.force)
    if not args.quiet:
        print(cal.report())
    print(f"wrote {path}")
    sys.stdout.flush()
    return 0
