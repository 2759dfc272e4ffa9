"""What a MAV_CMD's parameters may be: one rule per parameter, checked before any handler acts.

A command's rules are a row of a table kept with its handler (:data:`sitl.autopilot_commands.COMMANDS`,
the face's own commands, and the mission items of :mod:`sitl.missionplan`): a dict from
the parameter's index (1–7, as the MAVLink spec numbers them) to an :class:`Arg`.
A parameter the command does not take (:func:`unused`: one the spec leaves "Empty" or
"Reserved", or one PX4 does not take although the spec defines it, :data:`NOT_TAKEN`)
must be 0 or NaN, as PX4 checks its masks of supported parameters; any other parameter
without a rule is taken and ignored. :func:`argument_problem` gives the first parameter
that breaks its rule and why; the caller refuses the command with MAV_RESULT_DENIED (the
spec's "supported, but one or more parameter values are invalid") and nothing moves.

NaN: the MAV_CMD enum says NaN may mark an optional parameter left at its default
("the component's current yaw or latitude"), and MAVSDK leaves every parameter it does not
set at NaN. An :class:`Arg` with ``nan`` (the text saying what NaN means) takes it; one
without refuses it, because the parameter is what the command is about (a mode, an
interval, the position DO_SET_HOME is asked to go to). Checks that depend on the
vehicle's state (the fence, being airborne) stay with the handlers.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from mission.dialect import concord as mavlink


@dataclass(frozen=True)
class Arg:
    """The values one command parameter may take.

    ``low``/``high`` bound it (inclusive unless ``open_low``); ``integral`` asks for a
    whole number; ``choices``, when given, are the only values; ``special`` are values
    outside the bounds with a meaning of their own (-1: "no change"); ``nan`` says what
    NaN means, if it may be NaN at all; ``when`` = (index, value) applies the rule only
    when that other parameter has that value (DO_SET_HOME's position, needed only when
    "use current" is 0).
    """

    label: str
    low: float = -math.inf
    high: float = math.inf
    integral: bool = False
    choices: tuple[float, ...] = ()
    special: tuple[float, ...] = ()
    nan: str | None = None
    open_low: bool = False
    when: tuple[int, float] | None = None

    def problem(self, value: float) -> str | None:
        """Why ``value`` is not allowed, or None."""
        if math.isnan(value):
            return None if self.nan is not None else f"{self.label} must be given (not NaN)"
        if value in self.special:
            return None
        if self.choices:
            if value in self.choices:
                return None
            return f"{self.label} {value:g} is not one of {', '.join(f'{c:g}' for c in self.choices)}"
        if math.isinf(value):
            return f"{self.label} must be finite"
        if self.integral and value != int(value):
            return f"{self.label} {value:g} is not a whole number"
        if value < self.low or (self.open_low and value == self.low) or value > self.high:
            low = "(" if self.open_low else "["
            return f"{self.label} {value:g} is outside {low}{self.low:g}, {self.high:g}]"
        return None


Rules = Mapping[int, Arg]  #: parameter index (1–7) → its rule


#: Parameters PX4 does not take although the spec defines them (its masks of supported
#: parameters): command → index → what it would have been
NOT_TAKEN: dict[int, dict[int, str]] = {
    mavlink.MAV_CMD_NAV_WAYPOINT: {3: "a pass radius (a multicopter flies through its waypoints)"},
}
_EMPTY = re.compile(r"(Empty|Reserved)\b")


@functools.cache
def unused(command: int) -> frozenset[int]:
    """The parameters (1–7) of ``command`` that must be 0 or NaN: those the MAVLink spec
    leaves empty or reserved, and those of :data:`NOT_TAKEN`."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    spec = entry.param if entry is not None else {}
    empty = {n for n, text in spec.items() if text and _EMPTY.match(text.strip())}
    return frozenset(empty | set(NOT_TAKEN.get(command, {})))


def first_problem(rules: Rules, params: Sequence[float], command: int | None = None,
                  unused_in: Sequence[int] = range(1, 8)) -> tuple[int, str] | None:
    """The first of ``params`` (param1..param7) that breaks its rule or, for ``command``,
    is one of ``unused_in`` it does not take (:func:`unused`) and is not 0 or NaN (a
    COMMAND_INT's or item's x, y, z in a frame with positions are the frame's, not unused).
    Its index and why, or None."""
    for index in sorted(rules):
        arg = rules[index]
        if arg.when is not None and params[arg.when[0] - 1] != arg.when[1]:
            continue
        problem = arg.problem(params[index - 1])
        if problem is not None:
            return index, problem
    if command is not None:
        for index in sorted(unused(command) - set(rules)):
            value = params[index - 1]
            if index in unused_in and not (math.isnan(value) or value == 0):
                what = NOT_TAKEN.get(command, {}).get(index, "a parameter the command does not have")
                return index, f"param{index} {value:g} is {what}: it must be 0 or NaN"
    return None


def positional(frame: int, is_int: bool) -> bool:
    """Whether a COMMAND_INT's or a mission item's x, y, z are a position in ``frame``
    (anything but MAV_FRAME_MISSION), not parameters 5–7."""
    return is_int and frame != mavlink.MAV_FRAME_MISSION


def argument_problem(rules: Rules, params: Sequence[float], command: int | None = None,
                     frame: int = mavlink.MAV_FRAME_MISSION, is_int: bool = False) -> str | None:
    """:func:`first_problem`'s text for a STATUSTEXT, or None when every parameter is allowed."""
    found = first_problem(rules, params, command, range(1, 5) if positional(frame, is_int) else range(1, 8))
    return None if found is None else found[1]


def mavlink_id(label: str) -> Arg:
    """A message id parameter (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE): 24 bits, whole."""
    return Arg(label, 0, 2**24 - 1, integral=True)


LATITUDE = Arg("latitude", -90.0, 90.0, nan="the present position")
LONGITUDE = Arg("longitude", -180.0, 180.0, nan="the present position")
ALTITUDE = Arg("altitude", nan="the present altitude")
