"""The numbers a mission or sweep file takes, each with its unit and the range it must lie in.

One table for every reader: the mission file's parser (:mod:`mission.files.missionfile`) checks each
number against its :class:`Bound`, a sweep checks the values its axes give a path
(:func:`bound_for_path`), and docs/missions.md lists the same table (a test compares them).
A protocol's parameters carry their own bounds (:mod:`mission.protocols.parts`), listed by
``concord mission protocols`` and docs/protocols.md.
The ranges are physical where physics gives one — no period shorter than the robots' control
tick, no wheel speed past the Qbot's — and otherwise wide limits of our choosing that refuse
a typo (``1e308``) with its field before it overflows a simulation.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mission.wire.networks import MAX_AGENT_ID

if TYPE_CHECKING:
    from mission.protocols.base import Protocol

MAX_TIME_S = 3600.0  #: an hour of mission time (the thesis's experiments last at most two minutes)
MAX_COORDINATE_M = 1000.0  #: an arena 2 km across
#: the robots' control tick and the world's contact step: a period shorter than this cannot be honoured
MIN_PERIOD_S = 0.02
MAX_SEED = 2**63 - 1


@dataclass(frozen=True)
class Bound:
    """The range ``[low, high]`` (``low_open``/``high_open``: the end itself excluded) of a
    number in ``unit``; ``integer``: a whole number; ``why``: where the range comes from."""

    low: float
    high: float
    unit: str = ""
    low_open: bool = False
    high_open: bool = False
    integer: bool = False
    why: str = ""

    def holds(self, value: float) -> bool:
        """Whether ``value`` (a finite number) lies in the range."""
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def problem(self, value: float) -> str | None:
        """Why ``value`` is out of the range (one phrase), or None when it is in it."""
        if not math.isfinite(value):
            return f"expected a finite number, got {value!r}"
        if self.holds(value):
            return None
        return f"must be within {self.text()}, got {_short(value)}"

    def text(self) -> str:
        """The range as docs and messages write it: ``[0.02, 3600] s``, ``(0, 1)``."""
        left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
        unit = f" {self.unit}" if self.unit else ""
        return f"{left}{_number(self.low)}, {_number(self.high)}{right}{unit}"


def _number(value: float) -> str:
    if value == MAX_SEED:
        return "2⁶³ − 1"
    if float(value).is_integer():
        return str(int(value)) if abs(value) <= 1e6 else f"{value:.0e}".replace("e+", "e")
    return f"{value:g}"


def _short(value: float) -> str:
    text = repr(value)
    return text if len(text) <= 24 else text[:23] + "…"


PERIOD = Bound(MIN_PERIOD_S, MAX_TIME_S, "s", why="no shorter than the robots' 20 ms control tick, at most an hour")
ROTATE_SPEED = Bound(0.01, 0.5, "m/s", why="the Qbot's wheel limit; below 1 cm/s a quarter turn takes 13 s")
GAIN = Bound(0.0, 1e6, low_open=True, why="positive; the theorems' bounds are far below 10⁶")
COORDINATE = Bound(-MAX_COORDINATE_M, MAX_COORDINATE_M, "m", why="an arena 2 km across")

#: every number a mission file takes, by its place in the file (``[]``: any entry of an array)
MISSION: dict[str, Bound] = {
    "duration_s": Bound(0.0, MAX_TIME_S, "s", low_open=True, why="at most an hour"),
    "seed": Bound(0, MAX_SEED, integer=True, why="a 64-bit seed"),
    "tolerance_m": Bound(0.0, MAX_COORDINATE_M, "m", low_open=True, why="the arena's size"),
    "network.loss_probability": Bound(0.0, 1.0, high_open=True, why="a probability below 1"),
    # a fleet of 250 or fewer uses them as MAVLink system ids (mission.wire.networks)
    "agents[].id": Bound(1, MAX_AGENT_ID, integer=True, why="an agent's id"),
    "agents[].x": COORDINATE,
    "agents[].y": COORDINATE,
    "agents[].heading_deg": Bound(-360.0, 360.0, "°", why="one turn either way"),
    "agents[].start_s": Bound(0.0, MAX_TIME_S, "s", why="an asynchronous protocol's, before its check period"),
    "agents[].payload_kg": Bound(0.0, 1.0, "kg", why="what a Qball-X4 lifts beside itself"),
    "agents[].payload_offset_m[]": Bound(-0.5, 0.5, "m", why="on the frame, from its centre"),
    "topology.switch_every": Bound(1, 1_000_000, integer=True, why="samples a graph holds for"),
    "topology.graphs[].edges[].weight": Bound(0.0, 1000.0, low_open=True, why="a_ij, positive"),
    "topology.transition[][]": Bound(0.0, 1.0, why="a probability (rows sum to 1)"),
}

#: every number a sweep file takes, by its place in the file (``*``: any dotted path)
SWEEP: dict[str, Bound] = {
    "seed": Bound(0, MAX_SEED, integer=True, why="a 64-bit seed"),
    "repeat": Bound(1, 10_000, integer=True, why="seeds of every point"),
    "axes.*.num": Bound(1, 10_000, integer=True, why="values of one axis"),
    "axes.*.start": Bound(-1e12, 1e12, why="finite; each value is then the mission's field's to check"),
    "axes.*.stop": Bound(-1e12, 1e12, why="finite; each value is then the mission's field's to check"),
    "random.count": Bound(1, 10_000, integer=True, why="draws"),
    "random.*.uniform[]": Bound(-1e12, 1e12, why="finite"),
    "random.*.normal[]": Bound(-1e12, 1e12, why="finite (the deviation positive)"),
}

def mission_key(field: str) -> str:
    """A mission field's key in :data:`MISSION`: ``agents[2].x`` → ``agents[].x``."""
    return re.sub(r"\[\d+\]", "[]", field)


def bound_for_path(path: str, protocol: Protocol | None = None) -> Bound | None:
    """The bound of the mission field a sweep's dotted path sets (``"agents.3.x"``,
    ``"topology.graphs.0.edges.1.2"``, a parameter of ``protocol``'s table such as
    ``"event.sigma"`` or ``"formation.offsets.2.0"``), or None for a path that is not a number's."""
    parts = path.split(".")
    if protocol is not None and parts[0] == protocol.table and len(parts) > 1:
        parameter = protocol.parameters().get(parts[1])
        return parameter.bound if parameter is not None else None
    key = ""
    for n, part in enumerate(parts):
        if part.isdigit():
            if key.endswith("edges[]") and n == len(parts) - 1:
                key += ".weight" if part == "2" else ".ends"
            else:
                key += "[]"
        else:
            key += ("." if key else "") + part
    return MISSION.get(key)
