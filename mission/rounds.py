"""What a mission's protocol decides, in one place: the rounds of the synchronous
protocols and the network of the event-triggered one.

The ideal agents (:mod:`mission.ideal`), the batched fleet (:mod:`sitl.batched`) and the
ground station's coordinator (:mod:`gcs.coordinator`) all take them from here, so the
same mission draws the same m_k, picks the same G(t_k) and the same gains, and delays
and loses the same broadcasts, whichever of them runs it.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mission.graphs import Graph
from mission.missionfile import Mission
from mission.network import NetworkModel
from mission.sampling import Gains, GainPolicy
from mission.vocabulary import Protocol

#: m_k are drawn by a generator seeded ``[seed, SAMPLING_STREAM]`` (the network's by ``seed``)
SAMPLING_STREAM = 3


@dataclass(frozen=True)
class Round:
    """One sampling instant t_k of a synchronous protocol and what holds until t_{k+1}."""

    k: int
    t_s: float  #: t_k, mission seconds
    period_s: float  #: t_{k+1} − t_k: m_k h (Ch. 3) or the dwell time (Ch. 5, 6)
    multiple: int | None  #: m_k ∈ Γ (Ch. 3), None for the dwell protocols
    graph_index: int  #: which of the mission's graphs G(t_k) is
    full_graph: Graph  #: G(t_k) as the schedule has it
    graph: Graph  #: G(t_k) among the agents taking part
    gains: Gains | None  #: β_k (and α_k) of Lemma 3.1 or (3.16)–(3.17); None for the dwell protocols

    @property
    def beta(self) -> float | None:
        return self.gains.beta if self.gains is not None else None

    @property
    def alpha(self) -> float | None:
        return self.gains.alpha if self.gains is not None else None

    def record(self, ids: Sequence[int] = (), positions: np.ndarray | None = None,
               velocities: np.ndarray | None = None) -> dict[str, Any]:
        """The round as its runs record it: k, t_k, the period, the graph's index, m_k, β_k,
        α_k and, given the agents ``ids`` sampled, their states at t_k (``positions`` and
        ``velocities``, (N, 2), keyed by id): what :mod:`mission.agreement` judges."""
        out: dict[str, Any] = {
            "k": self.k, "t_s": self.t_s, "period_s": self.period_s, "graph": self.graph_index,
            "m": self.multiple, "beta": None if self.beta is None else float(self.beta),
            "alpha": None if self.alpha is None else float(self.alpha)}
        if positions is not None:
            out["agents"] = [int(i) for i in ids]
            out["positions"] = {str(i): [float(c) for c in p] for i, p in zip(ids, positions)}
        if velocities is not None:
            out["velocities"] = {str(i): [float(c) for c in p] for i, p in zip(ids, velocities)}
        return out


class Rounds:
    """The rounds of a synchronous mission (Ch. 3, 5, 6), one :meth:`next` per t_k.

    - m_k is drawn uniformly from Γ by a generator of its own, seeded
      ``[seed, SAMPLING_STREAM]``, so the graphs and gains do not change the draws;
    - G(t_k) is the schedule's graph for k (:meth:`mission.missionfile.Mission.schedule`);
    - the gains are :class:`mission.sampling.GainPolicy`'s over the Laplacian of G(t_k)
      among the agents taking part: β_k of Lemma 3.1 for (3.2)–(3.3), α_k and β_k of
      (3.16)–(3.17) with m_{k−1} and m_k for (3.8)–(3.9) (m_{−1} = m_0); none for the
      averages (5.18), (6.6).
    """

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.schedule = mission.schedule()
        s = mission.sampling
        self.policy = GainPolicy(s.h_s, s.multiples, s.beta, s.alpha) if s is not None else None
        self.second_order = mission.protocol == Protocol.SAMPLED_SECOND_ORDER
        self._rng = np.random.default_rng([mission.seed, SAMPLING_STREAM])
        self._m_prev: int | None = None
        self.k = -1  #: the last round's k

    def next(self, t_s: float, among: Collection[int] | None = None) -> Round:
        """Round k + 1, at t_k = ``t_s``, over the agents ``among`` (None: all of them)."""
        self.k += 1
        s = self.mission.sampling
        if s is not None:
            multiple = int(s.multiples[self._rng.integers(len(s.multiples))])
            period = multiple * s.h_s
        else:
            multiple, period = None, self.mission.dwell.period_s
        index = self.schedule.index(self.k)
        full = self.schedule.graphs[index]
        gone = [] if among is None else [i for i in full.ids if i not in among]
        graph = full.without(gone) if gone else full
        gains = None
        if self.policy is not None and graph.size:
            lap = graph.laplacian()
            if self.second_order:
                m_prev = multiple if self._m_prev is None else self._m_prev
                gains = self.policy.second_order(lap, m_prev, multiple)
            else:
                gains = self.policy.first_order(lap, multiple)
        if multiple is not None:
            self._m_prev = multiple
        return Round(self.k, t_s, period, multiple, index, full, graph, gains)


def network_model(mission: Mission) -> NetworkModel:
    """The event-triggered mission's network: delays τ ∈ [min, max] and losses, drawn by a
    generator seeded with the mission's seed."""
    e = mission.event
    return NetworkModel(e.max_delay_s, e.min_delay_s, mission.network.loss_probability, mission.seed)
