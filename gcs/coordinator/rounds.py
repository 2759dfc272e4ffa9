"""A synchronous protocol's sampling clock, which the coordinator owns.

At each t_k it takes every present vehicle's position (and velocity, where the protocol
exchanges it) from the fleet model, takes round k — G(t_k), its period and the common
values over the vehicles present — from :class:`mission.maths.rounds.Rounds`, as
:mod:`sitl.batched` and :mod:`mission.maths.ideal` do, turns the samples into the exchanged
states z_i (:meth:`~mission.protocols.base.SynchronousProtocol.exchange`) and sends each
vehicle a ROUND (k, t_k, t_{k+1}, the common values, |N_i(t_k)|, the graph's index), its
OWN z_i and one NEIGHBOUR per neighbour j ∈ N_i(t_k) with a_ij(t_k) and z_j(t_k), all
CONCORD_STATE_VECTOR. If the clock fell a whole period behind (a stalled ground station)
it starts again from the present.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from gcs.coordinator.common import EPS_S, Agent, Link, Log
from gcs.coordinator.graphs import GraphState
from gcs.coordinator.recordlog import RecordLog
from gcs.coordinator.view import FleetView
from mission.command_line import Record
from mission.dialect.consensus import NEIGHBOUR, OWN, ROUND, StateVector
from mission.files.missionfile import Mission
from mission.maths.rounds import Rounds, agent_parameters
from mission.protocols import protocol_id
from mission.protocols.base import SynchronousProtocol


class SampledRounds:
    """The rounds of one synchronous mission, sent over ``link`` (``send(sysid, msg)``)."""

    def __init__(self, mission: Mission, mission_id: int, link: Link, view: FleetView, graphs: GraphState,
                 log: Log) -> None:
        self.mission, self.mission_id, self.link, self.view = mission, mission_id, link, view
        self.graphs, self.log = graphs, log
        self.protocol = cast(SynchronousProtocol, mission.protocol)  # made for a synchronous mission alone
        self.protocol_id = protocol_id(self.protocol.name)
        self.rounds = Rounds(mission)
        self.k: int | None = None  #: the last sample index sent
        self.t_k: float | None = None  #: its t_k, mission s
        self.next_t: float = 0.0  #: t_{k+1}, mission s
        self.broadcasts: dict[int, int] = dict.fromkeys(mission.ids, 0)  #: rounds sent, per agent
        self.samples = RecordLog()  #: every round sent (on disk: gcs.coordinator.recordlog)
        self.protocol_events: list[Record] = []  #: none: a synchronous protocol's exchanges are its samples

    def step(self, now: float, tau: float, present: list[Agent]) -> None:
        """Send every round due by mission time ``tau`` to the vehicles ``present``."""
        while tau + EPS_S >= self.next_t:
            self.sample(now, tau, present)

    def next_due_s(self) -> float:
        """Mission time of the next sample."""
        return self.next_t

    def periodic_broadcasts(self) -> dict[int, int]:
        """What periodic sampling would have sent per agent by now: what was sent, one per sample."""
        return dict(self.broadcasts)

    def sample(self, now: float, tau: float, present_now: list[Agent]) -> None:
        """Round k at t_k = :attr:`next_t`, taken at mission time ``tau``."""
        view, protocol = self.view, self.protocol
        t_k = self.next_t
        present = [v for v in present_now if view.xy(v.sysid) is not None]
        missing = [v.sysid for v in present_now if view.xy(v.sysid) is None]
        r = self.rounds.next(t_k, among={v.sysid for v in present})
        k, index, period = r.k, r.graph_index, r.period_s
        for sysid in missing:
            self.log(now, "warning", f"vehicle {sysid}: no position to sample at t_{k}", sysid)
        self.graphs.set_round(index, r.full_graph, r.graph)
        graph = r.graph
        self.graphs.warn_no_tree(now, graph, index)
        ids = [v.sysid for v in present]
        xy = np.array([view.xy(i) for i in ids], dtype=float).reshape(-1, 2)
        vel = np.array([view.velocity(i) for i in ids], dtype=float).reshape(-1, 2)
        z = protocol.exchange(agent_parameters(self.mission, ids), xy, vel)
        state = {i: tuple(float(c) for c in row) for i, row in zip(ids, z)}
        t_k_ms, t_next_ms = int(round(t_k * 1000.0)), int(round((t_k + period) * 1000.0))
        common = tuple(float(c) for c in r.tick.common)
        for i in ids:
            neighbours = graph.neighbours(i)
            row = graph.index(i)
            send = self.link.send
            send(i, StateVector(i, self.mission_id, self.protocol_id, ROUND, k, t_k_ms, common, t_next_ms=t_next_ms,
                                count=len(neighbours), graph=index & 0xFF).message())
            send(i, StateVector(i, self.mission_id, self.protocol_id, OWN, k, t_k_ms, state[i], about=i).message())
            for j in neighbours:
                send(i, StateVector(i, self.mission_id, self.protocol_id, NEIGHBOUR, k, t_k_ms, state[j], about=j,
                                    weight=float(graph.adjacency[row, graph.index(j)])).message())
            self.broadcasts[i] += 1
        velocities = "vx" in protocol.exchanged
        self.samples.append({**r.record(ids, xy, vel if velocities else None), "sampled_s": tau})
        self.k, self.t_k = k, t_k
        self.next_t = t_k + period
        if self.next_t <= tau:
            self.log(now, "warning", f"sample {k} was {tau - t_k:.2f} s late: the clock starts again from now")
            self.next_t = tau + period
