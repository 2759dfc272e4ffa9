"""Mission time: the simulated seconds (the caller's ``now``, :mod:`mission.clock`) since
the mission started, mission time 0. An asynchronous
mission's clock stops while it is paused, as the vehicles' own clocks do (a synchronous
one's, which the coordinator owns, does not); it stops for good when the run ends."""

from __future__ import annotations


class MissionClock:
    """The mission clock of one run (see the module docstring)."""

    def __init__(self) -> None:
        self.base: float | None = None  #: the ``now`` of mission time 0 (with pauses taken out)
        self.paused_at: float | None = None  #: asynchronous: when it stopped for a pause
        self.frozen: float | None = None  #: mission time once the run ended (or the station stopped it)
        self.last_now: float | None = None  #: the ``now`` of the coordinator's last step

    def time(self, now: float) -> float | None:
        """Mission time at ``now``, s (None before the start)."""
        if self.frozen is not None:
            return self.frozen
        if self.base is None:
            return None
        at = self.paused_at if self.paused_at is not None else now
        return max(0.0, at - self.base)

    @property
    def running(self) -> bool:
        """Started and not stopped for a pause."""
        return self.base is not None and self.paused_at is None

    @property
    def t_end(self) -> float | None:
        """Where it stopped, else mission time at the last step (None if it never started)."""
        if self.frozen is not None:
            return self.frozen
        return self.time(self.last_now) if self.last_now is not None else None

    def at(self, tau: float) -> float:
        """The ``now`` at which it shows ``tau`` (started, not paused)."""
        assert self.base is not None  # only asked while running
        return self.base + tau

    def start(self, now: float) -> None:
        """Mission time 0 is ``now``."""
        self.base = now

    def pause(self, now: float) -> None:
        """Stop at ``now`` until :meth:`resume` (an asynchronous mission's pause)."""
        self.paused_at = now

    def resume(self, now: float) -> None:
        """Go on from where a pause stopped it, if one did."""
        if self.paused_at is not None:
            assert self.base is not None  # paused: it ran, from mission time 0
            self.base += now - self.paused_at
            self.paused_at = None

    def stop(self, now: float) -> None:
        """The ground station stops running the mission (the operator quit, a signal):
        the clock stays where it is now, if it has started and not already stopped."""
        if self.frozen is None and self.base is not None:
            self.frozen = self.time(now)

    def end(self, now: float) -> float | None:
        """The run ends at ``now``: the clock stops there; the mission time it shows."""
        self.frozen = self.time(now)
        return self.frozen
