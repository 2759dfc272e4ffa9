"""``concord sitl``: one vehicle as a process — its arguments, its main loop, its signals.

::

    concord sitl {quad,rover} [--instance N] [--sysid S] [--gcs-url URL] [--api-url URL]
                 [--speedup X] [--home LAT,LON,ALT] [--start X,Y[,HEADING_DEG]]
                 [--airframe {qball-x4,x500,qbot}] [--controller {ismc,lqr}]
                 [--state-dir DIR] [--signing-key FILE]
                 [--param NAME=VALUE ...] [--world udpout:HOST:PORT]

Defaults follow PX4 SITL and :mod:`mission.wire.ports`: system id N + 1 (stepping over 245),
GCS link ``udpout:127.0.0.1:14550``, API link ``udpout:127.0.0.1:api_port(N)``
(14540 + N, stepping over 14550), home at :class:`~mission.frames.GeoOrigin`'s default,
start at the arena origin facing +x. Once the sockets are open and the autopilot is
built it prints one line, ending in ``ready``, and flushes; then it runs until SIGINT,
SIGTERM or SIGHUP (exit 0 within a fraction of a second, after one summary line) or until
its parent process goes away (checked every second; launchers also set PR_SET_PDEATHSIG,
and the process asks for it itself). A bad flag or value is one line on stderr and exit 2.

Free-running, a :class:`~sitl.clock.SimClock` paces the autopilot's control tick at the
speedup; with ``--world`` the vehicle runs only as far as each of the world's grants says
(:class:`~sitl.clock.GrantedClock`). How each loop reads its links and batches its steps,
and what it reports of late steps: docs/internals.md, "A vehicle process's loop, in detail".
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import traceback
from collections.abc import Sequence
from typing import TYPE_CHECKING

from mission.command_line import OneLineParser
from mission.vocabulary import ApiAccess, Controller
from mission.wire import ports
from mission.wire.hosts import HOST_SPACING_M, count, hosted
from mission.wire.keys import KeyFileError, read_key
from mission.wire.networks import signing_link_id, system_name
from mission.wire.ports import LinkError
from mission.wire.vehicle_args import Refused, VehicleArgs, add_vehicle_arguments, argument_type, gcs_source
from mission.wire.vehicle_args import read_signing_key as _read_signing_key
from sitl.lifecycle import serve
from sitl.link import Link, UdpLink

PROG = "concord sitl"
NOT_FROM_PEER = "not from its peer's address"  #: a GCS or world link's refusal of a stranger's datagram


if TYPE_CHECKING:
    from mission.dialect.world import Grant
    from sitl.clock import GrantedClock, SimClock


class UsageError(Exception):
    """A bad argument value (one line on stderr, exit 2)."""


def add_parser(commands) -> argparse.ArgumentParser:
    """Add the ``sitl`` sub-command to an ``add_subparsers()`` object; it runs :func:`run`."""
    parser = commands.add_parser(
        "sitl", help="run one vehicle (or --count N of them) as a MAVLink SITL process (PX4-like)",
        description="Run one simulated quadrotor or ground robot with a PX4-like MAVLink face (or --count N "
        "of them in one process, each its own MAVLink system). Prints one line ending in 'ready' per vehicle "
        "once it is; stops on SIGINT/SIGTERM.")
    add_arguments(parser)
    parser.set_defaults(run=run)
    return parser


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """A vehicle's arguments (:func:`~mission.wire.vehicle_args.add_vehicle_arguments`) and the host's."""
    add_vehicle_arguments(parser)
    parser.add_argument("--count", type=argument_type(count), default=1, metavar="N",
                        help="run N vehicles in this process, instances N0 … N0+N−1 (N0 from --instance): each "
                        f"its own system id and API port, starting {HOST_SPACING_M:g} m apart along +y (default 1)")
    return parser


def read_signing_key(path: str) -> bytes:
    """:func:`mission.wire.vehicle_args.read_signing_key`, its error a UsageError."""
    try:
        return _read_signing_key(path)
    except ValueError as error:
        raise UsageError(f"--signing-key: {error}") from None


def _state_dir(path: str | None) -> str | None:
    if path is None:
        return None
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as error:
        raise UsageError(f"--state-dir: cannot create {path}: {error.strerror or error}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise UsageError(f"--state-dir: {path} is not writable")
    return path


class SitlInstance:
    """One SITL instance, as PX4 calls a vehicle of a SITL fleet: the vehicle process's
    autopilot, face, links and clock, built; :meth:`run` is its main loop."""

    clock: SimClock | GrantedClock  #: the free-running or the world's granted clock, once it runs

    def __init__(self, spec: VehicleArgs, links: tuple[Sequence[Link], Link] | None = None,
                 world_key: bytes | None = None, world_link: UdpLink | None = None,
                 owns_world: bool = True) -> None:
        """``spec``: its command line (:meth:`VehicleArgs.from_namespace` of what
        :func:`~mission.wire.vehicle_args.add_vehicle_arguments` parsed). ``links``: the
        MAVLink links (GCS first) and the
        world's link already made (a fleet in one process: :class:`sitl.link.MemoryLink`),
        instead of sockets for the URLs of ``spec``, and ``world_key`` the world's key
        instead of the file ``spec`` names. ``world_link``: the world socket it shares with
        the other vehicles of its host (:mod:`sitl.host`); the one that ``owns_world``
        closes it and counts what it refused."""
        self.spec = spec
        self.kind, self.sysid, self.network = spec.kind, spec.sysid, spec.network
        if ports.sysid_problem(self.sysid):
            raise UsageError(f"--instance {spec.instance} gives system id {self.sysid}: "
                             f"{ports.sysid_problem(self.sysid)}; pass --sysid")
        self.gcs_url, self.api_url = spec.gcs_url, spec.api_url
        if self.gcs_url == self.api_url:
            raise UsageError(f"the GCS and API links are the same ({self.gcs_url})")
        self.world_url = spec.world_url
        if self.world_url is not None and self.world_url in (self.gcs_url, self.api_url):
            raise UsageError(f"the world's link is also a MAVLink link ({self.world_url})")
        self.speedup = spec.speedup
        for protocol in spec.protocols:
            from mission import protocols

            try:
                protocols.load(protocol)
            except protocols.ProtocolError as error:
                raise UsageError(f"--protocol: {error}") from None
        key = read_signing_key(spec.signing_key) if spec.signing_key else None
        if self.world_url is not None and world_key is None:
            if spec.world_key is None:
                raise UsageError("--world needs --world-key FILE, the world's secret (concord world names its "
                                 "file in its ready line; concord fleet up and concord up make one per run)")
            try:
                world_key = read_key(spec.world_key)
            except KeyFileError as error:
                raise UsageError(f"--world-key: {error}") from None
        self.world_key = world_key
        access = spec.api_access or (ApiAccess.SIGNED if key is not None else ApiAccess.OPEN)
        state_dir = _state_dir(spec.state_dir)
        self.links: list[Link] = []
        self.world: Link | None = world_link
        self.owns_world = owns_world
        try:
            if links is not None:
                self.links, self.world = list(links[0]), links[1]
            else:  # the GCS and world links are their peers' alone (and a read-only API link its listener's)
                self.links = [UdpLink(self.gcs_url, "GCS", strangers=False),
                              UdpLink(self.api_url, "API", strangers=access is not ApiAccess.READ_ONLY)]
                if self.world is None and self.world_url:
                    self.world = UdpLink(self.world_url, "world", strangers=False)
        except LinkError as error:
            self.close()
            raise UsageError(str(error)) from None
        from mission.frames import GeoOrigin
        from sitl.autopilot import Autopilot
        from sitl.params import ParamError

        origin = GeoOrigin(*spec.home) if spec.home else GeoOrigin()
        try:
            self.autopilot = Autopilot(spec.kind, start=(spec.x_m, spec.y_m, spec.heading_rad), origin=origin,
                                       controller=spec.controller or Controller.ISMC, state_dir=state_dir,
                                       overrides=dict(spec.params), payload_kg=spec.payload_kg,
                                       payload_offset_m=spec.payload_offset_m, airframe=spec.airframe)
        except ParamError as error:
            self.close()
            raise UsageError(f"--param: {error}") from None
        except ValueError as error:
            self.close()
            raise UsageError(str(error)) from None
        from sitl.consensus import install
        from sitl.face import Face

        install(self.autopilot, self.sysid)

        names = ["GCS", "API"][: len(self.links)]
        self.face = Face(self.autopilot, self.sysid, self.links, names=names, signing_key=key, api_access=access,
                         speedup=self.speedup, network=self.network)
        for problem in getattr(self.autopilot.params, "load_problems", []):
            print(f"{PROG} {self.kind}: {problem}", file=sys.stderr, flush=True)
            self.face.notice(4, f"params: {problem}"[:200])  # MAV_SEVERITY_WARNING
        self.stop_reason: str | None = None
        self.autopilot_errors = 0
        self.flow_timeouts = 0  #: grants run without every datagram they counted (lost on the way)
        self.wall_s = 0.0

    def ready_line(self) -> str:
        """What it prints once ready (a launcher waits for the word ``ready``)."""
        pace = f"lockstep with {self.world_url}" if self.world_url else f"{self.speedup:g}x"
        gcs = self.links[0]
        source = f" from {gcs_source(gcs.local_address)}" if isinstance(gcs, UdpLink) else ""
        who = system_name(self.sysid, self.network)
        return f"{PROG} {self.kind}: {who}, GCS {self.gcs_url}{source}, API {self.api_url}, {pace}, ready"

    def stop(self, reason: str) -> None:
        """Ask the loop to end (from a signal handler, for instance)."""
        if self.stop_reason is None:
            self.stop_reason = reason

    def step(self, t: float) -> None:
        """One control step at simulated time ``t``: the autopilot, then the face."""
        step_together((self,), t)

    def start_lockstep(self) -> bytes:
        """Make the granted clock; the JOIN to send the world (again until a grant comes)."""
        from mission.dialect.world import ROLE_OF_KIND, Join, Reached, WorldCodec
        from sitl.clock import GrantedClock

        assert self.world_key is not None, "a vehicle with a world has its key (checked at start)"
        self.codec = WorldCodec(self.sysid, key=self.world_key, link_id=signing_link_id(self.network))
        clock = self.clock = GrantedClock(dt_us=round(self.autopilot.dt_s * 1e6))
        self.station_taken = 0  #: the ground station's datagrams taken in (or given up on as lost)
        x, y, _ = self.autopilot.vehicle.pos_enu_m
        self.report: Join | Reached = Join(self.sysid, ROLE_OF_KIND[self.kind], clock.now_us, float(x), float(y),
                                           self._heading(), self.network)
        return self.codec.pack(self.report)

    def run_grant(self, grant: Grant, inbox: list[tuple[int, bytes, bool]]) -> bytes:
        """Run one grant of the world's lockstep; the REACHED to send back.

        ``inbox`` holds what came in on the links since the last grant, in arrival order,
        as (link index, datagram, from the ground station). The ground station's
        datagrams are taken up to the count the grant carries; those it sent after its
        report stay in ``inbox`` for the next grant, so what a vehicle handles at a
        boundary never depends on when a datagram arrived. Any the grant counts that are
        missing are taken as lost (once). A grant of :data:`EVERY_DATAGRAM` takes all and
        starts the count again. Then the contact correction, everything taken
        handled at the grant's start, and every step before its end (several vehicles'
        grants together: :func:`run_grants`)."""
        return run_grants([(self, grant, inbox)])[0]

    def start_grant(self, grant: Grant, inbox: list[tuple[int, bytes, bool]]) -> None:
        """A grant's start (:meth:`run_grant`): the datagrams it takes, the clock caught up,
        the contact correction, what was taken handled."""
        from mission.dialect.world import EVERY_DATAGRAM, to_s
        from sitl.clock import GrantedClock

        ap, clock = self.autopilot, self.clock
        assert isinstance(clock, GrantedClock), "a grant is run on the granted clock (start_lockstep)"
        taken, kept = [], []
        if grant.expect == EVERY_DATAGRAM:  # nothing to count against, or a count starting again
            taken, self.station_taken = list(inbox), 0
        else:
            wanted = grant.expect - self.station_taken
            for item in inbox:
                if item[2] and wanted <= 0:
                    kept.append(item)
                    continue
                taken.append(item)
                wanted -= item[2]
            if wanted > 0:
                self.flow_timeouts += 1
            self.station_taken = max(self.station_taken, grant.expect)
        inbox[:] = kept
        clock.catch_up(grant.time_us)
        if math.isfinite(grant.x) and math.isfinite(grant.y):  # a robot, or a quadrotor on the floor, bumped
            ap.vehicle.pushed_to(grant.x, grant.y)
        t_start = to_s(grant.time_us)
        for index, data, _ in taken:
            self.face.receive(index, data, t_start)

    def end_grant(self, grant: Grant) -> bytes:
        """A grant's end (:meth:`run_grant`): the REACHED to send back."""
        from mission.dialect.world import Reached

        ap = self.autopilot
        (x, y, z), (vx, vy, _) = ap.vehicle.pos_enu_m, ap.vehicle.vel_enu_mps
        self.report = Reached(self.sysid, grant.until_us, self._next_boundary_us(grant.until_us), float(x), float(y),
                              float(z), self._heading(), float(vx), float(vy), self.links[0].sent_to_target,
                              self.network)
        return self.codec.pack(self.report)

    def _next_boundary_us(self, now_us: int) -> int:
        """The boundary to ask the world for (0: none): in an asynchronous mission, one
        contact step (20 ms) after its next check, so that a broadcast made there reaches
        the ground station within 20 ms (deliveries land at their t + τ when τ ≥ 20 ms)."""
        from mission.wire.lockstep import DEFAULT_STEP_US

        consensus = getattr(self.autopilot, "consensus", None)
        check = consensus.next_check_s() if consensus is not None else None
        if check is None:
            return 0
        return max(now_us + 1, math.ceil(check * 1e6) + DEFAULT_STEP_US)

    def _heading(self) -> float:
        """The vehicle's heading, rad anticlockwise from +x."""
        return float(self.autopilot.vehicle.euler_flu_rad[2])

    def _autopilot_error(self, t_s: float, error: Exception) -> None:
        self.autopilot_errors += 1
        if self.autopilot_errors == 1:
            traceback.print_exc(file=sys.stderr)
            sys.stderr.flush()
        self.face.complain(t_s, 2, f"autopilot: {type(error).__name__}: {error}")  # MAV_SEVERITY_CRITICAL

    def summary(self) -> str:
        """The one line printed at exit: times, steps, lateness, link counters."""
        rejected = self.face.reports.rejected()  # (brings the kernel's drop counts in)
        c, clock = self.face.counters, getattr(self, "clock", None)
        sim = clock.now_s if clock else 0.0
        steps, late = (clock.steps, clock.late_steps) if clock else (0, 0)
        worst = clock.worst_lateness_s * 1000 if clock else 0.0
        p99 = clock.lateness_quantile_s(0.99) * 1000 if clock else 0.0
        from sitl.face_reports import REJECTED

        kinds = ", ".join(f"{k.replace('_', ' ')} {c[k]}" for k in REJECTED)
        who = system_name(self.sysid, self.network)
        return (f"{PROG} {self.kind}: {who} stopped ({self.stop_reason}) after {sim:.1f} s simulated "
                f"in {self.wall_s:.1f} s; {steps} steps, {late} late (worst {worst:.1f} ms, p99 {p99:.1f} ms); "
                f"received {c['rx_frames']} frames, rejected {rejected} ({kinds}); handler errors "
                f"{c['handler_error']}, autopilot errors {self.autopilot_errors}" + self._lockstep_summary())

    def _lockstep_summary(self) -> str:
        if self.world is None:
            return ""
        jumped = getattr(self.clock, "jumped_us", 0) / 1e6
        return (f"; lockstep with {self.world_url}: skipped {jumped:.2f} s rejoining, "
                f"{self.flow_timeouts} grants without all of the ground station's datagrams")

    def counts(self) -> dict[str, Refused]:
        """What it refused: on its world link (by reason and by source) and its GCS link
        (strangers' datagrams, by source), and on its API link (what acts, unsigned, by kind)."""
        out: dict[str, Refused] = {}
        for name, link in zip(("gcs", "api"), self.links):
            if isinstance(link, UdpLink):
                out[name] = {"refused": {NOT_FROM_PEER: link.strangers} if link.strangers else {},
                             "refused_from": dict(link.stranger_from)}
        api = out.setdefault("api", {"refused": {}})
        api["refused"] = {**api["refused"], **self.face.api_refused()}
        if self.world is not None and hasattr(self, "codec"):
            refused, refused_from = dict(self.codec.refused), dict(self.codec.refused_from)
            if isinstance(self.world, UdpLink) and self.world.strangers and self.owns_world:
                refused[NOT_FROM_PEER] = self.world.strangers
                for where, n in self.world.stranger_from.items():
                    refused_from[where] = refused_from.get(where, 0) + n
            out["world"] = {"refused": refused, "refused_from": refused_from}
        return out

    def close(self) -> None:
        """Close the sockets."""
        for link in self.links:
            link.close()
        if self.world is not None and self.owns_world:
            self.world.close()


