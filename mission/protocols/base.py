"""The contract of a consensus protocol: everything Concord asks of one (docs/protocols.md).

A protocol is a frozen dataclass deriving from :class:`SynchronousProtocol` (the ground
station samples every agent at each t_k and relays the states: Ch. 3, 5, 6) or from
:class:`AsynchronousProtocol` (each vehicle checks a trigger on its own clock and the
network relays its broadcasts: Ch. 4). Its fields are its parameters, declared with
:func:`~mission.protocols.parts.number` and its kin and read from the mission file's
``[table]``. Where each part runs: :meth:`~Protocol.check`, :meth:`~Protocol.conditions`,
:meth:`~SynchronousProtocol.tick` and :meth:`~SynchronousProtocol.exchange` on the ground
(or in the ideal run); :meth:`~SynchronousProtocol.step` and :meth:`~AsynchronousProtocol.agent`
on every vehicle too, which knows only its own :meth:`~Protocol.agent_parameters` and what
it is sent, so they are class methods: they use their arguments and the class's
constants, never a mission's parameters.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from mission.protocols import parts
from mission.protocols.parts import AsynchronousAgent, AsynchronousFleet, Motion, Parameter, Tick
from mission.vocabulary import Controller, RobotScheme

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mission.command_line import Record
    from mission.files.missionfile import AgentSpec, Mission
    from mission.files.summary import RunSummary
    from mission.maths.agreement import Agreement
    from mission.maths.conditions import Condition
    from mission.maths.graphs import Graph
    from mission.maths.ideal import IdealRun
    from mission.maths.network import NetworkModel

@dataclasses.dataclass(frozen=True)
class Protocol(abc.ABC):
    """What every protocol is; the two families below say how its agents exchange states."""

    name: ClassVar[str]  #: what a mission file's ``protocol`` and a run's summary call it
    table: ClassVar[str | None] = None  #: the TOML table its parameters are read from
    synchronous: ClassVar[bool]
    robot_scheme: ClassVar[RobotScheme] = RobotScheme.ROTATE_RUN  #: how a robot executes it
    controller: ClassVar[Controller | None] = None  #: the quadrotors' flight law (None: the vehicle's own)
    safety_height_m: ClassVar[float] = 0.5  #: where quadrotors fly, m

    def __str__(self) -> str:
        return self.name

    def __reduce__(self) -> tuple[Any, ...]:  # Any: pickle's (callable, arguments), as object's
        """Pickled as where it loads from and its values (a worker of a sweep loads it again)."""
        from mission.protocols import rebuild, source

        return rebuild, (source(type(self)).spec, {f.name: getattr(self, f.name) for f in dataclasses.fields(self)})

    @classmethod
    def parameters(cls) -> dict[str, Parameter]:
        """Its parameters by field name, in the order they are declared."""
        return {f.name: f.metadata["concord"] for f in dataclasses.fields(cls) if "concord" in f.metadata}

    def check(self, agents: tuple[AgentSpec, ...]) -> None:  # noqa: B027 (a hook: no check unless a protocol has one)
        """Refuse parameters that do not go together, or with these agents, by raising
        :class:`~mission.protocols.parts.ParameterError` (each is in range already)."""

    def conditions(self, mission: Mission) -> list[Condition]:
        """The convergence conditions it rests on, in the order its theory states them
        (``concord mission check``; a failing one stops ``concord up`` without --override)."""
        return []

    @property
    @abc.abstractmethod
    def longest_period_s(self) -> float:
        """The longest time between two exchanges: how long consensus must hold to be declared."""

    def rotate_speed(self) -> float:
        """v̄, the robots' wheel speed turning in place: its ``rotate_speed_mps`` parameter;
        for ``"auto"`` (None) :func:`auto_rotate_speed` over :attr:`turn_window_s`; a
        protocol without the parameter turns at :data:`~mission.protocols.parts.DEFAULT_ROTATE_SPEED_MPS`."""
        given = getattr(self, "rotate_speed_mps", parts.DEFAULT_ROTATE_SPEED_MPS)
        return float(given) if given is not None else parts.auto_rotate_speed(self.turn_window_s)

    @property
    def turn_window_s(self) -> float:
        """The least time a robot has to turn in place between two exchanges (Section 3.3.1's
        m_k h): by default the longest period."""
        return self.longest_period_s

    def agent_parameters(self, mission: Mission, index: int) -> tuple[float, ...]:
        """What agent ``index`` (in ``[[agents]]`` order) needs of the parameters on board:
        its p_i, sent in its setup (at most 32 numbers)."""
        return ()

    def shape(self, mission: Mission) -> np.ndarray | None:
        """Where each agent is to be relative to the others, (N, 2) in ``[[agents]]`` order: the
        offsets d_i of a formation; None (the default) for a rendezvous, where they meet. Every
        verdict on positions judges x_i − d_i (:func:`mission.maths.criteria.relative`)."""
        return None

    def ideal(self, mission: Mission) -> IdealRun:
        """Its run on ideal agents (``concord mission simulate --ideal``): by default every
        agent moves exactly as its motion says (synchronous) or at its own held velocity."""
        from mission.maths import ideal

        return ideal.run_rounds(mission) if self.synchronous else ideal.run_events(mission)

    @abc.abstractmethod
    def agreement(self, mission: Mission, samples: list[Record], events: list[Record]) -> Agreement:
        """Whether the protocol drives the states it exchanged together in a run with these
        recorded ``samples`` (rounds) and ``events`` (broadcasts) (:mod:`mission.maths.agreement`)."""

    def report(self, run: IdealRun, summary: RunSummary, save: Callable[[Figure, str], Path]
               ) -> list[tuple[str, list[str], list[Path]]]:
        """Sections of its own in ``concord mission report``'s summary.md: (title, lines, figures),
        each figure a matplotlib figure handed to ``save(figure, "name.png")`` (its path)."""
        return []

    def theorem_line(self, mission: Mission, parameter: str) -> tuple[float, str] | None:
        """Where its theory puts the edge of convergence along ``parameter`` for ``mission``,
        and that line's label (a sweep draws it), or None."""
        return None


