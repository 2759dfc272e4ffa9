"""Chapter 3: consensus under non-uniform synchronous sampling, first and second order.

All agents are sampled together at t_k; the next instant is t_{k+1} = t_k + m_k h with
m_k drawn uniformly from Γ (:attr:`FirstOrder.multiples`) by the mission's own stream.
The ground station picks the common gains over L(t_k) (:class:`~mission.protocols.sampled.gains.GainPolicy`:
β_k of Lemma 3.1; α_k, β_k of (3.16)–(3.17)) and each agent moves by (3.2)–(3.3), or
(3.6)–(3.9), until t_{k+1}: robots by Rotate&Run (Algorithms 3.1, 3.2), quadrotors along
the integrator's setpoint. The math is in :mod:`~mission.protocols.sampled.gains`, the
conditions in :mod:`~mission.protocols.sampled.conditions`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from mission.files import bounds as B
from mission.files.bounds import Bound
from mission.maths.conditions import Condition, spanning_tree_always
from mission.maths.linear_agents import Qbot
from mission.protocols.base import SynchronousProtocol
from mission.protocols.parts import ROTATE_SPEED_DOC, Motion, ParameterError, Tick, integers, number
from mission.protocols.sampled import conditions as C
from mission.protocols.sampled.gains import GainPolicy
from mission.vocabulary import Kind, RobotScheme

if TYPE_CHECKING:
    from mission.files.missionfile import AgentSpec, Mission
    from mission.maths.graphs import Graph

_MULTIPLE = Bound(1, 1_000_000, integer=True, why="and h_s × m at most an hour")
_PER_S, _PER_S2 = replace(B.GAIN, unit="1/s"), replace(B.GAIN, unit="1/s²")


@dataclass(frozen=True)
class FirstOrder(SynchronousProtocol):
    """Non-uniform sampling, single integrators: u_i = −β_k Σ_j a_ij (x_i − x_j) (3.2), held to t_{k+1}."""

    name: ClassVar[str] = "sampled-first-order"
    table: ClassVar[str] = "sampling"
    common: ClassVar[tuple[str, ...]] = ("beta",)
    robot_scheme: ClassVar[RobotScheme] = RobotScheme.ROTATE_RUN
    theorem: ClassVar[str] = "Theorem 3.1"

    h_s: float = number(B.PERIOD, "base sampling period", symbol="h")
    multiples: tuple[int, ...] = integers(_MULTIPLE, "Γ, the multiples m_k of h drawn for each period", symbol="m_k")
    beta: float | None = number(_PER_S, "common gain of (3.2); auto: half Lemma 3.1's bound", symbol="β", auto=True)
    rotate_speed_mps: float | None = number(B.ROTATE_SPEED, ROTATE_SPEED_DOC, symbol="v̄", auto=True)

    def check(self, agents: tuple[AgentSpec, ...]) -> None:
        for n, m in enumerate(self.multiples):
            if self.h_s * m > B.MAX_TIME_S:
                raise ParameterError(f"multiples[{n}]", f"h_s · {m} = {self.h_s * m:g} s is beyond {B.MAX_TIME_S:g} s")

    @property
    def policy(self) -> GainPolicy:
        """How the ground station picks the gains at each t_k."""
        return GainPolicy(self.h_s, self.multiples, self.beta, getattr(self, "alpha", None))

    @property
    def longest_period_s(self) -> float:
        return max(self.multiples) * self.h_s

    @property
    def turn_window_s(self) -> float:
        """The shortest period min(Γ) h: Section 3.3.1's ΔT ≤ t_{k+1} − t_k at its tightest."""
        return min(self.multiples) * self.h_s

    def conditions(self, mission: Mission) -> list[Condition]:
        schedule = mission.schedule()
        return [spanning_tree_always(schedule, self.theorem), C.first_order_gains(self.policy, schedule),
                C.turning_time(mission, self, "Section 3.3.1")]

    def _multiple(self, rng: np.random.Generator) -> int:
        return int(self.multiples[rng.integers(len(self.multiples))])

    def tick(self, k: int, graph: Graph, rng: np.random.Generator, previous: Tick | None) -> Tick:
        """m_k ∈ Γ drawn, β_k of Lemma 3.1 over L(t_k) (NaN with nobody to sample)."""
        m = self._multiple(rng)
        if not graph.size:
            return Tick(m * self.h_s, (float("nan"),), {"m": m, "beta": None, "alpha": None})
        beta = float(self.policy.first_order(graph.laplacian(), m).beta)
        return Tick(m * self.h_s, (beta,), {"m": m, "beta": beta, "alpha": None})

    @classmethod
    def step(cls, z: np.ndarray, graph: Graph, p: np.ndarray, common: tuple[float, ...], period_s: float) -> Motion:
        """(3.2): x_i drifts at u_i = −β_k (L x)_i, to x̂_i(t_{k+1}) of (3.3)."""
        (beta,) = common
        return Motion.drift(z, -beta * (graph.laplacian() @ z))

    def theorem_line(self, mission: Mission, parameter: str) -> tuple[float, str] | None:
        if parameter != "beta":
            return None
        bound = C.first_order_gains(self.policy, mission.schedule()).numbers["beta_bound"]
        return bound, "Lemma 3.1: β = 1 / (m_k h Σ_j a_ij)"


