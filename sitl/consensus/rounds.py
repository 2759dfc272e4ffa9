"""The synchronous protocols' side on a vehicle: rounds assembled from CONCORD_STATE_VECTOR
(a ROUND, the vehicle's OWN state and a NEIGHBOUR per neighbour), each executed once
complete for t_{k+1} − t_k from its receipt by the protocol's own step (the flow is in
:mod:`sitl.consensus`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np

from mission.dialect.consensus import NEIGHBOUR, OWN, ROUND, MissionSetup, StateVector
from mission.maths.graphs import Graph
from mission.protocols.base import SynchronousProtocol
from sitl.consensus.common import LIVE, Plan

if TYPE_CHECKING:
    from sitl.consensus.vehicle import VehicleConsensus

MAX_PENDING_ROUNDS = 8  #: incomplete rounds kept at once (the oldest go first)


@dataclass
class Round:
    """One round being assembled: its common values, the own state and the neighbours'."""

    k: int
    received_s: float | None = None  #: when its ROUND arrived (t_k maps here)
    period_s: float = 0.0  #: t_{k+1} − t_k
    common: tuple[float, ...] = ()
    count: int = -1  #: |N_i(t_k)|; −1 until the ROUND is in
    own: tuple[float, ...] | None = None  #: z_i(t_k)
    neighbours: dict[int, tuple[float, tuple[float, ...]]] = field(default_factory=dict)  #: j → (a_ij, z_j)

    @property
    def complete(self) -> bool:
        """The ROUND, the own state and every neighbour it announced are in."""
        return self.count >= 0 and self.own is not None and len(self.neighbours) == self.count


