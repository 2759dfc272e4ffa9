"""Simulated time: the one kind of time every floor computes with.

Vehicles, the world, the coordinator, the fleet model and the link take their ``now`` in
simulated seconds from a :class:`Clock`. Two kinds exist: a *paced* clock runs simulated
time at a speedup × the wall clock (:class:`PacedClock` here; a vehicle's stepping
:class:`sitl.clock.SimClock` stands on it), and a *granted* clock runs only as far as a
world's lockstep allows (:class:`sitl.clock.GrantedClock`, the ground station's
:class:`gcs.lockstep.LockstepStation`). Code that is given a ``now`` does not know which.

Wall time is read only where a wall bound is the point: how long a process may take to
start, how long a user waits, and the floor of a loss bound (:func:`lost`), which a peer
that runs behind the clock, or at its own wall pace, must not trip.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    """Where simulated time is read."""

    @property
    def now_s(self) -> float:
        """Simulated seconds now."""
        ...


class PacedClock:
    """Simulated seconds at ``speedup`` × the ``wall`` clock (monotonic s) since it was
    made: 0 then, never jumping."""

    def __init__(self, speedup: float = 1.0, wall: Callable[[], float] = time.monotonic) -> None:
        if not speedup > 0:
            raise ValueError("a paced clock's speedup must be positive")
        self.speedup, self.wall = float(speedup), wall
        self.origin_wall_s = wall()  #: the wall time of simulated time 0

    @property
    def now_s(self) -> float:
        """Simulated seconds now."""
        return self.speedup * (self.wall() - self.origin_wall_s)

    def wall_at(self, t_s: float) -> float:
        """The wall time at which it shows ``t_s``."""
        return self.origin_wall_s + t_s / self.speedup


def lost(limit_s: float, heard_s: float, heard_wall_s: float | None, t_s: float, wall_s: float | None) -> bool:
    """Whether something last heard at ``heard_s`` (wall time ``heard_wall_s``) is older than
    ``limit_s`` at ``t_s`` (wall time ``wall_s``): in simulated time and, when both wall
    times are known, in wall time too: a peer behind a paced clock (a loaded process) or
    sending at its own wall pace (a person's client) is then not lost at a high speedup.
    Without wall times (in a world's lockstep) simulated time alone decides, the same on
    every machine."""
    old_sim = t_s - heard_s > limit_s
    return old_sim and (wall_s is None or heard_wall_s is None or wall_s - heard_wall_s > limit_s)


__all__ = ["Clock", "PacedClock", "lost"]
