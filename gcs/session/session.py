"""The session itself: building its parts (the run folder, the link, the fleet, the
coordinator, the station), the loop that drives them, and its end (every process it
started stopped, the run folder written). The progress lines (the station's events, the
periodic status lines, the verdict) go to stdout headless, and to ``events.log`` either
way."""

from __future__ import annotations

import math
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from queue import Empty, SimpleQueue
from typing import TYPE_CHECKING, Any, TextIO

from gcs.launcher import FREE, PortChoice
from gcs.session.lines import progress_line, status_line, verdict_line
from gcs.session.signals import StopSignals, handling_signals
from mission import protocols
from mission.command_line import emit, fail
from mission.vocabulary import MissionState
from mission.wire import ports

if TYPE_CHECKING:  # only for annotations: a session imports its parts when it makes them
    from gcs.coordinator import Coordinator
    from gcs.fleet_model import FleetModel
    from gcs.launcher import Fleet, FleetSpec, VehicleProcess, WorldProcess
    from gcs.link import GcsLink
    from gcs.lockstep import LockstepStation
    from gcs.runlog import RunFolder
    from gcs.station import Station
    from mission.files.missionfile import Mission

DEFAULT_RUNS_DIR = "runs"
PROGRESS_EVERY_S = 2.0  #: wall seconds between status lines while preparing or running
MIN_STATUS_GAP_S = 0.25  #: a new sample k gets its status line, but at most this often (wall s)
LINGER_S = 3.0  #: wall seconds, at most, for the vehicles to confirm the end of the mission
#: wall seconds allowed on top of the mission's duration (at the speedup) for bringing the
#: fleet up and preparing it; the coordinator's own time-outs come first
SLACK_WALL_S = 120.0
STATION_WAIT_S = 0.05  #: lockstep: the longest wait for the world's next act (wall s), so signals are seen
JOIN_WALL_S = 60.0  #: lockstep: wall seconds the world may take to give the ground station its first act
#: lockstep: wall seconds without a grant from the world after which the mission ends (the
#: world drops a silent vehicle after 2 s, so a grant may wait that long; this is past it)
WORLD_SILENT_S = 5.0
#: exit status of a run that reached consensus after losing a vehicle on the way
REACHED_WITH_LOSS = 5
INTERRUPTED = 130  #: exit status of a run interrupted before its mission started (128 + SIGINT)

#: draws a run's figures: (run, run folder, summary, conditions) → the files written
Figures = Callable[[Any, Path, dict, list], list]


def trust_counts(link: Any, station: Any, world: Sequence[dict[str, Any] | None],
                 vehicles: Sequence[dict[str, Any] | None]) -> dict[str, Any]:
    """summary.json's counts of what was refused, from the ground station's ``link``, its
    seat in the world (``station``, a :class:`gcs.lockstep.LockstepStation`, or None), the
    world's own counts and each vehicle's (their exit lines, :meth:`sitl.process.SitlInstance.counts`):
    ``refused`` (the ground station's link), ``world`` and ``vehicles``."""
    from gcs.runlog import refusal_totals

    codec = station.codec if station is not None else None
    seat = {"refused": codec.refused, "refused_from": codec.refused_from} if codec is not None else None
    return {
        "refused": link.trust.refusals(),
        "world": refusal_totals(*world, seat, *((v or {}).get("world") for v in vehicles)),
        "vehicles": refusal_totals(*((v or {}).get(part) for v in vehicles for part in ("gcs", "api"))),
    }


