"""A vehicle host: one process serving one or more vehicles (``concord sitl --count N``).

Each vehicle is a whole :class:`sitl.process.SitlInstance` — its own MAVLink system, its
own GCS and API sockets, its own clock, parameters, failsafes and signing — so a client
cannot tell a hosted vehicle from a lone one. What they share is the process (one
interpreter, one copy of the libraries), one loop that waits on every socket at once (an
epoll set, so a host is not bound by ``select``'s 1024 descriptors) instead of one
process per vehicle each waking on its own, and, in a world, one world socket. A lone
vehicle is a host of one: the loops here are the only vehicle loops there are
(docs/internals.md, "A vehicle process's loop, in detail").

Free-running, every vehicle steps its own :class:`sitl.clock.SimClock`, all made at the
same instant, so a host of N paces them as N processes would. In a world's lockstep each
vehicle keeps its own seat (its JOIN, GRANT and REACHED, signed as its own); the host runs
the grants ready in a pass together, the vehicles on one clock stepped tick by tick side by
side so that its quadrotors' sensors, controllers and plants run as one kernel call each
(:func:`sitl.process.run_grants`; each vehicle's numbers are those it would have alone), and
sends the pass's reports together.
"""

from __future__ import annotations

import gc
import os
import selectors
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from mission.wire.modes import Mode
from mission.wire.networks import system_name
from mission.wire.vehicle_args import VehicleArgs, counts_line
from sitl.link import UdpLink

if TYPE_CHECKING:
    from mission.dialect.world import Grant
    from sitl.process import SitlInstance

MAX_WAIT_S = 0.05  #: longest wait for the sockets (how soon a signal's flag is seen, at worst)
RX_BURST = 64  #: datagrams read per link per pass at most
RX_MIN = 8  #: datagrams read per link per pass even when a step is due
STEP_BURST = 200  #: steps a vehicle runs back to back before the host looks at the sockets again
AHEAD_S = 0.04  #: steps due within this much wall time run in the same pass, early...
AHEAD_SIM_S = 0.05  #: ...and, in CONSENSUS mode, no more than this much sim time ahead
RESEND_S = 0.5  #: lockstep: wall seconds before a JOIN or REACHED that got no grant is sent again
FLOW_WAIT_S = 0.5  #: lockstep: wall seconds a grant waits for the ground station's datagrams it counts
FLOW_POLL_S = 0.002  #: lockstep: how often a waiting grant looks for them again
CHECK_EVERY_S = 1.0  #: wall seconds between looks at the CPU load and the parent process


@dataclass(eq=False)
class _Seat:
    """One vehicle's part in a world's lockstep, between the host's passes."""

    vehicle: SitlInstance
    inbox: list[tuple[int, bytes, bool]] = field(default_factory=list)  #: (link, datagram, from the GCS)
    grant: Grant | None = None  #: the grant being waited on or run
    granted_at: float = 0.0  #: wall time it came
    reached_us: int = -1  #: the end of the last grant run
    resend_at: float = 0.0  #: wall time to send the JOIN or the last REACHED again


