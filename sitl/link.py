"""The UDP links of a vehicle process, in pymavlink's URL forms.

- ``udpout:HOST:PORT``: a socket bound to an ephemeral port (on loopback when HOST is a
  loopback address, else on the address the route to HOST leaves from), sending to HOST:PORT and receiving from
  whoever answers. A peer that writes to us from another address is answered too (as
  PX4 and MAVProxy do), up to :data:`MAX_EXTRA_PEERS` of them, each forgotten after
  :data:`PEER_EXPIRY_S` of silence, unless the link is its target's alone
  (``strangers=False``: a vehicle's GCS link and its world link): then a datagram from
  any other address is dropped unread and counted (:attr:`UdpLink.strangers`).
- ``udpin:HOST:PORT``: a socket bound to HOST:PORT, sending to its peer: the first one
  heard from (nothing until one has spoken). Another peer's datagrams are taken but
  counted (:attr:`UdpLink.foreign`) and not answered while the peer speaks; once it has
  been silent for :data:`PEER_SWITCH_S`, a new peer that sends twice in a row takes its
  place (a restarted ground station), so one forged datagram cannot take the replies.

A link only moves datagrams, over a :class:`mission.wire.udp.DatagramSocket` (the ground
station's socket too); the MAVLink codec is :mod:`sitl.face`'s. :attr:`UdpLink.dropped`
is the kernel's count of datagrams dropped because the receive queue was full (a flood).

What a face writes to is a :class:`Transport`; what a vehicle process keeps of its links,
sockets or in memory, a :class:`Link`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

from mission.wire.udp import DatagramSocket

MAX_EXTRA_PEERS = 4  #: answered peers besides a udpout link's target
MAX_SOURCES = 256  #: strangers are counted by address for this many addresses, then as "others"
STRANGER_BURST = 16  #: strangers' datagrams one recv() drops at most before it returns
PEER_EXPIRY_S = 30.0  #: wall seconds of silence after which an extra peer is dropped
PEER_SWITCH_S = 3.0  #: udpin: wall seconds its peer must be silent before another one takes its place
RECEIVE_BUFFER_BYTES = 1 << 20  #: asked for; the kernel caps it at net.core.rmem_max


class Transport(Protocol):
    """What a vehicle's MAVLink face writes its frames to (its codecs' file): a
    :class:`UdpLink`, a :class:`MemoryLink`, or a test's recorder."""

    def write(self, data: bytes) -> None:
        """Send one datagram."""


class Link(Transport, Protocol):
    """A vehicle process's link (:class:`sitl.process.SitlInstance`): a :class:`UdpLink`,
    or a :class:`MemoryLink` for a fleet simulated in one process."""

    name: str  #: what the link is called in messages ("GCS", "world")
    sent_to_target: int  #: datagrams sent to the peer it was made for

    def send(self, data: bytes) -> None:
        """Send one datagram to the peer(s)."""

    def close(self) -> None:
        """Close it."""


