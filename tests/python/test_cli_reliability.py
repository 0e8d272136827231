"""Issue 14, command line: no input overwritten, a session folder replaced as a whole, SIGINT
and SIGTERM handled alike, results independent of --chunk-rows.  The signal tests run the
real command in a subprocess and interrupt it at random moments (seeded, bounded loops)."""
from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from gyrocal.cli import main
from gyrocal.files import read_log, write_log

# the command as a user runs it, in a fresh interpreter; it prints one byte once main() has
# its handlers in place (from the work main() guards, _main) so that a delay can be measured
# from there: the launcher's own lines and the package import before main() are not main()'s
# to guard (an interrupt there, on a loaded machine, was a traceback of the launcher's line)
_LAUNCH = ("import os, sys; import gyrocal.cli._main as m; work = m._main; "
           "m._main = lambda argv: (os.write(1, b'R'), work(argv))[1]; "
           "import gyrocal.cli as c; c.console_main(sys.argv[1:])")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def digest(folder):
    """name -> sha256 of every entry of a folder (hidden ones included)."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def _default_signals():
    # A job started in the background of a non-interactive shell (nohup, `cmd &`, some CI
    # runners) inherits SIGINT as ignored, and Python then installs no KeyboardInterrupt: give
    # the child the terminal user's default, which is what these tests are about.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(*argv, cwd=None):
    proc = subprocess.Popen([sys.executable, "-c", _LAUNCH, *map(str, argv)], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=_default_signals)
    assert proc.stdout.read(1) == b"R"
    return proc


def interrupt_after(proc, delay, sig):
    """Send ``sig`` after ``delay`` s; the exit code, with a death by the signal itself
    (``-sig``: it came after main() had returned, while the interpreter was exiting and had
    restored the default handlers) reported as 0 -- the work was complete then."""
    time.sleep(delay)
    if proc.poll() is None:
        proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    code = proc.returncode
    if code == -int(sig):
        assert b"wrote" in out, (out, err)   # main() had finished its work and said so
        code = 0
    return code, err.decode("utf-8", "replace")


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    d = tmp_path_factory.mktemp("rel")
    for seed in (1, 2):
        assert main(["simulate", "--scenario", "lab", "-o", str(d / f"s{seed}"), "--duration", "40",
                     "--seed", str(seed)]) == 0
    assert main(["calibrate", str(d / "s1" / "session.json"), "-o", str(d / "cal.json"),
                 "--quiet"]) == 0
    return d


# ------------------------------------------------------------------------------ item 1

@pytest.mark.parametrize("how", ["manifest", "log", "symlink", "hardlink", "relative"])
def test_calibrate_refuses_an_input_as_output(lab, tmp_path, capsys, how):
    s = tmp_path / "s"
    shutil.copytree(lab / "s1", s)
    manifest = s / "session.json"
    if how == "manifest":
        out = manifest
    elif how == "log":
        out = s / "east.csv"
    elif how == "symlink":
        out = tmp_path / "link.json"
        out.symlink_to(s / "north.csv")
    elif how == "hardlink":
        out = tmp_path / "hard.json"
        os.link(s / "azimuth.csv", out)
    else:   # the same file by another spelling
        out = s / ".." / "s" / "east.csv"
    before = digest(s)
    code, _, err = run(capsys, "calibrate", manifest, "-o", out, "--force", "--quiet")
    assert code == 1, err
    assert "inputs are never modified" in err
    assert digest(s) == before                      # nothing replaced, no temporary left
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_apply_refuses_its_calibration_or_input_through_a_hard_link(lab, tmp_path, capsys):
    src = tmp_path / "in.csv"
    shutil.copy(lab / "s1" / "east.csv", src)
    alias = tmp_path / "alias.csv"
    os.link(src, alias)
    before = src.read_bytes()
    code, _, err = run(capsys, "apply", "--cal", lab / "cal.json", src, "-o", alias, "--force")
    assert code == 1 and "inputs are never modified" in err and src.read_bytes() == before


# ------------------------------------------------------------------------------ item 2

def test_simulate_checks_before_the_work_and_says_force(lab, tmp_path, capsys):
    s = tmp_path / "s"
    shutil.copytree(lab / "s1", s)
    before = digest(s)
    t0 = time.perf_counter()
    code, _, err = run(capsys, "simulate", "--scenario", "lab", "-o", s, "--duration", "40",
                       "--seed", "2")
    assert code == 1 and "--force" in err and "overwrite=True" not in err
    assert digest(s) == before
    assert time.perf_counter() - t0 < 1.0           # refused before simulating (which takes ~1 s)
    # a file simulate does not write would be lost by replacing the folder: refused
    (s / "cal.json").write_text("mine")
    code, _, err = run(capsys, "simulate", "--scenario", "lab", "-o", s, "--duration", "40",
                       "--seed", "2", "--force")
    assert code == 1 and "cal.json" in err and (s / "cal.json").read_text() == "mine"


def test_simulate_force_replaces_the_folder_as_a_whole(lab, tmp_path, capsys):
    s = tmp_path / "s"
    shutil.copytree(lab / "s1", s)
    code, _, err = run(capsys, "simulate", "--scenario", "lab", "-o", s, "--duration", "40",
                       "--seed", "2", "--force")
    assert code == 0, err
    assert digest(s) == digest(lab / "s2")
    assert [p.name for p in tmp_path.iterdir()] == ["s"]    # no sibling left


def test_simulate_interrupted_leaves_the_old_or_the_new_session(lab, tmp_path):
    """SIGINT at random moments of `simulate -o S --force` over an existing session: S is
    then exactly the old session or exactly the new one, and nothing else is left."""
    old, new = digest(lab / "s1"), digest(lab / "s2")
    s = tmp_path / "s"
    shutil.copytree(lab / "s1", s)
    rng = random.Random(14)
    argv = ["simulate", "--scenario", "lab", "-o", s, "--duration", "40", "--force"]
    t0 = time.perf_counter()
    proc = start(*argv, "--seed", "1")
    assert proc.wait(timeout=120) == 0
    full = time.perf_counter() - t0                  # the whole run, from main() on
    seen = {0: 0, 130: 0}
    state = "old"
    for i in range(10):
        target = "new" if state == "old" else "old"
        seed = "2" if target == "new" else "1"
        proc = start(*argv, "--seed", seed)
        code, err = interrupt_after(proc, rng.uniform(0.0, 1.2 * full), signal.SIGINT)
        assert code in seen, (code, err)
        assert "Traceback" not in err, err
        seen[code] += 1
        now = digest(s)
        assert now in (old, new), sorted(now)
        state = "old" if now == old else "new"
        assert state == (target if code == 0 else state)
        assert [p.name for p in tmp_path.iterdir()] == ["s"], list(tmp_path.iterdir())
    assert seen[130] >= 3, seen                      # the loop did interrupt


# ------------------------------------------------------------------------------ item 3

@pytest.fixture(scope="module")
def big_log(lab):
    """A 150000-row log: apply takes a few seconds, long enough to be interrupted."""
    log = read_log(lab / "s1" / "east.csv")
    reps = 25
    n = log.t.size * reps
    t = np.arange(n) * 0.01
    gyro = np.tile(log.gyro, (reps, 1))
    path = lab / "big.csv"
    write_log(path, {"t": t, "dither": np.tile(log.dither, reps), "gyro": gyro})
    ref = lab / "big_ref.csv"
    t0 = time.perf_counter()
    proc = start("apply", "--cal", lab / "cal.json", path, "-o", ref)
    assert proc.wait(timeout=300) == 0
    return path, ref, time.perf_counter() - t0       # the run's length, from main() on


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_apply_interrupted_leaves_no_temporary(big_log, lab, tmp_path, sig, code):
    src, ref, full = big_log
    rng = random.Random(int(sig))
    expect = ref.read_bytes()
    interrupted = 0
    need = 3 if sig == signal.SIGTERM else 2
    for i in range(10):                              # bounded: stop once enough were interrupted
        if interrupted >= need:
            break
        out = tmp_path / f"out{i}.csv"
        proc = start("apply", "--cal", lab / "cal.json", src, "-o", out)
        rc, err = interrupt_after(proc, rng.uniform(0.0, 0.7 * full), sig)
        assert rc in (0, code), (rc, err)
        assert "Traceback" not in err, err
        leftovers = [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
        assert not leftovers, leftovers
        if rc == code:
            interrupted += 1
            assert "interrupted" in err
            # interrupted before the rename: no output; after it: the complete output
            assert not out.exists() or out.read_bytes() == expect
        else:
            assert out.read_bytes() == expect
    assert interrupted >= need


def test_interrupt_during_start_up_prints_no_traceback(lab, tmp_path):
    """SIGINT and SIGTERM within main()'s start-up (argument parsing, the imports of the
    simulator and of the command, reading the manifest) give the clean exit codes."""
    rng = random.Random(3)
    for i in range(8):
        sig = signal.SIGINT if i % 2 == 0 else signal.SIGTERM
        proc = start("calibrate", lab / "s1" / "session.json", "-o", tmp_path / f"c{i}.json",
                     "--quiet")
        rc, err = interrupt_after(proc, rng.uniform(0.0, 0.6), sig)
        assert "Traceback" not in err, err
        assert rc in (0, 128 + int(sig)), (rc, err)
        assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_console_script_import_is_light_so_main_sees_every_interrupt():
    """The console script runs ``from gyrocal.cli import console_main`` before main() can catch
    anything: an interrupt there printed a traceback, and that import took ~0.4 s (the package
    imported numpy, the extension module and every submodule). Now the package is lazy, so the
    heavy imports run inside main(), where the interrupt tests above send their signals."""
    code = ("import sys; from gyrocal.cli import console_main; "
            "print(' '.join(m for m in ('numpy', 'scipy', 'gyrocal._core', 'gyrocal.estimator') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"imported before main(): {out.stdout.strip()}"


# ------------------------------------------------------------------------------ item 4

@pytest.fixture(scope="module")
def increments(lab):
    cal = json.loads((lab / "cal.json").read_text())
    cal["bias_rad_s"] = [1e-5, -2e-5, 3e-5]
    calp = lab / "cal_bias.json"
    calp.write_text(json.dumps(cal))
    log = read_log(lab / "s1" / "north.csv")
    n = 50
    path = lab / "inc.csv"
    write_log(path, {"t": log.t[:n], "gyro": log.gyro[:n] * 0.01})
    return calp, path, cal, log.gyro[:n] * 0.01


def test_increments_do_not_depend_on_chunk_rows(increments, tmp_path, capsys):
    calp, src, cal, inc = increments
    outs = {}
    for rows in (None, 1, 7):
        out = tmp_path / f"o{rows}.csv"
        argv = ["apply", "--cal", calp, src, "-o", out, "--kind", "increment"]
        if rows:
            argv += ["--chunk-rows", rows]
        code, _, err = run(capsys, *argv)
        assert code == 0, err
        outs[rows] = out.read_bytes()
    assert outs[1] == outs[None] and outs[7] == outs[None]
    # and the bias is removed with the true interval, 0.01 s, on every row (the first included)
    got = read_log(tmp_path / "oNone.csv", required=("t", "gx", "gy", "gz")).gyro
    expect = (inc - np.array(cal["bias_rad_s"]) * 0.01) @ np.array(cal["C"]).T
    np.testing.assert_allclose(got, expect, rtol=1e-13, atol=1e-18)


def test_time_check_spans_chunk_borders(increments, tmp_path, capsys):
    calp, src, _, _ = increments
    lines = src.read_text().splitlines()
    row = 8                                          # data row 7: a border for chunks of 7 and 1
    fields = lines[row].split(",")
    fields[0] = repr(float(fields[0]) + 0.004)
    lines[row] = ",".join(fields)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    for rows in ("1", "7", "65536"):
        code, _, err = run(capsys, "apply", "--cal", calp, bad, "-o", tmp_path / "o.csv",
                           "--kind", "increment", "--chunk-rows", rows)
        assert code == 3 and f"bad.csv:{row + 1}:" in err and "non-uniform" in err, (rows, err)
        assert "np.float64" not in err
        assert not (tmp_path / "o.csv").exists()


def test_a_one_row_increment_log_needs_dt(increments, tmp_path, capsys):
    calp, src, cal, inc = increments
    one = tmp_path / "one.csv"
    one.write_text("\n".join(src.read_text().splitlines()[:2]) + "\n")
    code, _, err = run(capsys, "apply", "--cal", calp, one, "-o", tmp_path / "o.csv",
                       "--kind", "increment")
    assert code == 3 and "one.csv:2:" in err and "--dt" in err and not (tmp_path / "o.csv").exists()
    code, _, err = run(capsys, "apply", "--cal", calp, one, "-o", tmp_path / "o.csv",
                       "--kind", "increment", "--dt", "0.01")
    assert code == 0, err
    got = read_log(tmp_path / "o.csv", required=("t", "gx", "gy", "gz")).gyro
    expect = (inc[:1] - np.array(cal["bias_rad_s"]) * 0.01) @ np.array(cal["C"]).T
    np.testing.assert_allclose(got, expect, rtol=1e-13, atol=1e-18)


@pytest.mark.parametrize("wrap", [ImportError, OSError, RuntimeError])
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_turned_into_another_error_is_still_an_interrupt(monkeypatch, capsys, wrap,
                                                                      sig, code):
    """A signal inside an extension's import (scipy's lazy `_highs` core: "ImportError:
    initialization failed", seen under load in the simulate test above) or inside a clean-up
    comes back as another exception whose cause or context is the KeyboardInterrupt: it is
    the interrupt's exit code, not exit 1 with a misleading message."""
    from gyrocal.cli import _main as cli_main
    from gyrocal.cli import simulate as cli_simulate

    def interrupted_run(args):
        try:
            if sig == signal.SIGTERM:
                cli_main._on_sigterm(sig, None)
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            if wrap is ImportError:
                raise wrap("initialization failed") from ki
            raise wrap(9, "Bad file descriptor")     # implicit context, as in a finally

    monkeypatch.setattr(cli_simulate, "run", interrupted_run)
    code_seen = main(["simulate", "--scenario", "lab", "-o", "unused"])
    err = capsys.readouterr().err
    assert code_seen == code, err
    assert f"interrupted ({signal.Signals(sig).name})" in err and "error" not in err, err


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_lost_inside_c_code_is_still_an_interrupt(monkeypatch, lab, tmp_path, sig, code,
                                                         capsys):
    """A signal landing inside an extension's import can come back as an unrelated error
    with the KeyboardInterrupt dropped (seen in CI: SIGTERM in numpy's import gave
    ``PyCapsule_Import could not import module "datetime"`` and exit 1): main() still
    reports the interrupt."""
    import gyrocal.cli._main as cli_main

    def lossy_command(args):
        try:
            os.kill(os.getpid(), sig)
            time.sleep(5)                    # the handler raises in here
        except KeyboardInterrupt:
            pass                             # what the C code does: the interrupt is dropped
        raise ImportError('PyCapsule_Import could not import module "datetime"')

    monkeypatch.setattr(cli_main, "_handler", lambda name: lossy_command)
    # Python's own SIGINT handler, as in a terminal (a job started in the background of a
    # non-interactive shell inherits SIGINT ignored, and main() leaves an ignored one alone)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        out = tmp_path / "out.csv"
        rc = main(["apply", "--cal", str(lab / "cal.json"), str(lab / "s2" / "session.json"), "-o", str(out)])
        after = signal.getsignal(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, before)
    assert rc == code
    assert "interrupted" in capsys.readouterr().err
    assert after is signal.default_int_handler, "main() restored the SIGINT handler it found"
