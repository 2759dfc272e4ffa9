"""The consensus protocol's messages (mission.dialect.consensus): every one survives a real
frame both ways, and a field that cannot be used is refused with its name and the problem a
vehicle counts it under, never raised as anything else."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mission.dialect import concord as M
from mission.dialect.consensus import (
    MAX_PERIOD_S, Broadcast, ConsensusMessageError, MissionEnd, MissionSetup, NeighbourState, SampleRound, Status,
    decode,
)
from mission.missionfile import PROTOCOLS

f32 = st.floats(-1e4, 1e4, width=32)
nan_or_f32 = st.one_of(st.just(math.nan), f32)
positive = st.floats(0.015625, 100, width=32)
ids = st.integers(1, 255)
u32 = st.integers(0, 0xFFFFFFFF)


def _setup(target, mission_id, protocol, count, h, sigma, offset, rotate, height):
    event = protocol == "event-triggered"
    return MissionSetup(target, mission_id, protocol, count, h, sigma if event else math.nan,
                        offset if event else 0.0, rotate, height)


@given(st.one_of(
    st.builds(_setup, ids, st.integers(1, 0xFFFFFFFF), st.sampled_from(PROTOCOLS), ids,
              st.floats(0.015625, 3600, width=32), positive, st.floats(0, 3600, width=32),
              st.one_of(st.just(math.nan), st.floats(0.015625, 0.5, width=32)),
              st.one_of(st.just(math.nan), st.floats(0.015625, 10, width=32))),
    st.builds(MissionEnd, st.integers(0, 255), u32, st.booleans()),
    st.builds(lambda t, m, k, tk, d, b, a, n, g, x, y, vx, vy: SampleRound(t, m, k, tk, tk + d, b, a, n, g, x, y, vx, vy),
              ids, u32, u32, st.integers(0, 2**31), st.integers(1, 3_600_000), nan_or_f32, nan_or_f32,
              st.integers(0, 255), st.integers(0, 255), f32, f32, nan_or_f32, nan_or_f32),
    st.builds(NeighbourState, ids, u32, u32, ids, positive, f32, f32, nan_or_f32, nan_or_f32),
    st.builds(lambda t, m, s, q, ts, axes, x, y, w: Broadcast(t, m, s, q, ts, axes[0], axes[1],
                                                              x if axes[0] else math.nan, y if axes[1] else math.nan, w),
              st.integers(0, 255), u32, ids, st.integers(0, 0xFFFF), u32,
              st.sampled_from([(True, False), (False, True), (True, True)]), f32, f32,
              st.one_of(st.just(math.nan), positive)),
    st.builds(Status, u32, st.sampled_from(sorted(M.enums["CONCORD_STATE"])[:6]), u32, nan_or_f32, nan_or_f32,
              u32, u32),
))
def test_every_consensus_message_round_trips_through_a_frame(item):
    codec = M.MAVLink(None, 255, 190)
    codec.robust_parsing = True
    (msg,) = codec.parse_buffer(item.message().pack(codec))
    back = decode(msg)
    assert type(back) is type(item)
    for name, value in vars(item).items():
        got = getattr(back, name)
        assert got == value or (math.isnan(got) and math.isnan(value)), name


def test_the_end_of_a_mission_is_a_setup_with_protocol_0():
    msg = MissionEnd(0, 7, done=True).message()
    assert msg.protocol == 0 and msg.agent_count == M.CONCORD_STATE_DONE and msg.target_system == 0
    assert decode(MissionEnd(3, 7, done=False).message()) == MissionEnd(3, 7, False)


def test_a_forward_keeps_the_sample_and_carries_its_weight():
    sent = Broadcast(0, 7, 2, 41, 1500, True, False, 0.25, math.nan)
    forward = sent.forwarded(3, 0.5)
    assert (forward.target, forward.weight, forward.axes) == (3, 0.5, M.CONCORD_AXIS_X)
    assert (forward.sender, forward.seq, forward.t_sample_ms, forward.x) == (2, 41, 1500, 0.25)
    assert forward.message().target_component == 1 and sent.message().target_component == 0


SETUP = dict(target_system=1, target_component=1, mission_id=7, protocol=M.CONCORD_PROTOCOL_SAMPLED_FIRST_ORDER,
             agent_count=4, h=0.5, sigma=math.nan, start_offset=0.0, rotate_speed=0.2, safety_height=0.5)
ROUND = dict(target_system=1, target_component=1, mission_id=7, k=0, t_k=0, t_next=1000, beta=0.2, alpha=math.nan,
             neighbour_count=1, graph=0, x=0.0, y=0.0, vx=math.nan, vy=math.nan)
NEIGHBOUR = dict(target_system=1, target_component=1, mission_id=7, k=0, neighbour=2, weight=1.0, x=0.0, y=0.0,
                 vx=math.nan, vy=math.nan)
BROADCAST = dict(target_system=1, target_component=1, mission_id=7, sender=2, seq=0, t_sample=0, axes=3, x=0.0,
                 y=0.0, weight=1.0)


@pytest.mark.parametrize("kind, fields, change, field, problem", [
    (M.MAVLink_concord_mission_setup_message, SETUP, {"protocol": 77}, "protocol", "unknown_protocol"),
    (M.MAVLink_concord_mission_setup_message, SETUP, {"mission_id": 0}, "mission_id", "bad_setup"),
    (M.MAVLink_concord_mission_setup_message, SETUP, {"h": 0.001}, "h", "bad_setup"),
    (M.MAVLink_concord_mission_setup_message, SETUP, {"rotate_speed": 2.0}, "rotate_speed", "bad_setup"),
    (M.MAVLink_concord_mission_setup_message, SETUP,
     {"protocol": M.CONCORD_PROTOCOL_EVENT_TRIGGERED, "sigma": -1.0}, "sigma", "bad_setup"),
    (M.MAVLink_concord_sample_round_message, ROUND, {"t_next": 0}, "t_next", "bad_field"),
    (M.MAVLink_concord_sample_round_message, ROUND, {"t_next": int(MAX_PERIOD_S * 1000) + 1}, "t_next", "bad_field"),
    (M.MAVLink_concord_sample_round_message, ROUND, {"beta": math.inf}, "beta", "bad_field"),
    (M.MAVLink_concord_sample_round_message, ROUND, {"x": math.nan}, "x", "bad_field"),
    (M.MAVLink_concord_neighbour_state_message, NEIGHBOUR, {"weight": 0.0}, "weight", "bad_weight"),
    (M.MAVLink_concord_neighbour_state_message, NEIGHBOUR, {"neighbour": 0}, "neighbour", "bad_field"),
    (M.MAVLink_concord_broadcast_message, BROADCAST, {"axes": 0}, "axes", "bad_field"),
    (M.MAVLink_concord_broadcast_message, BROADCAST, {"axes": 1, "x": math.nan}, "x", "bad_field"),
    (M.MAVLink_concord_broadcast_message, BROADCAST, {"weight": -1.0}, "weight", "bad_weight"),
    (M.MAVLink_concord_status_message, dict(mission_id=7, state=9, k=0, target_x=0.0, target_y=0.0, checks=0,
                                           broadcasts=0), {}, "state", "bad_field"),
])
def test_a_field_that_cannot_be_used_is_refused_by_name(kind, fields, change, field, problem):
    with pytest.raises(ConsensusMessageError, match=field) as error:
        decode(kind(**{**fields, **change}))
    assert error.value.problem == problem


def test_an_axis_not_carried_needs_no_value():
    item = decode(M.MAVLink_concord_broadcast_message(**{**BROADCAST, "axes": M.CONCORD_AXIS_Y, "x": math.nan}))
    assert (item.x_fired, item.y_fired) == (False, True) and math.isnan(item.x)


def test_other_messages_are_not_consensus_messages():
    assert decode(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)) is None


_VALUES = st.one_of(st.integers(-(2**40), 2**40), st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([None, "x", b"\x00", np.int64(3), np.float32(0.5), True]))


@given(st.data())
def test_no_field_value_raises_anything_but_a_refusal(data):
    kind = data.draw(st.sampled_from([M.MAVLink_concord_mission_setup_message, M.MAVLink_concord_sample_round_message,
                                      M.MAVLink_concord_neighbour_state_message, M.MAVLink_concord_broadcast_message,
                                      M.MAVLink_concord_status_message]))
    msg = kind(**{name: data.draw(_VALUES) for name in kind.fieldnames})
    try:
        decode(msg)
    except ConsensusMessageError as error:
        assert error.problem in ("bad_setup", "unknown_protocol", "bad_field", "bad_weight")
