"""Asynchronous event-triggered rendezvous with bounded delays (thesis Chapter 4).

Agent i starts at its own offset t_0^i ∈ [0, h), samples and broadcasts then, and
afterwards checks its integral-type trigger every h on its own clock, per axis
(4.5), (4.10). Between deliveries its control is held (4.2), (4.7):
u_i(t) = −Σ_j ã_ij(t) (x̂_i(t) − x̂_j(t)), with x̂ the latest *delivered* broadcasts
and ã_ij = a_ij only once i and j have each received the other's first broadcast.

:class:`EventAgent` is one agent's side of all this — what a vehicle computes for itself
(:mod:`sitl.consensus`); :class:`EventNetwork` runs every agent's :class:`EventAgent`
together with the network model for the ideal run and the in-process fleet.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypedDict, cast

import numpy as np

from mission.maths.graphs import Graph
from mission.maths.network import NetworkModel

if TYPE_CHECKING:
    from mission.command_line import Record

#: a broadcast's delivery in :class:`EventNetwork`'s queue: (receiver, sender, value, axes)
_Delivery = tuple[int, int, np.ndarray, np.ndarray]


class EventSummary(TypedDict):
    """:meth:`EventNetwork.summary`: counts keyed by agent id as text (JSON's keys)."""

    periodic_broadcasts: dict[str, int]
    axis_triggers: dict[str, dict[str, int]]
    lost_deliveries: int


def disagreement(own: np.ndarray, neighbours: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Σ_j a_ij (x_i − x_j): agent i's row of L x, from what it holds of ``own`` (2,), its
    ``neighbours`` (n, 2) and their ``weights`` (n,)."""
    own = np.asarray(own, dtype=float)
    neighbours = np.asarray(neighbours, dtype=float).reshape(-1, own.shape[-1])
    weights = np.asarray(weights, dtype=float).reshape(-1)
    row: np.ndarray = weights @ (own - neighbours)
    return row


def event_control(own_hat: np.ndarray, neighbour_hats: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """u_i = −Σ_j ã_ij (x̂_i − x̂_j) (4.2), (4.7), m/s; ``weights`` are ã_ij(t) (0 before a link exists)."""
    return -disagreement(own_hat, neighbour_hats, weights)


def check_instants(start_s: float, h_s: float, until_s: float) -> np.ndarray:
    """Agent i's event-checking instants t_k^i = t_0^i + k h, k ≥ 1, up to ``until_s``."""
    n = int(np.floor((until_s - start_s) / h_s + 1e-12))
    return start_s + h_s * np.arange(1, n + 1)


@dataclass
class EventTrigger:
    """One agent's integral-type triggering condition on both axes (4.5), (4.10).

    At a check instant t = t_(k)^i + q h, axis a triggers when

        |x_i,a(t) − x̂_i,a| > σ √( ∫_{t−h+τ_l}^{t} (L_i x̂(w))² dw / h ),

    where x̂_i,a = x_i,a(t_(k)^i) is the value last broadcast on that axis and the
    window starts at the previous check instant, or at the delivery of the broadcast
    made there (delay τ_l) if there was one. (4.5) prints the left-hand side as
    x_i(t_(k)^i + q h) − x_i(t_(k)^i + τ_(k)^i); the proof bounds
    x_i(t_p^i) − x̂_i(t_{p−1}^i + τ_{p−1}^i) (4.17), the distance from the broadcast
    value, and that reading is the one implemented. L_i x̂ = −u_i, so an agent needs
    only its own control history: it integrates u_i² while it drives.
    """

    h_s: float
    sigma: float
    broadcast: np.ndarray  #: x̂_i per axis: the values sampled at the last event
    integral: np.ndarray = field(default_factory=lambda: np.zeros(2))
    integrating: np.ndarray = field(default_factory=lambda: np.zeros(2, dtype=bool))

    def __post_init__(self) -> None:
        self.broadcast = np.array(self.broadcast, dtype=float)

    def accumulate(self, u: np.ndarray, dt_s: float) -> None:
        """Add ∫ u² over ``dt_s`` seconds with ``u`` held, on the axes whose window is open."""
        self.integral += np.where(self.integrating, np.square(u) * dt_s, 0.0)

    def threshold(self) -> np.ndarray:
        """The right-hand side of (4.5)/(4.10) for the current window, per axis."""
        threshold: np.ndarray = self.sigma * np.sqrt(self.integral / self.h_s)
        return threshold

    def check(self, position: np.ndarray) -> np.ndarray:
        """Evaluate the trigger at a check instant; returns which axes fire.

        A firing axis samples ``position`` as its new broadcast value; its next window
        opens when that broadcast is delivered (:meth:`delivered`). The others open
        their next window now.
        """
        position = np.asarray(position, dtype=float)
        fired: np.ndarray = np.abs(position - self.broadcast) > self.threshold()
        self.broadcast = np.where(fired, position, self.broadcast)
        self.integral = np.zeros(2)
        self.integrating = ~fired
        return fired

    def delivered(self, axes: np.ndarray) -> None:
        """The broadcast made at the last check on ``axes`` has arrived: open their windows."""
        self.integrating = self.integrating | np.asarray(axes, dtype=bool)


def delay_condition(start_s: float, max_delay_s: float, h_s: float) -> bool:
    """Theorem 4.1's bound t_k^i + τ_k^i < (k + 1) h, i.e. t_0^i + τ_max < h."""
    return start_s + max_delay_s < h_s


def rendezvous_margin(h_s: float, sigma: float, lambda_max: float) -> tuple[float, float]:
    """Both sides of (4.11): (2h + 3σ/2, 1/λ_N)."""
    return 2.0 * h_s + 1.5 * sigma, (1.0 / lambda_max if lambda_max > 0 else float("inf"))


def rendezvous_limits(h_s: float, sigma: float, lambda_max: float) -> tuple[float, float]:
    """Where (4.11) turns: the σ that makes 2h + 3σ/2 = 1/λ_N at this h, and the h that
    does at this σ (a sweep's theorem line)."""
    _, right = rendezvous_margin(h_s, sigma, lambda_max)
    return (right - 2.0 * h_s) / 1.5, (right - 1.5 * sigma) / 2.0


class EventAgent:
    """One agent's side of the event-triggered protocol: its trigger, the broadcast values
    it holds and its control (4.2), (4.7) — what a vehicle computes for itself.

    Agent i samples and broadcasts both axes at t_0^i (:meth:`start`, Algorithm 4.1
    step 1), then evaluates its trigger every h (:meth:`check`). Its own held value x̂_i
    switches when its broadcast is delivered (:meth:`own_delivered`, the sender's x̂_i
    switches at t + τ as the receivers' do, which keeps the average invariant (4.4));
    a neighbour's x̂_j when that neighbour's broadcast arrives (:meth:`receive`, with
    a_ij). ã_ij = a_ij once i and j have each received the other's first broadcast (4.2):
    i knows it holds x̂_j; that j holds x̂_i it learns either from whoever delivers
    (:meth:`acknowledged`, ``confirm_by_echo=False``: the network model, which knows
    every delivery) or, as a vehicle must, from the delivery of its own first broadcast
    (``confirm_by_echo=True``): the network delivers a broadcast to the sender and to its
    neighbours after the same τ (Section 4.3.2), so from t_0^i + τ_0^i on every
    neighbour holds x̂_i — the thesis's ã_ij = a_ij for t ≥ max{t_0^i + τ_0^i,
    t_0^j + τ_0^j}. The two agree unless a first broadcast is lost.

    Neighbours are keyed by any hashable id (indices in :class:`EventNetwork`, system
    ids on a vehicle); sums run over them in sorted order.
    """

    def __init__(self, h_s: float, sigma: float, confirm_by_echo: bool = True) -> None:
        self.h_s, self.sigma = h_s, sigma
        self.trigger: EventTrigger | None = None  #: None until t_0^i
        self.own_hat = np.zeros(2)  #: x̂_i, 0 before its first delivery (4.2)
        self.hats: dict[int, np.ndarray] = {}  #: x̂_j of every neighbour heard from
        self.weights: dict[int, float] = {}  #: a_ij of the same neighbours
        self.delivered_once = False  #: t ≥ t_0^i + τ_0^i
        self.heard_by: set[int] | None = None if confirm_by_echo else set()  #: who holds x̂_i (None: by echo)
        self.checks = 0  #: trigger checks so far
        self.broadcasts = 0  #: broadcasts so far, the one at t_0^i included
        self.axis_triggers = [0, 0]  #: how often each axis fired

    @property
    def period_s(self) -> float:
        """h: the time between two checks."""
        return self.h_s

    @property
    def started(self) -> bool:
        """Whether t_0^i has passed."""
        return self.trigger is not None

    def start(self, position: np.ndarray) -> np.ndarray:
        """t_0^i: sample ``position`` on both axes; returns the axes to broadcast (both)."""
        self.trigger = EventTrigger(self.h_s, self.sigma, np.array(position, dtype=float))
        self.broadcasts += 1
        return np.array([True, True])

    def check(self, position: np.ndarray) -> np.ndarray:
        """A check instant t_0^i + k h: (4.5), (4.10) at ``position``; returns the axes that
        fired (to broadcast, with the values :attr:`sample` now holds)."""
        self.checks += 1
        assert self.trigger is not None  # checks come after start
        fired = self.trigger.check(position)
        for axis in np.flatnonzero(fired):
            self.axis_triggers[axis] += 1
        if fired.any():
            self.broadcasts += 1
        return fired

    @property
    def sample(self) -> np.ndarray:
        """x_i at the last event, per axis: the values of the latest broadcast."""
        assert self.trigger is not None  # there is a sample from start on
        return self.trigger.broadcast.copy()

    def accumulate(self, u: np.ndarray, dt_s: float) -> None:
        """The trigger integrates this agent's input ``u`` (2,) held over ``dt_s`` (once started)."""
        if self.trigger is not None:
            self.trigger.accumulate(u, dt_s)

    def own_delivered(self, value: np.ndarray, axes: np.ndarray) -> None:
        """Its own broadcast of ``value`` on ``axes`` has been delivered: x̂_i switches and
        those axes' trigger windows open."""
        axes = np.asarray(axes, dtype=bool)
        self.own_hat = np.where(axes, value, self.own_hat)
        if self.trigger is not None:
            self.trigger.delivered(axes)
        self.delivered_once = True

    def receive(self, sender: int, value: np.ndarray, axes: np.ndarray, weight: float) -> None:
        """Neighbour ``sender``'s broadcast of ``value`` on ``axes`` arrived, a_ij = ``weight``."""
        held = self.hats.get(sender, np.zeros(2))
        self.hats[sender] = np.where(np.asarray(axes, dtype=bool), value, held)
        self.weights[sender] = float(weight)

    def acknowledged(self, receiver: int) -> None:
        """``receiver`` now holds x̂_i (only with ``confirm_by_echo=False``)."""
        if self.heard_by is not None:
            self.heard_by.add(receiver)

    def linked(self, neighbour: int) -> bool:
        """ã_ij > 0: each of i and j has received the other's first broadcast."""
        if neighbour not in self.hats:
            return False
        return self.delivered_once if self.heard_by is None else neighbour in self.heard_by

    def control(self) -> np.ndarray:
        """u_i = −Σ_j ã_ij (x̂_i − x̂_j) (4.2), (4.7) from the values it holds, m/s."""
        linked = [j for j in sorted(self.hats) if self.linked(j)]
        if not linked:
            return np.zeros(2)
        return event_control(
            self.own_hat, np.array([self.hats[j] for j in linked]), np.array([self.weights[j] for j in linked])
        )


class EventNetwork:
    """The event-triggered protocol of a whole fleet: every agent's :class:`EventAgent`
    and the broadcasts in flight between them.

    Pure bookkeeping in simulated time, shared by the ideal run and the vehicle fleet:
    the caller advances the agents, feeds each agent's input to :meth:`accumulate`, and
    calls :meth:`process` with the positions at the next event time. Agent i starts at
    t_0^i by sampling and broadcasting both axes, then checks its trigger every h
    (Algorithm 4.1, step 1); a broadcast reaches the sender's neighbours and the sender
    itself (its own x̂_i) after the network's delay. ã_ij = a_ij once i and j have each
    received the other's first broadcast (4.2); the network knows every delivery and
    tells the sender (:meth:`EventAgent.acknowledged`). Events are recorded as dicts.

    Parameters
    ----------
    graph
        The fixed undirected graph of Theorem 4.1.
    starts_s
        t_0^i of every agent, in the graph's order.
    h_s, sigma
        The checking period and the trigger parameter of (4.5), (4.10).
    network
        Delays and losses.
    until_s
        No check or delivery after this time is scheduled.
    """

    def __init__(
        self,
        graph: Graph,
        starts_s: list[float],
        h_s: float,
        sigma: float,
        network: NetworkModel,
        until_s: float,
    ) -> None:
        self.graph, self.h_s, self.sigma, self.network, self.until_s = graph, h_s, sigma, network, until_s
        #: each agent's own side, in the graph's order (neighbours keyed by index)
        self.agents = [EventAgent(h_s, sigma, confirm_by_echo=False) for _ in graph.ids]
        self.broadcasts = dict.fromkeys(graph.ids, 0)
        self.checks = dict.fromkeys(graph.ids, 0)
        self.axis_triggers = {i: agent.axis_triggers for i, agent in zip(graph.ids, self.agents)}
        self.lost = 0
        self.events: list[Record] = []  #: checks, broadcasts and deliveries
        #: (t, priority, order, kind, payload): an agent's index for a start or a check, a delivery's tuple
        self._queue: list[tuple[float, int, int, str, int | _Delivery]] = []
        self._order = itertools.count()
        for idx, start in enumerate(starts_s):
            self._push(float(start), 1, "start", idx)
            for c in check_instants(float(start), h_s, until_s):
                self._push(float(c), 1, "check", idx)

    @property
    def seen(self) -> np.ndarray:
        """seen[i, j]: the x̂_j agent i holds (x̂_i for j = i; 0 before any), (N, N, 2)."""
        n = self.graph.size
        out = np.zeros((n, n, 2))
        for i, agent in enumerate(self.agents):
            out[i, i] = agent.own_hat
            for j, value in agent.hats.items():
                out[i, j] = value
        return out

    @property
    def received(self) -> np.ndarray:
        """received[i, j]: agent i has had j's first broadcast (j = i: its own was delivered), (N, N)."""
        n = self.graph.size
        out = np.zeros((n, n), dtype=bool)
        for i, agent in enumerate(self.agents):
            out[i, i] = agent.delivered_once
            out[i, list(agent.hats)] = True
        return out

    @property
    def triggers(self) -> list[EventTrigger | None]:
        """Every agent's trigger (None before its t_0^i)."""
        return [agent.trigger for agent in self.agents]

    def _push(self, t_s: float, priority: int, kind: str, payload: int | _Delivery) -> None:
        if t_s <= self.until_s + 1e-9:
            heapq.heappush(self._queue, (t_s, priority, next(self._order), kind, payload))

    def next_time(self) -> float | None:
        """When the next start, check or delivery happens (None: nothing left)."""
        return self._queue[0][0] if self._queue else None

    def accumulate(self, u: np.ndarray, dt_s: float) -> None:
        """Every started agent's trigger integrates its input ``u`` (N, 2) held over ``dt_s``."""
        for i, agent in enumerate(self.agents):
            agent.accumulate(u[i], dt_s)

    def process(self, t_s: float, positions: np.ndarray) -> set[int]:
        """Handle everything due by ``t_s`` with the agents at ``positions`` (N, 2).

        Returns the agents whose input changed: receivers, and senders whose broadcast
        was delivered (Algorithm 4.1, step 6).
        """
        changed: set[int] = set()
        ids = self.graph.ids
        while self._queue and self._queue[0][0] <= t_s + 1e-9:
            t, _, _, kind, payload = heapq.heappop(self._queue)
            if kind == "start":
                idx = cast(int, payload)  # kind says which payload it is
                self._send(t, idx, self.agents[idx].start(positions[idx]), positions)
            elif kind == "check":
                idx = cast(int, payload)
                agent = self.agents[idx]
                fired = agent.check(positions[idx])
                self.checks[ids[idx]] = agent.checks
                self.events.append(
                    {"t_s": t, "agent": ids[idx], "kind": "check", "x": bool(fired[0]), "y": bool(fired[1])}
                )
                if fired.any():
                    self._send(t, idx, fired, positions)
            else:
                receiver, sender, value, axes = cast(_Delivery, payload)
                if receiver == sender:
                    self.agents[sender].own_delivered(value, axes)
                else:
                    self.agents[receiver].receive(sender, value, axes, self.graph.adjacency[receiver, sender])
                    self.agents[sender].acknowledged(receiver)
                self.events.append(
                    {"t_s": t, "agent": ids[receiver], "kind": "delivery", "from": ids[sender],
                     "x": bool(axes[0]), "y": bool(axes[1])}
                )
                changed |= {receiver, sender}
        return changed

    def _send(self, t_s: float, idx: int, axes: np.ndarray, positions: np.ndarray) -> None:
        ids = self.graph.ids
        b = self.network.broadcast(ids[idx], t_s, self.graph)
        value = np.where(axes, positions[idx], np.nan)
        self._push(t_s + b.delay_s, 0, "deliver", (idx, idx, value, axes))
        for d in b.deliveries:
            self._push(d.arrival_s, 0, "deliver", (self.graph.index(d.receiver), idx, value, axes))
        self.lost += len(b.lost)
        self.broadcasts[ids[idx]] = self.agents[idx].broadcasts
        self.events.append(
            {"t_s": t_s, "agent": ids[idx], "kind": "broadcast", "x": bool(axes[0]), "y": bool(axes[1]),
             "value_x": float(positions[idx, 0]), "value_y": float(positions[idx, 1]), "delay_s": b.delay_s}
        )

    def controls(self) -> np.ndarray:
        """(4.2), (4.7) for every agent from the values it holds: u_i = −Σ_j ã_ij (x̂_i − x̂_j), (N, 2)."""
        return np.array([agent.control() for agent in self.agents]).reshape(-1, 2)

    def summary(self) -> EventSummary:
        """Counts for a run's summary: per-axis triggers, periodic-sampling equivalent, losses."""
        return {
            "periodic_broadcasts": {str(i): c + 1 for i, c in self.checks.items()},
            "axis_triggers": {str(i): {"x": v[0], "y": v[1]} for i, v in self.axis_triggers.items()},
            "lost_deliveries": self.lost,
        }
