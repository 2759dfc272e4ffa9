"""The network between agents: who hears a broadcast, when, or not at all.

A broadcast by agent j at time t reaches every agent i with a_ij > 0 in the graph in
force. It takes one delay τ drawn uniformly from [min_delay, max_delay], the same for
every receiver, as the thesis's τ_k^j (Section 4.3.2); the sender's own held value
x̂_j switches at t + τ too, which keeps the average invariant (4.4). Each delivery is
lost independently with probability ``loss_probability``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mission.maths.graphs import Graph


@dataclass(frozen=True)
class Delivery:
    """A broadcast arriving at ``receiver`` at ``arrival_s``."""

    receiver: int
    arrival_s: float


@dataclass(frozen=True)
class Broadcast:
    """What became of one broadcast: its delay and the deliveries that were not lost."""

    sender: int
    sent_s: float
    delay_s: float
    deliveries: tuple[Delivery, ...]
    lost: tuple[int, ...]


@dataclass
class NetworkModel:
    """Seeded bounded-delay, lossy broadcast network.

    Parameters
    ----------
    max_delay_s, min_delay_s
        Bounds of the delay τ, seconds.
    loss_probability
        Chance that one delivery is lost, in [0, 1).
    seed
        Seed of the delay and loss draws; the same calls give the same answers.
    """

    max_delay_s: float = 0.0
    min_delay_s: float = 0.0
    loss_probability: float = 0.0
    seed: int = 0
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_delay_s <= self.max_delay_s:
            raise ValueError("delays must satisfy 0 ≤ min_delay_s ≤ max_delay_s")
        if not 0.0 <= self.loss_probability < 1.0:
            raise ValueError("loss_probability must lie in [0, 1)")
        self._rng = np.random.default_rng(self.seed)

    def broadcast(self, sender: int, sent_s: float, graph: Graph) -> Broadcast:
        """Deliver ``sender``'s broadcast at ``sent_s`` over ``graph`` (receivers in id order)."""
        delay = float(self._rng.uniform(self.min_delay_s, self.max_delay_s))
        column = graph.adjacency[:, graph.index(sender)]
        receivers = [graph.ids[i] for i in np.flatnonzero(column)]
        lost_draws = self._rng.random(len(receivers)) < self.loss_probability
        return Broadcast(
            sender=sender,
            sent_s=sent_s,
            delay_s=delay,
            deliveries=tuple(
                Delivery(r, sent_s + delay) for r, lost in zip(receivers, lost_draws) if not lost
            ),
            lost=tuple(r for r, lost in zip(receivers, lost_draws) if lost),
        )
