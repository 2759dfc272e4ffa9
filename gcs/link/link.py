"""The link itself: its socket, reading it, its clock's tick, and sending.

:class:`GcsLink` never blocks: the socket is non-blocking, :meth:`GcsLink.poll` reads at
most ``max_datagrams`` datagrams a call, and a send that would block is dropped and
counted. Time is passed in: ``poll`` and ``tick`` take ``now`` (seconds of one monotonic
clock); what sends without being given a time reads the ``wall`` clock given to the
constructor. Not thread-safe: use a link from one thread.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import BinaryIO, cast

from gcs.link.commands import AUTOPILOT_COMPONENT, Commands
from gcs.link.frames import Intake, Peer
from gcs.link.tlog import TrafficLog
from gcs.link.trust import Trust
from gcs.link.vehicles import FleetRate, LinkEvent, LinkStats, Vehicle, where
from gcs.runlog import TlogWriter
from mission.dialect import concord as mavlink
from mission.wire import ports
from mission.wire.networks import system_name
from mission.wire.ports import LinkError, parse_link_url
from mission.wire.udp import DatagramSocket

M = mavlink
DEFAULT_LISTEN = f"udpin:{ports.LOOPBACK}:{ports.GCS_PORT}"  #: where QGroundControl listens
GCS_SYSTEM_ID = 255  #: ground stations' system id (QGroundControl, MAVProxy)
GCS_COMPONENT_ID = 190  #: MAV_COMP_ID_MISSIONPLANNER
LOST_AFTER_S = 3.0  #: default: a vehicle without a HEARTBEAT for this long is lost
HEARTBEAT_PERIOD_S = 1.0  #: default: our HEARTBEAT's period
MAX_DATAGRAMS = 2048  #: default bound on the datagrams one poll() reads
RECEIVE_BUFFER_BYTES = 4 << 20  #: asked for; the kernel caps it at net.core.rmem_max

#: every counter in :attr:`GcsLink.counters`
COUNTERS = (
    "rx_datagrams",  # datagrams read
    "rx_bytes",
    "rx_frames",  # frames accepted (returned by poll)
    "garbage",  # runs of bytes that are not a frame
    "garbage_bytes",
    "bad_crc",
    "bad_frame",  # bad length, bad header, system id 0, undecodable payload
    "unknown_id",  # a well-formed frame of a message this dialect does not know
    "unsigned",  # with a key: frames without a signature
    "bad_signature",  # with a key: wrong signature, replayed or stale timestamp
    "own",  # frames carrying our own system id (an echo)
    "foreign",  # frames with a known system id from another address while its own still speaks (dropped)
    "split_frames",  # datagrams that ended inside a frame (its start kept for the next one)
    "recv_errors",  # errors reading the socket (e.g. ECONNREFUSED from an earlier send)
    "kernel_dropped",  # datagrams the kernel dropped because the receive queue was full
    "full_polls",  # polls that stopped at max_datagrams with more waiting
    "peers_evicted",  # source-address parsers dropped (more than MAX_PEERS)
    "tx_frames",
    "tx_errors",  # sends that failed or would have blocked (dropped)
    "unroutable",  # sends to a system id never heard from
    "unnamed",  # frames from a network's system id that names no vehicle of the fleet (see ``ids``)
    "pack_errors",  # messages that could not be packed
)


class GcsLink(Commands):
    """The ground station's UDP link to many vehicles (see :mod:`gcs.link`).

    Parameters
    ----------
    listen
        ``udpin:HOST:PORT`` (default ``udpin:127.0.0.1:14550``; port 0 picks a free one,
        see :attr:`address`) or ``udpout:HOST:PORT``; None for a link without a socket,
        for recorded traffic: frames come only through :meth:`receive`, :meth:`tick`
        keeps the statistics, and nothing is ever sent. A list of ``udpin`` URLs serves a
        fleet on several MAVLink networks (:mod:`mission.wire.networks`): network k's
        vehicles send to the k-th.
    ids
        The station's name for each vehicle: (network, system id) → the number
        :meth:`poll` returns and :meth:`send` takes for it (a mission's agent id). None:
        a vehicle of network 0 is named by its system id, and nothing is heard beyond it.
        A frame from a (network, system id) that names no vehicle is counted (``unnamed``)
        and refused. A message sent to one vehicle that names it as ``target_system`` goes
        out with its system id on its network there. :class:`LinkStats`'s ``sysid`` is
        this name, its ``network`` and ``system_id`` the address.
    signing_key
        The fleet's 32-byte MAVLink 2 signing secret, or None (no signing: signed and
        unsigned frames are accepted alike).
    system_id, component_id
        Ours (255, 190).
    lost_after_s
        A vehicle without a HEARTBEAT for longer than this is flagged lost.
    tlog
        Where to record the traffic: None, a path, a binary file object or a
        :class:`gcs.runlog.TlogWriter`; a path is opened (and closed by :meth:`close`)
        here, a file or writer given is flushed but left open. With several networks,
        network k > 0 has its own log (its system ids repeat network 0's) beside the path
        given (or the writer's): ``traffic.tlog`` → ``traffic-network-1.tlog``; with a file
        object, network 0 alone is recorded.
    clock
        The station's clock, simulated seconds (:mod:`mission.clock`): the ``now`` of the
        methods that are not given one (:meth:`send` and the helpers built on it).
    wall_floor
        A free-running station's wall clock (monotonic s): a vehicle is then lost only after
        ``lost_after_s`` of it too (:func:`mission.clock.lost`), so one that runs behind the
        paced clock is not. None (in a world's lockstep): simulated time alone decides, the
        same on every machine.
    unix_time
        The Unix clock (s): read at construction for the tlog's stamps (``now`` plus the
        offset between the two clocks then) and, when signing, at every poll and tick for
        the signing timestamps.
    heartbeat_period_s
        Our HEARTBEAT's period.
    max_datagrams
        The most datagrams one :meth:`poll` reads.
    send_datagram
        For a link without a socket (``listen`` None) in a fleet simulated in one
        process: what is sent goes to ``send_datagram(frame, address)``.
    roster
        The vehicles of a fleet the caller started: system id → the address its process
        sends from (None: the first address it is heard from); nobody else is admitted
        (see "A fleet of our own"). An empty mapping admits nobody until ``trust.pin``.
        None (the default): any vehicle that speaks, as QGroundControl does.
    """

    def __init__(self, listen: str | Sequence[str] | None = DEFAULT_LISTEN, *, signing_key: bytes | None = None,
                 system_id: int = GCS_SYSTEM_ID, component_id: int = GCS_COMPONENT_ID,
                 lost_after_s: float = LOST_AFTER_S, tlog: str | os.PathLike | BinaryIO | TlogWriter | None = None,
                 clock: Callable[[], float] = time.monotonic, wall_floor: Callable[[], float] | None = None,
                 unix_time: Callable[[], float] = time.time,
                 heartbeat_period_s: float = HEARTBEAT_PERIOD_S, max_datagrams: int = MAX_DATAGRAMS,
                 send_datagram: Callable[[bytes, tuple[str, int]], None] | None = None,
                 roster: dict[int, tuple[str, int] | None] | None = None,
                 ids: Mapping[tuple[int, int], int] | None = None) -> None:
        if signing_key is not None and len(bytes(signing_key)) != 32:
            raise ValueError(f"a MAVLink 2 signing key is 32 bytes, got {len(bytes(signing_key))}")
        if not (lost_after_s > 0 and heartbeat_period_s > 0 and max_datagrams >= 1):
            raise ValueError("lost_after_s and heartbeat_period_s must be > 0 and max_datagrams ≥ 1")
        urls = [listen] if isinstance(listen, str) else list(listen) if listen is not None else []
        if len(urls) > 1 and any(parse_link_url(u)[0] != "udpin" for u in urls):
            raise LinkError("a link on several networks listens (udpin) on each")
        self.listen = urls[0] if urls else None  #: network 0's URL
        self.mode = parse_link_url(urls[0])[0] if urls else None
        self.system_id, self.component_id = int(system_id), int(component_id)
        self.lost_after_s = float(lost_after_s)
        self.heartbeat_period_s = float(heartbeat_period_s)
        self.max_datagrams = int(max_datagrams)
        self._clock, self._wall_floor = clock, wall_floor
        self._send_datagram = send_datagram
        unix_offset_s = unix_time() - clock()  #: Unix time − the station's time
        #: network k's UDP socket is the k-th (none for a link for recorded traffic)
        self.socks: list[DatagramSocket] = []
        try:
            for url in urls:
                self.socks.append(DatagramSocket(url, receive_bytes=RECEIVE_BUFFER_BYTES, send_bytes=1 << 20))
        except LinkError:
            for sock in self.socks:
                sock.close()
            raise
        #: network 0's socket (None for a link without one: frames come by receive(), nothing is sent)
        self.sock = self.socks[0] if self.socks else None
        self._ids = dict(ids) if ids is not None else None
        self._addresses = {name: address for address, name in self._ids.items()} if self._ids is not None else {}
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)  #: everything counted (COUNTERS)
        #: signing, the roster and what was refused
        self.trust = Trust(bytes(signing_key) if signing_key is not None else None, unix_time, self.counters,
                           roster, self.named)
        self._vehicles: dict[int, Vehicle] = {}
        #: each source's parser: datagrams to frames, good frames to _accept
        self.intake = Intake(self.system_id, self.component_id, self.trust, self.counters, self._vehicles,
                             self._accept)
        self.stats: dict[int, LinkStats] = {}  #: the station's name for a vehicle (see ``ids``) → its statistics
        self.more = False  #: the last poll stopped at max_datagrams: more may be waiting
        self.rate_hz = 0.0  #: accepted frames per second over all vehicles (at the last tick)
        self._rate = FleetRate()
        self._next_heartbeat: float | None = None
        #: where the traffic is recorded (None: nowhere), and network k's beyond network 0
        self.traffic = TrafficLog(tlog, unix_offset_s) if tlog is not None else None
        where = tlog.path if isinstance(tlog, TlogWriter) else tlog if isinstance(tlog, (str, os.PathLike)) else None
        self._traffic = [self.traffic] + [
            TrafficLog(_network_log(where, k), unix_offset_s) if where is not None else None
            for k in range(1, max(len(self.socks), 1 + max((k for k, _ in self._ids or ()), default=0)))]
        self._heartbeat = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                      M.MAV_STATE_ACTIVE, 3)
        self.closed = False

    # --- the socket ----------------------------------------------------------------------

    @property
    def address(self) -> tuple[str, int]:
        """Where the socket is bound (host, port): a port 0 in ``listen`` shows here."""
        return self._socket().address

    def fileno(self) -> int:
        """Network 0's socket's file descriptor (for ``select``, or an event loop's ``add_reader``)."""
        return self._socket().fileno()

    def filenos(self) -> list[int]:
        """Every network's socket's file descriptor, network 0's first (for ``select``)."""
        self._socket()
        return [sock.fileno() for sock in self.socks]

    # --- names ------------------------------------------------------------------------------

    def named(self, network: int, sysid: int) -> int | None:
        """The station's name for system ``sysid`` of ``network`` (see ``ids``), None if it names no vehicle."""
        if self._ids is None:
            return sysid if network == 0 else None
        return self._ids.get((network, sysid))

    def address_of(self, name: int) -> tuple[int, int]:
        """(network, system id) of the vehicle the station names ``name``."""
        return self._addresses.get(name, (0, name))

    @property
    def receive_buffer_bytes(self) -> int:
        """The receive queue the kernel granted the socket, bytes (0 without one)."""
        return 0 if self.sock is None else self.sock.receive_buffer_bytes

    def _socket(self) -> DatagramSocket:
        if self.sock is None:
            raise LinkError("this link has no socket (made with listen=None, for recorded traffic)")
        return self.sock

    def close(self) -> None:
        """Close the socket, and the tlog if this link opened it (else flush it). Safe twice."""
        if self.closed:
            return
        self.closed = True
        for sock in self.socks:
            sock.close()
        for traffic in self._traffic:
            if traffic is not None:
                traffic.close()

    def __enter__(self) -> GcsLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- receiving -----------------------------------------------------------------------

    def poll(self, now: float) -> list[tuple[int, M.MAVLink_message]]:
        """Every message accepted since the last call, as (system id, message), reading at
        most ``max_datagrams`` datagrams (:attr:`more` says whether it stopped there).
        Never blocks, never raises for anything a peer sent."""
        out: list[tuple[int, M.MAVLink_message]] = []
        if self.closed or self.sock is None:
            return out
        self.trust.refresh()
        c, intake = self.counters, self.intake
        self.more = False
        for network, sock in enumerate(self.socks):
            for _ in range(self.max_datagrams):
                try:
                    received = sock.receive()
                except OSError:  # ECONNREFUSED and the like from an earlier send: keep reading
                    c["recv_errors"] += 1
                    continue
                if received is None:
                    break
                data, address = received
                c["rx_datagrams"] += 1
                c["rx_bytes"] += len(data)
                if not self.trust.screen(data, address, now, network):
                    continue
                intake.datagram(address, data, now, out, network)
            else:
                self.more = True
                c["full_polls"] += 1
        c["kernel_dropped"] = sum(sock.kernel_dropped for sock in self.socks)
        return out

    def receive(self, data: bytes, address: tuple[str, int], now: float,
                network: int = 0) -> list[tuple[int, M.MAVLink_message]]:
        """Handle one datagram as if it had come from ``address`` on ``network``'s socket
        (what :meth:`poll` does with each one after ``trust.screen``, which is the caller's
        here: for tests, recorded traffic and a caller that reads the sockets itself)."""
        out: list[tuple[int, M.MAVLink_message]] = []
        c = self.counters
        c["rx_datagrams"] += 1
        c["rx_bytes"] += len(data)
        self.intake.datagram(address, bytes(data), now, out, network)
        return out

    def _accept(self, peer: Peer, frame: bytearray, msg: M.MAVLink_message, now: float, out: list) -> None:
        """Take a good frame from the intake: not an echo of ours, a system id the trust
        gives ``peer``; its vehicle's statistics, the tlog, and the poll's output."""
        c = self.counters
        header = msg._header
        sysid, mid = header.srcSystem, header.msgId
        if sysid == self.system_id:
            c["own"] += 1
            return
        if sysid == 0:
            c["bad_frame"] += 1
            return
        name = self.named(peer.network, sysid)
        if name is None:
            c["unnamed"] += 1
            self.trust.refuse(peer.address, sysid, f"{system_name(sysid, peer.network)} is no vehicle of this fleet",
                              now)
            return
        v = self._vehicles.get(name)
        if not self.trust.claim(peer, name, v, mid, header.seq, now, self.lost_after_s):
            return
        if v is None:
            v = self._new_vehicle(name, peer, now, sysid)
        c["rx_frames"] += 1
        st = v.stats
        v.count(header.srcComponent, header.seq)
        st.frames += 1
        st.last_heard = now
        if mid == 0:
            st.heartbeats += 1
            st.last_heartbeat = now
            heartbeat = cast(mavlink.MAVLink_heartbeat_message, msg)  # message id 0
            if heartbeat.autopilot != M.MAV_AUTOPILOT_INVALID:
                st.mav_type, st.base_mode = heartbeat.type, heartbeat.base_mode
        traffic = self._traffic[peer.network]
        if traffic is not None:
            traffic.write(frame, now)
        out.append((name, msg))

    def _new_vehicle(self, name: int, peer: Peer, now: float, sysid: int) -> Vehicle:
        v = self._vehicles[name] = Vehicle.heard(name, peer, now, sysid)
        self.stats[name] = v.stats
        return v

    # --- the clock: heartbeats, lost links, rates -------------------------------------------

    def tick(self, now: float) -> list[LinkEvent]:
        """Bring the statistics up to date, flag lost and recovered links, and send our
        HEARTBEAT when due; the events since the last tick, in the order noticed."""
        events = self.trust.events()
        if self.closed:
            return events
        self.trust.refresh()
        lost_after, wall = self.lost_after_s, self._wall_floor() if self._wall_floor is not None else None
        for v in self._vehicles.values():
            st = v.stats
            if not v.announced:
                v.announced = True
                events.append(LinkEvent("new", st.sysid, now, f"first heard from {where(st.address)}"))
                self._send_peer(v.peer, self._heartbeat, now, (v,))
            event = v.watch(now, wall, lost_after)
            if event is not None:
                events.append(event)
            v.window(now)
        self.rate_hz = self._rate.update(now, self.counters["rx_frames"])
        due = self._next_heartbeat
        if due is None or now >= due:
            self._send_heartbeats(now)
            due = (now if due is None else due) + self.heartbeat_period_s
            self._next_heartbeat = due if due > now else now + self.heartbeat_period_s
        for traffic in self._traffic:
            if traffic is not None:
                traffic.tick(now)
        return events

    def _send_heartbeats(self, now: float) -> None:
        self.send_all(self._heartbeat, now=now)
        if self.mode == "udpout":
            known = {v.peer.address for v in self._vehicles.values()}
            target = self.sock.target if self.sock is not None else None  # a udpout socket has one
            if target is not None and target not in known:
                peer = self.intake.peer(target, now)
                self._send_peer(peer, self._heartbeat, now, ())

    # --- sending ---------------------------------------------------------------------------

    def _send_peer(self, peer: Peer, msg: M.MAVLink_message, now: float, vehicles: Iterable[Vehicle],
                   to: Vehicle | None = None) -> bool:
        """Send ``msg`` to ``peer`` (for ``vehicles``' statistics); to one vehicle ``to``
        that it names as its target by the station's name, with its system id there."""
        if self.sock is None and self._send_datagram is None:  # a link for recorded traffic never sends
            return False
        codec = peer.codec
        named = getattr(msg, "target_system", None) if to is not None else None
        renamed = to is not None and named == to.stats.sysid != to.stats.system_id
        try:
            if renamed:
                assert to is not None  # (renamed says so)
                setattr(msg, "target_system", to.stats.system_id)  # noqa: B010 (not every message has one)
            frame = msg.pack(codec)
        except Exception:
            self.counters["pack_errors"] += 1
            return False
        finally:
            if renamed:
                setattr(msg, "target_system", named)  # noqa: B010
        codec.seq = (codec.seq + 1) & 0xFF
        try:
            if self.sock is None:
                assert self._send_datagram is not None  # checked above
                self._send_datagram(frame, peer.address)
            else:
                self.socks[peer.network].send(frame, peer.address)
        except OSError:  # would block (send buffer full), no route, closed: dropped
            self.counters["tx_errors"] += 1
            return False
        self.counters["tx_frames"] += 1
        for v in vehicles:
            v.stats.tx_frames += 1
        traffic = self._traffic[peer.network]
        if traffic is not None:
            traffic.write(frame, now)
        return True

    def send(self, sysid: int, msg: M.MAVLink_message, *, now: float | None = None) -> bool:
        """Send ``msg`` (a :mod:`mission.dialect.concord` message object) to vehicle
        ``sysid`` at the address it last sent from. False if it was not sent: a system id
        never heard from (``counters["unroutable"]``), a message that cannot be packed, or
        a send that would block (both counted). ``now`` stamps the tlog (default: ``clock``)."""
        if self.closed:
            return False
        v = self._vehicles.get(sysid)
        if v is None:
            self.counters["unroutable"] += 1
            return False
        return self._send_peer(v.peer, msg, self._clock() if now is None else now, (v,), v)

    def send_all(self, msg: M.MAVLink_message, *, now: float | None = None) -> int:
        """Send ``msg`` to every known vehicle, lost ones included (once per address, when
        several system ids share one, e.g. behind a router); how many sends succeeded."""
        if self.closed:
            return 0
        now = self._clock() if now is None else now
        by_peer: dict[int, tuple[Peer, list[Vehicle]]] = {}
        for v in self._vehicles.values():
            by_peer.setdefault(id(v.peer), (v.peer, []))[1].append(v)
        return sum(self._send_peer(peer, msg, now, vs) for peer, vs in by_peer.values())

    # --- views -------------------------------------------------------------------------------

    @property
    def sysids(self) -> list[int]:
        """The known vehicles (the station's names: system ids on network 0, see ``ids``), in the order first heard."""
        return list(self._vehicles)

    def forget(self, sysid: int) -> None:
        """Drop a vehicle (its stats, its place in our heartbeats); it is "new" again if it
        sends anything."""
        self._vehicles.pop(sysid, None)
        self.stats.pop(sysid, None)


def _network_log(tlog: str | os.PathLike, network: int) -> Path:
    """Where network ``network``'s traffic goes beside ``tlog``: ``traffic.tlog`` → ``traffic-network-1.tlog``."""
    path = Path(tlog)
    return path.with_name(f"{path.stem}-network-{network}{path.suffix}")


__all__ = ["AUTOPILOT_COMPONENT", "COUNTERS", "DEFAULT_LISTEN", "GCS_SYSTEM_ID", "LOST_AFTER_S", "GcsLink"]
