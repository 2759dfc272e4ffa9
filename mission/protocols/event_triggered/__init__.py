"""Chapter 4: asynchronous event-triggered rendezvous with bounded delays.

Agent i starts at its own offset t_0^i ∈ [0, h), samples and broadcasts then, and checks
its integral-type trigger every h on its own clock, per axis (4.5), (4.10); the network
delivers each broadcast to the neighbours and back to the sender after one delay
τ ∈ [τ_min, τ_max] (or loses it). Between deliveries each agent drives at
u_i = −Σ_j ã_ij (x̂_i − x̂_j) (4.2), (4.7): robots by Rotate&Compensate&Run (Algorithm
4.1). The trigger and the network are in :mod:`~mission.protocols.event_triggered.trigger`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from mission.files import bounds as B
from mission.files.bounds import Bound
from mission.maths.conditions import Condition, undirected_connected
from mission.maths.network import NetworkModel
from mission.protocols.base import AsynchronousProtocol
from mission.protocols.event_triggered import conditions as C
from mission.protocols.event_triggered.trigger import EventAgent, EventNetwork
from mission.protocols.parts import ParameterError, number

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mission.command_line import Record
    from mission.files.missionfile import AgentSpec, Mission
    from mission.files.summary import RunSummary
    from mission.maths.agreement import Agreement
    from mission.maths.ideal import IdealRun


@dataclass(frozen=True)
class EventTriggered(AsynchronousProtocol):
    """Event-triggered rendezvous (4.2), (4.5), (4.7), (4.10) over a network with delays, Algorithm 4.1."""

    name: ClassVar[str] = "event-triggered"
    table: ClassVar[str] = "event"

    h_s: float = number(B.PERIOD, "check period", symbol="h")
    sigma: float = number(Bound(0.0, 1000.0, low_open=True, why="positive; the thesis's runs take 2.4"),
                          "trigger parameter (4.5)", symbol="σ")
    max_delay_s: float = number(Bound(0.0, B.MAX_TIME_S, "s", why="at most an hour"), "delay bound", symbol="τ_max")
    min_delay_s: float = number(Bound(0.0, B.MAX_TIME_S, "s", why="and at most max_delay_s"), "least delay",
                                default=0.0, symbol="τ_min")

    def check(self, agents: tuple[AgentSpec, ...]) -> None:
        if self.min_delay_s > self.max_delay_s:
            raise ParameterError("min_delay_s",
                                 f"must be <= max_delay_s ({self.max_delay_s!r}), got {self.min_delay_s!r}")
        for n, agent in enumerate(agents):
            if agent.start_s >= self.h_s:
                raise ParameterError(f"agents[{n}].start_s",
                                     f"must be < event.h_s ({self.h_s!r}), got {agent.start_s!r}")

    @property
    def check_period_s(self) -> float:
        return self.h_s

    def conditions(self, mission: Mission) -> list[Condition]:
        schedule = mission.schedule()
        return [undirected_connected(schedule, "Theorem 4.1"), C.rendezvous_bound(schedule, self.h_s, self.sigma),
                C.delay_bound({a.id: a.start_s for a in mission.agents}, self.max_delay_s, self.h_s)]

    def agent_parameters(self, mission: Mission, index: int) -> tuple[float, ...]:
        """(h, σ): what every vehicle's trigger needs."""
        return (self.h_s, self.sigma)

    @classmethod
    def agent(cls, p: tuple[float, ...]) -> EventAgent:
        h_s, sigma = p
        return EventAgent(h_s, sigma)

    def network(self, mission: Mission) -> NetworkModel:
        """Delays τ ∈ [τ_min, τ_max] and the ``[network]`` losses, drawn by a generator
        seeded with the mission's seed."""
        return NetworkModel(self.max_delay_s, self.min_delay_s, mission.network.loss_probability, mission.seed)

    def fleet(self, mission: Mission) -> EventNetwork:
        return EventNetwork(mission.schedule().graph(0), [a.start_s for a in mission.agents], self.h_s, self.sigma,
                            self.network(mission), mission.duration_s)

    def agreement(self, mission: Mission, samples: list[Record], events: list[Record]) -> Agreement:
        """Judged on :meth:`broadcast_pairs` (:mod:`mission.maths.agreement`)."""
        from mission.maths.agreement import verdict

        return verdict(self.broadcast_pairs(mission, events))

    def broadcast_pairs(self, mission: Mission,
                        events: list[Record]) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(x̂, x̂ − h L x̂) after every broadcast, once every agent has made its first one:
        where the held inputs (4.2) take the agents by the next check."""
        graph = mission.schedule().graph(0)
        lap, h = graph.laplacian(), self.h_s
        hats = np.full((graph.size, 2), np.nan)
        for e in events:
            if e.get("kind") != "broadcast":
                continue
            row = graph.index(e["agent"])
            for axis, name in enumerate("xy"):
                if e.get(name) and e.get(f"value_{name}") is not None:
                    hats[row, axis] = e[f"value_{name}"]
            if not np.isnan(hats).any():
                yield hats.copy(), hats - h * (lap @ hats)

    def report(self, run: IdealRun, summary: RunSummary, save: Callable[[Figure, str], Path]
               ) -> list[tuple[str, list[str], list[Path]]]:
        """Broadcast savings: the ratio to periodic sampling, when the trigger saved, the σ it
        saves from on ideal agents, and the broadcasts and checks (Figs. 4.8, 4.9)."""
        from mission.protocols.event_triggered.savings import broadcasts_figure, savings_lines

        figures = [save(broadcasts_figure(run), "broadcasts.png")] if any(
            e["kind"] == "check" for e in run.events) else []
        return [("Broadcast savings", savings_lines(run, summary), figures)]

    def theorem_line(self, mission: Mission, parameter: str) -> tuple[float, str] | None:
        """(4.11)'s σ at the mission's h, or its h at the mission's σ."""
        if parameter not in ("sigma", "h_s"):
            return None
        turns = C.rendezvous_turning_points(mission)
        if turns is None:
            return None
        return turns[0] if parameter == "sigma" else turns[1], "(4.11): 2h + 3σ/2 = 1/λ_N"
