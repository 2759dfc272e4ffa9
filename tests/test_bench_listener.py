"""The benchmark's lean listener (tests/bench/bench_hosts.py) finds every intact ATTITUDE a codec packed."""

import os

from hypothesis import given
from hypothesis import strategies as st

from mission.dialect import concord as M
from mission.dialect.signing import SigningCodec
from tests.bench.bench_hosts import attitude_stamps


class _Buffer:
    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, data: bytes) -> None:
        self.data += data


@given(st.lists(st.tuples(st.integers(1, 250), st.sampled_from([0, 1, 255, 2**24, 2**32 - 1]), st.booleans(),
                          st.booleans()), max_size=12), st.booleans())
def test_attitude_stamps_are_the_attitudes_pymavlink_parses(frames, signed):
    """Among other frames, signed or not, zero-truncated payloads included, past corrupted
    ones and junk, each intact ATTITUDE's system id and time_boot_ms, in order."""
    out, want = _Buffer(), []
    key = os.urandom(32) if signed else None
    for sysid, boot_ms, other_first, corrupt in frames:
        codec = SigningCodec(out, sysid, 1)
        if key is not None:
            codec.signing.secret_key, codec.signing.sign_outgoing = key, True
        if other_first:
            codec.send(M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
        start = len(out.data)
        codec.send(M.MAVLink_attitude_message(boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        if corrupt:  # its first payload byte changed (MAVLink 2 keeps one at least): its CRC fails
            out.data[start + 10] ^= 0x01
        else:
            want.append((sysid, boot_ms))
    assert list(attitude_stamps(bytes(out.data))) == want
    assert list(attitude_stamps(b"\x00junk" + bytes(out.data))) == want  # a datagram that starts off a frame