class Rounds:
    """The rounds of ``owner``'s synchronous mission (a :class:`~sitl.consensus.VehicleConsensus`,
    whose set-up, protocol, state and problem counts it reads and adds to)."""

    def __init__(self, owner: VehicleConsensus) -> None:
        self.owner = owner
        self.k: int | None = None  #: last round executed
        self._rounds: dict[int, Round] = {}
        self._pending: Round | None = None  #: complete, waiting for a tick
        self._newest_complete = -1

    def clear(self) -> None:
        """Drop the rounds not executed yet (the mission ended)."""
        self._pending, self._rounds = None, {}

    def _checks(self, msg: StateVector) -> bool:
        """Whether a round's vector is for us, our synchronous mission and a new k (else counted)."""
        c = self.owner
        problems = c.problems
        if msg.target != c.system_id:
            problems["other_system"] += 1
        elif c.setup is None:
            problems["no_mission"] += 1
        elif msg.mission_id != c.setup.mission_id:
            problems["other_mission"] += 1
        elif c.protocol is None or not c.protocol.synchronous or msg.protocol != c.setup.protocol:
            problems["wrong_protocol"] += 1
        elif c.state not in LIVE:
            problems["not_running"] += 1
        elif msg.k < self._newest_complete:
            problems["stale_k"] += 1
        elif msg.k == self._newest_complete:
            problems["duplicate"] += 1
        else:
            return True
        return False

    def _mission(self) -> tuple[MissionSetup, type[SynchronousProtocol]]:
        """The owner's mission and its protocol (synchronous: asked for once :meth:`_checks`
        has passed a vector of it)."""
        c = self.owner
        assert c.setup is not None and c.protocol is not None and c.protocol.synchronous, "a synchronous mission"
        return c.setup, cast(type[SynchronousProtocol], c.protocol)  # as .synchronous says

    def _round(self, k: int) -> Round:
        rnd = self._rounds.get(k)
        if rnd is None:
            rnd = self._rounds[k] = Round(k)
            while len(self._rounds) > MAX_PENDING_ROUNDS:
                del self._rounds[min(self._rounds)]
                self.owner.problems["overflow"] += 1
        return rnd

    def on_vector(self, t_s: float, msg: StateVector) -> None:
        """A ROUND, OWN or NEIGHBOUR vector of round ``msg.k``, received at sim time ``t_s``."""
        if not self._checks(msg):
            return
        c, problems = self.owner, self.owner.problems
        setup, protocol = self._mission()
        width = {ROUND: len(protocol.common)}.get(msg.part, len(protocol.exchanged))
        if len(msg.values) != width:
            problems["bad_length"] += 1
            return
        if msg.part == ROUND:
            if not msg.count < setup.agent_count:
                problems["too_many_neighbours"] += 1
                return
            rnd = self._round(msg.k)
            if rnd.count >= 0:
                problems["duplicate"] += 1
                return
            rnd.received_s, rnd.period_s, rnd.count, rnd.common = t_s, msg.period_s, msg.count, msg.values
            for older in [j for j in self._rounds if j < msg.k]:
                del self._rounds[older]
                problems["superseded"] += 1
        elif msg.part == OWN:
            if msg.about != c.agent_id:
                problems["other_system"] += 1
                return
            rnd = self._round(msg.k)
            if rnd.own is not None:
                problems["duplicate"] += 1
                return
            rnd.own = msg.values
        elif msg.part == NEIGHBOUR:
            if msg.about == c.agent_id:
                problems["self_neighbour"] += 1
                return
            rnd = self._round(msg.k)
            if msg.about in rnd.neighbours:
                problems["duplicate"] += 1
                return
            rnd.neighbours[msg.about] = (msg.weight, msg.values)
        else:
            problems["wrong_protocol"] += 1
            return
        self._maybe_complete(rnd)

    def _maybe_complete(self, rnd: Round) -> None:
        if rnd.count >= 0 and len(rnd.neighbours) > rnd.count:
            self.owner.problems["neighbour_mismatch"] += 1
            del self._rounds[rnd.k]
            return
        if not rnd.complete:
            return
        if self._pending is not None:
            self.owner.problems["superseded"] += 1
        self._pending = rnd
        self._newest_complete = rnd.k
        for k in [j for j in self._rounds if j <= rnd.k]:
            del self._rounds[k]

    def tick(self, t_s: float) -> Plan | None:
        """The plan of the round completed since the last tick, if its period has not run out."""
        rnd, self._pending = self._pending, None
        if rnd is None or rnd.received_s is None:  # pending only once its ROUND is in
            return None
        end = rnd.received_s + rnd.period_s
        if end <= t_s:
            self.owner.problems["expired"] += 1
            return None
        return self._execute(rnd, end)

    def _execute(self, rnd: Round, end_s: float) -> Plan | None:
        """The protocol's step on this vehicle and its neighbours (row 0: itself), until t_{k+1}."""
        start_s = rnd.received_s
        assert start_s is not None, "a round is executed once its ROUND is in"
        c = self.owner
        setup, protocol = self._mission()
        ids = [c.agent_id, *sorted(rnd.neighbours)]
        adjacency = np.zeros((len(ids), len(ids)))
        adjacency[0, 1:] = [rnd.neighbours[j][0] for j in ids[1:]]
        z = np.array([rnd.own, *(rnd.neighbours[j][1] for j in ids[1:])], dtype=float)
        own = np.asarray(setup.parameters, dtype=float)
        p = np.full((len(ids), len(own)), np.nan)
        p[0] = own
        try:
            motion = protocol.step(z, Graph(tuple(ids), adjacency), p, rnd.common, rnd.period_s)[0]
            target = motion.target(rnd.period_s)
        except Exception:  # the protocol's own code failed on what it was sent: nothing to execute
            c.problems["protocol_error"] += 1
            return None
        if not (np.isfinite(motion.x0).all() and np.isfinite(motion.v0).all() and np.isfinite(motion.a).all()):
            c.problems["protocol_error"] += 1
            return None
        self.k, c.target = rnd.k, np.asarray(target, dtype=float)
        return Plan(start_s, end_s, motion)
