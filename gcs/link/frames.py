"""The link's intake: each source address has its own parser, which cuts that source's
datagrams into MAVLink frames and decodes them, so frames from different vehicles never
mix and a frame split across two datagrams of one sender is joined. Garbage, bad CRCs,
cut-off frames and unknown ids are counted and passed over, losing at most the bad frame;
frames that signing rejects go to the link's trust; good ones to the link to accept."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from mission.dialect import concord as mavlink
from mission.dialect.signing import SigningCodec

if TYPE_CHECKING:
    from gcs.link.trust import Trust
    from gcs.link.vehicles import Vehicle

MAX_PEERS = 1024  #: parsers kept for source addresses (the least recently heard go first)
V2, V1 = 0xFD, 0xFE  #: the start markers of a MAVLink 2 and a MAVLink 1 frame

#: takes a good frame: (its peer, the frame, its message, now, the poll's output)
Accept = Callable[["Peer", bytearray, mavlink.MAVLink_message, float, list], None]


class Peer:
    """A source address: its parser (codec, the start of a split frame), send sequence,
    and the MAVLink network whose socket it was first heard on (the one replies leave from)."""

    __slots__ = ("address", "codec", "pending", "last_heard", "network")

    def __init__(self, address: tuple[str, int], codec: SigningCodec, now: float, network: int = 0) -> None:
        self.address = address
        self.network = network
        self.codec = codec
        self.pending = b""
        self.last_heard = now


def next_magic(buf: bytes | bytearray, start: int) -> int:
    """Index of the next MAVLink start marker at or after ``start``, or len(buf)."""
    a = buf.find(b"\xfd", start)
    b = buf.find(b"\xfe", start)
    if a < 0:
        return len(buf) if b < 0 else b
    return a if b < 0 or a < b else b


class Intake:
    """The parsers of every source a link hears (see the module docstring).

    ``system_id``, ``component_id``: ours, for the codecs; ``trust``: the link's (its
    signing is every codec's); ``counters``: the link's; ``vehicles``: the link's known
    vehicles (their peers are kept when parsers must be dropped); ``accept``: what takes
    each good frame.
    """

    def __init__(self, system_id: int, component_id: int, trust: Trust, counters: dict[str, int],
                 vehicles: Mapping[int, Vehicle], accept: Accept) -> None:
        self.system_id, self.component_id = system_id, component_id
        self.trust, self.counters, self.vehicles = trust, counters, vehicles
        self._accept = accept
        self.peers: dict[tuple[str, int], Peer] = {}  #: source address → its parser

    def peer(self, address: tuple[str, int], now: float, network: int = 0) -> Peer:
        """The parser of ``address``, made if there is none, as heard on ``network`` (dropping
        the least recently heard one that no vehicle sends from when there are :data:`MAX_PEERS`)."""
        peer = self.peers.get(address)
        if peer is not None:
            return peer
        peers = self.peers
        if len(peers) >= MAX_PEERS:
            in_use = {id(v.peer) for v in self.vehicles.values()}
            idle = [p for p in peers.values() if id(p) not in in_use] or list(peers.values())
            oldest = min(idle, key=lambda p: p.last_heard)
            del peers[oldest.address]
            self.counters["peers_evicted"] += 1
        codec = SigningCodec(None, self.system_id, self.component_id)
        codec.signing = self.trust.signing
        peer = peers[address] = Peer(address, codec, now, network)
        return peer

    def datagram(self, address: tuple[str, int], data: bytes, now: float, out: list, network: int = 0) -> None:
        """Take one datagram from ``address`` on ``network`` (after the kept start of a split
        frame): cut it into frames and hand the good ones to ``accept``."""
        peer = self.peer(address, now, network)
        peer.last_heard = now
        c = self.counters
        if peer.pending:
            buf = peer.pending + data
            peer.pending = b""
        else:
            buf = data
        n, i = len(buf), 0
        while i < n:
            magic = buf[i]
            if magic == V2:
                size = buf[i + 1] + (25 if buf[i + 2] & 0x01 else 12) if n - i >= 3 else n + 1
            elif magic == V1:
                size = buf[i + 1] + 8 if n - i >= 2 else n + 1
            else:
                j = next_magic(buf, i + 1)
                c["garbage"] += 1
                c["garbage_bytes"] += j - i
                i = j
                continue
            if i + size > n:  # cut off: the rest of a split frame, unless a real one follows
                j = self._tail(peer, buf, i, now, out)
                if j < 0:
                    peer.pending = bytes(buf[i:])
                    c["split_frames"] += 1
                    return
                i = j
                continue
            if self._frame(peer, bytearray(buf[i : i + size]), now, out):
                i += size
            else:  # not a frame after all: look for one from the next byte
                i = next_magic(buf, i + 1)

    def _tail(self, peer: Peer, buf: bytes, i: int, now: float, out: list) -> int:
        """At ``i`` a frame starts that the buffer cuts off (fewer than 280 bytes remain):
        if a complete, real frame starts after it, the start at ``i`` was garbage: count
        it, take that frame, and return the index after it; else -1 (keep the tail)."""
        n, k = len(buf), i
        while True:
            k = next_magic(buf, k + 1)
            if k >= n:
                return -1
            if buf[k] == V2:
                size = buf[k + 1] + (25 if buf[k + 2] & 0x01 else 12) if n - k >= 3 else n + 1
            else:
                size = buf[k + 1] + 8 if n - k >= 2 else n + 1
            if k + size <= n and self._frame(peer, bytearray(buf[k : k + size]), now, out):
                self.counters["garbage"] += 1
                self.counters["garbage_bytes"] += k - i
                return k + size

    def _frame(self, peer: Peer, frame: bytearray, now: float, out: list) -> bool:
        """Decode one candidate frame and, if good, hand it on. True if it was a real frame
        (its CRC checked out), whether accepted or refused by signing or as an echo; False
        if it was not one (bad CRC, bad length, an id we cannot check: look again from the
        next byte)."""
        c = self.counters
        try:
            msg = peer.codec.decode(frame)
        except mavlink.MAVError as error:
            if "signature" in error.message:  # CRC good: a real frame, but not one of ours
                self.trust.unauthenticated(frame)
                return True
            c["bad_crc" if "CRC" in error.message else "bad_frame"] += 1
            return False
        except Exception:  # a payload pymavlink cannot unpack: count it, never raise
            c["bad_frame"] += 1
            return False
        if msg._header.msgId < 0:  # unknown id: its CRC cannot be checked, so it may not be a frame at all
            c["unknown_id"] += 1
            return False
        self._accept(peer, frame, msg, now, out)
        return True
