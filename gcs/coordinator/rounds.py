"""The synchronous protocols' sampling clock (Ch. 3, 5, 6), which the coordinator owns.

At each t_k it takes every present vehicle's position (and velocity, second order) from
the fleet model, takes round k — G(t_k), m_k and the common gains over the vehicles
present — from :class:`mission.rounds.Rounds`, as :mod:`sitl.batched` and
:mod:`mission.ideal` do (β_k of Lemma 3.1 for (3.2)–(3.3); α_k, β_k of (3.16)–(3.17) for
(3.8)–(3.9); none for the averages (5.18), (6.6)), and sends each vehicle
CONCORD_SAMPLE_ROUND (k, t_k, t_{k+1}, β_k, α_k, |N_i(t_k)|, the graph's index, its own
sampled state) and one CONCORD_NEIGHBOUR_STATE per neighbour j ∈ N_i(t_k) with a_ij(t_k)
and x_j(t_k). If the clock fell a whole period behind (a stalled ground station) it
starts again from the present.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gcs.coordinator.common import EPS_S, Agent, Link
from gcs.coordinator.graphs import GraphState, Log
from gcs.coordinator.view import FleetView
from mission.dialect.consensus import NeighbourState, SampleRound
from mission.missionfile import Mission
from mission.rounds import Rounds
from mission.vocabulary import Protocol


class SampledRounds:
    """The rounds of one synchronous mission, sent over ``link`` (``send(sysid, msg)``)."""

    def __init__(self, mission: Mission, mission_id: int, link: Link, view: FleetView, graphs: GraphState,
                 log: Log) -> None:
        self.mission, self.mission_id, self.link, self.view = mission, mission_id, link, view
        self.graphs, self.log = graphs, log
        self.rounds = Rounds(mission)
        self.k: int | None = None  #: the last sample index sent
        self.t_k: float | None = None  #: its t_k, mission s
        self.next_t: float = 0.0  #: t_{k+1}, mission s
        self.broadcasts: dict[int, int] = dict.fromkeys(mission.ids, 0)  #: rounds sent, per agent
        self.samples: list[dict[str, Any]] = []

    def step(self, now: float, tau: float, present: list[Agent]) -> None:
        """Send every round due by mission time ``tau`` to the vehicles ``present``."""
        while tau + EPS_S >= self.next_t:
            self.sample(now, tau, present)

    def next_due_s(self) -> float:
        """Mission time of the next sample."""
        return self.next_t

    def sample(self, now: float, tau: float, present_now: list[Agent]) -> None:
        """Round k at t_k = :attr:`next_t`, taken at mission time ``tau``."""
        m, view = self.mission, self.view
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
        beta = r.beta if r.beta is not None else math.nan
        alpha = r.alpha if r.alpha is not None else math.nan
        second = m.protocol == Protocol.SAMPLED_SECOND_ORDER
        xy = {v.sysid: view.xy(v.sysid) for v in present}
        vel = {v.sysid: view.velocity(v.sysid) if second else np.full(2, np.nan) for v in present}
        t_k_ms, t_next_ms = int(round(t_k * 1000.0)), int(round((t_k + period) * 1000.0))
        for v in present:
            i = v.sysid
            neighbours = graph.neighbours(i)
            row = graph.index(i)
            self.link.send(i, SampleRound(
                i, self.mission_id, k, t_k_ms, t_next_ms, beta, alpha, len(neighbours), index & 0xFF,
                float(xy[i][0]), float(xy[i][1]), float(vel[i][0]), float(vel[i][1])).message())
            for j in neighbours:
                self.link.send(i, NeighbourState(
                    i, self.mission_id, k, j, float(graph.adjacency[row, graph.index(j)]), float(xy[j][0]),
                    float(xy[j][1]), float(vel[j][0]), float(vel[j][1])).message())
            self.broadcasts[i] += 1
        ids = [v.sysid for v in present]
        self.samples.append({
            **r.record(ids, np.array([xy[i] for i in ids]).reshape(-1, 2),
                       np.array([vel[i] for i in ids]).reshape(-1, 2) if second else None),
            "sampled_s": tau,
        })
        self.k, self.t_k = k, t_k
        self.next_t = t_k + period
        if self.next_t <= tau:
            self.log(now, "warning", f"sample {k} was {tau - t_k:.2f} s late: the clock starts again from now")
            self.next_t = tau + period
