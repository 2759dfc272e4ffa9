"""The ground station as a participant of a world's lockstep (:mod:`mission.wire.lockstep`).

In a world the ground station acts only at boundaries, on simulated time, and only at
those it asks for (every 0.1 s, and at its samples and deliveries): the world sends it
every vehicle's state at such a boundary T (CONCORD_WORLD_STATE) and then a grant to act
at T. It takes every datagram the vehicles sent it up to T (the states count them;
it waits for the missing ones at most :data:`FLOW_WAIT_S` of wall time), feeds them to
the link, the fleet model and the coordinator in an order that does not depend on how
they arrived (by the station's name for the vehicle, each vehicle's in the order it sent
them), writes the
world's states over the model's positions (so a sample at t_k is x_i(t_k) exactly, not
the last telemetry), steps the coordinator at T, and reports T reached with the next
instant it needs a boundary at (a sample t_{k+1}, a delivery t + τ) and how many
datagrams it has sent each vehicle, which the world passes on in their grants.

So in lockstep the station's ``now`` is simulated seconds: the caller makes the
coordinator with ``speedup = 1`` and the link with a heartbeat period of one simulated
second. :class:`LockstepStation` is pure of clocks but the wall-time waits it is given.

What it takes is the fleet's alone: the world's datagrams only from the world's address
and signed with the world's key (:class:`mission.dialect.world.WorldCodec`), the
vehicles' only as the link's trust (:meth:`gcs.link.trust.Trust.screen`) admits them, so a stranger's
datagram is neither counted against the world's states nor handled.

The world names a vehicle by (network, system id), the station by its name for it
(:meth:`gcs.link.GcsLink.named`: a mission's agent id); the link translates both ways.
"""

from __future__ import annotations

import math
import select
from collections.abc import Callable
from typing import TYPE_CHECKING

from mission.dialect.world import GROUND_STATION, Flow, Grant, Join, Reached, WorldCodec, WorldState, to_s
from mission.wire.ports import parse_link_url
from mission.wire.udp import DatagramSocket

if TYPE_CHECKING:  # only for annotations: the station imports the app's snapshots
    from gcs.station import Station

FLOW_WAIT_S = 0.5  #: wall seconds an act waits for datagrams the vehicles' states count
RESEND_S = 0.5  #: wall seconds before a JOIN or REACHED with no answer is sent again
EPS_US = 1  #: a boundary asked for is rounded up to the next microsecond
ACT_EVERY_US = 100_000  #: the station acts at least this often, us of simulated time


def _source(data: bytes) -> int | None:
    """The system id of the first frame of a datagram (MAVLink 2 or 1), None if not a frame."""
    if len(data) > 5 and data[0] == 0xFD:
        return data[5]
    if len(data) > 3 and data[0] == 0xFE:
        return data[3]
    return None


