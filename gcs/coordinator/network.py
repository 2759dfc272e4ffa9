"""An asynchronous protocol's network: the coordinator *is* the network.

The vehicles check their triggers on their own clocks and broadcast to the network
(target 0). For each BROADCAST this draws one delay τ and the losses from the protocol's
network model (:meth:`~mission.protocols.base.AsynchronousProtocol.network`), as
:mod:`sitl.batched` does, and at its sample time + τ (never before it arrived) delivers
it to each neighbour j of the sender (target j, weight a_ji) that was not lost, and
echoes it to the sender (target i), which is when the sender's own x̂_i switches (4.2).
It keeps what happened (broadcasts and deliveries) and reconstructs the checks
t_0^i + k h from the vehicles' check counts.
"""

from __future__ import annotations

import heapq
import itertools
import math
from typing import cast

from gcs.coordinator.common import EPS_S, Agent, Link, Log
from gcs.coordinator.graphs import GraphState
from gcs.coordinator.recordlog import RecordLog
from mission.command_line import Record
from mission.dialect.consensus import BROADCAST, StateVector
from mission.files.missionfile import Mission
from mission.protocols.base import AsynchronousProtocol


class EventNetwork:
    """The network of one asynchronous mission, delivering over ``link`` (``send(sysid, msg)``)."""

    def __init__(self, mission: Mission, mission_id: int, link: Link, agents: dict[int, Agent], graphs: GraphState,
                 log: Log) -> None:
        self.mission, self.mission_id, self.link, self.agents = mission, mission_id, link, agents
        self.graphs, self.log = graphs, log
        protocol = cast(AsynchronousProtocol, mission.protocol)  # made for an asynchronous mission alone
        self.network = protocol.network(mission)
        self.h_s = protocol.check_period_s
        self.broadcasts: dict[int, int] = dict.fromkeys(mission.ids, 0)  #: broadcasts heard, per agent
        self.protocol_events = RecordLog()  #: broadcasts and deliveries (on disk: gcs.coordinator.recordlog)
        self.samples: list[Record] = []  #: none: an asynchronous protocol's exchanges are its events
        self.lost_deliveries = 0
        self._queue: list[tuple[float, int, StateVector]] = []  #: (due, order, delivery)
        self._order = itertools.count()
        self._seen: set[tuple[int, int, int]] = set()
        self._axis_triggers = {i: [0, 0] for i in mission.ids}
        #: per agent, t_ms → which of the two axes fired (:attr:`StateVector.carried` of a broadcast)
        self._fired: dict[int, dict[int, tuple[bool, ...]]] = {i: {} for i in mission.ids}

    def next_due_s(self) -> float | None:
        """Mission time of the next delivery, None if nothing is in flight."""
        return self._queue[0][0] if self._queue else None

    def on_broadcast(self, v: Agent, msg: StateVector, now: float, tau: float, present: list[Agent]) -> None:
        """A broadcast from ``v`` heard at mission time ``tau``: draw its delay and losses
        and queue its deliveries (a duplicate datagram or a forged sender is dropped)."""
        if msg.target != 0 or msg.mission_id != self.mission_id or msg.part != BROADCAST or len(msg.values) != 2:
            return
        if msg.about != v.sysid:
            self.log(now, "warning", f"vehicle {v.sysid} broadcast as {msg.about}: dropped", v.sysid)
            return
        key = (v.sysid, msg.k, msg.t_ms)
        if key in self._seen:
            return  # a duplicate datagram
        self._seen.add(key)
        fired = msg.carried
        self.broadcasts[v.sysid] += 1
        start_ms = int(round(self.mission.agent(v.sysid).start_s * 1000.0))
        if abs(msg.t_ms - start_ms) > 1:  # a trigger, not the first sample at t_0^i
            self._fired[v.sysid][msg.t_ms] = fired
            for axis in (0, 1):
                self._axis_triggers[v.sysid][axis] += int(fired[axis])
        graph = self.graphs.among(self.graphs.schedule.graph(0), [p.sysid for p in present])
        # τ counts from the sample on the sender's clock, which agrees with mission time to
        # within a batch (a sample "from the future" or long past is counted from its arrival)
        sampled = msg.t_ms / 1000.0
        if not tau - self.h_s <= sampled <= tau + self.h_s:
            sampled = tau
        b = self.network.broadcast(v.sysid, sampled, graph)
        self._push(max(tau, sampled + b.delay_s), msg.delivered(v.sysid, math.nan))  # the echo
        row = graph.index(v.sysid)
        for d in b.deliveries:
            weight = float(graph.adjacency[graph.index(d.receiver), row])
            self._push(max(tau, d.arrival_s), msg.delivered(d.receiver, weight))
        self.lost_deliveries += len(b.lost)
        self.protocol_events.append({
            "t_s": sampled, "agent": v.sysid, "kind": "broadcast", "x": fired[0], "y": fired[1],
            "value_x": msg.values[0] if fired[0] else None, "value_y": msg.values[1] if fired[1] else None,
            "delay_s": b.delay_s, "seq": msg.k,
            "received_s": tau, "lost": list(b.lost),
        })

    def _push(self, due: float, forward: StateVector) -> None:
        heapq.heappush(self._queue, (due, next(self._order), forward))

    def step(self, now: float, tau: float, present: list[Agent]) -> None:
        """Deliver every forward due by mission time ``tau`` (to a lost receiver: lost)."""
        while self._queue and self._queue[0][0] <= tau + EPS_S:
            due, _, forward = heapq.heappop(self._queue)
            if self.agents[forward.target].lost:
                self.lost_deliveries += 1
                continue
            self.link.send(forward.target, forward.message())
            fired = forward.carried
            self.protocol_events.append({
                "t_s": due, "agent": forward.target, "kind": "delivery", "from": forward.about,
                "x": fired[0], "y": fired[1], "seq": forward.k, "sent_s": tau,
            })

    def checks(self, sysid: int) -> int:
        """How many times the vehicle has checked its trigger in this mission (its status says)."""
        s = self.agents[sysid].status
        return s.checks if s is not None and s.mission_id == self.mission_id else 0

    def periodic_broadcasts(self) -> dict[int, int]:
        """What periodic sampling would have sent per agent by now: one per check plus the first."""
        return {i: self.checks(i) + 1 for i in self.mission.ids}

    def check_events(self) -> list[Record]:
        """The trigger checks t_0^i + k h, k = 1..(its check count), and which axes fired."""
        h = self.h_s
        out = []
        for a in self.mission.agents:
            fired = self._fired[a.id]
            for k in range(1, self.checks(a.id) + 1):
                t = a.start_s + k * h
                ms = int(round(t * 1000.0))
                x, y = fired.get(ms, fired.get(ms - 1, fired.get(ms + 1, (False, False))))
                out.append({"t_s": t, "agent": a.id, "kind": "check", "x": x, "y": y})
        return out

    def run_extra(self) -> tuple[dict[int, int], Record]:
        """For the run: the checks per agent, and the periodic broadcasts, axis triggers and lost deliveries."""
        checks = {i: self.checks(i) for i in self.mission.ids}
        return checks, {
            "periodic_broadcasts": {str(i): n for i, n in self.periodic_broadcasts().items()},
            "axis_triggers": {str(i): {"x": v[0], "y": v[1]} for i, v in self._axis_triggers.items()},
            "lost_deliveries": self.lost_deliveries,
        }
