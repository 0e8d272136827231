"""An interrupt that lands where Python cannot raise it -- a ``__del__``, a weakref callback
(CI: SIGINT in importlib's ``_get_module_lock.<locals>.cb``) -- still interrupts the command:
exit 130 / 143, one line on stderr and no "Exception ignored ... Traceback", the output
absent or complete.  Deterministic: the finalizer runs at a chosen point of a real command
(``apply``, its reader monkeypatched), and the signal is raised inside it synchronously."""
from __future__ import annotations

import importlib
import signal
import sys
import time
import weakref

import pytest

import gyrocal.files
from gyrocal.cli import _main as cli_main
from gyrocal.cli import main

SIGNALS = [(signal.SIGINT, 130), (signal.SIGTERM, 143)]


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A small session, its calibration, and apply's output on one of its logs."""
    d = tmp_path_factory.mktemp("unraisable")
    assert main(["simulate", "--scenario", "lab", "-o", str(d / "s"), "--duration", "40",
                 "--seed", "1"]) == 0
    assert main(["calibrate", str(d / "s" / "session.json"), "-o", str(d / "cal.json"),
                 "--quiet"]) == 0
    assert main(apply_argv(d, d / "ref.csv")) == 0
    return d


def apply_argv(lab, out):
    # small blocks: many of them come after the finalizer, each real work
    return ["apply", "--cal", str(lab / "cal.json"), str(lab / "s" / "east.csv"), "-o", str(out),
            "--chunk-rows", "16"]


@pytest.fixture(autouse=True)
def terminal_sigint():
    # Python's own SIGINT handler, as in a terminal, which main() then replaces with its own
    # (a job started in the background of a non-interactive shell inherits SIGINT ignored)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def finalizer(where, action):
    """Run ``action`` where an exception cannot propagate: in ``__del__`` or a weakref
    callback, both run at once by dropping the last reference."""
    if where == "__del__":
        class Doomed:
            def __del__(self):
                action()
        obj = Doomed()
    else:
        class Referent:
            pass
        obj = Referent()
        finalizer.refs.append(weakref.ref(obj, lambda ref: action()))
    del obj


finalizer.refs = []


def interrupt(sig, how):
    """What lands in the finalizer: the signal itself, through main()'s handler (what
    happened in CI), or the KeyboardInterrupt / SIGTERM's _Terminated raised directly."""
    if how == "signal":
        return lambda: signal.raise_signal(sig)
    exc = cli_main._Terminated if sig == signal.SIGTERM else KeyboardInterrupt
    def raise_it():
        raise exc()
    return raise_it


def reader_with(monkeypatch, action, at_block=2):
    """apply's reader, running ``action`` (a finalizer) before block ``at_block``."""
    real = gyrocal.files.iter_table
    blocks = []

    def iter_table(*args, **kwargs):
        for i, chunk in enumerate(real(*args, **kwargs)):
            if i == at_block:
                action()
            blocks.append(i)
            yield chunk

    monkeypatch.setattr(gyrocal.files, "iter_table", iter_table)
    return blocks


@pytest.mark.parametrize("sig, code", SIGNALS)
@pytest.mark.parametrize("how", ["signal", "raise"])
@pytest.mark.parametrize("where", ["__del__", "weakref"])
def test_an_interrupt_in_a_finalizer_interrupts_apply(lab, tmp_path, monkeypatch, capfd,
                                                      where, how, sig, code):
    out = tmp_path / "out.csv"
    blocks = reader_with(monkeypatch, lambda: finalizer(where, interrupt(sig, how)))
    rc = main(apply_argv(lab, out))
    err = capfd.readouterr().err
    assert rc == code, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert err.strip().splitlines() == [f"gyrocal: interrupted ({signal.Signals(sig).name})"]
    assert not out.exists() or out.read_bytes() == (lab / "ref.csv").read_bytes()
    assert [p.name for p in tmp_path.iterdir()] in ([], ["out.csv"])   # no temporary
    assert len(blocks) > 2                                    # the work went on after it


