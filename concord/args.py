"""Argument parsing the ``concord`` sub-commands share: one-line errors
(:class:`mission.command_line.OneLineParser`) and the value types of their common flags."""

from __future__ import annotations

import argparse
import math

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