class VehicleHost:
    """The vehicles of one process (see the module docstring); what
    :func:`sitl.lifecycle.serve` runs."""

    def __init__(self, vehicles: Sequence[SitlInstance]) -> None:
        if not vehicles:
            raise ValueError("a host serves at least one vehicle")
        lockstep = {v.world is not None for v in vehicles}
        if len(lockstep) != 1:
            raise ValueError("a host's vehicles all run in a world's lockstep or all free-run")
        self.vehicles = list(vehicles)
        self.stop_reason: str | None = None

    @property
    def lone(self) -> bool:
        """One vehicle: its lines are a lone ``concord sitl``'s, word for word."""
        return len(self.vehicles) == 1

    def ready_line(self) -> str:
        """One ready line per vehicle (a launcher waits for the word ``ready`` on each)."""
        return "\n".join(v.ready_line() for v in self.vehicles)

    def stop(self, reason: str) -> None:
        """Ask the loop to end (from a signal handler, for instance)."""
        if self.stop_reason is None:
            self.stop_reason = reason
        for v in self.vehicles:
            v.stop(reason)

    def close(self) -> None:
        """Close every vehicle's sockets."""
        for v in self.vehicles:
            v.close()

    def summary(self) -> str:
        """Each vehicle's exit line."""
        return "\n".join(v.summary() for v in self.vehicles)

    def counts_lines(self, prog: str) -> list[str]:
        """Each vehicle's counts line (a lone vehicle's as ``PROG: counts {...}``, a hosted
        one's as ``PROG system S: counts {...}``)."""
        if self.lone:
            return [counts_line(prog, self.vehicles[0].counts())]
        return [counts_line(f"{prog} {system_name(v.sysid, v.network)}", v.counts()) for v in self.vehicles]

    def run(self) -> None:
        """The main loop until :meth:`stop`: every vehicle free-running, or in lockstep."""
        for v in self.vehicles:
            v.face.warm_up()
        gc.collect()
        gc.freeze()  # the libraries' objects (hundreds of thousands) are never scanned again
        start = time.monotonic()
        with selectors.DefaultSelector() as selector:
            if self.vehicles[0].world is not None:
                self._run_lockstep(selector)
            else:
                self._run_free(selector)
        wall = time.monotonic() - start
        for v in self.vehicles:
            v.wall_s = wall

    def _register(self, selector: selectors.BaseSelector) -> None:
        """Every vehicle's MAVLink sockets and every world socket (once, if shared), keyed to
        (vehicle, link index; -1 for the world)."""
        worlds: set[int] = set()
        for v in self.vehicles:
            for index, link in enumerate(v.links):
                assert isinstance(link, UdpLink), "a host's loop runs on sockets"
                selector.register(link.fileno(), selectors.EVENT_READ, (v, index))
            if v.world is not None and id(v.world) not in worlds:
                assert isinstance(v.world, UdpLink), "a host's loop runs on sockets"
                worlds.add(id(v.world))
                selector.register(v.world.fileno(), selectors.EVENT_READ, (v, -1))

    def _run_free(self, selector: selectors.BaseSelector) -> None:
        """Free-running: each vehicle's steps paced by its clock at its speedup."""
        from sitl.clock import SimClock

        self._register(selector)
        clocks: dict[int, SimClock] = {}
        for v in self.vehicles:
            v.clock = clocks[id(v)] = SimClock(dt_s=v.autopilot.dt_s, speedup=v.speedup)
        late_seen = {id(v): 0 for v in self.vehicles}
        wall, cpu = time.monotonic, time.process_time
        parent = os.getppid()
        next_check, cpu_mark, wall_mark = wall() + CHECK_EVERY_S, cpu(), wall()
        while self.stop_reason is None:
            wait = min(clock.wait_s() for clock in clocks.values())
            for key, _ in selector.select(min(wait, MAX_WAIT_S) if wait > 0 else 0.0):
                vehicle, index = key.data
                link, clock = vehicle.links[index], clocks[id(vehicle)]
                for n in range(RX_BURST):
                    if n >= RX_MIN and clock.wait_s() <= 0.0:
                        break
                    data = link.recv()
                    if data is None:
                        break
                    vehicle.face.receive(index, data, clock.now_s)
            for v in self.vehicles:
                clock = clocks[id(v)]
                ahead = min(AHEAD_S, AHEAD_SIM_S / v.speedup) if v.autopilot.mode is Mode.CONSENSUS else AHEAD_S
                steps = 0
                while steps < STEP_BURST and clock.wait_s() <= (ahead if steps else 0.0):
                    v.step(clock.tick())
                    steps += 1
                if clock.late_steps != late_seen[id(v)]:
                    late_seen[id(v)] = clock.late_steps
                    v.face.reports.note_lateness(clock.now_s, clock.late_steps, clock.worst_lateness_s)
            now = wall()
            if now >= next_check:
                used = cpu()
                load = int(1000 * (used - cpu_mark) / max(1e-9, now - wall_mark))
                for v in self.vehicles:
                    v.face.builders.health.load_permille = load
                cpu_mark, wall_mark, next_check = used, now, now + CHECK_EVERY_S
                if os.getppid() != parent:
                    self.stop("parent exited")

    def _run_lockstep(self, selector: selectors.BaseSelector) -> None:
        """In a world's lockstep (see :mod:`mission.wire.lockstep`): every vehicle joins,
        then for each grant waits (at most :data:`FLOW_WAIT_S`) for the ground station's
        datagrams it counts and runs it (:meth:`sitl.process.SitlInstance.run_grant`).
        Vehicles that share a world socket hear their grants in one datagram, parsed once,
        and send their reports of one pass together."""
        from mission.dialect.world import EVERY_DATAGRAM, Grant
        from sitl.process import run_grants

        self._register(selector)
        seats = {(v.network, v.sysid): _Seat(v) for v in self.vehicles}
        worlds: dict[int, tuple[UdpLink, list[_Seat]]] = {}  #: id of a world link → it and its seats
        for seat in seats.values():
            world = seat.vehicle.world
            assert isinstance(world, UdpLink)  # in a world, every vehicle of a host has a world socket
            worlds.setdefault(id(world), (world, []))[1].append(seat)
        outbox: dict[int, list[bytes]] = {key: [] for key in worlds}  #: frames to send, by world link
        wall = time.monotonic
        for key, (_, on_link) in worlds.items():
            for seat in on_link:
                outbox[key].append(seat.vehicle.start_lockstep())
                seat.resend_at = wall() + RESEND_S
        parent, next_check = os.getppid(), wall() + CHECK_EVERY_S
        while self.stop_reason is None:
            self._send(worlds, outbox)
            now = wall()
            waiting = False
            for key, (_, on_link) in worlds.items():
                for seat in on_link:
                    if seat.grant is None and now >= seat.resend_at:  # the JOIN, or the last REACHED, again
                        outbox[key].append(seat.vehicle.codec.pack(seat.vehicle.report))
                        seat.resend_at = now + RESEND_S
                    waiting = waiting or seat.grant is not None
            self._send(worlds, outbox)
            for event, _ in selector.select(FLOW_POLL_S if waiting else MAX_WAIT_S):
                vehicle, index = event.data
                if index < 0:
                    world, on_link = worlds[id(vehicle.world)]
                    codec = on_link[0].vehicle.codec  # the link's first vehicle parses (and counts) for all
                    while (data := world.recv()) is not None:
                        for item in codec.parse(data, world.target):
                            if not isinstance(item, Grant):
                                continue
                            to = seats.get(item.receiver)
                            if (to is not None and to.vehicle.world is world and not item.acting
                                    and item.until_us > to.reached_us and to.grant is None):
                                to.grant, to.granted_at = item, wall()
                    continue
                seat = seats[(vehicle.network, vehicle.sysid)]
                link, gcs = vehicle.links[index], vehicle.links[0]
                while True:
                    before = link.received_from_target
                    data = link.recv()
                    if data is None:
                        break
                    seat.inbox.append((index, data, link is gcs and link.received_from_target > before))
            now = wall()
            if now >= next_check:
                next_check = now + CHECK_EVERY_S
                if os.getppid() != parent:
                    self.stop("parent exited")
            for key, (_, on_link) in worlds.items():
                ready: list[tuple[_Seat, Grant]] = []
                for seat in on_link:
                    grant, v = seat.grant, seat.vehicle
                    if grant is None:
                        continue
                    arrived = sum(item[2] for item in seat.inbox)
                    missing = grant.expect != EVERY_DATAGRAM and grant.expect - v.station_taken > arrived
                    if missing and now - seat.granted_at < FLOW_WAIT_S:
                        continue
                    ready.append((seat, grant))
                if ready:  # the vehicles on one clock step together (their quadrotors' kernels batched)
                    outbox[key].extend(run_grants([(seat.vehicle, grant, seat.inbox) for seat, grant in ready]))
                for seat, grant in ready:
                    seat.reached_us, seat.grant, seat.resend_at = grant.until_us, None, wall() + RESEND_S

    @staticmethod
    def _send(worlds: dict[int, tuple[UdpLink, list[_Seat]]], outbox: dict[int, list[bytes]]) -> None:
        """Send each world link's frames, as few datagrams as they fit in."""
        from sitl.world import batched

        for key, frames in outbox.items():
            if frames:
                for datagram in batched(frames):
                    worlds[key][0].send(datagram)
                frames.clear()


