"""Argument parsing the ``concord`` sub-commands share: one-line errors
(:class:`mission.command_line.OneLineParser`) and the value types of their common flags."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from gcs.launcher import FREE
from mission.wire.vehicle_args import parse_pace


def number_in(text: str, low: float, high: float, *, above_low: bool = False) -> float:
    """``text`` as a number in [low, high] (above ``low`` with ``above_low``), for a flag's
    type; ArgumentTypeError (NaN and junk included) saying the range otherwise."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not ((low < value if above_low else low <= value) and value <= high):
        expected = f"above {low:g} and at most {high:g}" if above_low else f"from {low:g} to {high:g}"
        raise argparse.ArgumentTypeError(f"expected a number {expected}, got {text!r}")
    return value


def speedup_arg(text: str) -> float:
    """A positive, finite speed-up factor for --speedup (at most 1000)."""
    return number_in(text, 0.0, 1000.0, above_low=True)


def pace_arg(text: str) -> float | None:
    """A fleet's pace for --speedup: ``max`` (None) or a speedup above 0 and at most 1000."""
    try:
        return parse_pace(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def port_choice_arg(text: str) -> int | str:
    """A UDP port number or ``free`` for --gcs-port / --api-ports."""
    if text == FREE:
        return FREE
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 0 < value < 65536:
        raise argparse.ArgumentTypeError(f"expected a UDP port (1 to 65535) or {FREE!r}, got {text!r}")
    return value


def add_signing_switch(parser: argparse.ArgumentParser) -> None:
    """``--no-signing``, for the commands that sign a fleet of their own with a fresh key by default."""
    parser.add_argument("--no-signing", action="store_true",
                        help="sign nothing (said on stderr); by default every run has a fresh MAVLink 2 key "
                        "unless --signing-key names one")


AUTO, EACH = "auto", "each"  #: --hosts: HOSTS_PER_CORE hosts per CPU core; one process per vehicle
#: auto's hosts per core: in lockstep every host waits at each boundary for the slowest; with
#: one per core a core idles while its host waits (at 200 vehicles 2.8-2.9x, 170 % of 2 cores
#: busy), with four per core the hosts share the cores' caches (2.6-2.8x); two per core gave
#: 3.3-3.5x (tests/bench/bench_hosts.py, the fleets of 50, 200 and 1000 run in turn)
HOSTS_PER_CORE = 2


def whole_number_in(low: int, high: int) -> Callable[[str], int]:
    """A flag's type: a whole number from ``low`` to ``high`` (else argparse's one-line error)."""

    def whole_number(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = low - 1
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected a whole number from {low} to {high}, got {text!r}")
        return value

    return whole_number


def counting_number(text: str) -> int | None:
    """``text`` as a whole number from 1, or None if it is not one (for a flag's type)."""
    try:
        value = int(text)
    except ValueError:
        return None
    return value if value >= 1 else None


def hosts_arg(text: str) -> int | str:
    """``--hosts``: ``auto``, ``each`` or a number of processes from 1."""
    word = text.strip()
    if word in (AUTO, EACH):
        return word
    value = counting_number(word)
    if value is None:
        raise argparse.ArgumentTypeError(f"expected 'auto', 'each' or a number of processes from 1, got {text!r}")
    return value


def add_hosts_option(parser: argparse.ArgumentParser) -> None:
    """``--hosts K|auto|each`` (default auto) and ``--scheduler ADDRESS``, for the commands
    that start a fleet."""
    parser.add_argument("--hosts", type=hosts_arg, default=AUTO, metavar="K|auto|each",
                        help="run the vehicles in K processes, each vehicle still its own MAVLink system with its "
                        f"own ports (default auto: {HOSTS_PER_CORE} per CPU core, or one per worker thread with "
                        "--scheduler; each: one process per vehicle)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="place the vehicles' processes on the workers of the running Dask cluster whose "
                        "scheduler is at ADDRESS (tcp://HOST:PORT), the world and the ground station here")


def host_count(hosts: int | str, n: int, scheduler: str | None = None) -> int | None:
    """How many processes a fleet of ``n`` runs in for ``--hosts`` (:class:`gcs.launcher.Fleet`'s
    ``hosts``); None for one per vehicle: ``each``, K at least ``n``, or ``auto`` when the
    vehicles are a command of one's own (``CONCORD_SITL_COMMAND``), which a host cannot run.
    On a cluster (``scheduler``) every vehicle is in a host: None for ``auto`` is one on each
    worker thread."""
    import os

    from gcs.launcher import COMMAND_ENV

    if scheduler:
        return None if hosts == AUTO else n if hosts == EACH else min(int(hosts), n)
    if hosts == EACH or (hosts == AUTO and os.environ.get(COMMAND_ENV, "").strip()):
        return None
    k = HOSTS_PER_CORE * (os.cpu_count() or 1) if hosts == AUTO else int(hosts)
    return k if k < n else None
