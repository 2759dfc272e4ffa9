"""An asynchronous protocol's side on a vehicle: its own mission clock, the checks of its
agent's trigger at t_0^i + k h, its broadcasts to the network, and the broadcasts the
network delivers (the flow is in :mod:`sitl.consensus`). The agent is the protocol's
(:meth:`mission.protocols.base.AsynchronousProtocol.agent`): Chapter 4's (4.5), (4.10)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, ParamSpec, TypeVar

import numpy as np

from mission.dialect.consensus import BROADCAST, StateVector
from mission.protocols.parts import AsynchronousAgent, Motion
from sitl.consensus.common import EPS_S, LIVE, Plan

if TYPE_CHECKING:
    from sitl.consensus.vehicle import VehicleConsensus

_P = ParamSpec("_P")
_R = TypeVar("_R")


class EventSide:
    """The asynchronous run of ``owner`` (a :class:`~sitl.consensus.VehicleConsensus`,
    whose set-up, state, problem counts and outbox it reads and adds to) with ``agent``,
    its protocol's agent built from the setup's p_i."""

    def __init__(self, owner: VehicleConsensus, agent: AsynchronousAgent) -> None:
        self.owner = owner
        self.agent = agent  #: this agent's trigger and x̂
        self.u = np.zeros(2)  #: the control (4.2) held since the last delivery
        self._clock_base: float | None = None  #: sim time at mission time 0
        self._paused_tau: float | None = None
        self._integrated_tau = 0.0
        self._next_check_tau = math.inf
        self._replan = False
        self._seq = 0
        self._unechoed: dict[int, tuple[np.ndarray, np.ndarray]] = {}  #: seq → (value, axes)
        self._last_seq: dict[int, int] = {}  #: neighbour → latest seq applied
        self.failed = False  #: the agent's own code raised once: it is not called again, the vehicle stands

    # --- the mission clock --------------------------------------------------------------

    def start(self, t_s: float, resume: bool) -> None:
        """The clock starts at ``t_s`` (first check at t_0^i), or resumes where it stopped."""
        paused = self._paused_tau
        if resume and paused is not None:
            self._clock_base = t_s - paused
        else:
            setup = self.owner.setup
            assert setup is not None, "an asynchronous run is of the mission set up"
            self._clock_base = t_s
            self._next_check_tau = setup.start_offset_s
        self._paused_tau = None
        self._replan = True

    def stop(self, t_s: float) -> None:
        """The clock stops at ``t_s`` (a pause, or the end), the trigger integrated to then."""
        tau = self.mission_time(t_s)
        self._integrate_to(tau)
        self._paused_tau = tau

    def mission_time(self, t_s: float) -> float:
        """The mission clock at sim time ``t_s``, s (0 before the start)."""
        if self._clock_base is None:
            return 0.0
        if self._paused_tau is not None:
            return self._paused_tau
        return max(0.0, t_s - self._clock_base)

    def next_check_s(self) -> float | None:
        """The sim time of the next check t_0^i + k h while the clock runs; None otherwise."""
        if self._clock_base is None or self._paused_tau is not None or not math.isfinite(self._next_check_tau):
            return None
        return self._clock_base + self._next_check_tau

    # --- deliveries -----------------------------------------------------------------------

    def on_delivery(self, t_s: float, msg: StateVector) -> None:
        """A DELIVERY: a neighbour's x̂_j, or the echo of our own (for this vehicle and
        mission: the owner has checked)."""
        self._guarded(self._deliver, t_s, msg)

    def _guarded(self, step: Callable[_P, _R], *args: _P.args, **kwargs: _P.kwargs) -> _R | None:
        """``step(*args)``, unless the agent has failed; when the agent's code raises, it is
        counted (``protocol_error``) and the vehicle stands for the rest of the mission."""
        if self.failed:
            return None
        try:
            return step(*args, **kwargs)
        except Exception:
            self.owner.problems["protocol_error"] += 1
            self.failed, self.u, self._replan = True, np.zeros(2), True
            return None

    def _deliver(self, t_s: float, msg: StateVector) -> None:
        c = self.owner
        problems = c.problems
        if c.state not in LIVE:
            problems["not_running"] += 1
            return
        if len(msg.values) != 2:
            problems["bad_length"] += 1
            return
        tau = self.mission_time(t_s)
        axes = np.array(msg.carried)
        values = np.where(axes, msg.values, 0.0)
        if msg.about == c.agent_id:
            echo = self._unechoed.pop(msg.k, None)
            if echo is None:
                problems["unknown_echo"] += 1
                return
            self._integrate_to(tau)
            self.agent.own_delivered(*echo)
        else:
            if not math.isfinite(msg.weight):  # a forward carries a_ij > 0
                problems["bad_weight"] += 1
                return
            last = self._last_seq.get(msg.about)
            if last is not None and not 0 < (msg.k - last) % 0x10000 < 0x8000:
                problems["stale_broadcast" if msg.k != last else "duplicate"] += 1
                return
            self._last_seq[msg.about] = msg.k
            self._integrate_to(tau)
            self.agent.receive(msg.about, values, axes, msg.weight)
        self.u = self.agent.control()
        self._replan = True

    def _integrate_to(self, tau: float) -> None:
        """The trigger integrates the held u_i up to mission time ``tau``."""
        if tau > self._integrated_tau:
            self.agent.accumulate(self.u, tau - self._integrated_tau)
            self._integrated_tau = tau

    # --- the tick -------------------------------------------------------------------------

    def tick(self, t_s: float, position: np.ndarray) -> Plan | None:
        """The checks due by ``t_s`` at ``position`` (m, (2,)), and a new plan when u_i changed
        (standing still once the agent has failed)."""
        if self.failed:
            if not self._replan:
                return None
            self._replan, self.owner.target = False, position
            return Plan(t_s, None, Motion.drift(position, self.u))
        plan = self._guarded(self._tick, t_s, position)
        return self.tick(t_s, position) if self.failed else plan

    def _tick(self, t_s: float, position: np.ndarray) -> Plan | None:
        agent, c = self.agent, self.owner
        h = agent.period_s
        tau = self.mission_time(t_s)
        while tau + EPS_S >= self._next_check_tau:
            at = self._next_check_tau
            self._next_check_tau = at + h
            if agent.started and tau - at > h:  # not ticked for a while (disarmed): skip
                c.problems["missed_check"] += 1
                continue
            self._integrate_to(at)
            if not agent.started:
                self._send(at, agent.start(position))  # t_0^i: Algorithm 4.1, step 1
            else:
                if self._unechoed:
                    c.problems["echo_missing"] += len(self._unechoed)
                    self._unechoed.clear()
                fired = agent.check(position)  # (4.5), (4.10)
                if fired.any():
                    self._send(at, fired)
        self._integrate_to(tau)
        if not self._replan:
            return None
        self._replan = False
        c.target = position + h * self.u
        return Plan(t_s, None, Motion.drift(position, self.u))  # Alg. 4.1

    def _send(self, tau: float, axes: np.ndarray) -> None:
        """A BROADCAST of the agent's sample on ``axes`` to the network (NaN on the others)."""
        c, setup = self.owner, self.owner.setup
        assert setup is not None, "an asynchronous run is of the mission set up"
        value = np.where(axes, self.agent.sample, np.nan)
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFFFF
        self._unechoed[seq] = (value, axes.copy())
        c.post(StateVector(0, setup.mission_id, setup.protocol, BROADCAST, seq,
                           int(round(tau * 1000.0)) & 0xFFFFFFFF, tuple(float(v) for v in value),
                           about=c.agent_id).message())
