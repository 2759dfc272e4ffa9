"""The session's loop. Each pass waits for the link's socket at most a step (in a world's
lockstep, for the world's next act), takes in what came, steps the station at its time
and says what happened: the station's new events, the processes that exited, the periodic
status line. Headless, the passes run a mission to its end: prepare, start, run until a
final state (aborted past the deadline, or when the processes are gone), then a moment
for the vehicles to confirm the end. In lockstep a world that gives no time for
:data:`WORLD_SILENT_S` ends the mission."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from queue import Empty, SimpleQueue
from typing import TYPE_CHECKING

from gcs.session.output import Output
from mission.vocabulary import MissionState

if TYPE_CHECKING:  # only for annotations
    from gcs.launcher import Fleet, VehicleProcess, WorldProcess
    from gcs.lockstep import LockstepStation
    from gcs.station import Station
    from mission.clock import PacedClock
    from mission.files.missionfile import Mission

LINGER_S = 3.0  #: wall seconds, at most, for the vehicles to confirm the end of the mission
#: wall seconds allowed on top of the mission's duration (at the speedup) for bringing the
#: fleet up and preparing it; the coordinator's own time-outs come first
SLACK_WALL_S = 120.0
STATION_WAIT_S = 0.05  #: lockstep: the longest wait for the world's next act (wall s), so signals are seen
JOIN_WALL_S = 60.0  #: lockstep: wall seconds the world may take to give the ground station its first act
#: lockstep: wall seconds without a grant from the world after which the mission ends (the
#: world drops a silent vehicle after 2 s, so a grant may wait that long; this is past it)
WORLD_SILENT_S = 5.0


class Loop:
    """The loop around ``station`` (see the module docstring), saying through ``output``.

    ``exits`` is where the launcher puts each process that exited (of ``fleet``, the
    session's own, or None); ``lockstep`` the station's seat in the world at ``world_url``
    (None: free-running); ``now`` the station's clock (simulated seconds), free-running
    ``paced``'s. ``checkpoint`` is called at every pass (the session raises there a stop
    signal that was lost).
    """

    def __init__(self, station: Station, output: Output, exits: SimpleQueue[VehicleProcess | WorldProcess],
                 fleet: Fleet | None, lockstep: LockstepStation | None, world_url: str | None,
                 now: Callable[[], float], paced: PacedClock, checkpoint: Callable[[], None] = lambda: None) -> None:
        self.station, self.output, self.exits, self.fleet = station, output, exits, fleet
        self.checkpoint = checkpoint
        self.lockstep, self.world_url, self.now, self.paced = lockstep, world_url, now, paced
        self._running_since: tuple[float, float] | None = None  #: (wall, simulated) when the mission began running
        #: simulated seconds per wall second while the mission ran (lockstep), for summary.json
        self.mission_rtf: float | None = None
        self.world_gone = False  #: the world stopped giving time: nothing more can happen in it

    def tick(self) -> None:
        """One pass: wait at most a step, take in, step (in lockstep: wait for the world's
        next act, take in, step at its time, report to the world)."""
        self.checkpoint()
        if self.lockstep is not None:
            if not self.lockstep.wait(STATION_WAIT_S):
                self._pump_exits()
                self._check_world()
                return
            now = self.lockstep.act()
            self._pump_exits()
            self.station.step(now)
            self.lockstep.report()
            self._report(now)
            return
        now = self._wait()
        self._pump(now)
        self.station.step(now)
        self._report(now)

    def drive(self, mission: Mission, speedup: float) -> None:
        """Prepare, start and run ``mission`` to its end at ``speedup`` (in lockstep, once the
        world has given the station its first act), then let the vehicles confirm it."""
        c, fleet = self.station.coordinator, self.fleet
        assert c is not None and fleet is not None, "run() has a mission and a fleet of its own"
        if self.lockstep is not None:
            joined = time.monotonic() + JOIN_WALL_S
            while self.lockstep.now_s is None and time.monotonic() < joined:
                self.tick()
            if self.lockstep.now_s is None:
                self.output.warn(f"the world gave the ground station no time within {JOIN_WALL_S:g} s")
                return
        now = self.now()
        if self.lockstep is None:
            self._pump(now)
        slack = SLACK_WALL_S * speedup  # simulated seconds
        deadline = now + mission.duration_s + slack
        c.prepare(now)
        c.start(now)
        self._report(now)
        while not c.state.final:
            self.tick()
            now = self.now()
            if c.state.final:
                break
            if not fleet.running or (fleet.world is not None and not fleet.world.running):
                self.output.warn("every vehicle process has exited" if not fleet.running else "the world has exited")
                c.abort(now)
                return
            if now > deadline:
                self.output.say(f"{slack:g} s over the mission's duration: aborting")
                c.abort(now)
                break
        end = time.monotonic() + LINGER_S
        while time.monotonic() < end and fleet.running and not c.settled and not self.world_gone:
            self.tick()

    def _check_world(self) -> None:
        """In lockstep, end the mission when the world has given no time for
        :data:`WORLD_SILENT_S` of wall time (stalled, stopped, or gone)."""
        assert self.lockstep is not None  # tick() checks the world in lockstep
        c, last = self.station.coordinator, self.lockstep.last_grant_wall
        if c is None or c.state.final or last is None:
            return
        silent = time.monotonic() - last
        if silent <= WORLD_SILENT_S:
            return
        world = self.fleet.world if self.fleet is not None else None
        who = world.describe() if world is not None else f"the world at {self.world_url}"
        gone = world is not None and not world.running
        text = (f"{who} has exited with status {world.returncode}" if gone and world is not None else
                f"{who} has given the ground station no time for {silent:.1f} s of wall time")
        now = self.now()
        c.fail(now, f"{text}: ending the mission")
        self.world_gone = True
        self.station.step(now)
        self.output.emit_events()

    def _wait(self) -> float:
        """Wait for the link's socket (:meth:`gcs.station.Station.wait`); the time then."""
        self.station.wait(self.now(), self.paced.speedup)
        return self.now()

    def _pump(self, now: float) -> None:
        """Take in everything received and tick the link (the station logs its events), and
        say which processes exited."""
        self.station.pump(now)
        self._pump_exits()

    def _pump_exits(self) -> None:
        """Say which processes exited."""
        while True:
            try:
                v = self.exits.get_nowait()
            except Empty:
                break
            tail = v.stderr_tail(1)
            who = v.describe() if v is (self.fleet.world if self.fleet else None) else f"vehicle {v.describe()}"
            self.output.say(f"{who} exited with status {v.returncode}"
                            + (f" (its stderr ends: {tail})" if tail else ""), level="warning")

    def _report(self, now: float) -> None:
        """Emit the new events, and (headless) a status line when one is due."""
        c = self.station.coordinator
        self.output.emit_events()
        wall = time.monotonic()
        if self.lockstep is not None and c is not None and c.state == MissionState.RUNNING:
            if self._running_since is None:
                self._running_since = (wall, now)
            w0, t0 = self._running_since
            self.mission_rtf = round((now - t0) / (wall - w0), 3) if wall > w0 else None
        if c is not None:
            self.output.status(c, self.station.model, now, wall,
                               self.lockstep.real_time_factor if self.lockstep is not None else math.nan)
