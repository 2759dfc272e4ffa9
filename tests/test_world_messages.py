"""The world's messages (mission.dialect.world): every one survives a real frame, and a
field that cannot be used is refused with its name, never raised."""

import math
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mission.dialect import concord as M
from mission.dialect.signing import signing_timestamp
from mission.dialect.world import (
    GROUND_STATION,
    MAX_TIME_US,
    QUAD,
    ROVER,
    Flow,
    Grant,
    Join,
    Reached,
    WorldCodec,
    WorldMessageError,
    WorldState,
    decode,
    to_s,
    to_us,
)

KEY = bytes(range(32))
times = st.integers(0, MAX_TIME_US)
metres = st.floats(-1e5, 1e5, allow_nan=False)
sysids = st.integers(1, 255)
counts = st.integers(0, 0xFFFFFFFF)


@given(st.one_of(
    st.builds(Join, sysids, st.sampled_from([ROVER, QUAD, GROUND_STATION]), times, metres, metres, st.floats(-6, 6)),
    st.builds(Reached, sysids, times, times, metres, metres, metres, st.floats(-6, 6), st.floats(-10, 10, width=32),
              st.floats(-10, 10, width=32), counts),
    st.builds(lambda t, s, d, x, n: Grant(t, s, s + d, x, x, 1.5, n, 3), sysids, st.integers(0, MAX_TIME_US // 2),
              st.integers(0, MAX_TIME_US // 2), st.one_of(metres, st.just(math.nan)), counts),
    st.builds(WorldState, sysids, sysids, st.sampled_from([ROVER, QUAD]), times, metres, metres, metres,
              st.floats(-6, 6), st.floats(-10, 10, width=32), st.floats(-10, 10, width=32), counts),
    st.builds(Flow, sysids, sysids, counts),
))
def test_every_world_message_round_trips_through_a_frame(item):
    from_world = isinstance(item, (Grant, WorldState))  # a participant speaks only for itself
    sender = WorldCodec(255, 250, key=KEY) if from_world else WorldCodec(item.sysid, key=KEY)
    (back,) = WorldCodec(1, key=KEY).parse(sender.pack(item))
    assert type(back) is type(item)
    for name, value in vars(item).items():
        got = getattr(back, name)
        assert got == value or (math.isnan(got) and math.isnan(value)), name


def _signer(sysid: int, component: int) -> M.MAVLink:
    """A codec that signs with the world's key (what a participant's WorldCodec packs with)."""
    mav = M.MAVLink(None, sysid, component)
    mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.timestamp = KEY, True, signing_timestamp(time.time())
    return mav


def test_times_are_whole_microseconds():
    assert to_us(0.02) == 20_000 and to_us(1e-7) == 0 and to_s(1_500_000) == 1.5


@pytest.mark.parametrize("msg, field", [
    (M.MAVLink_concord_world_join_message(0, math.nan, 0, 0, 1, ROVER), "x"),
    (M.MAVLink_concord_world_join_message(0, 0, 0, 0, 1, 9), "role"),
    (M.MAVLink_concord_world_join_message(0, 0, 0, 0, 0, ROVER), "sysid"),
    (M.MAVLink_concord_time_reached_message(MAX_TIME_US + 1, 0, 0, 0, 0, 0, 0, 0, 0, 1), "time_us"),
    (M.MAVLink_concord_time_reached_message(0, 0, 0, math.inf, 0, 0, 0, 0, 0, 1), "y"),
    (M.MAVLink_concord_time_grant_message(10, 5, 0, 0, 1, 0, 0, 1), "until_us"),
    (M.MAVLink_concord_world_state_message(0, 0, 0, 0, 0, math.nan, 0, 0, 1, 2, ROVER), "vx"),
])
def test_a_field_that_cannot_be_used_is_refused_by_name(msg, field):
    with pytest.raises(WorldMessageError, match=field):
        decode(msg)
    codec = WorldCodec(1, key=KEY)
    frame = msg.pack(_signer(255, 250))
    assert codec.parse(frame) == [] and list(codec.refused)[0].startswith(field) and sum(codec.refused.values()) == 1


def test_garbage_and_other_messages_are_counted_not_raised():
    codec = WorldCodec(1, key=KEY)
    heartbeat = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(_signer(255, 190))
    assert codec.parse(b"\x00\xfd\xff garbage") == [] and codec.parse(heartbeat) == []
    assert codec.refused.get("HEARTBEAT") == 1 and sum(codec.refused.values()) >= 2


def test_frames_for_one_participant_travel_together_in_order():
    """The world sends a station its states and its grant in a few datagrams, not one each."""
    from sitl.world import batched

    codec = WorldCodec(255, 250, key=KEY)
    frames = [codec.pack(WorldState(200, i, ROVER, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0)) for i in range(1, 201)]
    frames.append(codec.pack(Grant(200, 0, 0, states=200)))
    datagrams = batched(frames, limit=8192)
    assert 1 < len(datagrams) < 5 and all(len(d) <= 8192 for d in datagrams)
    items = [item for d in datagrams for item in WorldCodec(1, key=KEY).parse(d)]
    assert [getattr(i, "sysid", None) for i in items[:-1]] == list(range(1, 201)) and isinstance(items[-1], Grant)
    assert batched([b"x" * 10000], limit=8192) == [b"x" * 10000]
