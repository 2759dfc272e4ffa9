"""Missions run on ideal agents: each protocol's own agent model, no vehicle dynamics.

A protocol says how (:meth:`mission.protocols.base.Protocol.ideal`); by default

- a synchronous protocol's agents move exactly as its motion says from each t_k
  (:func:`run_rounds`): integrators under (3.2), so Ψ_k has λ_k = I (3.3), double
  integrators under (3.8), Π̂_k of (3.9), or straight to a target by t_{k+1} (6.6);
- an asynchronous protocol's agents drive at their held inputs between events, simulated
  event by event with the network's delays and losses, exact in between (:func:`run_events`).

Everything runs in simulated time; the same mission and seed give the same run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np
from scipy.spatial.distance import pdist

from mission.files.missionfile import Mission
from mission.files.summary import RunSummary, with_protocol_keys
from mission.maths.agreement import protocol_agreement
from mission.maths.rounds import Rounds, agent_parameters

if TYPE_CHECKING:
    from mission.command_line import Record
    from mission.protocols.base import AsynchronousProtocol, SynchronousProtocol

#: Spacing of the recorded time series, seconds (intervals are split evenly).
RECORD_STEP_S = 0.1



def spreads(xy: np.ndarray) -> np.ndarray:
    """max_ij ‖x_i − x_j‖ at each instant of ``xy`` (T, N, d), m (0 for fewer than two;
    NaN where a position is): an instant at a time, N²/2 distances each, never a T × N × N
    array (1000 agents over a minute would be gigabytes)."""
    return np.array([pdist(row).max() if len(row) > 1 else 0.0 for row in np.asarray(xy, dtype=float)])


@dataclass
class IdealRun:
    """What an ideal run produced: the time series and the protocol's own records."""

    mission: Mission
    times: np.ndarray  #: (T,) seconds
    positions: np.ndarray  #: (T, N, 2) metres, arena frame
    samples: list[Record] = field(default_factory=list)  #: one per t_k
    events: list[Record] = field(default_factory=list)  #: checks, broadcasts, deliveries
    broadcasts: dict[int, int] = field(default_factory=dict)
    event_checks: dict[int, int] | None = None
    extra: Record = field(default_factory=dict)
    _spread: np.ndarray | None = field(default=None, init=False, repr=False)

    def spread(self) -> np.ndarray:
        """max_ij ‖x_i − x_j‖ at every recorded time, metres (of x_i − d_i for a protocol
        that holds a shape, :meth:`~mission.protocols.base.Protocol.shape`)."""
        if self._spread is None:
            shape = self.mission.protocol.shape(self.mission)
            p = self.positions[:, :, :2]
            self._spread = spreads(p if shape is None else p - np.asarray(shape, dtype=float))
        return self._spread

    def time_to_consensus(self) -> float | None:
        """First time after which the spread stays below the mission's tolerance."""
        above = np.flatnonzero(self.spread() >= self.mission.tolerance_m)
        if len(above) == 0:
            return 0.0
        if above[-1] == len(self.times) - 1:
            return None
        return float(self.times[above[-1] + 1])

    def summary(self) -> RunSummary:
        """The JSON summary of ``concord mission simulate``."""
        ids = self.mission.ids
        ttc = self.time_to_consensus()
        agreement = protocol_agreement(self.mission, self.samples, self.events)
        out: RunSummary = {
            "name": self.mission.name,
            "protocol": self.mission.protocol.name,
            "model": "ideal",
            "duration_s": float(self.times[-1]),
            "reached": ttc is not None and agreement.holds,
            **agreement.as_dict(),
            "physical_rendezvous": ttc is not None,
            "time_to_consensus_s": ttc,
            "tolerance_m": self.mission.tolerance_m,
            "initial_average": [float(v) for v in self.positions[0].mean(axis=0)],
            "final_average": [float(v) for v in self.positions[-1].mean(axis=0)],
            "final": {str(i): [float(v) for v in p] for i, p in zip(ids, self.positions[-1])},
            "max_pairwise_distance_m": float(self.spread()[-1]),
            "broadcasts": {str(i): n for i, n in self.broadcasts.items()},
        }
        if self.samples:
            out["samples"] = len(self.samples)
        if self.event_checks is not None:
            out["event_checks"] = {str(i): n for i, n in self.event_checks.items()}
        with_protocol_keys(out, self.extra)
        if out.get("periodic_broadcasts"):  # an asynchronous protocol's: what its trigger saved
            out["broadcast_ratio"] = broadcast_ratio(out)
        return out


def broadcast_ratio(summary: RunSummary) -> float:
    """Broadcasts made over those periodic sampling would have made.

    An asynchronous protocol reports what periodic sampling would have sent
    (``periodic_broadcasts``: every agent at each of its checks every h, and at t_0^i);
    a synchronous one exchanges at every sampling instant, which is periodic sampling
    itself (non-uniform in Ch. 3), so its ratio is 1 by definition.
    """
    if not summary.get("periodic_broadcasts"):
        return 1.0
    made, periodic = broadcast_counts(summary)
    return made / max(1, periodic)


