"""The synchronous protocols' side on a vehicle (Ch. 3, 5, 6): rounds assembled from
CONCORD_SAMPLE_ROUND and CONCORD_NEIGHBOUR_STATE, each executed once complete for
t_{k+1} − t_k from its receipt (the flow is in :mod:`sitl.consensus`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mission.dialect.consensus import NeighbourState, SampleRound
from mission.dwell import neighbour_average
from mission.sampling import first_order_control, first_order_target, second_order_control, second_order_update
from mission.vocabulary import Protocol
from sitl.consensus.common import LIVE, Plan, Setpoint

MAX_PENDING_ROUNDS = 8  #: incomplete rounds kept at once (the oldest go first)


@dataclass
class Round:
    """One sampling round being assembled: the header and the neighbours' states."""

    k: int
    received_s: float | None = None  #: when its header arrived (t_k maps here)
    period_s: float = 0.0  #: t_{k+1} − t_k
    beta: float = math.nan
    alpha: float = math.nan
    count: int = -1  #: |N_i(t_k)|; −1 until the header is in
    own: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    own_vel: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    neighbours: dict[int, tuple[float, np.ndarray]] = field(default_factory=dict)  #: j → (a_ij, x_j)

    @property
    def complete(self) -> bool:
        """The header and every neighbour it announced are in."""
        return self.count >= 0 and len(self.neighbours) == self.count


class Rounds:
    """The rounds of ``owner``'s synchronous mission (a :class:`~sitl.consensus.VehicleConsensus`,
    whose set-up, state and problem counts it reads and adds to)."""

    def __init__(self, owner: Any) -> None:
        self.owner = owner
        self.k: int | None = None  #: last round executed
        self._rounds: dict[int, Round] = {}
        self._pending: Round | None = None  #: complete, waiting for a tick
        self._newest_complete = -1

    def clear(self) -> None:
        """Drop the rounds not executed yet (the mission ended)."""
        self._pending, self._rounds = None, {}

    def _checks(self, msg: SampleRound | NeighbourState) -> bool:
        """Whether a round's message is for us, our synchronous mission and a new k (else counted)."""
        c = self.owner
        problems = c.problems
        if msg.target != c.system_id:
            problems["other_system"] += 1
        elif c.setup is None:
            problems["no_mission"] += 1
        elif msg.mission_id != c.setup.mission_id:
            problems["other_mission"] += 1
        elif not c.setup.synchronous:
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

    def _round(self, k: int) -> Round:
        rnd = self._rounds.get(k)
        if rnd is None:
            rnd = self._rounds[k] = Round(k)
            while len(self._rounds) > MAX_PENDING_ROUNDS:
                del self._rounds[min(self._rounds)]
                self.owner.problems["overflow"] += 1
        return rnd

    def on_round(self, t_s: float, msg: SampleRound) -> None:
        """CONCORD_SAMPLE_ROUND: a round's header, with this vehicle's own sample."""
        if not self._checks(msg):
            return
        setup, problems = self.owner.setup, self.owner.problems
        ok = not Protocol(setup.protocol).sampled or math.isfinite(msg.beta)
        if setup.protocol == Protocol.SAMPLED_SECOND_ORDER:
            ok = ok and all(math.isfinite(v) for v in (msg.alpha, msg.vx, msg.vy))
        if not ok:
            problems["bad_field"] += 1
            return
        if not msg.neighbour_count < setup.agent_count:
            problems["too_many_neighbours"] += 1
            return
        rnd = self._round(msg.k)
        if rnd.count >= 0:
            problems["duplicate"] += 1
            return
        rnd.received_s, rnd.period_s, rnd.count = t_s, msg.period_s, msg.neighbour_count
        rnd.beta, rnd.alpha = msg.beta, msg.alpha
        rnd.own, rnd.own_vel = np.array([msg.x, msg.y]), np.array([msg.vx, msg.vy])
        for older in [j for j in self._rounds if j < msg.k]:
            del self._rounds[older]
            problems["superseded"] += 1
        self._maybe_complete(rnd)

    def on_neighbour(self, t_s: float, msg: NeighbourState) -> None:
        """CONCORD_NEIGHBOUR_STATE: one neighbour's sample in a round."""
        if not self._checks(msg):
            return
        if msg.neighbour == self.owner.system_id:
            self.owner.problems["self_neighbour"] += 1
            return
        rnd = self._round(msg.k)
        if msg.neighbour in rnd.neighbours:
            self.owner.problems["duplicate"] += 1
            return
        rnd.neighbours[msg.neighbour] = (msg.weight, np.array([msg.x, msg.y]))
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
        if rnd is None:
            return None
        end = rnd.received_s + rnd.period_s
        if end <= t_s:
            self.owner.problems["expired"] += 1
            return None
        return self._execute(rnd, end)

    def _execute(self, rnd: Round, end_s: float) -> Plan:
        """u_i from the round, for this vehicle's controller until t_{k+1}."""
        protocol, start, period = self.owner.setup.protocol, rnd.received_s, rnd.period_s
        ids = sorted(rnd.neighbours)
        weights = np.array([rnd.neighbours[j][0] for j in ids])
        positions = np.array([rnd.neighbours[j][1] for j in ids]).reshape(-1, 2)
        own = rnd.own
        zero = np.zeros(2)
        if protocol == Protocol.SAMPLED_FIRST_ORDER:
            u = first_order_control(own, positions, weights, rnd.beta)  # (3.2)
            target = first_order_target(own, positions, weights, rnd.beta, period)  # (3.3)
            command, setpoint = target, Setpoint(start, end_s, own, u, zero)
        elif protocol == Protocol.SAMPLED_SECOND_ORDER:
            u = second_order_control(own, rnd.own_vel, positions, weights, rnd.alpha, rnd.beta)  # (3.8)
            target, v_next = second_order_update(own, rnd.own_vel, u, period)  # (3.6), (3.9)
            command, setpoint = v_next, Setpoint(start, end_s, own, rnd.own_vel, u)
        else:
            target = neighbour_average(own, positions)  # (5.18), (6.6)
            command, setpoint = target, Setpoint(start, end_s, target, zero, zero)
        self.k, self.owner.target = rnd.k, np.asarray(target, dtype=float)
        return Plan(start, end_s, command, setpoint)
