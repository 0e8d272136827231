"""``gyrocal calibrate``: session manifest -> calibration file + short report."""
from __future__ import annotations

import sys

__all__ = ["run"]


def run(args) -> int:
    from ..calibration import calibrate
    from ..files import check_writable

    check_writable(args.output, args.force)          # fail before the work, not after
    cal = calibrate(args.manifest, method=args.method, require_all=args.require_all,
                    chunk_rows=args.chunk_rows)
    path = cal.save(args.output, force=args.force)
    if not args.quiet:
        print(cal.report())
    print(f"wrote {path}")
    sys.stdout.flush()
    return 0