def host_of(specs: Sequence[VehicleArgs]) -> VehicleHost:
    """A host of the vehicles ``specs`` say, their sockets open (those already opened are
    closed again when one cannot be: :class:`sitl.process.UsageError`). Vehicles of one
    world share one world socket, so what the world and the host say to each other at a
    boundary is a datagram or two, not one per vehicle."""
    from mission.wire.ports import LinkError
    from sitl.process import SitlInstance, UsageError

    shared: UdpLink | None = None
    worlds = {spec.world_url for spec in specs}
    if len(specs) > 1 and len(worlds) == 1 and None not in worlds:
        try:
            shared = UdpLink(specs[0].world_url or "", "world", strangers=False)
        except LinkError as error:
            raise UsageError(str(error)) from None
    vehicles: list[SitlInstance] = []
    try:
        for k, spec in enumerate(specs):
            vehicles.append(SitlInstance(spec, world_link=shared, owns_world=k == 0))
    except UsageError:
        for v in vehicles:
            v.close()
        if shared is not None:
            shared.close()
        raise
    return VehicleHost(vehicles)


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl.host --vehicle "ARGS" --vehicle "ARGS" ...``: a host of the vehicles
    whose ``concord sitl`` arguments each ``--vehicle`` gives (a launcher's host, whose
    vehicles differ in more than their instance: starts, payloads, controllers). The exit
    status as ``concord sitl``'s."""
    import shlex

    from mission.command_line import OneLineParser
    from sitl.lifecycle import serve
    from sitl.process import PROG, UsageError

    parser = OneLineParser(prog="python -m sitl.host", description="Run several concord sitl vehicles in one process.")
    parser.add_argument("--vehicle", action="append", required=True, metavar="ARGS",
                        help="one vehicle's concord sitl arguments, as one shell-quoted string (repeatable)")
    args = parser.parse_args(argv)

    def build() -> VehicleHost:
        specs = []
        for text in args.vehicle:
            try:
                specs.append(VehicleArgs.from_argv(shlex.split(text)))
            except ValueError as error:
                raise UsageError(f"--vehicle {text!r}: {error}") from None
        if len({(s.network, s.sysid) for s in specs}) != len(specs):
            raise UsageError("two vehicles have the same system id on one network")
        return host_of(specs)

    return serve(build, PROG, (UsageError,))


if __name__ == "__main__":
    raise SystemExit(main())