class UdpLink:
    """One UDP link (see the module docstring). Non-blocking; :meth:`fileno` for select.

    Parameters
    ----------
    url
        ``udpout:HOST:PORT`` or ``udpin:HOST:PORT``.
    name
        What the link is called in messages ("GCS", "API").
    clock
        Wall clock (monotonic seconds) for peer expiry; tests pass a fake one.
    strangers
        udpout: take and answer peers other than the target (True), or drop what they send
        unread, counted (False).
    """

    def __init__(self, url: str, name: str = "UDP", clock: Callable[[], float] = time.monotonic,
                 strangers: bool = True) -> None:
        self.url, self.name, self._clock = url, name, clock
        self.takes_strangers = strangers
        # room for a client's burst (a few hundred PARAM_SETs) between two control passes
        self.sock = DatagramSocket(url, name=f"{name} link {url}", receive_bytes=RECEIVE_BUFFER_BYTES)
        self.mode = self.sock.mode
        self.target = self.sock.target
        self._extra: dict[tuple[str, int], float] = {}  #: peer → when last heard (udpout)
        self._last_peer: tuple[str, int] | None = None  #: udpin: its peer
        self._peer_heard = 0.0  #: udpin: when its peer last spoke
        self._candidate: tuple[tuple[str, int], int] | None = None  #: udpin: (another peer, datagrams in a row)
        self.foreign = 0  #: udpin: datagrams from a peer other than its own (taken, not answered)
        self.strangers = 0  #: udpout with ``strangers=False``: datagrams from another address, dropped unread
        self.stranger_from: dict[str, int] = {}  #: of those, by "HOST:PORT" (at most MAX_SOURCES)
        self._destinations: list[tuple[str, int]] = [self.target] if self.target else []
        self.send_errors = 0  #: sendto failures (e.g. no route)
        self.received = 0  #: datagrams received
        self.sent = 0  #: datagrams sent
        #: datagrams sent to / received from the peer a udpout link was made for (udpin: any
        #: peer): what a world's lockstep counts between a vehicle and its ground station
        self.sent_to_target = 0
        self.received_from_target = 0

    def fileno(self) -> int:
        """The socket's file descriptor (for ``select``)."""
        return self.sock.fileno()

    @property
    def local_address(self) -> tuple[str, int]:
        """Where the socket is bound."""
        return self.sock.address

    @property
    def dropped(self) -> int:
        """Datagrams the kernel dropped (receive queue full)."""
        return self.sock.kernel_dropped

    def recv(self) -> bytes | None:
        """One pending datagram, or None when there is none (never blocks); a stranger's
        is dropped and counted on the way (``strangers=False``), at most
        :data:`STRANGER_BURST` of them a call (then None, so a flood cannot hold the caller)."""
        for _ in range(STRANGER_BURST):
            try:
                received = self.sock.receive()
            except OSError:  # e.g. ECONNREFUSED surfacing from an earlier send
                return None
            if received is None:
                return None
            data, peer = received
            if self.mode == "udpout" and not self.takes_strangers and peer != self.target:
                self._stranger(peer)
                continue
            self.received += 1
            self._heard(peer)
            if peer == (self.target if self.mode == "udpout" else self._last_peer):
                self.received_from_target += 1
            return data
        return None

    def _stranger(self, peer: tuple[str, int]) -> None:
        self.strangers += 1
        where = f"{peer[0]}:{peer[1]}"
        if where not in self.stranger_from and len(self.stranger_from) >= MAX_SOURCES:
            where = "others"
        self.stranger_from[where] = self.stranger_from.get(where, 0) + 1

    def _heard(self, peer: tuple[str, int]) -> None:
        if self.mode == "udpin":
            now = self._clock()
            if peer == self._last_peer:
                self._peer_heard, self._candidate = now, None
                return
            row = self._candidate[1] + 1 if self._candidate is not None and self._candidate[0] == peer else 1
            self._candidate = (peer, row)
            if self._last_peer is None or (now - self._peer_heard >= PEER_SWITCH_S and row >= 2):
                self._last_peer, self._peer_heard, self._candidate = peer, now, None
                self._destinations = [peer]
            else:
                self.foreign += 1
            return
        if peer == self.target:
            return
        now = self._clock()
        known = peer in self._extra
        self._extra[peer] = now
        if known:
            return
        for old, seen in list(self._extra.items()):
            if now - seen > PEER_EXPIRY_S:
                del self._extra[old]
        while len(self._extra) > MAX_EXTRA_PEERS:
            del self._extra[min(self._extra, key=lambda peer: self._extra[peer])]
        self._destinations = [*([] if self.target is None else [self.target]), *self._extra]

    def peers(self) -> list[tuple[str, int]]:
        """Where :meth:`send` sends now."""
        return list(self._destinations)

    def send(self, data: bytes) -> None:
        """Send one datagram to every peer (errors are counted, never raised)."""
        for peer in self._destinations:
            try:
                self.sock.send(data, peer)
                self.sent += 1
                if self.mode == "udpin" or peer == self.target:
                    self.sent_to_target += 1
            except OSError:
                self.send_errors += 1

    def write(self, data: bytes) -> None:
        """Same as :meth:`send` (the file-like method a pymavlink codec calls)."""
        self.send(data)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


class MemoryLink:
    """A link with no socket, for a fleet simulated in one process (an in-memory world):
    what is sent goes to ``deliver``; what comes in is the world's to hand over (to
    :meth:`sitl.process.SitlInstance.run_grant`). Everything sent counts as the target's (it
    has one peer)."""

    def __init__(self, name: str, deliver: Callable[[bytes], None]) -> None:
        self.name, self._deliver = name, deliver
        self.sent = self.sent_to_target = 0

    def send(self, data: bytes) -> None:
        """Send one datagram to the peer."""
        self.sent += 1
        self.sent_to_target += 1
        self._deliver(data)

    write = send

    def close(self) -> None:
        """Nothing to close."""
