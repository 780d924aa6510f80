"""Stopping on SIGINT, SIGTERM and SIGHUP the way ``ros2 launch`` and a terminal send them.

The first signal asks the program to stop (``received`` is set; the loop that spins sees it
within one ``spin_once`` timeout); from then on, and during the teardown that follows (closing a
recording, destroying nodes), further signals are ignored: ``ros2 launch`` forwards SIGINT on top
of the one the process group already got, and a second signal must not interrupt ``destroy_node``
or a recording's summary with a KeyboardInterrupt traceback.  The previous handlers are put back
when the ``with`` block ends if no signal came; a process's main calls :func:`ignore_stop_signals`
last, so that a signal in its final milliseconds cannot kill it after a clean exit.
"""

from __future__ import annotations

import signal
import threading

STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))


def ignore_stop_signals() -> None:
    """For a process about to exit: ignore further stop signals.

    Python resets a handler it installed to the default action when the interpreter finalizes, so
    a signal arriving in the last milliseconds (the second SIGINT of ``ros2 launch``) would kill
    the process (exit -2) after it finished cleanly; an ignored signal stays ignored.
    """
    if threading.current_thread() is not threading.main_thread():
        return
    quiet = lambda signum, frame: None  # noqa: E731 - a signal already on its way is handled, not raised
    for sig in STOP_SIGNALS:
        signal.signal(sig, quiet)
    try:
        for sig in STOP_SIGNALS:  # SIG_IGN: the kernel drops them, in every thread, through finalization
            signal.signal(sig, signal.SIG_IGN)
        signal.getsignal(STOP_SIGNALS[0])  # one more call: a signal that tripped just before is seen here
    except OSError:  # "Signal N ignored due to race condition": it was ignored, as wanted
        pass


class StopSignals:
    """``with StopSignals() as stop: while not stop.received: ...``; ``stop.signal_number`` says which."""

    def __init__(self, on_stop=None):
        self._on_stop = on_stop
        self._previous: dict = {}
        self.received = False
        self._ignoring = False
        self.signal_number: int | None = None

    def _handle(self, signum, frame) -> None:
        if self.received or self._ignoring:
            return  # a second signal while stopping: ignored (this handler stays until the process exits)
        self.received = True
        self.signal_number = signum
        if self._on_stop is not None:
            self._on_stop()

    @property
    def exit_status(self) -> int:
        """128 + the signal number (130 for SIGINT, 143 for SIGTERM), as a shell reports it."""
        return 128 + (self.signal_number or signal.SIGINT)

    @property
    def name(self) -> str:
        return signal.Signals(self.signal_number).name if self.signal_number else ""

    def teardown(self) -> None:
        """From now on every stop signal is ignored (the handler stays installed and returns at once;
        switching to SIG_IGN here would race with a signal already on its way)."""
        self._ignoring = True

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():  # only the main thread may set handlers
            self._previous = {sig: signal.signal(sig, self._handle) for sig in STOP_SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        """Put the previous handlers back, unless a stop signal came: then the program is stopping,
        and the ignoring handler stays (see :func:`ignore_stop_signals` for the process's exit)."""
        if self.signal_number is None:
            for sig, handler in self._previous.items():
                if handler is not None:  # None: a handler set outside Python, which cannot be put back
                    signal.signal(sig, handler)
        self._previous = {}
