"""The rounds of a synchronous mission, in one place.

The ideal agents (:mod:`mission.maths.ideal`), the batched fleet (:mod:`sitl.batched`) and the
ground station's coordinator (:mod:`gcs.coordinator`) all take them from here, so the
same mission picks the same G(t_k) and has its protocol draw the same periods and common
values (:meth:`mission.protocols.base.SynchronousProtocol.tick`) whichever of them runs it.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np

from mission.files.missionfile import Mission
from mission.maths.graphs import Graph
from mission.protocols.parts import Tick

if TYPE_CHECKING:
    from mission.command_line import Record
    from mission.protocols.base import SynchronousProtocol

#: a protocol's draws come from a generator seeded ``[seed, SAMPLING_STREAM]`` (the network's by ``seed``)
SAMPLING_STREAM = 3


@dataclass(frozen=True)
class Round:
    """One sampling instant t_k of a synchronous protocol and what holds until t_{k+1}."""

    k: int
    t_s: float  #: t_k, mission seconds
    graph_index: int  #: which of the mission's graphs G(t_k) is
    full_graph: Graph  #: G(t_k) as the schedule has it
    graph: Graph  #: G(t_k) among the agents taking part
    tick: Tick  #: the protocol's period and common values

    @property
    def period_s(self) -> float:
        """t_{k+1} − t_k."""
        return self.tick.period_s

    def record(self, ids: Sequence[int] = (), positions: np.ndarray | None = None,
               velocities: np.ndarray | None = None) -> Record:
        """The round as its runs record it: k, t_k, the period, the graph's index, the common
        values, the protocol's own record (m_k, β_k, ...) and, given the agents ``ids``
        sampled, their states at t_k (``positions`` and ``velocities``, (N, 2), keyed by
        id): what :mod:`mission.maths.agreement` judges."""
        out: Record = {"k": self.k, "t_s": self.t_s, "period_s": self.period_s, "graph": self.graph_index,
                               **self.tick.record, "common": [float(c) for c in self.tick.common]}
        if positions is not None:
            out["agents"] = [int(i) for i in ids]
            out["positions"] = {str(i): [float(c) for c in p] for i, p in zip(ids, positions)}
        if velocities is not None:
            out["velocities"] = {str(i): [float(c) for c in p] for i, p in zip(ids, velocities)}
        return out


class Rounds:
    """The rounds of a synchronous mission, one :meth:`next` per t_k: G(t_k) is the
    schedule's graph for k (:meth:`mission.files.missionfile.Mission.schedule`) among the agents
    taking part, and the period and common values are the protocol's tick over it, drawn
    from a generator of its own seeded ``[seed, SAMPLING_STREAM]`` (so the graphs do not
    change the draws)."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.protocol = cast("SynchronousProtocol", mission.protocol)  # a synchronous mission's
        self.schedule = mission.schedule()
        self._rng = np.random.default_rng([mission.seed, SAMPLING_STREAM])
        self._previous: Tick | None = None
        self.k = -1  #: the last round's k

    def next(self, t_s: float, among: Collection[int] | None = None) -> Round:
        """Round k + 1, at t_k = ``t_s``, over the agents ``among`` (None: all of them)."""
        self.k += 1
        index = self.schedule.index(self.k)
        full = self.schedule.graphs[index]
        gone = [] if among is None else [i for i in full.ids if i not in among]
        graph = full.without(gone) if gone else full
        tick = self.protocol.tick(self.k, graph, self._rng, self._previous)
        if len(tick.common) != len(self.protocol.common):
            raise ValueError(f"protocol {self.protocol.name}: a tick of {len(tick.common)} common values, "
                             f"where it declares {len(self.protocol.common)} ({', '.join(self.protocol.common)})")
        self._previous = tick
        return Round(self.k, t_s, index, full, graph, tick)


def agent_parameters(mission: Mission, ids: Sequence[int] | None = None) -> np.ndarray:
    """Every agent's p_i (:meth:`~mission.protocols.base.Protocol.agent_parameters`), one row
    each, for the agents ``ids`` (None: all, in ``[[agents]]`` order): (N, P)."""
    order = {a.id: n for n, a in enumerate(mission.agents)}
    rows = [mission.protocol.agent_parameters(mission, order[i]) for i in (mission.ids if ids is None else ids)]
    width = max((len(r) for r in rows), default=0)
    return np.array(rows, dtype=float).reshape(len(rows), width)
