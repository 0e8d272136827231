"""An interrupt that Python could only report as "unraisable", sent again to be raised in
ordinary code.

A SIGINT or SIGTERM whose handler runs inside a ``__del__``, a weakref callback (importlib's
module-lock callback ``_get_module_lock.<locals>.cb``, seen in CI) or a GC callback raises its
KeyboardInterrupt where no exception can propagate: Python prints "Exception ignored in ..."
and a traceback through ``sys.unraisablehook``, drops the interrupt, and the command runs to
its end as if the user had not pressed Ctrl-C.  :class:`InterruptRelay`, ``sys.unraisablehook``
while ``main()`` runs, takes such an interrupt off that path and sends its signal again to
the main thread, whose handler then raises it at the next check point of ordinary code.

Why a thread sends it: whatever the hook does in its own thread (``signal.raise_signal``,
``_thread.interrupt_main``) makes the handler run before the hook has returned -- Python runs
pending handlers after every call (measured on 3.11) -- and a KeyboardInterrupt raised in the
hook is swallowed as well ("Exception ignored in sys.unraisablehook").  A helper thread needs
the GIL to send it, so it sends once the main thread has left the hook (a few ms, the switch
interval; at once if the main thread waits on I/O).  Why a real signal (``pthread_kill``) and
not ``_thread.interrupt_main``: the latter ignores the signal mask, and the session swap
blocks SIGINT/SIGTERM so that a signal waits until the swap is done (files/atomic_dir.py).
"""
from __future__ import annotations

import _thread
import signal
import sys
from types import FrameType
from typing import Any, Callable

__all__ = ["InterruptRelay"]


class InterruptRelay:
    """``sys.unraisablehook`` for the duration of ``main()``: a KeyboardInterrupt (a SIGTERM's
    subclass too) raised in the main thread is sent again as its signal, any other
    unraisable exception goes to the hook that was installed before, unchanged.

    Create it in the main thread, with the signal handlers in place."""

    def __init__(self) -> None:
        self.previous: Callable[[Any], object] = sys.unraisablehook
        self.main_ident = _thread.get_ident()
        #: the last signal number sent again (None: none); main() reports it if the work
        #: ended before the signal landed
        self.resent: int | None = None
        self._in_flight: list[Any] = []     # one lock per send, released once it is sent

    def hook(self, unraisable: Any) -> None:
        """The unraisable hook (``sys.unraisablehook = relay.hook``).

        Parameters
        ----------
        unraisable : sys.UnraisableHookArgs
            What Python could not raise; ``exc_type`` decides.
        """
        exc_type = unraisable.exc_type
        if (isinstance(exc_type, type) and issubclass(exc_type, KeyboardInterrupt)
                and _thread.get_ident() == self.main_ident):
            # signal handlers run in the main thread only: a KeyboardInterrupt elsewhere is
            # no signal of ours; _Terminated carries SIGTERM as its class attribute
            self.resend(int(getattr(exc_type, "signum", signal.SIGINT)))
            return
        self.previous(unraisable)

    def resend(self, signum: int) -> None:
        """Send ``signum`` again to the main thread, from a helper thread (module docstring).

        Also for a signal handler that finds itself running inside :meth:`hook`
        (:meth:`inside_hook`), where raising is as useless as in the callback."""
        self.resent = signum
        done = _thread.allocate_lock()
        done.acquire()
        self._in_flight.append(done)
        try:
            _thread.start_new_thread(self._send, (signum, done))
        except RuntimeError:    # no thread to be had: main() reports it when the work ends
            done.release()

    def _send(self, signum: int, done: Any) -> None:
        try:
            if hasattr(signal, "pthread_kill"):
                signal.pthread_kill(self.main_ident, signum)
            else:               # no POSIX threads (Windows): the mask question does not arise
                _thread.interrupt_main(signum)
        finally:
            done.release()

    def inside_hook(self, frame: FrameType | None) -> bool:
        """Whether ``frame`` (a signal handler's) is :meth:`hook` or runs below it.

        Parameters
        ----------
        frame : frame or None
            The frame a signal handler was called in.

        Returns
        -------
        bool
            True: an exception raised there would be swallowed with a traceback printed.
        """
        code = InterruptRelay.hook.__code__
        while frame is not None:
            if frame.f_code is code:
                return True
            frame = frame.f_back
        return False

    def settle(self) -> None:
        """Wait until every signal :meth:`resend` started is sent, so that none arrives once
        ``main()`` has given the handlers back (it would interrupt its caller)."""
        while self._in_flight:
            self._in_flight.pop().acquire()