@dataclass(frozen=True)
class SecondOrder(FirstOrder):
    """Non-uniform sampling, double integrators: u_i = −α_k v_i − β_k Σ_j a_ij (x_i − x_j) (3.8)."""

    name: ClassVar[str] = "sampled-second-order"
    exchanged: ClassVar[tuple[str, ...]] = ("x", "y", "vx", "vy")
    common: ClassVar[tuple[str, ...]] = ("beta", "alpha")
    robot_scheme: ClassVar[RobotScheme] = RobotScheme.ROTATE_RUN_VELOCITY
    theorem: ClassVar[str] = "Theorem 3.2"

    beta: float | None = number(_PER_S2, "common position gain of (3.8); auto: half (3.17)'s bound", symbol="β",
                                auto=True)
    alpha: float | None = number(_PER_S, "common velocity gain of (3.8); auto: γ / (m_k h), γ mid of (3.16)",
                                 symbol="α", auto=True)

    def conditions(self, mission: Mission) -> list[Condition]:
        schedule, policy = mission.schedule(), self.policy
        robots = any(a.kind == Kind.ROVER for a in mission.agents)
        turning = [C.second_order_gains_turning(policy, schedule, Qbot().max_rotation_time_s(self.rotate_speed()),
                                                self.rotate_speed())] if robots else []
        return [spanning_tree_always(schedule, self.theorem), C.held_for_two_samples(schedule),
                C.second_order_gains(policy, schedule), *turning, C.turning_time(mission, self, "Section 3.3.2")]

    def tick(self, k: int, graph: Graph, rng: np.random.Generator, previous: Tick | None) -> Tick:
        """m_k ∈ Γ drawn, α_k and β_k of (3.16)–(3.17) with m_{k−1} and m_k (m_{−1} = m_0)."""
        m = self._multiple(rng)
        m_prev = m if previous is None else previous.record["m"]
        if not graph.size:
            return Tick(m * self.h_s, (float("nan"),) * 2, {"m": m, "beta": None, "alpha": None})
        gains = self.policy.second_order(graph.laplacian(), m_prev, m)
        assert gains.alpha is not None  # second-order gains carry α
        beta, alpha = float(gains.beta), float(gains.alpha)
        return Tick(m * self.h_s, (beta, alpha), {"m": m, "beta": beta, "alpha": alpha})

    @classmethod
    def step(cls, z: np.ndarray, graph: Graph, p: np.ndarray, common: tuple[float, ...], period_s: float) -> Motion:
        """(3.8): x_i, v_i under u_i = −α_k v_i − β_k (L x)_i, to (3.9) at t_{k+1}."""
        beta, alpha = common
        x, v = z[:, :2], z[:, 2:]
        return Motion.accelerate(x, v, -alpha * v - beta * (graph.laplacian() @ x))

    def theorem_line(self, mission: Mission, parameter: str) -> tuple[float, str] | None:
        return None  # (3.16)–(3.17) bound β with α and ρ_i together: no closed-form line
