"""``gyrocal simulate``: scenario -> session folder (session.json, one CSV log per experiment)."""
from __future__ import annotations

import json
import os
import pathlib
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


_SESSION_FILES = ("session.json", "truth.json")


def _old_session_entries(folder: pathlib.Path) -> set:
    """Names a session folder written by ``simulate`` holds: the manifest, the truth, the
    logs its manifest lists by plain name, and temporaries of interrupted atomic writes."""
    names = set(_SESSION_FILES)
    try:
        doc = json.loads((folder / "session.json").read_text(encoding="utf-8"))
        for e in doc.get("experiments", []):
            f = e.get("file") if isinstance(e, dict) else None
            if isinstance(f, str) and "/" not in f and "\\" not in f:
                names.add(f)
    except (OSError, ValueError, AttributeError):
        pass
    return names


def check_output_folder(out: pathlib.Path, new_logs: list, force: bool) -> None:
    """Before any work: may ``out`` become the new session folder?

    It may if it does not exist or is empty; with ``--force`` also if it is a session folder
    (nothing in it but what ``simulate`` writes: it is replaced as a whole, so a file of
    yours in it, a calibration for instance, would be lost -- that is refused)."""
    if not out.exists():
        if os.path.lexists(out):
            raise FileNotFoundError(f"{out} is a dangling symbolic link")
        return
    if not out.is_dir():
        raise FileExistsError(f"{out} exists and is not a folder")
    entries = sorted(p.name for p in out.iterdir())
    if not entries:
        return
    ours = _old_session_entries(out) | set(new_logs)
    session = [n for n in entries if n in ours]
    foreign = [n for n in entries if n not in ours
               and not (n.startswith(".") and n.endswith(".tmp"))]
    if foreign:
        shown = ", ".join(foreign[:5]) + (" ..." if len(foreign) > 5 else "")
        raise FileExistsError(f"{out} holds files simulate does not write ({shown}); a session "
                              f"folder is replaced as a whole, so move them or choose another -o")
    if not force:
        raise FileExistsError(f"{out} already holds a session ({', '.join(session)}); use "
                              f"--force to overwrite it")


def run(args) -> int:
    from ..files.atomic_dir import build_then_swap
    from ..sim import write_session

    out = pathlib.Path(args.output)
    # the experiments' names (hence the log names) are known only after simulating, but the
    # scenario's default plan is what nearly every run uses; the check is repeated below
    check_output_folder(out, [], args.force)
    session = simulate_session(args.scenario, args.seed, args.duration, args.overrides)
    logs = [f"{e.name}.csv" for e in session.experiments]
    check_output_folder(out, logs, args.force)
    with build_then_swap(out) as tmp:
        write_session(session, tmp, truth=args.truth)
    path = out / "session.json"
    n = sum(len(e.t) for e in session.experiments)
    print(f"wrote {path} ({len(session.experiments)} experiments, {n} samples, scenario "
          f"{session.scenario}, seed {session.seed}{', with truth.json' if args.truth else ''})")
    for e in session.experiments:
        print(f"  {e.name:<10s} dither axis {e.dither_axis}, psi {e.psi_deg:g} deg, "
              f"{len(e.t)} samples -> {e.name}.csv")
    sys.stdout.flush()
    return 0
