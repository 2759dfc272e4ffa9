"""A process's life around its main object (the vehicles' :class:`sitl.host.VehicleHost`,
the world's :class:`sitl.world.World`): built, its ready line, run until a signal or its
parent's death, closed, its summary; and the one-line prints that survive a lost stdout."""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from typing import Protocol

from mission.wire.vehicle_args import ask_for_death_signal


def say(line: str) -> None:
    """Print one line and flush it; nothing if stdout has gone (with the launcher)."""
    try:
        print(line, flush=True)
    except (OSError, ValueError):
        pass


class Served(Protocol):
    """What :func:`serve` runs: a process's main object (its ``counts_lines(prog)``, the
    lines of what it refused, :func:`mission.wire.vehicle_args.counts_line`, are optional)."""

    def ready_line(self) -> str:
        """The line (a host's: lines) printed once it is ready (a launcher waits for the word ``ready``)."""

    def run(self) -> None:
        """Its main loop, until :meth:`stop`."""

    def stop(self, reason: str) -> None:
        """Ask the loop to end (from a signal handler)."""

    def close(self) -> None:
        """Release its sockets (and files)."""

    def summary(self) -> str:
        """The line printed at exit."""


def serve(build: Callable[[], Served], prog: str, refused: tuple[type[Exception], ...]) -> int:
    """Run a process's main object (a :class:`sitl.host.VehicleHost`, a :class:`sitl.world.World`): ask
    for SIGTERM when the parent dies, stop it on SIGINT, SIGTERM or SIGHUP (also one that
    comes while it is being built), print its ready line, run it, close it and print its
    summary; exit status 0, or 2 with one line on stderr when ``build`` raises one of
    ``refused``. The object has ``ready_line()``, ``run()``, ``stop(reason)``, ``close()``
    and ``summary()``."""
    ask_for_death_signal()
    early: list[str] = []  # a signal while it is being built (imports take a second)
    built: Served | None = None

    def on_signal(signum: int, frame: object) -> None:
        name = signal.Signals(signum).name
        built.stop(name) if built is not None else early.append(name)

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, on_signal)
    try:
        built = build()
    except refused as error:
        print(f"{prog}: error: {error}", file=sys.stderr, flush=True)
        return 2
    if early:
        built.stop(early[0])
    try:
        say(built.ready_line())
        built.run()
    finally:
        built.close()
    say(built.summary())
    for line in getattr(built, "counts_lines", lambda prog: [])(prog):
        say(line)
    return 0