class Session:
    """One ``concord up`` run: the run folder, the link, the fleet, the model, the
    coordinator and the loop that drives them (see the module docstring). Headless,
    :meth:`run` does it all; under the app, :meth:`open` makes the folder, the link and the
    coordinator, and the app's :class:`gcs.live.LiveService` runs :meth:`begin` (start the
    fleet), :meth:`tick` and :meth:`end` (stop it, write the folder) on its worker thread.

    Parameters
    ----------
    mission
        The loaded mission; ``mission_path`` its file (copied into the run folder).
    speedup
        Simulated seconds per wall second, for the vehicles and the coordinator.
    runs_dir
        Where the run folder is made.
    override
        Run although the mission's conditions fail (recorded).
    gcs_port, api_ports
        Port choices for :meth:`gcs.launcher.FleetSpec.from_mission` (a number or ``"free"``).
    signing_key_file, signing_key
        The fleet's signing key: the file for the vehicles, its 32 bytes for the link.
    sign
        With no key given, sign the run with a fresh key of its own (its fleet's vehicles
        and the link); False: nothing is signed (``--no-signing``, said on stderr).
    open_api
        The fleet's API links take unsigned commands (``--open-api``); by default they are
        read-only to a sender without the key while the mission runs.
    world_key
        The key of the world given by ``world_url`` (``concord gcs --world``); a fleet of
        the session's own makes its world's key.
    default
        Whether the mission is the embedded default (said in the output and ``run.json``).
    out
        Where progress lines go (stdout).
    app
        Under the app: nothing is printed (the app shows the event log; events.log has it).
    listen
        Attach to vehicles already running (``concord gcs``): listen there and start no
        fleet; ``mission`` may then be None (no coordinator).
    command
        The command, for ``run.json``.
    figures
        Draws the run's figures into the run folder: ``figures(run, folder, summary,
        conditions)`` → the files written (``concord mission report``'s; None: none).
    """

    def __init__(self, mission: Mission | None, mission_path: Path | None, *, speedup: float | None = 1.0,
                 runs_dir: Path = Path(DEFAULT_RUNS_DIR), override: bool = False,
                 gcs_port: PortChoice = ports.GCS_PORT, api_ports: PortChoice | None = None,
                 signing_key_file: str | None = None, signing_key: bytes | None = None, sign: bool = False,
                 open_api: bool = False, default: bool = False, out: TextIO | None = None, app: bool = False,
                 listen: str | None = None, command: str = "concord up", lockstep: bool = False,
                 world_url: str | None = None, world_key: bytes | None = None,
                 figures: Figures | None = None) -> None:
        self.mission, self.figures = mission, figures
        self.mission_path = Path(mission_path) if mission_path is not None else None
        self.listen, self.command = listen, command
        #: run the fleet in a world, the station taking part (``--lockstep``)
        self.lockstep_wanted = bool(lockstep)
        #: the world the station takes part in: the fleet's own (``concord up``) or one given
        #: (``concord gcs --world``); None: free-running
        self.world_url = world_url
        #: at most this many simulated seconds per wall second; None: as fast as possible (lockstep only)
        self.speedup = float(speedup) if speedup is not None else None
        self.runs_dir, self.override = Path(runs_dir), override
        self.gcs_port, self.api_ports = gcs_port, api_ports
        self.signing_key_file, self.signing_key = signing_key_file, signing_key
        self.sign, self.open_api, self.world_key = sign, open_api, world_key
        self.default, self.app = default, app
        self.out = out if out is not None else sys.stdout
        self.spec: FleetSpec | None = None
        self.fleet: Fleet | None = None
        self.link: GcsLink | None = None
        self.model: FleetModel | None = None
        self.coordinator: Coordinator | None = None
        self.folder: RunFolder | None = None
        self.station: Station | None = None
        self.interrupted = False
        self.code: int | None = None  #: the exit status, once the run has ended
        self._exits: SimpleQueue[VehicleProcess | WorldProcess] = SimpleQueue()
        self._shown_events = 0
        self._next_status = 0.0
        self._last_status = -math.inf
        self._last_k: int | None = None
        self.signals = StopSignals()  #: what a stop signal does, and when
        #: the ground station's part in the fleet's world (None: attached, free-running)
        self.lockstep: LockstepStation | None = None
        self._unix0 = time.time()  #: when the session began (the run folder's clock in lockstep)
        self._running_since: tuple[float, float] | None = None  #: (wall, simulated) when the mission began running
        #: simulated seconds per wall second while the mission ran (lockstep), for summary.json
        self.mission_rtf: float | None = None
        self._said_failed: set[str] = set()  #: run-folder files whose failed write is already on stderr
        self._world_gone = False  #: the world stopped giving time: nothing more can happen in it
        self._never_started = False  #: the fleet could not be started (its folder is not kept)

    # --- output ------------------------------------------------------------------------------

    def say(self, text: str, *, level: str = "info") -> None:
        """Log one progress line in the station's event log (printed at once, headless, and
        appended to the run folder's events log)."""
        if self.station is None:
            self._output(text)
            return
        now = self.station_now()
        self.station.note(now, text, level=level)
        self._emit_events(now)

    def _output(self, line: str) -> None:
        """One progress line: printed (headless) and appended to the run folder's events log."""
        if not self.app:
            emit(line, self.out)
        if self.folder is not None:
            self.folder.log_event(line)

    def warn(self, text: str) -> None:
        """A problem: one line on stderr (headless) or a warning in the app's event log,
        and in the events log either way."""
        if self.app:
            self.say(text, level="warning")
            return
        self._stderr(text)

    # --- the run -----------------------------------------------------------------------------

    def run(self) -> int:
        """Do the whole run headless; the exit status. The run folder's path is the last
        line printed (when a folder was made)."""
        with handling_signals(self.signals.handle):
            return self._run()

    def _run(self) -> int:
        from gcs.coordinator import ConditionsFailed
        from gcs.launcher import FleetStartError
        from gcs.launcher.plan import PortTaken

        try:
            code = self.open()
            if code is not None:
                return code
            assert self.coordinator is not None, "run() is concord up's, which has a mission"
            if self.coordinator.failing_conditions() and not self.override:
                self.say("not started: the mission's conditions fail (--override runs it anyway)")
                return 1
            try:
                self._start_fleet()
            except FleetStartError as error:
                self.warn(str(error))
                self._never_started = True
                return 2 if isinstance(error, PortTaken) else 1
            try:
                self._drive()
            except ConditionsFailed as error:  # prepare() checks them again (checked above already)
                self.warn(f"not started: {error}")
        except KeyboardInterrupt:
            self.interrupted = True
        finally:
            code = self._finish()
            if self.folder is not None:
                emit(self.folder.path, self.out)
        return code

    def open(self) -> int | None:
        """Make the run folder, the link (on the fleet's GCS port, or ``listen``, with the
        tlog), the coordinator (when there is a mission) and the station, and say the
        mission and its conditions; None when all is ready, else the exit status (the
        reason said)."""
        from gcs.coordinator import Coordinator
        from gcs.fleet_model import FleetModel
        from gcs.launcher import Fleet, FleetError, FleetSpec
        from gcs.link import GcsLink, LinkError
        from gcs.runlog import RunFolder
        from gcs.station import Station
        from mission.vocabulary import ApiAccess
        from mission.wire.keys import fresh_key

        m = self.mission
        info: dict[str, Any] = {"command": self.command, "argv": sys.argv[1:], "speedup": self.speedup,
                                "app": self.app, "lockstep": self.in_lockstep or self.lockstep_wanted}
        if self.listen is None:
            assert m is not None, "a fleet of the session's own is planned from its mission"
            access = ApiAccess.OPEN if self.open_api else ApiAccess.READ_ONLY
            try:
                spec = FleetSpec.from_mission(m, speedup=self.speedup_number, gcs_port=self.gcs_port,
                                              api_ports=self.api_ports, signing_key=self.signing_key_file,
                                              api_access=access)
                if self.lockstep_wanted:
                    # the world is concord up's own: a free port, never one a user's world holds
                    spec = spec.in_lockstep(speedup=self.speedup, port=FREE, extra_participants=1)
                    assert spec.world is not None  # in_lockstep() gives it one
                    self.world_url = spec.world.url
                self.spec = spec
            except FleetError as error:
                return fail(self.command, str(error))
            fresh = None
            if self.signing_key is None and self.sign:
                self.signing_key = fresh = fresh_key()
            self.fleet = Fleet(spec, on_exit=self._exits.put, signing_key=fresh)
            self.world_key = self.fleet.world_key
            gcs_port = spec.vehicles[0].gcs_port
            listen = f"udpin:{ports.LOOPBACK}:{gcs_port}"
            info.update(default_mission=self.default, gcs_port=gcs_port, api_access=access, vehicles=[
                {"sysid": v.sysid, "kind": v.kind, "api_port": v.api_port} for v in spec.vehicles])
        else:
            listen = info["listen"] = self.listen
        info["signing"] = ("off" if self.signing_key is None else
                           "the key file given" if self.signing_key_file is not None else "a fresh key for this run")
        self.model = FleetModel()
        try:
            self.folder = RunFolder.create(self.runs_dir, self.mission_path, info=info, clock=self.unix_now)
            if m is not None:
                self._keep_protocol_file(m)
        except OSError as error:
            return fail(self.command, f"cannot make a run folder in {self.runs_dir}: {error}", 1)
        if self.signing_key is None and self.listen is None:
            self._stderr("--no-signing: nothing is signed; the ground station admits its vehicles by their "
                         "addresses alone")
        try:
            # in lockstep the station's clock is simulated seconds: a heartbeat every one
            self.link = GcsLink(listen, signing_key=self.signing_key, tlog=self.folder.tlog,
                                heartbeat_period_s=1.0 if self.in_lockstep else 1.0 / self.speedup_number,
                                wall=self.station_now, unix_time=self.unix_now,
                                roster={} if self.listen is None else None)  # pinned once the fleet is up
        except LinkError as error:
            self.app = False  # no app opens for this run: say why on stderr
            hint = "try --gcs-port free" if self.listen is None else "try another --listen"
            self.warn(f"cannot listen on {listen}: {error} (another ground station? {hint})")
            self.folder.discard()  # nothing ran: no folder is left behind
            self.folder = None
            return 2
        if m is not None:
            self.coordinator = Coordinator(m, self.link, self.model, speedup=1.0 if self.in_lockstep
                                           else self.speedup_number, override=self.override,
                                           wall=time.monotonic if self.in_lockstep else None)
        self.station = Station(self.link, self.model, self.coordinator, mission=m)
        if self.in_lockstep:
            from gcs.lockstep import LockstepStation

            # the fleet's own world's key, or the one concord gcs --world requires
            assert self.world_key is not None, "a world is joined with its key"
            self.lockstep = LockstepStation(self.world_url, self.station, time.monotonic, key=self.world_key)
        if m is None:
            self.say(f"listening on {listen} for vehicles; no mission loaded")
            return None
        which = "the embedded default mission " if self.default else ""
        self.say(f"{which}{m.name} ({m.protocol}, {len(m.agents)} agents, {m.duration_s:g} s) "
                 f"from {self.mission_path}")
        origin = protocols.source(type(m.protocol)).origin
        if origin != "built in":
            self.say(f"protocol {m.protocol} loaded from {origin}: its code runs here and in every vehicle")
        assert self.coordinator is not None  # made above, with the mission
        for condition in self.coordinator.conditions:
            self.say(condition.line(), level="info" if condition.holds else "warning")
        self._keep("conditions.json", [c.as_dict() for c in self.coordinator.conditions])
        return None

    def _keep_protocol_file(self, m: Mission) -> None:
        """A protocol's code read from files beside the mission file (or below it) is copied
        into the run folder at the same places beside ``mission.toml``, so that the run
        replays on its own."""
        if protocols.source(type(m.protocol)).file is None or self.mission_path is None:
            return
        assert self.folder is not None  # open() made it
        folder = Path(self.mission_path).resolve().parent
        for where in protocols.code_files(type(m.protocol)):
            try:
                inside = Path(where).relative_to(folder)
            except ValueError:
                continue  # elsewhere: a replay reads it where it is (run.json names the mission's folder)
            target = self.folder.path / inside
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(where, target)

    def _start_fleet(self) -> None:
        """Start one vehicle process per agent, wait for their ready lines, and admit on the
        link only what comes from the addresses they send from."""
        spec = self.spec
        assert spec is not None and self.fleet is not None and self.link is not None, "open() planned the fleet"
        kinds = ", ".join(f"{v.sysid} {v.kind}" for v in spec.vehicles)
        if spec.world is not None:
            pace = "as fast as possible" if self.speedup is None else f"at most {self.speedup:g}x"
            pace = f"in lockstep with the world at {spec.world.listen_url}, {pace}"
        else:
            pace = f"at {self.speedup:g}x"
        self.say(f"starting {len(spec)} vehicle processes ({kinds}) {pace}; "
                 f"ground station on udp {ports.LOOPBACK}:{spec.vehicles[0].gcs_port}")
        self.fleet.start()
        self.link.trust.pin(self.fleet.roster())
        self.say(f"{len(self.fleet)} vehicles ready in {self.fleet.start_s:.1f} s")

    def begin(self) -> None:
        """Under the app: start the fleet unless attached to running vehicles (a failure is
        said; the app stays open)."""
        from gcs.launcher import FleetStartError

        if self.listen is None:
            try:
                self._start_fleet()
            except FleetStartError as error:
                self.warn(str(error))
        if self.coordinator is None:
            return
        if self.coordinator.failing_conditions() and not self.override:
            self.say("the mission's conditions fail: s refuses to start it, shift+S starts it anyway (recorded)",
                     level="warning")
        else:
            self.say("ready: press s to start the mission")

    def tick(self) -> None:
        """One pass of the loop: wait at most a step, take in, step (in lockstep: wait for
        the world's next act, take in, step at its time, report to the world)."""
        if self.lockstep is not None:
            if not self.lockstep.wait(STATION_WAIT_S):
                self._pump_exits()
                self._check_world()
                return
            now = self.lockstep.act()
            self._pump_exits()
            self._opened().step(now)
            self.lockstep.report()
            self._report(now)
            return
        now = self._wait()
        self._pump(now)
        self._opened().step(now)
        self._report(now)

    def _opened(self) -> Station:
        """The station, which :meth:`open` made (the loop runs only once it has)."""
        assert self.station is not None, "the session is open"
        return self.station

    def _check_world(self) -> None:
        """In lockstep, end the mission when the world has given no time for
        :data:`WORLD_SILENT_S` of wall time (stalled, stopped, or gone)."""
        assert self.lockstep is not None  # tick() checks the world in lockstep
        c, last = self.coordinator, self.lockstep.last_grant_wall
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
        now = self.station_now()
        c.fail(now, f"{text}: ending the mission")
        self._world_gone = True
        self._opened().step(now)
        self._emit_events(now)

    @property
    def in_lockstep(self) -> bool:
        """The station takes part in a world (``concord up``'s own, ``concord gcs --world``)."""
        return self.world_url is not None

    @property
    def speedup_number(self) -> float:
        """The speedup as a number: ``--speedup max`` counts as 1 where one is needed."""
        return self.speedup if self.speedup is not None else 1.0

    def station_now(self) -> float:
        """The station's ``now``: simulated seconds in lockstep, else the wall clock."""
        if self.in_lockstep:
            return self.lockstep.now_s if self.lockstep is not None and self.lockstep.now_s is not None else 0.0
        return time.monotonic()

    def unix_now(self) -> float:
        """The run folder's clock (Unix seconds): in lockstep the Unix time the run began
        plus simulated time, so the tlog, events.log and record.json share one timeline
        with the station's ``now`` whatever the pace; else the wall clock."""
        return self._unix0 + self.station_now() if self.in_lockstep else time.time()

    def end(self) -> None:
        """Under the app, when it quits: stop every process and write the run folder."""
        self.code = self._finish()

    def _drive(self) -> None:
        """Prepare, start and run the mission to its end, then let the vehicles confirm it."""
        c, m, fleet = self.coordinator, self.mission, self.fleet
        assert c is not None and m is not None and fleet is not None, "run() has a mission and a fleet of its own"
        if self.lockstep is not None:
            joined = time.monotonic() + JOIN_WALL_S
            while self.lockstep.now_s is None and time.monotonic() < joined:
                self.tick()
            if self.lockstep.now_s is None:
                self.warn(f"the world gave the ground station no time within {JOIN_WALL_S:g} s")
                return
        now = self.station_now()
        if self.lockstep is None:
            self._pump(now)
            slack = SLACK_WALL_S
            deadline = now + m.duration_s / self.speedup_number + slack
        else:
            slack = SLACK_WALL_S * self.speedup_number
            deadline = now + m.duration_s + slack
        c.prepare(now)
        c.start(now)
        self._report(now)
        while not c.state.final:
            self.tick()
            now = self.station_now()
            if c.state.final:
                break
            if not fleet.running or (fleet.world is not None and not fleet.world.running):
                self.warn("every vehicle process has exited" if not fleet.running else "the world has exited")
                c.abort(now)
                return
            if now > deadline:
                self.say(f"{slack:g} s over the mission's duration: aborting")
                c.abort(now)
                break
        end = time.monotonic() + LINGER_S
        while time.monotonic() < end and fleet.running and not c.settled and not self._world_gone:
            self.tick()

    def _wait(self) -> float:
        """Wait for the link's socket (:meth:`gcs.station.Station.wait`); the time then."""
        self._opened().wait(time.monotonic())
        return time.monotonic()

    def _pump(self, now: float) -> None:
        """Take in everything received and tick the link (the station logs its events), and
        say which processes exited."""
        self._opened().pump(now)
        self._pump_exits()

    def _pump_exits(self) -> None:
        """Say which processes exited."""
        while True:
            try:
                v = self._exits.get_nowait()
            except Empty:
                break
            tail = v.stderr_tail(1)
            who = v.describe() if v is (self.fleet.world if self.fleet else None) else f"vehicle {v.describe()}"
            self.say(f"{who} exited with status {v.returncode}"
                     + (f" (its stderr ends: {tail})" if tail else ""), level="warning")

    def _emit_events(self, now: float) -> None:
        """Append the station's new events to events.log and, headless, print them."""
        station = self._opened()
        for row in station.events[self._shown_events:]:
            self._output(progress_line(row))
        self._shown_events = len(station.events)

    def _report(self, now: float) -> None:
        """Emit the new events, and (headless) a status line when one is due."""
        c = self.coordinator
        self._emit_events(now)
        wall = time.monotonic()
        if self.lockstep is not None and c is not None and c.state == MissionState.RUNNING:
            if self._running_since is None:
                self._running_since = (wall, now)
            w0, t0 = self._running_since
            self.mission_rtf = round((now - t0) / (wall - w0), 3) if wall > w0 else None
        if self.app or c is None:
            return
        new_sample = c.synchronous and c.k is not None and c.k != self._last_k
        if wall >= self._next_status or (new_sample and wall - self._last_status >= MIN_STATUS_GAP_S):
            line = status_line(c, self.model, now)
            if line is not None:
                if self.lockstep is not None and math.isfinite(self.lockstep.real_time_factor):
                    line += f"  {self.lockstep.real_time_factor:.2f}x"
                self._next_status, self._last_status = wall + PROGRESS_EVERY_S, wall
                self._last_k = c.k
                self._output(line)

    # --- the end -----------------------------------------------------------------------------

    def _finish(self) -> int:
        """Stop every process, close the link, write the run folder; the exit status."""
        if self.interrupted and self.coordinator is not None:
            self.coordinator.clock.stop(self.station_now())
        with self.signals.stopping_processes():
            if self.fleet is not None:
                self.fleet.stop()
            if self.link is not None:
                self.link.close()
        c = self.coordinator
        before_start = self.interrupted and self.listen is None and (c is None or c.state == MissionState.IDLE)
        if before_start or self._never_started:  # nothing ran: no folder is left behind
            if self.folder is not None:
                self.folder.discard()
                self.folder = None
            if before_start:
                emit(f"{self.command}: interrupted before the mission started: every process it had started "
                     "is stopped, nothing was kept", sys.stderr)
                return INTERRUPTED
            return 1
        if self.folder is None:
            return 1
        reached = c is None  # attached without a mission: nothing to reach
        try:
            if c is not None:
                self._emit_events(self.station_now())
                if self.interrupted:
                    self.say("interrupted: every vehicle process stopped" if self.listen is None
                             else "interrupted: the ground station stopped (the vehicles run on)")
                reached = c.outcome.reached
                self._say_refused()
                self._write_results()
                self.say(verdict_line(c, self.interrupted))
            elif self.link is not None:
                self._say_refused()
        except KeyboardInterrupt:
            self.say("interrupted again: the run folder may be incomplete")
        finally:
            self.folder.close()
        if not self.folder.incomplete:
            if reached and c is not None and c.presence.outages:
                return REACHED_WITH_LOSS
            return 0 if reached else 1
        for failure in self.folder.failures:
            if failure.split(":")[0] not in self._said_failed:
                self._stderr(f"could not write {failure}")
        verdict = "consensus reached" if reached else "consensus not reached"
        self._stderr(f"the run folder {self.folder.path} is incomplete ({verdict}; exit status {3 if reached else 4})")
        return 3 if reached else 4

    def _stderr(self, line: str) -> None:
        """One line on stderr, app or not (a failing write is said where it can be seen
        after the app has closed), and in the events log if that can still be written."""
        emit(f"{self.command}: {line}", sys.stderr)
        if self.folder is not None:
            self.folder.log_event(line)

    def _keep(self, name: str, data: Any, *, tries: int = 1) -> bool:
        """Write ``name`` into the run folder; if that fails, one line on stderr. Whether written."""
        assert self.folder is not None, "a run folder is made before anything is kept in it"
        why = self.folder.keep_json(name, data, tries=tries)
        if why is None:
            return True
        self._said_failed.add(name)
        self._stderr(f"could not write {name} in {self.folder.path}: {why}"
                     + (f" (tried {tries} times; its content is the next line)" if tries > 1 else ""))
        return False

    def trust(self) -> dict[str, Any]:
        """What was refused, for summary.json: ``refused`` (the ground station's link, by
        source), ``world`` (the world, its link to the station and the vehicles' links to it)
        and ``vehicles`` (their GCS links' strangers, their API links' refusals)."""
        fleet = self.fleet
        return trust_counts(self.link, self.lockstep, [fleet.world.counts()] if fleet and fleet.world else [],
                            [v.counts() for v in fleet.vehicles] if fleet else [])

    def _say_refused(self) -> None:
        """Name every source whose datagrams were refused, and what the world refused."""
        assert self.link is not None  # the session listened
        for where, refusal in self.link.trust.refused.items():
            self.say(refusal.line(where), level="warning")
        world = self.trust()["world"]
        if world["datagrams"]:
            reasons = ", ".join(f"{why} {n}" for why, n in sorted(world["by_reason"].items()))
            sources = ", ".join(sorted(world["by_source"]))
            self.say(f"the world and its links refused {world['datagrams']:,}".replace(",", " ")
                     + f" datagrams ({reasons})" + (f" from {sources}" if sources else ""), level="warning")

    def _write_results(self) -> None:
        """summary.json, record.json and the figures of ``concord mission report``."""
        from mission.command_line import json_ready, json_text

        c, folder = self.coordinator, self.folder
        assert c is not None and folder is not None  # _finish() writes the results of a mission run in its folder
        summary = c.outcome.summary(self.interrupted)
        summary["reached_at_s"] = c.outcome.reached_at
        summary["interrupted"] = self.interrupted
        summary["speedup"] = self.speedup if self.speedup is not None else "max"
        summary["lockstep"] = self.lockstep is not None
        if self.lockstep is not None:
            summary["real_time_factor"] = self.mission_rtf
        if self.link is not None:
            summary["link"] = {k: self.link.counters[k] for k in ("rx_frames", "tx_frames", "kernel_dropped",
                                                                  "bad_crc", "tx_errors", "foreign", "unsigned",
                                                                  "bad_signature")}
            summary.update(self.trust())
        if not self._keep("summary.json", summary, tries=2):
            emit(json_text(json_ready(summary)), sys.stderr)
        record = c.outcome.record()
        # the wall times above are monotonic: this pair, read together, puts them on the tlog's clock
        record["clock"] = {"monotonic_s": self.station_now(), "unix_s": self.unix_now()}
        self._keep("record.json", record)
        if c.recorder.recorded and self.figures is not None:
            try:
                written = self.figures(c.outcome.run(), folder.path, summary, c.conditions)
            except OSError as error:
                self._said_failed.add("figures")
                self._stderr(f"could not write the figures in {folder.path}: {folder.failed('figures', error)}")
            except ValueError as error:
                self.warn(f"the figures could not be drawn: {error}")
            else:
                self.say("figures: " + ", ".join(p.name for p in written))


__all__ = ["DEFAULT_RUNS_DIR", "Figures", "Session", "trust_counts"]