def step_together(vehicles: Sequence[SitlInstance], t: float) -> None:
    """One control step at ``t`` of each of ``vehicles`` (a host's, on one clock): each
    autopilot's tick with the quadrotors' steps taken together in it
    (:func:`sitl.vehicle_quad.step_each`: the same numbers as one by one), then each face.
    An error in an autopilot's tick is that vehicle's, reported as its own, and ends its tick
    (one in the quadrotors' steps taken together, each quadrotor's)."""
    if len(vehicles) == 1:  # a lone vehicle's whole tick: what a vehicle out of a host runs
        v = vehicles[0]
        try:
            v.autopilot.tick(t, v.face.wall_time())
        except Exception as error:
            v._autopilot_error(t, error)
        v.face.tick(t)
        return
    from sitl.vehicle_quad import QuadVehicle, step_each

    started: list[SitlInstance] = []
    for v in vehicles:
        try:
            v.autopilot.tick_start(t, v.face.wall_time())
            started.append(v)
        except Exception as error:
            v._autopilot_error(t, error)
    quads: list[SitlInstance] = []
    stepped: list[SitlInstance] = []
    backends: list[QuadVehicle] = []
    for v in started:
        backend = v.autopilot.vehicle
        if isinstance(backend, QuadVehicle):
            quads.append(v)
            backends.append(backend)
            continue
        try:
            backend.step(t)
            stepped.append(v)
        except Exception as error:
            v._autopilot_error(t, error)
    try:
        step_each(t, backends)
        stepped.extend(quads)
    except Exception as error:
        for v in quads:
            v._autopilot_error(t, error)
    for v in stepped:
        try:
            v.autopilot.tick_end(t)
        except Exception as error:
            v._autopilot_error(t, error)
    for v in vehicles:
        v.face.tick(t)


