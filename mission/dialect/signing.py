"""MAVLink 2 signing as both ends check it: one codec for the vehicles and the ground station.

pymavlink's codec records a signed frame's timestamp before it checks the signature, so a
forged frame with a timestamp far ahead locks the real sender out until its clock gets
there. :class:`SigningCodec` checks the signature first and then pymavlink's (and the
MAVLink spec's) timestamp rules: a stream (link id, system, component) must go forward
(no replay), and a new stream may start at most a minute behind our own timestamp.
Timestamps count 10 µs from :data:`SIGNING_EPOCH_UNIX_S` and come from the Unix clock
(:func:`advance`), so a restarted sender never goes back in time.
"""

from __future__ import annotations

import hashlib
import struct

from mission.dialect import concord

SIGNING_EPOCH_UNIX_S = 1420070400  #: MAVLink 2 signing timestamps count 10 µs from 2015-01-01
NEW_STREAM_SLACK = 6000 * 1000  #: a new signed stream may be 1 minute behind our clock (10 µs units)
_TIMESTAMP = struct.Struct("<IH")  #: the 48-bit timestamp as two little-endian words


def signing_timestamp(unix_s: float) -> int:
    """The signing timestamp of Unix time ``unix_s``: 10 µs units since 2015-01-01."""
    return int((unix_s - SIGNING_EPOCH_UNIX_S) * 1e5)


def advance(signing: concord.MAVLinkSigning, unix_s: float) -> None:
    """Bring a codec's outgoing timestamp (``MAVLinkSigning``) up to the clock, never back."""
    stamp = signing_timestamp(unix_s)
    if stamp > signing.timestamp:
        signing.timestamp = stamp


SIGNATURE_BLOCK = 13  #: a signed frame's tail: link id (1), timestamp (6), signature (6)
_V2_HEADER, _CRC = 10, 2
Stream = tuple[int, int, int]  #: a signed stream: (link id, system, component)


def signature_ok(key: bytes, frame: bytes | bytearray | memoryview) -> bool:
    """Whether a signed MAVLink 2 frame's signature is the one ``key`` gives."""
    return hashlib.sha256(key + bytes(frame[:-6])).digest()[:6] == bytes(frame[-6:])


def frame_stream(frame: bytes | bytearray | memoryview) -> tuple[Stream, int]:
    """A signed MAVLink 2 frame's stream (link id, system, component) and timestamp."""
    low, high = _TIMESTAMP.unpack(bytes(frame[-12:-6]))
    return (frame[-13], frame[5], frame[6]), low + (high << 32)


def is_fresh(streams: dict[Stream, int], own: int, stream: Stream, stamp: int) -> bool:
    """Whether ``stamp`` may follow on ``stream``: past the stream's last one, or for a new
    stream at most :data:`NEW_STREAM_SLACK` behind our own timestamp ``own``."""
    last = streams.get(stream)
    return stamp > last if last is not None else stamp + NEW_STREAM_SLACK >= own


class SigningCodec(concord.MAVLink):
    """The Concord dialect's codec, checking a signature before its timestamp."""

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:  # noqa: N803
        """Whether a signed frame is good: its signature, then its timestamp (forward on
        its stream, or a new stream at most :data:`NEW_STREAM_SLACK` behind us)."""
        s = self.signing
        assert s.secret_key is not None  # MAVLink.decode checks a signature only with a key set
        if not signature_ok(s.secret_key, msgbuf):
            return False
        stream, stamp = frame_stream(msgbuf)
        if not is_fresh(s.stream_timestamps, s.timestamp, stream, stamp):
            return False
        s.stream_timestamps[stream] = stamp
        if stamp > s.timestamp:
            s.timestamp = stamp
        return True


class DatagramGuard:
    """Whole datagrams of signed MAVLink 2 frames, checked before anything parses them.

    A datagram passes only if it is at most ``max_bytes`` long and made, end to end, of
    MAVLink 2 frames each signed with ``key`` and fresh on its stream (:func:`is_fresh`,
    against our own timestamp, brought up to the Unix clock at each check). Checking is a
    walk over the frames' lengths and one SHA-256 a frame, so junk and forgeries cost
    about as much as reading them; a datagram that fails changes no stream's timestamp."""

    def __init__(self, key: bytes, max_bytes: int) -> None:
        if len(key) != 32:
            raise ValueError(f"a key is 32 bytes, got {len(key)}")
        self.key, self.max_bytes = bytes(key), int(max_bytes)
        self.streams: dict[Stream, int] = {}
        self.timestamp = 0  #: our own: the Unix clock's signing timestamp, or the latest stamp seen

    def frames(self, data: bytes, unix_s: float) -> list[bytes] | str:
        """The frames of ``data`` if it passes, else the reason it does not (a few words)."""
        n = len(data)
        if n > self.max_bytes:
            return "oversize"
        self.timestamp = max(self.timestamp, signing_timestamp(unix_s))
        frames: list[bytes] = []
        seen: dict[Stream, int] = {}
        i = 0
        while i < n:
            if n - i < _V2_HEADER or data[i] != 0xFD:
                return "not a signed frame"
            if not data[i + 2] & 0x01:
                return "unsigned"
            end = i + _V2_HEADER + data[i + 1] + _CRC + SIGNATURE_BLOCK
            if end > n:
                return "truncated"
            frame = data[i:end]
            if not signature_ok(self.key, frame):
                return "bad signature"
            stream, stamp = frame_stream(frame)
            if not is_fresh(seen if stream in seen else self.streams, self.timestamp, stream, stamp):
                return "replayed"
            seen[stream] = stamp
            frames.append(frame)
            i = end
        if not frames:
            return "empty"
        self.streams.update(seen)
        self.timestamp = max(self.timestamp, *seen.values())
        return frames
