"""Argument parsing, dispatch and the exit-code contract of the ``gyrocal`` command.

Exit codes (SPEC §7, docs/cli.md):
    0  success
    2  usage: bad or missing arguments (argparse), unknown --set key, bad --set value
    3  bad input data: a malformed manifest, log or calibration file, timestamps off the
       grid, a record too short or without dither, a plan that cannot observe what was asked
       -- the message on stderr is ``FILE:LINE: problem``; nothing is written
    1  anything else: an input file that does not exist or cannot be read, an output that
       exists (no --force), an I/O error, a missing optional dependency
  130  interrupted by SIGINT (Ctrl-C), 143 by SIGTERM: 128 + the signal number, what a shell
       reports for a process the signal killed; every output is then left as it was
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings

from .._names import METHODS, SCENARIO_NAMES
from ._priors import add_prior_options
from ._relay import InterruptRelay
from ._usage import EXIT_BAD_INPUT, EXIT_OK, EXIT_OTHER, EXIT_USAGE, UsageError

__all__ = ["main", "build_parser", "UsageError", "EXIT_OK", "EXIT_OTHER", "EXIT_USAGE",
           "EXIT_BAD_INPUT"]

class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so ``main`` can return the code."""

    def exit(self, status=0, message=None):
        if message:
            sys.stderr.write(message)
        raise _ParserExit(status)

    def error(self, message):
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


class _ParserExit(Exception):
    def __init__(self, status: int) -> None:
        super().__init__(status)
        self.status = status


