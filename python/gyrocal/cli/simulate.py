"""``gyrocal simulate``: scenario -> session folder (session.json, one CSV log per experiment)."""
from __future__ import annotations

import sys

from ._usage import UsageError

__all__ = ["run", "overrides_from_args"]


def overrides_from_args(pairs) -> dict:
    """``--set key=value`` pairs -> overrides dict (values stay strings; the simulator
    converts them to each parameter's type)."""
    out = {}
    for key, value in pairs:
        out[key] = value
    return out


def simulate_session(scenario, seed, duration, pairs):
    """Simulate, mapping a bad ``--set`` key or value to a usage error (exit 2)."""
    from ..sim import simulate

    try:
        return simulate(scenario, seed=seed, duration_s=duration,
                        overrides=overrides_from_args(pairs))
    except ValueError as err:
        raise UsageError(f"--set/--duration: {err}") from None


def run(args) -> int:
    from ..sim import write_session

    session = simulate_session(args.scenario, args.seed, args.duration, args.overrides)
    path = write_session(session, args.output, truth=args.truth, overwrite=args.force)
    n = sum(len(e.t) for e in session.experiments)
    print(f"wrote {path} ({len(session.experiments)} experiments, {n} samples, scenario "
          f"{session.scenario}, seed {session.seed}{', with truth.json' if args.truth else ''})")
    for e in session.experiments:
        print(f"  {e.name:<10s} dither axis {e.dither_axis}, psi {e.psi_deg:g} deg, "
              f"{len(e.t)} samples -> {e.name}.csv")
    sys.stdout.flush()
    return 0