def broadcast_counts(summary: RunSummary) -> tuple[int, int]:
    """All agents' broadcasts in a run's ``summary``, and what periodic sampling at every
    check would have made (0 when the summary has no ``periodic_broadcasts``)."""
    return sum(summary["broadcasts"].values()), sum((summary.get("periodic_broadcasts") or {}).values())


class Recorder:
    """Collects positions at evenly split instants of each interval."""

    def __init__(self) -> None:
        self.times: list[np.ndarray] = []
        self.positions: list[np.ndarray] = []

    @staticmethod
    def offsets(dt_s: float) -> np.ndarray:
        n = max(1, int(np.ceil(dt_s / RECORD_STEP_S - 1e-9)))
        return np.arange(n) * (dt_s / n)

    def add(self, t0_s: float, offsets: np.ndarray, positions: np.ndarray) -> None:
        """Record `positions` (one row per instant) at `t0_s + offsets`."""
        self.times.append(t0_s + offsets)
        self.positions.append(positions)

    def finish(self, t_s: float, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Record the final `positions` at `t_s`; return all times and positions in order."""
        self.add(t_s, np.zeros(1), positions[None])
        return np.concatenate(self.times), np.concatenate(self.positions)


def initial_positions(mission: Mission) -> np.ndarray:
    """(N, 2) where the agents start."""
    return np.array([[a.x, a.y] for a in mission.agents], dtype=float)


def run_rounds(mission: Mission) -> IdealRun:
    """A synchronous protocol on ideal agents: at every t_k each agent's exchanged state is
    sampled from its position and velocity, and it moves exactly as the protocol's
    :class:`~mission.protocols.parts.Motion` says until t_{k+1} (:meth:`Motion.ideal`)."""
    protocol = cast("SynchronousProtocol", mission.protocol)  # run_rounds runs a synchronous mission
    rounds = Rounds(mission)
    p = agent_parameters(mission)
    x = initial_positions(mission)
    v = np.zeros_like(x)
    velocities = "vx" in protocol.exchanged
    rec, samples = Recorder(), []
    t = 0.0
    while t < mission.duration_s - 1e-9:
        r = rounds.next(t)
        dt = r.period_s
        motion = protocol.step(protocol.exchange(p, x, v), r.graph, p, r.tick.common, dt)
        tau = rec.offsets(dt)[:, None, None]
        rec.add(t, tau[:, 0, 0], motion.ideal(x, tau, dt))
        samples.append(r.record(mission.ids, x, v if velocities else None))
        x, v = motion.target(dt), motion.end_velocity(dt)
        t += dt
    times, positions = rec.finish(t, x)
    n = len(samples)
    return IdealRun(mission, times, positions, samples, broadcasts={i: n for i in mission.ids})


def run_events(mission: Mission) -> IdealRun:
    """An asynchronous protocol on ideal agents: every agent and the network on one clock
    (:meth:`~mission.protocols.base.AsynchronousProtocol.fleet`), the agents moving in
    straight lines at their held inputs between events."""
    net = cast("AsynchronousProtocol", mission.protocol).fleet(mission)  # run_events runs an asynchronous one
    x = initial_positions(mission)
    u = np.zeros_like(x)
    grid = np.arange(0.0, mission.duration_s, RECORD_STEP_S)
    rec_x: list[np.ndarray] = []
    t = 0.0
    while True:
        due = net.next_time()
        done = due is None or due > mission.duration_s
        t_next = mission.duration_s if due is None or done else due
        # Between events every input is held: the agents move in straight lines.
        rec_x.extend(x + (tau - t) * u for tau in grid[(grid >= t) & (grid < t_next)])
        x = x + (t_next - t) * u
        net.accumulate(u, t_next - t)
        t = t_next
        if done:
            break
        net.process(t, x)
        u = net.controls()
    times = np.append(grid[: len(rec_x)], t)
    run = IdealRun(
        mission,
        times,
        np.array([*rec_x, x]),
        events=net.events,
        broadcasts=net.broadcasts,
        event_checks=net.checks,
    )
    run.extra.update(net.summary())
    return run


class Diverged(ArithmeticError):
    """An ideal run whose states grew past what a float holds: the protocol diverges with
    the mission's gains and weights (the conditions that fail say which)."""


def simulate_ideal(mission: Mission) -> IdealRun:
    """Run ``mission`` on its protocol's ideal agents for its whole duration; :class:`Diverged`
    if the agents' states overflow (rather than a run of NaN and infinities)."""
    with np.errstate(over="raise"):
        try:
            return mission.protocol.ideal(mission)
        except FloatingPointError:
            raise Diverged(f"{mission.source}: the ideal agents' states overflowed: {mission.protocol.name}'s "
                           "update grows without bound with these gains and weights") from None