def _key_value(text: str):
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected key=value, got {text!r}")
    return key.strip(), value.strip()


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return v


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def _version() -> str:
    try:
        from .. import __version__
        return __version__
    except Exception:  # pragma: no cover - the compiled module is missing
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    # Names only: importing the simulator here would load scipy for every command, --help too.
    scenarios = SCENARIO_NAMES
    p = _Parser(prog="gyrocal", description="Gyro installation-error calibration by the "
                "gyro-axis dither technique (Yang et al. 2003), with an efficient least-squares "
                "estimator.  See docs/cli.md.")
    p.add_argument("--version", action="version", version=f"gyrocal {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    s = sub.add_parser("simulate", help="simulate a session into a folder (session.json + logs)",
                       description="Simulate the paper's calibration session for a scenario and "
                       "write session.json and one CSV log per experiment.")
    s.add_argument("--scenario", required=True, choices=scenarios, help="simulator scenario")
    s.add_argument("-o", "--output", required=True, metavar="DIR", help="session folder (created)")
    s.add_argument("--seed", type=_nonneg_int, default=0, help="random seed (default 0)")
    s.add_argument("--duration", type=_positive_float, metavar="S",
                   help="seconds of dither per experiment after the settle time (default: scenario's)")
    s.add_argument("--set", dest="overrides", action="append", type=_key_value, default=[],
                   metavar="KEY=VALUE", help="simulator parameter override, repeatable "
                   "(e.g. arw_deg_rth=0.001, misalignment_arcsec.xy=30)")
    s.add_argument("--truth", action="store_true", help="also write truth.json (true M, angles)")
    s.add_argument("--force", action="store_true", help="overwrite existing files")
    s.set_defaults(func="simulate")

    c = sub.add_parser("calibrate", help="manifest -> calibration file + report",
                       description="Estimate every experiment of a session, solve for the six "
                       "misalignment angles and write the calibration file.")
    c.add_argument("manifest", metavar="MANIFEST", help="session manifest (.json or .toml)")
    c.add_argument("-o", "--output", required=True, metavar="CAL.json", help="calibration file")
    c.add_argument("--method", choices=METHODS, default=METHODS[0],
                   help="coupling estimator (default ls)")
    c.add_argument("--require-all", action="store_true",
                   help="fail (exit 3) unless every angle and scale factor is observable")
    c.add_argument("--chunk-rows", type=_positive_int, default=65536, metavar="N",
                   help="rows per block when streaming the logs (default 65536)")
    c.add_argument("--allow-implausible", action="store_true",
                   help="write a solved model no INS could have (angles, scale factors or "
                   "dither couplings far out of range) instead of exit 3; see docs/cli.md")
    c.add_argument("--columns", metavar="MAP", help="the logs' column names, e.g. "
                   "t=timestamp,gx=w_RS_S_x,... (a manifest 'columns' key overrides it)")
    add_prior_options(c)
    c.add_argument("--quiet", action="store_true", help="do not print the report")
    c.add_argument("--force", action="store_true", help="overwrite an existing output")
    c.set_defaults(func="calibrate")

    a = sub.add_parser("apply", help="correct a gyro log with a calibration (streaming)",
                       description="Apply omega_corrected = C (omega_meas - b) to the gx, gy, gz "
                       "columns of a log (CSV, NPZ, HDF5, Parquet, Arrow IPC) of any size; other "
                       "columns are kept.")
    a.add_argument("input", metavar="IN", help="input log (.csv, .npz, .h5, .parquet, .arrow; "
                   "- for standard input; with --dask a Parquet dataset folder)")
    a.add_argument("--cal", required=True, metavar="CAL.json", help="calibration file")
    a.add_argument("-o", "--output", required=True, metavar="OUT", help="corrected log")
    a.add_argument("--kind", choices=("rate", "increment"), default="rate",
                   help="gx, gy, gz are rates (default) or angle increments per sample")
    a.add_argument("--in-units", metavar="U",
                   help="units of gx, gy, gz in IN (rate: rad/s|deg/s|deg/h, default rad/s; "
                   "increment: rad|deg|arcsec, default rad)")
    a.add_argument("--units", metavar="U", help="units of gx, gy, gz in OUT (default: as IN)")
    a.add_argument("--dt", type=_positive_float, metavar="S",
                   help="increment: sample interval in s (default: from the t column)")
    a.add_argument("--chunk-rows", type=_positive_int, default=65536, metavar="N",
                   help="rows per block (default 65536)")
    a.add_argument("--format", metavar="FMT", help="format of IN/OUT given as - (csv, npz, "
                   "hdf5, parquet, arrow)")
    a.add_argument("--in-format", metavar="FMT", help="format of IN (default: its extension)")
    a.add_argument("--out-format", metavar="FMT", help="format of OUT (default: its extension)")
    a.add_argument("--columns", metavar="MAP", help="column names in IN, e.g. "
                   "t=timestamp,gx=w_RS_S_x,gy=w_RS_S_y,gz=w_RS_S_z")
    a.add_argument("--gyro-dataset", metavar="PATH", help="HDF5/NPZ: one (n, 3) gyro array, "
                   "e.g. /imu/gyro")
    a.add_argument("--time-dataset", metavar="PATH", help="HDF5: the time dataset, e.g. /imu/t")
    a.add_argument("--dither-dataset", metavar="PATH", help="HDF5: the dither angle dataset")
    a.add_argument("--dask", nargs="?", const="local", metavar="SCHEDULER",
                   help="IN and OUT are Parquet dataset folders, corrected on Dask (a local "
                   "cluster, or a scheduler address); needs gyrocal[dask]")
    a.add_argument("--force", action="store_true", help="overwrite an existing output")
    a.set_defaults(func="apply")

    m = sub.add_parser("montecarlo", help="scenario x runs -> bias, RMS, CRB, coverage table",
                       description="Repeat simulate + calibrate over seeds and tabulate, per angle "
                       "and method, the bias, RMS error, Cramer-Rao bound and 95 % coverage.")
    m.add_argument("--scenario", required=True, choices=scenarios)
    m.add_argument("--runs", required=True, type=_positive_int, metavar="N")
    m.add_argument("--seed", type=_nonneg_int, default=0, help="first seed (runs use seed..seed+N-1)")
    m.add_argument("--duration", type=_positive_float, metavar="S",
                   help="seconds of dither per experiment (default: scenario's)")
    m.add_argument("--set", dest="overrides", action="append", type=_key_value, default=[],
                   metavar="KEY=VALUE")
    m.add_argument("--method", choices=(*METHODS, "both"), default="both")
    add_prior_options(m)
    m.add_argument("-o", "--output", metavar="TABLE", help="write the table (.json or .csv)")
    m.add_argument("--force", action="store_true", help="overwrite an existing output")
    m.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    m.set_defaults(func="montecarlo")

    d = sub.add_parser("demo", help="the paper's whole procedure on paper2003, both methods",
                       description="Simulate paper2003, calibrate with the paper's lock-in and "
                       "with least squares, and compare with the truth and the paper's result.")
    d.add_argument("--seed", type=_nonneg_int, default=0)
    d.add_argument("--duration", type=_positive_float, metavar="S",
                   help="seconds of dither per experiment (default 600, as in SPEC §9)")
    d.add_argument("--plot", metavar="FILE.png", help="write a figure (needs matplotlib)")
    d.add_argument("--force", action="store_true", help="overwrite an existing plot")
    d.set_defaults(func="demo")

    x = sub.add_parser("export", help="calibration JSON <-> firmware image (.bin), C header (.h)",
                       description="Convert a calibration file to the firmware calibration image "
                       "(-o cal.bin) or to a C header of constants (-o cal.h), or an image back "
                       "to a calibration file (-o cal.json). See docs/integration.md.")
    x.add_argument("input", metavar="IN", help="calibration file (.json) or calibration image")
    x.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="output: .bin/.img (image), .h (C header) or .json (from an image)")
    x.add_argument("--c-prefix", metavar="NAME",
                   help="prefix of the C identifiers in a .h output (default gyrocal_cal)")
    x.add_argument("--force", action="store_true", help="overwrite an existing output")
    x.set_defaults(func="export")
    return p