class SynchronousProtocol(Protocol):
    """Rounds: at every t_k the ground station samples each agent, takes :meth:`tick`, and
    sends every agent its own exchanged state z_i(t_k), its neighbours' z_j with a_ij and
    the common values; each agent then moves by :meth:`step` until t_{k+1}."""

    synchronous = True
    exchanged: ClassVar[tuple[str, ...]] = ("x", "y")  #: z_i's components ("vx", "vy": it samples velocities)
    common: ClassVar[tuple[str, ...]] = ()  #: the names of :attr:`Tick.common`'s values

    @abc.abstractmethod
    def tick(self, k: int, graph: Graph, rng: np.random.Generator, previous: Tick | None) -> Tick:
        """Round k over ``graph`` (G(t_k) among the agents taking part): its period and common
        values; ``rng`` is the mission's own stream for its draws, ``previous`` round k − 1's."""

    @classmethod
    def exchange(cls, p: np.ndarray, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """z_i of agents with parameters ``p`` (N, P) at ``position`` and ``velocity`` (N, 2):
        what is sampled and sent (by default x_i, and v_i if :attr:`exchanged` names it)."""
        return np.hstack([position, velocity]) if "vx" in cls.exchanged else position

    def agreement(self, mission: Mission, samples: list[Record], events: list[Record]) -> Agreement:
        """By the contraction of the first two components of z over every round (:mod:`mission.maths.agreement`)."""
        from mission.maths import agreement

        return agreement.verdict(agreement.round_pairs(mission, samples))

    @classmethod
    @abc.abstractmethod
    def step(cls, z: np.ndarray, graph: Graph, p: np.ndarray, common: tuple[float, ...], period_s: float) -> Motion:
        """How agents with exchanged states ``z`` (N, d) in ``graph``'s order move until
        t_{k+1}. A vehicle calls it on itself (row 0) and its neighbours: row 0 of the graph
        holds its a_ij, of ``p`` its own p_i, and only row 0 of the answer is used."""


class AsynchronousProtocol(Protocol):
    """Own clocks: agent i starts at t_0^i (its ``start_s``, before :attr:`check_period_s`),
    checks its trigger every h and broadcasts x_i when it fires; the network delivers each
    broadcast to the neighbours and back to the sender after one delay, and each agent
    drives at the velocity its :meth:`agent` holds (Algorithm 4.1)."""

    synchronous = False
    robot_scheme = RobotScheme.ROTATE_COMPENSATE_RUN

    @property
    @abc.abstractmethod
    def check_period_s(self) -> float:
        """h, the time between two checks of an agent's trigger."""

    @property
    def longest_period_s(self) -> float:
        return self.check_period_s

    @classmethod
    @abc.abstractmethod
    def agent(cls, p: tuple[float, ...]) -> AsynchronousAgent:
        """A vehicle's side, from its p_i: ``start(x)`` and ``check(x)`` (the axes to
        broadcast; ``sample`` their values), ``own_delivered(values, axes)``,
        ``receive(sender, values, axes, a_ij)``, ``accumulate(u, dt)``, ``control()`` (u_i),
        ``started``, ``checks`` and ``broadcasts`` (:class:`~mission.protocols.parts.AsynchronousAgent`)."""

    @abc.abstractmethod
    def network(self, mission: Mission) -> NetworkModel:
        """The :class:`~mission.maths.network.NetworkModel` that delays and loses the broadcasts."""

    @abc.abstractmethod
    def fleet(self, mission: Mission) -> AsynchronousFleet:
        """Every agent and the network on one clock, for the ideal run and the in-process
        fleet: ``next_time()``, ``process(t, x)`` (the agents whose input changed),
        ``controls()``, ``accumulate(u, dt)``, ``events``, ``broadcasts``, ``checks``,
        ``summary()`` (:class:`~mission.protocols.parts.AsynchronousFleet`)."""
