"""``gyrocal calibrate``: session manifest -> calibration file + short report."""
from __future__ import annotations

import sys

__all__ = ["run"]


def run(args) -> int:
    from ..calibration import calibrate
    from ..files import check_not_an_input, check_writable, load_manifest

    # Every check before the work: the output is none of the inputs (the manifest, any log,
    # through symbolic and hard links too) and does not exist unless --force.
    manifest = load_manifest(args.manifest)
    check_not_an_input(args.output, [args.manifest], "the session manifest")
    for e in manifest.experiments:
        check_not_an_input(args.output, [e.file], f"the log of experiment {e.name!r}")
    check_writable(args.output, args.force)
    cal = calibrate(manifest, method=args.method, require_all=args.require_all,
                    chunk_rows=args.chunk_rows, allow_implausible=args.allow_implausible)
    path = cal.save(args.output, force=args.force)
    if not args.quiet:
        print(cal.report())
    print(f"wrote {path}")
    sys.stdout.flush()
    return 0
