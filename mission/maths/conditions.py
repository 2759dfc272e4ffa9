"""Convergence conditions as checkers that show their numbers.

Each checker returns a :class:`Condition`: where it comes from, what it asks, the
numbers behind the verdict, and the verdict. :func:`check_mission` asks the mission's
protocol for every condition it rests on (:meth:`mission.protocols.base.Protocol.conditions`);
the checkers here are those about graphs alone, which several protocols share.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from mission.files.missionfile import Mission
from mission.maths.graphs import Graph
from mission.maths.schedules import TopologySchedule

if TYPE_CHECKING:
    from mission.command_line import Record


@dataclass(frozen=True)
class Condition:
    """One condition, its verdict and the numbers behind it."""

    source: str  #: where in the thesis, e.g. "Theorem 4.1 (4.11)"
    statement: str  #: what it asks, in words
    holds: bool
    detail: str  #: the numbers, for a person
    numbers: Record = field(default_factory=dict)

    def line(self) -> str:
        """One line: mark, source, statement and numbers."""
        return f"{'✓' if self.holds else '✗'} {self.source}: {self.statement} — {self.detail}"

    def as_dict(self) -> Record:
        """A JSON-ready form."""
        return {
            "source": self.source,
            "statement": self.statement,
            "holds": self.holds,
            "detail": self.detail,
            "numbers": self.numbers,
        }


def possible_graphs(schedule: TopologySchedule) -> list[tuple[int, Graph]]:
    """Every graph the schedule can put in force, with its index."""
    return [(i, schedule.graphs[i]) for i in schedule.possible_indices()]


def spanning_tree_always(schedule: TopologySchedule, source: str) -> Condition:
    """Every graph the schedule can put in force has a directed spanning tree."""
    roots = {i: g.spanning_tree_root() for i, g in possible_graphs(schedule)}
    missing = [i for i, r in roots.items() if r is None]
    detail = ", ".join(f"G{i}: {'none' if r is None else f'root {r}'}" for i, r in roots.items())
    return Condition(
        source,
        "a directed spanning tree at every sampling instant",
        not missing,
        detail,
        {"roots": {str(i): r for i, r in roots.items()}, "without_tree": missing},
    )


def undirected_connected(schedule: TopologySchedule, source: str) -> Condition:
    """The communication graph is one fixed graph, undirected and connected."""
    graphs = possible_graphs(schedule)
    undirected = all(g.is_undirected() for _, g in graphs)
    connected = all(g.is_connected() for _, g in graphs)
    fixed = len({g for _, g in graphs}) == 1
    detail = f"undirected: {'yes' if undirected else 'no'}, connected: {'yes' if connected else 'no'}"
    if undirected:
        detail += ", λ2 = " + ", ".join(f"{g.lambda_2():.4g}" for _, g in graphs)
    if not fixed:
        detail += "; the theorem is for one fixed graph"
    return Condition(
        source,
        "the graph is undirected and connected",
        undirected and connected and fixed,
        detail,
        {"undirected": undirected, "connected": connected, "fixed": fixed},
    )


def check_mission(mission: Mission) -> list[Condition]:
    """Every condition the mission's protocol needs, in the order its theory states them."""
    return mission.protocol.conditions(mission)
