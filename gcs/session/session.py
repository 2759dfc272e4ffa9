"""The session itself: building its parts (the run folder, the link, the fleet, the
coordinator, the station and the loop that drives them), and its end (every process it
started stopped, the run folder written, the exit status)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from queue import SimpleQueue
from typing import TYPE_CHECKING, TextIO

from gcs.launcher import FREE, PortChoice
from gcs.session.lines import verdict_line
from gcs.session.loop import Loop
from gcs.session.output import Figures, Output, trust_counts
from gcs.session.signals import StopSignals, handling_signals
from mission import protocols
from mission.clock import PacedClock
from mission.command_line import Record, emit, fail
from mission.files.summary import RunSummary
from mission.vocabulary import Kind, MissionState
from mission.wire import ports
from mission.wire.networks import fleet_names
from mission.wire.ports import parse_link_url

if TYPE_CHECKING:  # only for annotations: a session imports its parts when it makes them
    from gcs.coordinator import Coordinator
    from gcs.fleet_model import FleetModel
    from gcs.launcher import Fleet, FleetSpec, VehicleProcess, WorldProcess
    from gcs.link import GcsLink
    from gcs.lockstep import LockstepStation
    from gcs.record.live import LiveServer
    from gcs.station import Station
    from mission.files.missionfile import Mission

DEFAULT_RUNS_DIR = "runs"
INTERRUPTED = 130  #: exit status of a run interrupted before its mission started (128 + SIGINT)


class Session:
    """One ``concord up`` run: the run folder, the link, the fleet, the model, the
    coordinator and the loop that drives them (see :mod:`gcs.session`). Headless,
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
    out, app
        Where progress lines go (stdout); under the ``app`` nothing is printed (it shows the event log).
    listen
        Attach to vehicles already running (``concord gcs``): listen there and start no
        fleet; ``mission`` may then be None (no coordinator).
    networks
        Attached: listen for this many MAVLink networks, network k on ``listen``'s port + k
        (a fleet of more than 250, as ``concord fleet up`` splits it), and name vehicles by
        :func:`mission.wire.networks.fleet_names` (the mission's agent ids in file order).
    command
        The command, for ``run.json``.
    figures
        Draws the run's figures into the run folder: ``figures(run, folder, summary,
        conditions)`` → the files written (``concord mission report``'s; None: none).
    hosts, scheduler
        The fleet's vehicles in this many processes (None: one a vehicle), on the workers of the
        Dask cluster whose scheduler is at ``scheduler`` if given (:class:`gcs.launcher.Fleet`'s).
    live
        Also serve the run on this Foxglove server (``--foxglove``; :mod:`gcs.record.live`).
    """

    def __init__(self, mission: Mission | None, mission_path: Path | None, *, speedup: float | None = 1.0,
                 runs_dir: Path = Path(DEFAULT_RUNS_DIR), override: bool = False,
                 gcs_port: PortChoice = ports.GCS_PORT, api_ports: PortChoice | None = None,
                 signing_key_file: str | None = None, signing_key: bytes | None = None, sign: bool = False,
                 open_api: bool = False, default: bool = False, out: TextIO | None = None, app: bool = False,
                 listen: str | None = None, networks: int = 1, command: str = "concord up", lockstep: bool = False,
                 world_url: str | None = None, world_key: bytes | None = None,
                 figures: Figures | None = None, hosts: int | None = None, scheduler: str | None = None,
                 live: LiveServer | None = None, history_len: int | None = None) -> None:
        self.mission, self.figures = mission, figures
        #: rows of history a vehicle keeps at most (``--history-len``; None: the model's default)
        self.history_len = history_len
        self.mission_path = Path(mission_path) if mission_path is not None else None
        self.listen, self.networks, self.command = listen, networks, command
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
        self.default = default
        self.hosts, self.scheduler = hosts, scheduler
        #: where its lines and its run folder's files go (and, with ``live``, a Foxglove server)
        self.output = Output(command, out or sys.stdout, app, self.station_now, self.unix_now, live)
        self.spec: FleetSpec | None = None
        self.fleet: Fleet | None = None
        self.link: GcsLink | None = None
        self.model: FleetModel | None = None
        self.coordinator: Coordinator | None = None
        self.station: Station | None = None
        self.interrupted = False
        self.code: int | None = None  #: the exit status, once the run has ended
        self._exits: SimpleQueue[VehicleProcess | WorldProcess] = SimpleQueue()
        self.signals = StopSignals()  #: what a stop signal does, and when
        #: the ground station's part in the fleet's world (None: attached, free-running)
        self.lockstep: LockstepStation | None = None
        self._unix0 = time.time()  #: when the session began (the run folder's clock at simulated time 0)
        #: free-running, the station's clock: simulated seconds at the speedup (in lockstep the world's)
        self.paced = PacedClock(self.speedup_number)
        self.loop: Loop | None = None  #: the loop around the station, once open() has made it
        self._never_started = False  #: the fleet could not be started (its folder is not kept)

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
            self.signals.check(self.interrupted)
            assert self.coordinator is not None, "run() is concord up's, which has a mission"
            if self.coordinator.failing_conditions() and not self.override:
                self.output.say("not started: the mission's conditions fail (--override runs it anyway)")
                return 1
            try:
                self._start_fleet()
            except FleetStartError as error:
                self.output.warn(str(error))
                self._never_started = True
                return 2 if isinstance(error, PortTaken) else 1
            try:
                assert self.loop is not None and self.mission is not None  # open() made it, for the mission
                self.loop.drive(self.mission, self.speedup_number)
            except ConditionsFailed as error:  # prepare() checks them again (checked above already)
                self.output.warn(f"not started: {error}")
        except KeyboardInterrupt:
            self.interrupted = True
        finally:
            code = self._finish()
            if self.output.folder is not None:
                emit(self.output.folder.path, self.output.out)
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
        # timeline: the run folder's stamps are simulated seconds on from the Unix time it began
        info: Record = {"command": self.command, "argv": sys.argv[1:], "speedup": self.speedup, "timeline": "simulated",
                                "app": self.output.app, "lockstep": self.in_lockstep or self.lockstep_wanted}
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
            try:
                self.fleet = Fleet(spec, on_exit=self._exits.put, signing_key=fresh, hosts=self.hosts,
                                   scheduler=self.scheduler)
            except FleetError as error:
                return fail(self.command, str(error))
            self.spec = spec = self.fleet.spec  # (on a cluster: on the addresses its workers reach)
            self.world_key = self.fleet.world_key
            if spec.world is not None:
                self.world_url = spec.world.url
            gcs_port = spec.vehicles[0].gcs_port
            listens = [f"udpin:{self.fleet.station_host}:{parse_link_url(url)[2]}" for url in spec.gcs_urls]
            names = spec.names()
            info.update(default_mission=self.default, gcs_port=gcs_port, api_access=access, vehicles=[
                {"sysid": names[(v.network, v.sysid)], "kind": v.kind, "api_port": v.api_port,
                 **({"network": v.network, "system_id": v.sysid} if len(listens) > 1 else {})}
                for v in spec.vehicles])
            listen = listens[0]
        else:
            listen = info["listen"] = self.listen
            listens, names = [listen], None
            if self.networks > 1:
                mode, host, port = parse_link_url(listen)
                listens = [f"{mode}:{host}:{port + k}" for k in range(self.networks)]
                names = fleet_names(self.networks, m.ids if m is not None else ())
                info["networks"] = self.networks
        info["signing"] = ("off" if self.signing_key is None else
                           "the key file given" if self.signing_key_file is not None else "a fresh key for this run")
        self.model = FleetModel() if self.history_len is None else FleetModel(history_len=self.history_len)
        try:
            self.output.folder = RunFolder.create(self.runs_dir, self.mission_path, info=info, clock=self.unix_now)
            if m is not None:
                self.output.keep_protocol_files(m, self.mission_path)
        except OSError as error:
            return fail(self.command, f"cannot make a run folder in {self.runs_dir}: {error}", 1)
        if self.signing_key is None and self.listen is None:
            self.output.stderr("--no-signing: nothing is signed; the ground station admits its vehicles by their "
                               "addresses alone")
        try:
            self.link = GcsLink(listens, ids=names, signing_key=self.signing_key, tlog=self.output.folder.tlog,
                                clock=self.station_now, unix_time=self.unix_now, wall_floor=self.wall_floor,
                                roster={} if self.listen is None else None)  # pinned once the fleet is up
        except LinkError as error:
            self.output.app = False  # no app opens for this run: say why on stderr
            hint = "try --gcs-port free" if self.listen is None else "try another --listen"
            self.output.warn(f"cannot listen on {listen}: {error} (another ground station? {hint})")
            self.output.discard()  # nothing ran: no folder is left behind
            return 2
        self.output.describe(info)
        if m is not None:
            self.coordinator = Coordinator(m, self.link, self.model, override=self.override,
                                           wall=time.monotonic, wall_floor=self.wall_floor)
            self.output.follow(self.coordinator, self.station_now)
        self.station = self.output.station = Station(self.link, self.model, self.coordinator, mission=m)
        if self.in_lockstep:
            from gcs.lockstep import LockstepStation

            # the fleet's own world's key, or the one concord gcs --world requires
            assert self.world_key is not None, "a world is joined with its key"
            self.lockstep = LockstepStation(self.world_url, self.station, time.monotonic, key=self.world_key)
        self.loop = Loop(self.station, self.output, self._exits, self.fleet, self.lockstep, self.world_url,
                         self.station_now, self.paced, checkpoint=lambda: self.signals.check(self.interrupted))
        if m is None:
            self.output.say(f"listening on {listen} for vehicles; no mission loaded")
            return None
        which = "the embedded default mission " if self.default else ""
        self.output.say(f"{which}{m.name} ({m.protocol}, {len(m.agents)} agents, {m.duration_s:g} s) "
                        f"from {self.mission_path}")
        origin = protocols.source(type(m.protocol)).origin
        if origin != "built in":
            self.output.say(f"protocol {m.protocol} loaded from {origin}: its code runs here and in every vehicle")
        assert self.coordinator is not None  # made above, with the mission
        for condition in self.coordinator.conditions:
            self.output.say(condition.line(), level="info" if condition.holds else "warning")
        self.output.keep_conditions([c.as_dict() for c in self.coordinator.conditions])
        return None

    def _start_fleet(self) -> None:
        """Start one vehicle process per agent, wait for their ready lines, and admit on the
        link only what comes from the addresses they send from."""
        spec = self.spec
        assert spec is not None and self.fleet is not None and self.link is not None, "open() planned the fleet"
        names = spec.names()
        kinds = (", ".join(f"{names[(v.network, v.sysid)]} {v.kind}" for v in spec.vehicles) if len(spec) <= 20 else
                 ", ".join(f"{sum(v.kind == kind for v in spec.vehicles)} {kind}s" for kind in Kind))
        networks = len(spec.gcs_urls)
        port = spec.vehicles[0].gcs_port
        ports_used = f"{port}" if networks == 1 else f"{port}-{port + networks - 1} (a port per MAVLink network of 250)"
        if spec.world is not None:
            pace = "as fast as possible" if self.speedup is None else f"at most {self.speedup:g}x"
            pace = f"in lockstep with the world at {spec.world.listen_url}, {pace}"
        else:
            pace = f"at {self.speedup:g}x"
        self.output.say(f"starting {len(spec)} vehicle processes ({kinds}) {pace}; "
                        f"ground station on udp {self.fleet.station_host}:{ports_used}")
        self.fleet.start()
        self.link.trust.pin(self.fleet.roster())
        self.output.say(f"{len(self.fleet)} vehicles ready in {self.fleet.start_s:.1f} s")

    def begin(self) -> None:
        """Under the app: start the fleet unless attached to running vehicles (a failure is
        said; the app stays open)."""
        from gcs.launcher import FleetStartError

        if self.listen is None:
            try:
                self._start_fleet()
            except FleetStartError as error:
                self.output.warn(str(error))
        if self.coordinator is None:
            return
        if self.coordinator.failing_conditions() and not self.override:
            self.output.say("the mission's conditions fail: s refuses to start it, shift+S starts it anyway (recorded)",
                            level="warning")
        else:
            self.output.say("ready: press s to start the mission")

    def tick(self) -> None:
        """One pass of the loop (:meth:`gcs.session.loop.Loop.tick`), as the app's worker runs it."""
        assert self.loop is not None, "the session is open"
        self.loop.tick()

    @property
    def in_lockstep(self) -> bool:
        """The station takes part in a world (``concord up``'s own, ``concord gcs --world``)."""
        return self.world_url is not None

    @property
    def speedup_number(self) -> float:
        """The speedup as a number: ``--speedup max`` counts as 1 where one is needed."""
        return self.speedup if self.speedup is not None else 1.0

    def station_now(self) -> float:
        """The station's ``now``, simulated seconds (:mod:`mission.clock`): the world's
        granted time in lockstep (0 until its first grant), else the paced clock's."""
        if self.in_lockstep:
            return self.lockstep.now_s if self.lockstep is not None and self.lockstep.now_s is not None else 0.0
        return self.paced.now_s

    @property
    def wall_floor(self) -> Callable[[], float] | None:
        """The wall clock a loss bound must also pass: free-running the wall's (a vehicle
        behind the paced clock is not lost), in lockstep none (simulated time decides)."""
        return None if self.in_lockstep else time.monotonic

    def unix_now(self) -> float:
        """The run folder's clock (Unix seconds): the Unix time the session began plus
        simulated time, so the tlog, events.log and record.json share one timeline with the
        station's ``now`` whatever the pace."""
        return self._unix0 + self.station_now()

    def end(self) -> None:
        """Under the app, when it quits: stop every process and write the run folder."""
        self.code = self._finish()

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
            self.output.discard()
            if before_start:
                emit(f"{self.command}: interrupted before the mission started: every process it had started "
                     "is stopped, nothing was kept", sys.stderr)
                return INTERRUPTED
            return 1
        folder = self.output.folder
        if folder is None:
            return 1
        reached = c is None  # attached without a mission: nothing to reach
        try:
            if c is not None:
                self.output.emit_events()
                if self.interrupted:
                    self.output.say("interrupted: every vehicle process stopped" if self.listen is None
                                    else "interrupted: the ground station stopped (the vehicles run on)")
                reached = c.outcome.reached
                self._say_refused()
                self.output.results(c, self.interrupted, self._facts(), self.figures)
                self.output.say(verdict_line(c, self.interrupted))
            elif self.link is not None:
                self._say_refused()
        except KeyboardInterrupt:
            self.output.say("interrupted again: the run folder may be incomplete")
        finally:
            folder.close()
        return self.output.exit_status(reached, c is not None and bool(c.presence.outages))

    def trust(self) -> RunSummary:
        """What was refused, for summary.json: ``refused`` (the ground station's link, by
        source), ``world`` (the world, its link to the station and the vehicles' links to it)
        and ``vehicles`` (their GCS links' strangers, their API links' refusals)."""
        fleet = self.fleet
        return trust_counts(self.link, self.lockstep, [fleet.world.counts()] if fleet and fleet.world else [],
                            [v.counts() for v in fleet.vehicles] if fleet else [])

    def _say_refused(self) -> None:
        """Name every source whose datagrams were refused, and what the world refused."""
        assert self.link is not None  # the session listened
        self.output.say_refused(self.link, self.trust()["world"])

    def _facts(self) -> RunSummary:
        """What summary.json has of the session besides the coordinator's summary: whether it
        was interrupted, its pace, the link's counts and what was refused."""
        facts: RunSummary = {"interrupted": self.interrupted,
                                 "speedup": self.speedup if self.speedup is not None else "max",
                                 "lockstep": self.lockstep is not None}
        if self.lockstep is not None:
            assert self.loop is not None  # made with the station's seat in the world
            facts["real_time_factor"] = self.loop.mission_rtf
        if self.link is not None:
            facts["link"] = {k: self.link.counters[k] for k in ("rx_frames", "tx_frames", "kernel_dropped", "bad_crc",
                                                                "tx_errors", "foreign", "unsigned", "bad_signature")}
            facts.update(self.trust())
        return facts


__all__ = ["DEFAULT_RUNS_DIR", "Session"]
