"""Topology schedules: which graph G(t_k) is in force at every sampling instant k.

A schedule is deterministic for its seed and answers for any k in any order: the
random draws are made segment by segment from a seeded generator and remembered.
Each choice is held for ``switch_every`` consecutive samples (Theorem 3.2 needs a
switched graph to stay for the next two samples, i.e. ``switch_every ≥ 3``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mission.maths.graphs import Graph

SCHEDULES = ("fixed", "cycle", "random", "markov")


@dataclass
class TopologySchedule:
    """G(t_k) for every k.

    Parameters
    ----------
    kind
        ``fixed`` (one graph), ``cycle`` (through the list in order), ``random``
        (uniformly from the list) or ``markov`` (a Markov chain over the list).
    graphs
        The graphs the schedule chooses from, all over the same agents.
    switch_every
        Samples each choice is held for (≥ 1).
    seed
        Seed of the random and Markov draws.
    transition
        Row-stochastic matrix P with P[a, b] the probability of moving from graph a
        to graph b at a switch (``markov`` only).
    initial
        Index of the graph in force at k = 0 (``markov`` only; the others start at 0,
        except ``random``, whose first graph is drawn too).
    """

    kind: str
    graphs: Sequence[Graph]
    switch_every: int = 1
    seed: int = 0
    transition: np.ndarray | None = None
    initial: int = 0
    _segments: list[int] = field(default_factory=list, init=False, repr=False)
    _rng: np.random.Generator | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.kind not in SCHEDULES:
            raise ValueError(f"schedule must be one of {', '.join(SCHEDULES)}, got {self.kind!r}")
        if not self.graphs:
            raise ValueError("a schedule needs at least one graph")
        if self.kind == "fixed" and len(self.graphs) != 1:
            raise ValueError("a fixed schedule has exactly one graph")
        if self.switch_every < 1:
            raise ValueError("switch_every must be at least 1")
        ids = self.graphs[0].ids
        if any(g.ids != ids for g in self.graphs):
            raise ValueError("all graphs of a schedule must be over the same agents")
        if self.kind == "markov":
            p = np.asarray(self.transition, dtype=float) if self.transition is not None else None
            n = len(self.graphs)
            if p is None or p.shape != (n, n):
                raise ValueError(f"a markov schedule needs a {n}×{n} transition matrix")
            if (p < 0).any() or not np.allclose(p.sum(axis=1), 1.0):
                raise ValueError("transition matrix rows must be probabilities summing to 1")
            self.transition = p
        if not 0 <= self.initial < len(self.graphs):
            raise ValueError(f"initial graph index must be in 0..{len(self.graphs) - 1}")
        self._rng = np.random.default_rng(self.seed)

    def _segment_choice(self, segment: int) -> int:
        n = len(self.graphs)
        if self.kind == "fixed":
            return 0
        if self.kind == "cycle":
            return segment % n
        assert self._rng is not None  # made in __post_init__
        while len(self._segments) <= segment:
            if self.kind == "random":
                self._segments.append(int(self._rng.integers(n)))
            elif not self._segments:
                self._segments.append(self.initial)
            else:
                assert self.transition is not None  # a markov schedule's, checked in __post_init__
                row = self.transition[self._segments[-1]]
                self._segments.append(int(self._rng.choice(n, p=row)))
        return self._segments[segment]

    def index(self, k: int) -> int:
        """Index into ``graphs`` of G(t_k)."""
        if k < 0:
            raise ValueError("sample index k must be non-negative")
        return self._segment_choice(k // self.switch_every)

    def graph(self, k: int) -> Graph:
        """G(t_k), the graph in force from sample k to sample k + 1."""
        return self.graphs[self.index(k)]

    def possible_indices(self) -> tuple[int, ...]:
        """Indices of the graphs this schedule can ever put in force."""
        if self.kind != "markov":
            return tuple(range(len(self.graphs)))
        assert self.transition is not None  # a markov schedule's, checked in __post_init__
        reached, frontier = {self.initial}, [self.initial]
        while frontier:
            a = frontier.pop()
            for b in np.flatnonzero(self.transition[a] > 0):
                if int(b) not in reached:
                    reached.add(int(b))
                    frontier.append(int(b))
        return tuple(sorted(reached))

    def can_switch(self) -> bool:
        """Whether two different graphs can follow each other."""
        possible = [self.graphs[i] for i in self.possible_indices()]
        return any(g != possible[0] for g in possible[1:])