@pytest.mark.parametrize("sig, code", SIGNALS)
def test_a_signal_in_importlibs_module_lock_callback_interrupts_apply(lab, tmp_path, monkeypatch,
                                                                      capfd, sig, code):
    """What CI saw: the signal lands as importlib's module-lock weakref callback
    (``_get_module_lock.<locals>.cb``) starts, after an import in the middle of the work.
    A call-event trace function raises it there, once."""
    mods = tmp_path / "mods"
    mods.mkdir()
    (mods / "gyrocal_sigfix_fresh.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(mods))
    fired = []

    def tracer(frame, event, arg):
        if (event == "call" and not fired and frame.f_code.co_name == "cb"
                and "importlib._bootstrap" in frame.f_code.co_filename):
            fired.append(frame.f_code.co_qualname)
            signal.raise_signal(sig)
        return None

    def import_fresh():
        before = sys.gettrace()
        sys.settrace(tracer)
        try:
            importlib.import_module("gyrocal_sigfix_fresh")   # its lock dies at the end
        finally:
            sys.settrace(before)

    monkeypatch.delitem(sys.modules, "gyrocal_sigfix_fresh", raising=False)
    blocks = reader_with(monkeypatch, import_fresh)
    out = tmp_path / "out.csv"
    rc = main(apply_argv(lab, out))
    err = capfd.readouterr().err
    assert fired == ["_get_module_lock.<locals>.cb"]
    assert rc == code, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert err.strip().splitlines() == [f"gyrocal: interrupted ({signal.Signals(sig).name})"]
    assert not out.exists() or out.read_bytes() == (lab / "ref.csv").read_bytes()
    assert len(blocks) > 2


@pytest.mark.parametrize("sig, code", SIGNALS)
def test_the_interrupt_is_raised_in_the_command_soon_after(monkeypatch, capfd, sig, code):
    """Raised in ordinary code while the command is still working, not only reported at the
    end: the command waits for it (bounded) doing real work."""
    seen = []

    def command(args):
        finalizer("weakref", interrupt(sig, "signal"))
        deadline = time.monotonic() + 30.0
        try:
            while time.monotonic() < deadline:
                sum(range(1000))
                time.sleep(0.0005)
        except KeyboardInterrupt as e:
            seen.append(type(e))
            raise
        return 0

    monkeypatch.setattr(cli_main, "_handler", lambda name: command)
    rc = main(["export", "in.json", "-o", "unused.h"])
    err = capfd.readouterr().err
    assert rc == code, err
    assert seen == [cli_main._Terminated if sig == signal.SIGTERM else KeyboardInterrupt]
    assert "Traceback" not in err and "Exception ignored" not in err, err


def test_an_interrupt_sent_again_after_the_work_ended_is_reported_not_leaked(monkeypatch,
                                                                              capfd):
    """The command ends right after the lost interrupt, before it is raised again: main()
    reports it, and no signal goes off after main() has returned (it would interrupt the
    caller: a KeyboardInterrupt in this test)."""
    def command(args):
        finalizer("__del__", interrupt(signal.SIGINT, "signal"))
        return 0

    monkeypatch.setattr(cli_main, "_handler", lambda name: command)
    rc = main(["export", "in.json", "-o", "unused.h"])
    time.sleep(0.2)                                  # a signal still in flight lands here
    err = capfd.readouterr().err
    assert rc == 130, err
    assert err.strip().splitlines() == ["gyrocal: interrupted (SIGINT)"]


def test_other_unraisable_exceptions_reach_the_previous_hook(lab, tmp_path, monkeypatch,
                                                             capfd):
    """A ValueError in a finalizer is not ours: the hook installed before main() gets it,
    unchanged, and the command's result is unchanged; main() puts that hook back."""
    got = []
    previous = got.append
    monkeypatch.setattr(sys, "unraisablehook", previous)

    def bad():
        raise ValueError("not an interrupt")

    reader_with(monkeypatch, lambda: finalizer("__del__", bad))
    out = tmp_path / "out.csv"
    rc = main(apply_argv(lab, out))
    err = capfd.readouterr().err
    assert rc == 0, err
    assert out.read_bytes() == (lab / "ref.csv").read_bytes()
    assert [(u.exc_type, str(u.exc_value)) for u in got] == [(ValueError, "not an interrupt")]
    assert sys.unraisablehook is previous


def test_a_signal_inside_the_previous_hook_is_not_lost(lab, tmp_path, monkeypatch, capfd):
    """A Ctrl-C that lands while the previous hook reports another unraisable exception is
    inside the unraisable hook too, where raising is swallowed: it is sent again."""
    def previous(unraisable):
        signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(sys, "unraisablehook", previous)

    def bad():
        raise ValueError("not an interrupt")

    reader_with(monkeypatch, lambda: finalizer("weakref", bad))
    out = tmp_path / "out.csv"
    rc = main(apply_argv(lab, out))
    err = capfd.readouterr().err
    assert rc == 130, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert not out.exists() or out.read_bytes() == (lab / "ref.csv").read_bytes()