def run_grants(grants: Sequence[tuple[SitlInstance, Grant, list[tuple[int, bytes, bool]]]]) -> list[bytes]:
    """:meth:`SitlInstance.run_grant` of each (vehicle, grant, inbox), the REACHEDs in their
    order: each grant started, then the vehicles whose clocks and grants agree stepped tick
    by tick together (:func:`step_together`), then each ended. What a vehicle does is what it
    would do alone (tests/test_lockstep_process.py runs a mission both ways)."""
    from sitl.clock import GrantedClock

    for v, grant, inbox in grants:
        v.start_grant(grant, inbox)
    together: dict[tuple[int, int, int], tuple[list[SitlInstance], list[GrantedClock]]] = {}
    for v, grant, _ in grants:
        clock = v.clock
        assert isinstance(clock, GrantedClock), "a grant is run on the granted clock (start_lockstep)"
        members, clocks = together.setdefault((clock.now_us, clock.dt_us, grant.until_us), ([], []))
        members.append(v)
        clocks.append(clock)
    for (_, _, until_us), (members, clocks) in together.items():
        while clocks[0].due_before(until_us):
            t = clocks[0].tick()
            for clock in clocks[1:]:
                clock.tick()
            step_together(members, t)
    return [v.end_grant(grant) for v, grant, _ in grants]


def run(args: argparse.Namespace) -> int:
    """Run ``concord sitl`` with parsed ``args``; the exit status (0 after a signal, 2 on a bad value)."""
    from sitl.host import VehicleHost, host_of

    def build() -> VehicleHost:
        try:
            first = VehicleArgs.from_namespace(args)
            specs = hosted(first, args.count, sysid_given=args.sysid is not None, api_given=args.api_url is not None)
        except ValueError as error:  # flags that do not go together
            raise UsageError(str(error)) from None
        return host_of(specs)

    return serve(build, PROG, (UsageError,))


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl.process ...``: the same as ``concord sitl ...``."""
    parser = add_arguments(OneLineParser(prog=PROG))
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
