"""MAVLink 2 signing as both ends check it (mission.dialect.signing)."""

import time

from mission.dialect import concord as M
from mission.dialect.signing import NEW_STREAM_SLACK, SigningCodec, advance, signing_timestamp

KEY = bytes(range(32))


def _codec(key: bytes = KEY, sysid: int = 1) -> SigningCodec:
    codec = SigningCodec(None, sysid, 1)
    codec.signing.secret_key, codec.signing.sign_outgoing, codec.signing.link_id = key, True, 0
    codec.robust_parsing = True
    return codec


def _frame(codec: SigningCodec, stamp: int) -> bytes:
    codec.signing.timestamp = stamp
    return M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(codec)


def _accepts(receiver: SigningCodec, frame: bytes) -> bool:
    return any(m.get_type() == "HEARTBEAT" for m in receiver.parse_buffer(frame) or [])


def test_the_timestamp_counts_ten_microseconds_from_2015():
    assert signing_timestamp(1420070400) == 0
    assert signing_timestamp(1420070401.5) == 150_000


def test_advance_never_goes_back():
    codec = _codec()
    advance(codec.signing, time.time())
    ahead = codec.signing.timestamp + 10**9
    codec.signing.timestamp = ahead
    advance(codec.signing, time.time())
    assert codec.signing.timestamp == ahead


def test_a_forged_frame_far_ahead_does_not_lock_the_real_sender_out():
    now = signing_timestamp(time.time())
    receiver = _codec(sysid=255)
    receiver.signing.timestamp = now
    forger, sender = _codec(key=bytes(32)), _codec()
    assert not _accepts(receiver, _frame(forger, now + 10**10))  # wrong key, ten hours ahead
    assert _accepts(receiver, _frame(sender, now + 1))


def test_a_replay_and_a_stale_new_stream_are_refused():
    now = signing_timestamp(time.time())
    receiver = _codec(sysid=255)
    receiver.signing.timestamp = now
    sender = _codec()
    frame = _frame(sender, now + 5)
    assert _accepts(receiver, frame)
    assert not _accepts(receiver, frame)  # the same timestamp again
    late = _codec(sysid=2)
    assert not _accepts(receiver, _frame(late, now - NEW_STREAM_SLACK - 1))
    assert _accepts(receiver, _frame(late, now - NEW_STREAM_SLACK + 100))
