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
from typing import Any

from mission.dialect import concord

SIGNING_EPOCH_UNIX_S = 1420070400  #: MAVLink 2 signing timestamps count 10 µs from 2015-01-01
NEW_STREAM_SLACK = 6000 * 1000  #: a new signed stream may be 1 minute behind our clock (10 µs units)
_TIMESTAMP = struct.Struct("<IH")  #: the 48-bit timestamp as two little-endian words


def signing_timestamp(unix_s: float) -> int:
    """The signing timestamp of Unix time ``unix_s``: 10 µs units since 2015-01-01."""
    return int((unix_s - SIGNING_EPOCH_UNIX_S) * 1e5)


def advance(signing: Any, unix_s: float) -> None:
    """Bring a codec's outgoing timestamp (``MAVLinkSigning``) up to the clock, never back."""
    stamp = signing_timestamp(unix_s)
    if stamp > signing.timestamp:
        signing.timestamp = stamp


class SigningCodec(concord.MAVLink):
    """The Concord dialect's codec, checking a signature before its timestamp."""

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:  # noqa: N803
        """Whether a signed frame is good: its signature, then its timestamp (forward on
        its stream, or a new stream at most :data:`NEW_STREAM_SLACK` behind us)."""
        s = self.signing
        h = hashlib.sha256(s.secret_key)
        h.update(msgbuf[:-6])
        if h.digest()[:6] != bytes(msgbuf[-6:]):
            return False
        low, high = _TIMESTAMP.unpack(msgbuf[-12:-6])
        stamp = low + (high << 32)
        key = (msgbuf[-13], srcSystem, srcComponent)
        last = s.stream_timestamps.get(key)
        if last is not None:
            if stamp <= last:
                return False
        elif stamp + NEW_STREAM_SLACK < s.timestamp:
            return False
        s.stream_timestamps[key] = stamp
        if stamp > s.timestamp:
            s.timestamp = stamp
        return True
