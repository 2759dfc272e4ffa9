"""Simulated time for a vehicle process, in steps (:class:`mission.clock.Clock`s).

A :class:`SimClock` steps a :class:`mission.clock.PacedClock` (``speedup`` × the wall
clock) and paces a fixed-step loop: :meth:`wait_s` says how long to sleep before the next step is due, and
a step that starts later than due is counted (and the lateness recorded), so a vehicle
that cannot keep up says so instead of drifting silently. Simulated time never jumps:
a late loop runs its steps back to back until it has caught up.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from mission.clock import PacedClock

LATENESS_BIN_S = 1e-4  #: width of a bin of :attr:`SimClock.lateness_histogram`
LATENESS_BINS = 1000  #: 0–100 ms in 0.1 ms bins, then one bin for the rest


@dataclass
class SimClock:
    """Simulated seconds at ``speedup`` × the wall clock, advanced in steps of ``dt_s``.

    Parameters
    ----------
    dt_s
        The simulated length of one step, s.
    speedup
        Simulated seconds per wall second (> 0).
    wall
        The wall clock, seconds (monotonic); tests pass a fake one.
    late_tolerance_s
        A step counts as late when it starts more than this many *wall* seconds after
        it was due.
    """

    dt_s: float
    speedup: float = 1.0
    wall: Callable[[], float] = time.monotonic
    late_tolerance_s: float = 0.002
    steps: int = 0  #: steps taken
    late_steps: int = 0  #: steps that started late
    worst_lateness_s: float = 0.0  #: the latest start seen, wall seconds
    _paced: PacedClock = field(init=False, repr=False)
    #: how many steps started 0–0.1 ms, 0.1–0.2 ms, … late (the last bin: LATENESS_BINS × 0.1 ms or more)
    lateness_histogram: list[int] = field(default_factory=lambda: [0] * (LATENESS_BINS + 1), repr=False)

    def __post_init__(self) -> None:
        if self.dt_s <= 0 or self.speedup <= 0:
            raise ValueError("dt_s and speedup must be positive")
        self._paced = PacedClock(self.speedup, self.wall)

    @property
    def now_s(self) -> float:
        """Simulated time of the next step, s."""
        return self.steps * self.dt_s

    def due_wall_s(self) -> float:
        """When (wall clock) the next step is due."""
        return self._paced.wall_at(self.now_s)

    def wait_s(self) -> float:
        """Wall seconds to sleep before the next step (0 when it is due or overdue)."""
        return max(0.0, self.due_wall_s() - self.wall())

    def tick(self) -> float:
        """Take the next step: returns its simulated time and records whether it was late."""
        lateness = self.wall() - self.due_wall_s()
        if lateness > self.late_tolerance_s:
            self.late_steps += 1
        self.worst_lateness_s = max(self.worst_lateness_s, lateness)
        self.lateness_histogram[min(LATENESS_BINS, max(0, int(lateness / LATENESS_BIN_S)))] += 1
        t = self.now_s
        self.steps += 1
        return t

    def lateness_quantile_s(self, q: float) -> float:
        """The ``q`` quantile (0–1) of how late steps started, wall seconds, to the next
        0.1 ms bin edge (early steps count as on time)."""
        if self.steps == 0:
            return 0.0
        rank, seen = q * self.steps, 0
        for i, count in enumerate(self.lateness_histogram):
            seen += count
            if seen >= rank:
                return (i + 1) * LATENESS_BIN_S
        return (LATENESS_BINS + 1) * LATENESS_BIN_S


@dataclass
class GrantedClock:
    """Simulated time in a world's lockstep: steps of ``dt_us`` run only as far as the world
    grants, never against the wall clock, so no step is ever late (the interface of
    :class:`SimClock` that a process's summary reads)."""

    dt_us: int
    steps: int = 0  #: steps taken
    jumped_us: int = 0  #: simulated time skipped to catch up with the world after a drop-out
    late_steps: int = 0  #: always 0: a granted step cannot be late
    worst_lateness_s: float = 0.0

    @property
    def now_s(self) -> float:
        """Simulated time of the next step, s."""
        return self.now_us / 1e6

    @property
    def now_us(self) -> int:
        """Simulated time of the next step, us."""
        return self.steps * self.dt_us + self.jumped_us

    def due_before(self, until_us: int) -> bool:
        """Whether the next step starts before ``until_us``."""
        return self.now_us < until_us

    def tick(self) -> float:
        """Take the next step: its simulated time, s."""
        t = self.now_s
        self.steps += 1
        return t

    def catch_up(self, start_us: int) -> None:
        """Skip ahead to the first step at or after ``start_us`` (a grant that starts later
        than this clock: it was dropped from the barrier and rejoins)."""
        behind = start_us - self.now_us
        if behind > 0:
            self.jumped_us += -(-behind // self.dt_us) * self.dt_us

    def lateness_quantile_s(self, q: float) -> float:
        """Always 0 (see :attr:`late_steps`)."""
        return 0.0
