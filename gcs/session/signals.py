"""Signals and stopping: SIGINT, SIGTERM and SIGHUP (the terminal closed) stop a run, but
never interrupt the stopping of its processes; a second one while its folder is written
skips the rest of the writing."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Callable, Iterator
from types import FrameType

#: what stops a run (SIGHUP: the terminal closed)
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))


@contextlib.contextmanager
def handling_signals(handler: Callable[[int, FrameType | None], None], signals: tuple[int, ...] = STOP_SIGNALS):
    """Within the block, ``handler`` handles each of ``signals``; then they are as before.
    A signal ignored when the block is entered (SIGHUP under nohup) stays ignored, and off
    the main thread (a test's thread) nothing changes. A stop that came before the block to
    a handler that only noted it (one whose ``pending`` is true, such as the ``concord``
    command's own until a command takes over) is ``handler``'s at once."""
    previous = {}
    try:
        for s in signals:
            if signal.getsignal(s) is not signal.SIG_IGN:
                previous[s] = signal.signal(s, handler)
    except ValueError:  # not the main thread
        pass
    try:
        if any(getattr(old, "pending", False) for old in previous.values()):
            handler(signal.SIGINT, None)
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)


class StopSignals:
    """What a session does with a stop signal (see the module docstring)."""

    def __init__(self) -> None:
        self.seen = 0  #: stop signals received
        self._stopping = False  #: the processes are being stopped
        self._stopped = False  #: they have been

    def handle(self, signum: int, frame: FrameType | None) -> None:
        """A signal handler: stop the run (KeyboardInterrupt), but not while the processes
        are being stopped; after that, every signal interrupts (the writing of the folder)."""
        self.seen += 1
        if self._stopping:
            return
        if self.seen == 1 or self._stopped:
            raise KeyboardInterrupt

    def check(self, taken: bool) -> None:
        """Raise again a stop that the run has not ``taken``: a handler's KeyboardInterrupt
        raised where Python could only report it (a weakref callback, a ``__del__``) is lost."""
        if self.seen and not taken and not self._stopping:
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def stopping_processes(self) -> Iterator[None]:
        """Within the block the processes are being stopped: a signal is counted, not raised."""
        self._stopping = True
        try:
            yield
        finally:
            self._stopping = False
            self._stopped = True
