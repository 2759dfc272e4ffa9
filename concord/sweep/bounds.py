"""The theorem's bound along a sweep's axis, where the protocol's theory states it in closed form.

The protocol says (:meth:`mission.protocols.base.Protocol.theorem_line`) for a parameter
of its own table: the thesis's rendezvous with triggers draws (4.11)'s σ or h, its
first-order sampling Lemma 3.1's β. Elsewhere there is no closed form to draw, and a
figure outlines the grid points where the conditions' verdict holds instead.
"""

from __future__ import annotations

import copy

from mission.command_line import Record
from mission.files.missionfile import Mission, MissionError, mission_from_data
from mission.files.sweepfile import Sweep, set_path


def theorem_line(mission: Mission, path: str) -> tuple[float, str] | None:
    """Where ``mission``'s closed-form condition turns along ``path`` and the line's name, or ``None``."""
    protocol = mission.protocol
    table, _, parameter = path.partition(".")
    if table != protocol.table or parameter not in protocol.parameters():
        return None
    return protocol.theorem_line(mission, parameter)


def bound_along(mission: Mission, path: str) -> float | None:
    """The value of ``path`` at which ``mission``'s closed-form condition turns, or ``None``."""
    line = theorem_line(mission, path)
    return None if line is None else line[0]


def has_closed_form(sweep: Sweep, path: str) -> bool:
    """Whether :func:`bound_along` knows a bound for ``path`` in this sweep's mission."""
    return bound_along(sweep.base, path) is not None


def line_name(sweep: Sweep, path: str) -> str:
    """What the theorem's line along ``path`` is, for a legend ("(4.11): 2h + 3σ/2 = 1/λ_N")."""
    line = theorem_line(sweep.base, path)
    return line[1] if line is not None else path


def bound_at(sweep: Sweep, values: Record, path: str) -> float | None:
    """:func:`bound_along` ``path`` for the sweep's mission with ``values`` (dotted path →
    value) set; ``None`` where there is no closed form or the values make it invalid."""
    data = copy.deepcopy(sweep.mission_data)
    for name, value in values.items():
        if name != path:
            set_path(data, name, value)
    try:
        mission = mission_from_data(data, sweep.mission_source)
    except MissionError:
        return None
    return bound_along(mission, path)
