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
    """A bar over the loaded manifest's experiments, or None off a terminal."""
    if not sys.stderr.isatty():
        return None
    return _ExperimentBar(len(manifest.experiments))


def run(args) -> int:
    from ..calibration import calibrate
    from ..files import check_not_an_input, check_writable, load_manifest
    from ._priors import prior_arguments

    columns = None                   # a usage mistake (exit 2) before any file is read
    if getattr(args, "columns", None):
        from ..files import parse_columns_option
        from ._usage import UsageError
        try:
            columns = parse_columns_option(args.columns)
        except ValueError as err:
            raise UsageError(str(err)) from None
    # Every check before the work: the output is none of the inputs (the manifest, any log,
    # through symbolic and hard links too) and does not exist unless --force.
    manifest = load_manifest(args.manifest)
    check_not_an_input(args.output, [args.manifest], "the session manifest")
    for e in manifest.experiments:
        check_not_an_input(args.output, [e.file], f"the log of experiment {e.name!r}")
    check_writable(args.output, args.force)
    bar = _progress_bar(manifest)
    try:
        cal = calibrate(manifest, method=args.method, require_all=args.require_all,
                        chunk_rows=args.chunk_rows, allow_implausible=args.allow_implausible,
                        columns=columns, progress=None if bar is None else bar.step,
                        **prior_arguments(args))
    finally:
        if bar is not None:
            bar.close()
    path = cal.save(args.output, force=args.force)
    if not args.quiet:
        print(cal.report())
    print(f"wrote {path}")
    sys.stdout.flush()
    return 0