class LockstepStation:
    """A :class:`gcs.station.Station` driven by a world's grants (see the module docstring).

    Parameters
    ----------
    world_url
        ``udpout:HOST:PORT`` of the world; None for a world in this process, which then
        passes the datagrams in (:meth:`take_world`, :meth:`take_datagram`).
    station
        The station (link, model, coordinator) to drive; its link's socket is read here.
    wall
        The monotonic wall clock for the waits (seconds).
    send
        With no ``world_url``: where what is for the world goes.
    key
        The world's key (its secret, 32 bytes).
    """

    def __init__(self, world_url: str | None, station: Station, wall: Callable[[], float],
                 send: Callable[[bytes], None] | None = None, *, key: bytes) -> None:
        self.world_url, self.station, self._wall = world_url, station, wall
        self.sysid = station.link.system_id
        self.codec = WorldCodec(self.sysid, station.link.component_id, key=key)
        self.sock: DatagramSocket | None = None
        self._send_to_world = send
        if world_url is not None:
            _, host, port = parse_link_url(world_url)
            self.sock = DatagramSocket(f"udpout:{host}:{port}", receive_bytes=None)  # the world is its target
        self.now_s: float | None = None  #: the boundary last acted at, simulated s
        self.real_time_factor = math.nan
        self.flow_timeouts = 0  #: acts that went on without every datagram the states counted
        self._states: dict[int, WorldState] = {}  #: by the station's name for the vehicle
        self._present: set[int] | None = None  #: the vehicles whose states the last act had
        self._grant: Grant | None = None
        #: (vehicle, arrival, address, data, network)
        self._inbox: list[tuple[int, int, tuple[str, int], bytes, int]] = []
        self._arrivals = 0
        self._received: dict[int, int] = {}  #: datagrams taken in per vehicle (with the ones given up on)
        self._flows: dict[int, int] = {}  #: datagrams sent per vehicle, as last told to the world
        #: the JOIN, then the last REACHED: sent again, freshly signed, while no grant answers it
        self._report: Join | Reached = Join(self.sysid, GROUND_STATION)
        self._resend_at = -math.inf
        self._waiting_since: float | None = None
        self.last_grant_wall: float | None = None  #: wall time the world's last grant came (None: none yet)

    def fileno(self) -> int:
        """The world socket's file descriptor."""
        assert self.sock is not None, "a world in this process has no socket (world_url None)"
        return self.sock.fileno()

    def close(self) -> None:
        """Close the world socket."""
        if self.sock is not None:
            self.sock.close()

    # --- the loop ---------------------------------------------------------------------------

    def wait(self, timeout_s: float) -> bool:
        """Wait at most ``timeout_s`` wall seconds for an act to be due; True when it is
        (then call :meth:`act`)."""
        assert self.sock is not None, "wait() reads the world's socket: a world in this process passes datagrams in"
        link_socks = self.station.link.socks
        assert link_socks, "wait() reads the link's sockets: a link without one is fed by take_datagram()"
        end = self._wall() + timeout_s
        while True:
            now = self._wall()
            if self._grant is None and now >= self._resend_at:
                self._send(self.codec.pack(self._report))
                self._resend_at = now + RESEND_S
            if self.due(now):
                return True
            left = end - now
            if left <= 0:
                return False
            wait = min(left, 0.002 if self._grant is not None else RESEND_S)
            try:
                ready, _, _ = select.select([self.sock, *link_socks], [], [], wait)
            except InterruptedError:
                continue
            for network, link_sock in enumerate(link_socks):
                if link_sock in ready:
                    self._read_link(link_sock, network)
            if self.sock in ready:
                self._read_world()

    def send_report(self) -> None:
        """Send the JOIN, or the last REACHED, again (what :meth:`wait` does while no grant comes)."""
        self._send(self.codec.pack(self._report))

    def due(self, now: float) -> bool:
        """Whether an act is due at wall time ``now``: the world's grant is in with every
        datagram its states count (or :data:`FLOW_WAIT_S` has passed waiting for them)."""
        grant = self._grant
        if grant is None:
            return False
        missing = {name: s.sent - self._received.get(name, 0) for name, s in self._states.items()}
        missing = {i: n for i, n in missing.items() if n > 0}
        if not missing:
            return True
        if self._waiting_since is None:
            self._waiting_since = now
        if now - self._waiting_since < FLOW_WAIT_S:
            return False
        self.flow_timeouts += 1
        for sysid, n in missing.items():  # lost on the way (or sent before we listened): go on
            self._received[sysid] = self._received.get(sysid, 0) + n
        return True

    def act(self) -> float:
        """Take in what came (in canonical order), the world's states, and return the
        boundary's simulated time: the ``now`` to step the station at."""
        grant, self._grant, self._waiting_since = self._grant, None, None
        assert grant is not None, "act() once an act is due()"
        t = to_s(grant.time_us)
        self.now_s, self.real_time_factor = t, grant.real_time_factor
        station = self.station
        if math.isfinite(grant.real_time_factor):
            station.real_time_factor = grant.real_time_factor
        link, model, c = station.link, station.model, station.coordinator
        self._inbox.sort(key=lambda item: (item[0], item[1]))
        for _, _, address, data, network in self._inbox:
            for sysid, msg in link.receive(data, address, t, network):
                model.update(sysid, msg, t)
                if c is not None:
                    c.handle(sysid, msg, t)
        self._inbox.clear()
        for name, state in sorted(self._states.items()):
            model.set_truth(name, (state.x, state.y, state.z), (state.vx, state.vy), t)
        present = set(self._states)
        if self._present is not None:
            for sysid in sorted(self._present - present):
                station.note(t, f"vehicle {sysid}: dropped from the world's lockstep (silent past its time-out)",
                             level="warning", sysid=sysid)
            for sysid in sorted(present - self._present):
                station.note(t, f"vehicle {sysid}: in the world's lockstep again", sysid=sysid)
        self._present = present
        self._states.clear()
        station.tick_link(t)
        return t

    def report(self) -> None:
        """After the station has stepped at the boundary: what it sent, and T reached."""
        assert self.now_s is not None, "report() after act()"
        grant_us = round(self.now_s * 1e6)
        stats = self.station.link.stats
        for name, st in sorted(stats.items()):
            if st.tx_frames != self._flows.get(name):
                self._flows[name] = st.tx_frames
                self._send(self.codec.pack(Flow(self.sysid, st.system_id, st.tx_frames, st.network)))
        self._report = Reached(self.sysid, grant_us, self._next_us(grant_us))
        self._send(self.codec.pack(self._report))
        self._resend_at = self._wall() + RESEND_S

    def _next_us(self, now_us: int) -> int:
        """When this station acts next: its coordinator's next sample or delivery, and at
        least every :data:`ACT_EVERY_US` (telemetry, the consensus criterion, commands)."""
        c = self.station.coordinator
        wanted = now_us + ACT_EVERY_US
        due = c.next_due() if c is not None else None
        if due is not None and math.isfinite(due):
            due_us = math.ceil(due * 1e6)
            wanted = min(wanted, due_us if due_us > now_us else now_us + EPS_US)
        return wanted

    # --- sockets -------------------------------------------------------------------------------

    def _send(self, data: bytes) -> None:
        if self.sock is None:
            assert self._send_to_world is not None, "no world_url: send is where datagrams for the world go"
            self._send_to_world(data)
            return
        target = self.sock.target
        assert target is not None  # a udpout socket's
        try:
            self.sock.send(data, target)
        except OSError:
            pass

    def take_datagram(self, address: tuple[str, int], data: bytes, network: int = 0) -> None:
        """A datagram a vehicle sent the station's link on ``network`` (from ``address``), if the link admits it."""
        link = self.station.link
        if not link.trust.screen(data, address, self.now_s or 0.0, network):
            return
        sysid = _source(data)
        name = link.named(network, sysid) if sysid is not None else None
        if name is not None:
            self._received[name] = self._received.get(name, 0) + 1
        self._arrivals += 1
        unframed = 1 << 30  # what is not a frame sorts last
        self._inbox.append((name if name is not None else unframed, self._arrivals, address, data, network))

    def take_world(self, data: bytes, source: tuple[str, int] | None = None) -> None:
        """A datagram from the world (from ``source``: the world's address, or a stranger's)."""
        if source is not None and self.sock is not None and source != self.sock.target:
            self.codec.refuse("not from the world's address", source)
            return
        for item in self.codec.parse(data, source):
            if isinstance(item, WorldState) and item.target == self.sysid:
                name = self.station.link.named(item.network, item.sysid)
                if name is not None:
                    self._states[name] = item
            elif isinstance(item, Grant) and item.target == self.sysid and item.acting:
                self._grant = item
                self.last_grant_wall = self._wall()

    def _read_link(self, sock: DatagramSocket, network: int) -> None:
        while True:
            try:
                received = sock.receive()
            except OSError:
                continue
            if received is None:
                return
            self.take_datagram(received[1], received[0], network)

    def _read_world(self) -> None:
        assert self.sock is not None  # wait() reads the world only from its socket
        while True:
            try:
                received = self.sock.receive()
            except OSError:
                continue
            if received is None:
                return
            self.take_world(received[0], received[1])
