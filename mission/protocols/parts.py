"""The pieces a protocol is made of: its parameters, a round's tick and the agents' motion,
and what an asynchronous protocol's agents are.

:mod:`mission.protocols.base` is the contract; these are the values that cross it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from mission.files.bounds import Bound
from mission.maths.linear_agents import Qbot

if TYPE_CHECKING:
    from mission.command_line import Record

#: The most values any vector on the wire carries: an exchanged state, a round's common
#: values, an agent's parameters (CONCORD_STATE_VECTOR and CONCORD_SETUP hold 32 floats).
MAX_VALUES = 32
#: a parameter a mission file must give
REQUIRED = dataclasses.MISSING


@dataclass(frozen=True)
class Parameter:
    """One parameter of a protocol, read from its TOML table by its field's name.

    ``kind`` is how it is written: ``number`` (a float), ``integer``, ``integers`` (a
    non-empty array of integers), ``per_agent`` (an array of ``shape`` numbers for each
    agent, in ``[[agents]]`` order: a tuple of tuples). ``auto``: the string ``"auto"``
    (or leaving it out) gives ``None``, for the protocol to choose. Every number must lie
    in ``bound``; ``symbol`` and ``doc`` say what it is (docs, ``concord mission
    protocols``, a sweep's axis label), ``bound.unit`` in what.
    """

    kind: str
    bound: Bound
    doc: str
    symbol: str = ""
    auto: bool = False
    shape: int = 1

    @property
    def unit(self) -> str:
        return self.bound.unit

    def label(self) -> str:
        """How a figure's axis names it: ``"σ, trigger parameter (4.5)"``, ``"h, check period (s)"``
        (its doc up to a semicolon)."""
        what = self.doc.split(";")[0]
        unit = f" ({self.unit})" if self.unit else ""
        return f"{self.symbol}, {what}{unit}" if self.symbol else f"{what}{unit}"


# _field and the four below take and return Any, as dataclasses.field does: a default of the
# parameter's own type, and a field that stands where a float, an int or a tuple is declared
def _field(kind: str, bound: Bound, doc: str, default: Any, **options: Any) -> Any:
    meta = {"concord": Parameter(kind, bound, doc, **options)}
    if isinstance(default, (list, dict)):
        raise TypeError("a parameter's default must be immutable (a tuple)")
    return dataclasses.field(default=default, metadata=meta)


DEFAULT_ROTATE_SPEED_MPS = 0.2  #: v̄ of a protocol without a ``rotate_speed_mps``: the Qbot's RR_ROT_SPEED
#: what a protocol's ``rotate_speed_mps`` parameter says of itself (``concord mission protocols``)
ROTATE_SPEED_DOC = ("robots' wheel speed turning in place; auto: the least from 0.2 m/s that turns 90° within the "
                    "shortest period, at most 0.5 m/s")


def auto_rotate_speed(window_s: float) -> float:
    """v̄ of ``rotate_speed_mps = "auto"``: the least speed from :data:`DEFAULT_ROTATE_SPEED_MPS`
    up at which a robot's 90° turn in place, π d / (4 v̄) (Section 3.3.1), ends within
    ``window_s``, at most the Qbot's wheel limit (where even that is too slow, the turning
    condition then says so)."""
    robot = Qbot()
    return min(robot.max_wheel_speed_mps, max(DEFAULT_ROTATE_SPEED_MPS, robot.rotate_speed_to_turn_within(window_s)))


def number(
    bound: Bound, doc: str, *, default: Any = REQUIRED, symbol: str = "", auto: bool = False,  # Any: as _field's
) -> Any:  # Any: as _field's
    """A float parameter in ``bound`` (``auto``: ``"auto"`` or absent gives None)."""
    return _field("number", bound, doc, None if auto else default, symbol=symbol, auto=auto)


def integer(bound: Bound, doc: str, *, default: Any = REQUIRED, symbol: str = "") -> Any:  # Any: as _field's
    """A whole-number parameter in ``bound``."""
    return _field("integer", bound, doc, default, symbol=symbol)


def integers(bound: Bound, doc: str, *, default: Any = REQUIRED, symbol: str = "") -> Any:  # Any: as _field's
    """A non-empty array of whole numbers, each in ``bound``: a tuple of ints."""
    return _field("integers", bound, doc, default, symbol=symbol)


def per_agent(bound: Bound, doc: str, *, shape: int = 2, symbol: str = "") -> Any:  # Any: as _field's
    """``shape`` numbers in ``bound`` for each agent, one entry per ``[[agents]]`` entry in
    its order: a tuple of tuples (required: an agent's part has no default)."""
    return _field("per_agent", bound, doc, REQUIRED, symbol=symbol, shape=shape)


class ParameterError(ValueError):
    """A protocol's parameters that do not go together (from :meth:`Protocol.check`):
    ``field`` is the parameter's name in the table (``"offsets[2]"``, ``"min_delay_s"``)
    or, starting with ``agents``, a field of an agent (``"agents[1].start_s"``)."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field, self.problem = field, problem


@dataclass(frozen=True)
class Tick:
    """What one round of a synchronous protocol holds for every agent until the next:
    its period t_{k+1} − t_k, the ``common`` values every agent is sent (the common gains
    β_k, α_k of Ch. 3; none for the averages of Ch. 5, 6) and what a run records of it
    (JSON-ready: ``{"m": 3, "beta": 0.4}``)."""

    period_s: float
    common: tuple[float, ...] = ()
    record: Record = dataclasses.field(default_factory=dict)


@dataclass(frozen=True)
class Motion:
    """What agents do from t_k on, one row each: the horizontal setpoint
    x0 + τ v0 + τ²/2 a, τ = t − t_k (metres, arena frame), a quadrotor flies along.

    A robot's Rotate&Run scheme is handed, as its protocol's scheme takes it, the
    setpoint's end :meth:`target` at t_{k+1}, its end velocity or its start velocity v0
    (:class:`~mission.vocabulary.RobotScheme`). Ideal agents move along the setpoint, or,
    when it does not start where they are (a target to go to, ``v0 = a = 0``), straight
    to where it ends (:meth:`ideal`).
    """

    x0: np.ndarray
    v0: np.ndarray
    a: np.ndarray

    @classmethod
    def drift(cls, x: np.ndarray, u: np.ndarray) -> Motion:
        """Integrators from ``x`` at the velocity ``u`` (3.2), (4.2)."""
        x = np.asarray(x, dtype=float)
        return cls(x, np.asarray(u, dtype=float), np.zeros_like(x))

    @classmethod
    def accelerate(cls, x: np.ndarray, v: np.ndarray, u: np.ndarray) -> Motion:
        """Double integrators from ``x`` at ``v`` under the acceleration ``u`` (3.6)."""
        return cls(np.asarray(x, dtype=float), np.asarray(v, dtype=float), np.asarray(u, dtype=float))

    @classmethod
    def go_to(cls, target: np.ndarray) -> Motion:
        """Each agent to its ``target`` by t_{k+1} (5.18), (6.6)."""
        target = np.asarray(target, dtype=float)
        return cls(target, np.zeros_like(target), np.zeros_like(target))

    def at(self, tau_s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The setpoint and its velocity τ seconds after t_k (τ a scalar, or (T, 1, 1) for a series)."""
        return self.x0 + tau_s * self.v0 + 0.5 * tau_s**2 * self.a, self.v0 + tau_s * self.a

    def target(self, period_s: float) -> np.ndarray:
        """Where the setpoint ends at t_{k+1}."""
        return self.at(period_s)[0]

    def end_velocity(self, period_s: float) -> np.ndarray:
        """How fast it moves at t_{k+1}."""
        return self.at(period_s)[1]

    def ideal(self, start: np.ndarray, tau_s: np.ndarray, period_s: float) -> np.ndarray:
        """Ideal agents at ``start`` (N, 2) at t_k, τ (T, 1, 1) later: on the setpoint where it
        starts at them, else on the straight line from ``start`` to where it ends."""
        along = self.at(tau_s)[0]
        on_it = np.all(start == self.x0, axis=-1, keepdims=True)
        if on_it.all():
            return along
        return np.where(on_it, along, start + (tau_s / period_s) * (self.target(period_s) - start))

    def __getitem__(self, rows: Any) -> Motion:  # Any: any numpy index of the first axis
        """The motion of some agents: ``rows`` indexes the first axis (an index, a mask)."""
        return Motion(self.x0[rows], self.v0[rows], self.a[rows])


class AsynchronousAgent(Protocol):
    """A vehicle's side of an asynchronous protocol, from its p_i
    (:meth:`~mission.protocols.base.AsynchronousProtocol.agent`): its trigger, the values it
    holds of itself and its neighbours, and its input u_i."""

    checks: int  #: trigger checks so far
    broadcasts: int  #: broadcasts so far, the one at t_0^i included

    @property
    def period_s(self) -> float:
        """h: the time between two checks."""

    @property
    def started(self) -> bool:
        """Whether t_0^i has passed."""

    @property
    def sample(self) -> np.ndarray:
        """x_i at the last event, per axis: the values of the latest broadcast."""

    def start(self, position: np.ndarray) -> np.ndarray:
        """t_0^i: sample ``position`` (2,); the axes to broadcast."""

    def check(self, position: np.ndarray) -> np.ndarray:
        """A check instant: the trigger at ``position``; the axes that fired (to broadcast)."""

    def own_delivered(self, value: np.ndarray, axes: np.ndarray) -> None:
        """Its own broadcast of ``value`` on ``axes`` has been delivered."""

    def receive(self, sender: int, value: np.ndarray, axes: np.ndarray, weight: float) -> None:
        """Neighbour ``sender``'s broadcast of ``value`` on ``axes`` arrived, a_ij = ``weight``."""

    def accumulate(self, u: np.ndarray, dt_s: float) -> None:
        """The trigger integrates the agent's input ``u`` (2,) held over ``dt_s``."""

    def control(self) -> np.ndarray:
        """u_i (2,), m/s, from the values it holds."""


class AsynchronousFleet(Protocol):
    """Every agent of an asynchronous protocol and the network on one clock
    (:meth:`~mission.protocols.base.AsynchronousProtocol.fleet`), for the ideal run and the in-process fleet."""

    events: list[Record]  #: checks, broadcasts and deliveries
    broadcasts: dict[int, int]  #: agent id → broadcasts so far
    checks: dict[int, int]  #: agent id → trigger checks so far

    def next_time(self) -> float | None:
        """When the next check or delivery is due, s (None: nothing more)."""

    def process(self, t_s: float, positions: np.ndarray) -> set[int]:
        """Every check and delivery due at ``t_s`` with the agents at ``positions`` (N, 2);
        the agents whose input changed."""

    def controls(self) -> np.ndarray:
        """Every agent's u_i, (N, 2), m/s."""

    def accumulate(self, u: np.ndarray, dt_s: float) -> None:
        """The triggers integrate the inputs ``u`` (N, 2) held over ``dt_s``."""

    def summary(self) -> Mapping[str, object]:
        """Counts for a run's summary."""
