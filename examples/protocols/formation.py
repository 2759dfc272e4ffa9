"""Formation keeping: the group agrees where its shape goes, and each agent takes its place.

Each agent i has an offset d_i, its place in the shape (``[formation] offsets``, one pair
per agent in ``[[agents]]`` order). It exchanges z_i = x_i − d_i, where the shape would be
if agent i were at its place, and runs Chapter 3's first-order consensus on z, sampled
every h:

    u_i = −β Σ_j a_ij (z_i − z_j),    held from t_k to t_{k+1} = t_k + h  (3.2)

As the z_i agree on one z*, agent i settles at z* + d_i: the shape, anywhere on the floor
(with an undirected graph, around where the agents started, as Σ z_i does not change).

This file is all there is to the protocol: copy it, change the rule, name it in a mission
file as ``protocol = "./formation.py:Formation"``. What Concord asks of it is in
docs/protocols.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from mission.files.bounds import PERIOD, ROTATE_SPEED, Bound
from mission.maths.conditions import Condition, possible_graphs, spanning_tree_always
from mission.protocols import SynchronousProtocol
from mission.protocols.parts import Motion, Tick, number, per_agent


def gain_bound(graph, h_s: float) -> float:
    """β < 1 / (h max_i Σ_j a_ij) keeps I − h β L stochastic with a positive diagonal (Lemma 3.1)."""
    degree = float(np.diag(graph.laplacian()).max(initial=0.0))
    return np.inf if degree == 0 else 1.0 / (h_s * degree)


@dataclass(frozen=True)
class Formation(SynchronousProtocol):
    """Formation keeping: consensus on x_i − d_i (3.2), sampled every h; Rotate&Run on robots."""

    name: ClassVar[str] = "formation"
    table: ClassVar[str] = "formation"
    common: ClassVar[tuple[str, ...]] = ("beta",)

    offsets: tuple[tuple[float, float], ...] = per_agent(
        Bound(-100.0, 100.0, "m", why="within the arena"), "where each agent sits in the shape", symbol="d_i")
    h_s: float = number(PERIOD, "sampling period", default=1.0, symbol="h")
    beta: float | None = number(Bound(0.0, 1e6, "1/s", low_open=True, why="positive"),
                                "consensus gain; auto: half of 1 / (h max_i Σ_j a_ij)", auto=True, symbol="β")
    rotate_speed_mps: float = number(ROTATE_SPEED, "robots' wheel speed turning in place", default=0.2,
                                     symbol="v̄")

    @property
    def longest_period_s(self) -> float:
        return self.h_s

    def shape(self, mission) -> np.ndarray:
        return np.array(self.offsets)

    def agent_parameters(self, mission, index: int) -> tuple[float, ...]:
        """d_i: what agent i needs on board to turn z back into where it goes."""
        return self.offsets[index]

    def conditions(self, mission) -> list[Condition]:
        """Theorem 3.1 on z: a spanning tree in every graph, and β inside Lemma 3.1's bound."""
        schedule = mission.schedule()
        bound = min(gain_bound(g, self.h_s) for _, g in possible_graphs(schedule))
        beta = 0.5 * bound if self.beta is None else self.beta
        return [spanning_tree_always(schedule, "Theorem 3.1 on x_i − d_i"),
                Condition("Lemma 3.1", "β keeps I − h β L stochastic with a positive diagonal", 0 < beta < bound,
                          f"β = {beta:.4g} {'<' if beta < bound else '≥'} 1 / (h max_i Σ_j a_ij) = {bound:.4g}",
                          {"beta": beta, "beta_bound": bound})]

    def tick(self, k: int, graph, rng: np.random.Generator, previous: Tick | None) -> Tick:
        beta = 0.5 * gain_bound(graph, self.h_s) if self.beta is None else self.beta
        beta = float(beta) if np.isfinite(beta) else 1.0  # nobody has a neighbour: nothing moves
        return Tick(self.h_s, (beta,), {"beta": beta})

    @classmethod
    def exchange(cls, p: np.ndarray, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """z_i = x_i − d_i."""
        return position - p

    @classmethod
    def step(cls, z: np.ndarray, graph, p: np.ndarray, common: tuple[float, ...], period_s: float) -> Motion:
        """(3.2) on z: agent i drifts from z_i + d_i (where it is) at u_i = −β (L z)_i."""
        (beta,) = common
        return Motion.drift(z + p, -beta * (graph.laplacian() @ z))

    def theorem_line(self, mission, parameter: str) -> tuple[float, str] | None:
        if parameter != "beta":
            return None
        bound = min(gain_bound(g, self.h_s) for _, g in possible_graphs(mission.schedule()))
        return bound, "Lemma 3.1: β = 1 / (h max_i Σ_j a_ij)"