def _handler(name: str):
    if name == "simulate":
        from .simulate import run
    elif name == "calibrate":
        from .calibrate import run
    elif name == "apply":
        from .apply import run
    elif name == "montecarlo":
        from .montecarlo import run
    elif name == "export":
        from .export import run
    else:
        from .demo import run
    return run


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt so that every clean-up path that
    handles an interrupt (temporary files removed, the old session kept) handles it too."""

    signum = signal.SIGTERM


#: The last SIGINT / SIGTERM main() received (None: none). A signal inside an extension's C
#: code can come back as an unrelated error with the KeyboardInterrupt dropped (numpy's
#: ``PyCapsule_Import could not import module "datetime"`` when SIGTERM lands in its import):
#: the run was interrupted all the same, and this says so.
_received: int | None = None

#: main()'s unraisable hook while it runs (None: main() is not running in the main thread)
_relay: InterruptRelay | None = None

#: True once main() is giving the handlers back: a signal then is only recorded, since a
#: KeyboardInterrupt raised in main()'s own clean-up would escape it with a traceback
_finishing = False


def _interrupt(signum: int, frame) -> None:
    global _received
    _received = signum
    if _finishing:
        return
    if _relay is not None and _relay.inside_hook(frame):
        # in the unraisable hook the KeyboardInterrupt would be swallowed like the one the
        # hook is handling: the signal is sent again instead
        _relay.resend(signum)
        return
    raise _Terminated() if signum == int(signal.SIGTERM) else KeyboardInterrupt()


def _on_sigterm(signum, frame):
    _interrupt(int(signal.SIGTERM), frame)


def _on_sigint(signum, frame):
    _interrupt(int(signal.SIGINT), frame)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """A warning as one line, ``gyrocal: warning: ...``: no Python file name, line number or
    source line (the default format shows the library's source)."""
    (file or sys.stderr).write(f"gyrocal: warning: {message}\n")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``gyrocal`` console script; returns the exit code.

    SIGTERM is handled like SIGINT (Ctrl-C) for the duration of the call: exit code 143 (130
    for SIGINT), no traceback, no output or temporary file left behind -- at any moment,
    start-up (the imports in here) included, and also when the signal lands in a ``__del__``
    or a weakref callback, where Python cannot raise it (sent again: _relay.py)."""
    global _received, _relay, _finishing
    _received = None
    _finishing = False
    previous = previous_int = relay = None
    code = interrupted = None
    # the handlers are installed inside the try, so that a Ctrl-C arriving while they are
    # being installed is caught like any later one
    try:
        try:
            previous = signal.signal(signal.SIGTERM, _on_sigterm)
            if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
                previous_int = signal.signal(signal.SIGINT, _on_sigint)
            # an interrupt raised where Python cannot propagate it (a __del__, a weakref
            # callback) is sent again instead of being printed and lost (_relay.py)
            _relay = relay = InterruptRelay()
            sys.unraisablehook = relay.hook
        except ValueError:   # not the main thread: signals are not ours to handle
            pass
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            code = _main(argv)
    except KeyboardInterrupt as e:
        interrupted = int(getattr(e, "signum", signal.SIGINT))
    finally:
        _finishing = True
        if relay is not None:
            sys.unraisablehook = relay.previous
            relay.settle()       # no signal of ours may land after the handlers are back
            _relay = None
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)   # runs a pending handler first
        if previous_int is not None:
            signal.signal(signal.SIGINT, previous_int)
    if interrupted is None:
        # a signal that never raised: sent again but the work ended before it landed, or
        # arrived during the clean-up above; the user interrupted all the same (the outputs
        # are complete, as after a signal past the last rename)
        interrupted = _received
        if interrupted is None and relay is not None:
            interrupted = relay.resent
    if interrupted is None:
        return code
    try:
        sys.stderr.write(f"\ngyrocal: interrupted ({signal.Signals(interrupted).name})\n")
    except (OSError, ValueError):
        pass
    return 128 + interrupted


def console_main(argv: list[str] | None = None) -> None:
    """Entry point of the ``gyrocal`` console script and of ``python -m gyrocal.cli``: exits
    the process with :func:`main`'s code.

    After an interrupt (130, 143) the process ends at once, stdout and stderr flushed
    (``os._exit``): a signal that lands in an extension module's import can leave C++ state
    whose teardown at interpreter exit aborts ("terminate called without an active
    exception", a core dump with status -6; seen once in 40 SIGTERMs within 0.6 s of start-up
    on a loaded machine). Everything main() owns (temporary files, a half-written output) is
    cleaned up before it returns, so nothing is left to the interpreter's exit."""
    code = main(argv)
    if code in (128 + int(signal.SIGINT), 128 + int(signal.SIGTERM)):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    sys.exit(code)


def _interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt (SIGINT, or SIGTERM as :class:`_Terminated`) in ``exc``'s chain.

    A signal inside an extension's import comes back as ``ImportError: initialization
    failed`` raised from it (scipy's lazy ``_highs`` core), one inside a clean-up as an
    ``OSError`` with it as context: the run was interrupted all the same."""
    seen = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return e
        seen.add(id(e))
        e = e.__cause__ if e.__cause__ is not None else e.__context__
    return None


def _main(argv: list[str] | None) -> int:
    from .._errors import GyrocalError, InsufficientDataError, InvalidInputError, UnobservableError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _ParserExit as e:
        return int(e.status)
    prog = f"gyrocal {args.command}"
    try:
        try:
            return int(_handler(args.func)(args) or EXIT_OK)
        except Exception as e:
            interrupt = _interrupt_behind(e)
            if interrupt is None and _received is not None:
                # the signal's KeyboardInterrupt was lost in C code (see _received)
                interrupt = _Terminated() if _received == int(signal.SIGTERM) else KeyboardInterrupt()
            if interrupt is not None:    # main() reports it: 130/143, not exit 1
                raise interrupt from None
            raise
    except UsageError as e:
        sys.stderr.write(f"{prog}: error: {e}\n")
        return EXIT_USAGE
    except (InvalidInputError, InsufficientDataError, UnobservableError) as e:
        # FileFormatError included: its message is FILE:LINE: problem
        sys.stderr.write(f"{prog}: error: {e}\n")
        return EXIT_BAD_INPUT
    except FileExistsError as e:
        sys.stderr.write(f"{prog}: error: {e}\n")
        return EXIT_OTHER
    except (OSError, ImportError, GyrocalError) as e:
        sys.stderr.write(f"{prog}: error: {e}\n")
        if os.environ.get("GYROCAL_TRACEBACK"):
            raise
        return EXIT_OTHER
    except Exception as e:  # noqa: BLE001 - last resort: a message, not a traceback
        if os.environ.get("GYROCAL_TRACEBACK"):
            raise
        sys.stderr.write(f"{prog}: internal error: {type(e).__name__}: {e} "
                         f"(set GYROCAL_TRACEBACK=1 for the traceback)\n")
        return EXIT_OTHER
