"""The ``concord`` command's entry point, kept apart from everything it runs.

Importing the commands takes a second (numpy, scipy, Textual): a Ctrl-C in that second,
or at any instant before a command has its own signal handling, is the user's to give,
and ends the command with one line and exit status 130 (128 + SIGINT), never a traceback.
(An interrupt that falls inside a compiled module's start-up, such as scipy's, makes CPython
end the process by SIGINT itself after the line, which a shell reports as 130 all the same.)

An interrupt raised where Python can only report an exception, not pass it on (a weakref
callback of the import machinery, a ``__del__``), would be lost and the run would go on:
:class:`EarlyInterrupts` notes it as well, the note is looked at once the commands are
imported, and a command's own handling takes it over
(:func:`gcs.session.signals.handling_signals`). Python's report of such a lost interrupt
("Exception ignored in ...", with a traceback) is left out (:func:`quiet_lost_interrupts`).
"""

from __future__ import annotations

import signal
import sys
from types import FrameType

INTERRUPTED = 130  #: 128 + SIGINT, as a shell reports a command stopped by Ctrl-C


class EarlyInterrupts:
    """The SIGINT handler until a command has its own: raise KeyboardInterrupt, and note it."""

    def __init__(self) -> None:
        self.pending = False  #: an interrupt came; a handler that takes over handles it

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.pending = True
        raise KeyboardInterrupt


def quiet_lost_interrupts(unraisable: sys.UnraisableHookArgs) -> None:
    """``sys.unraisablehook``: a KeyboardInterrupt Python could not pass on is not reported
    (the handler that raised it noted it); anything else is, as Python would."""
    if unraisable.exc_type is not KeyboardInterrupt:
        sys.__unraisablehook__(unraisable)


def main() -> int:
    """Run ``concord`` (:func:`concord.cli.main`); 130 after a Ctrl-C it did not handle itself."""
    early = EarlyInterrupts()
    sys.unraisablehook = quiet_lost_interrupts
    try:
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not SIG_IGN (``nohup``, ``&``)
            signal.signal(signal.SIGINT, early)
        from concord.cli import main as run

        if early.pending:  # raised inside the import where it could not stop it
            raise KeyboardInterrupt
        return run()
    except KeyboardInterrupt:
        try:
            sys.stderr.write("concord: interrupted\n")
            sys.stderr.flush()
        except (OSError, ValueError):
            pass
        return INTERRUPTED
