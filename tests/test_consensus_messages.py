"""The consensus messages (mission.dialect.consensus): every one survives a real frame both
ways, and a field that cannot be used is refused with its name and the problem a vehicle
counts it under, never raised as anything else."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mission.dialect import concord as M
from mission.dialect.consensus import (
    BROADCAST,
    DELIVERY,
    MAX_PERIOD_S,
    MAX_VALUES,
    NEIGHBOUR,
    OWN,
    ROUND,
    ConsensusMessageError,
    MissionEnd,
    MissionSetup,
    StateVector,
    Status,
    decode,
)
from mission.protocols import BUILT_IN, protocol_id

f32 = st.floats(-1e4, 1e4, width=32)
nan_or_f32 = st.one_of(st.just(math.nan), f32)
positive = st.floats(0.015625, 100, width=32)
ids = st.integers(1, 255)
u32 = st.integers(0, 0xFFFFFFFF)
vectors = st.lists(f32, max_size=MAX_VALUES).map(tuple)


def _round(target, mission_id, protocol, k, t, d, count, graph, values):
    return StateVector(target, mission_id, protocol, ROUND, k, t, values, t_next_ms=t + d, count=count, graph=graph)


def _sample(target, mission_id, protocol, part, k, t, about, weight, values):
    return StateVector(target, mission_id, protocol, part, k, t, values, about=about,
                       weight=weight if part == NEIGHBOUR else math.nan)


def _broadcast(target, mission_id, protocol, part, k, t, about, weight, values, carried):
    values = tuple(v if c else math.nan for v, c in zip(values, carried))
    return StateVector(target, mission_id, protocol, part, k, t, values, about=about,
                       weight=weight if part == DELIVERY else math.nan)


@given(st.one_of(
    st.builds(MissionSetup, ids, st.integers(1, 0xFFFFFFFF), st.integers(1, 0xFFFFFFFF), ids,
              st.floats(0, 3600, width=32), st.one_of(st.just(math.nan), st.floats(0.015625, 0.5, width=32)),
              st.one_of(st.just(math.nan), st.floats(0.015625, 10, width=32)), vectors),
    st.builds(MissionEnd, st.integers(0, 255), u32, st.booleans()),
    st.builds(_round, ids, u32, u32, u32, st.integers(0, 2**31), st.integers(1, 3_600_000), st.integers(0, 255),
              st.integers(0, 255), vectors),
    st.builds(_sample, ids, u32, u32, st.sampled_from([OWN, NEIGHBOUR]), u32, u32, ids, positive, vectors),
    st.builds(_broadcast, st.integers(0, 255), u32, u32, st.sampled_from([BROADCAST, DELIVERY]), u32, u32, ids,
              st.one_of(st.just(math.nan), positive), st.tuples(f32, f32),
              st.sampled_from([(True, False), (False, True), (True, True)])),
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
        if isinstance(value, tuple):
            assert len(got) == len(value) and all(g == v or (math.isnan(g) and math.isnan(v))
                                                  for g, v in zip(got, value)), name
        else:
            assert got == value or (math.isnan(got) and math.isnan(value)), name


def test_the_end_of_a_mission_is_a_setup_with_protocol_0():
    msg = MissionEnd(0, 7, done=True).message()
    assert msg.protocol == 0 and msg.agent_count == M.CONCORD_STATE_DONE and msg.target_system == 0
    assert decode(MissionEnd(3, 7, done=False).message()) == MissionEnd(3, 7, False)


def test_every_built_in_protocol_has_its_own_number_on_the_wire():
    numbers = {protocol_id(name) for name in BUILT_IN}
    assert len(numbers) == len(BUILT_IN) and 0 not in numbers


def test_a_delivery_keeps_the_sample_and_carries_its_weight():
    sent = StateVector(0, 7, 99, BROADCAST, 41, 1500, (0.25, math.nan), about=2)
    delivered = sent.delivered(3, 0.5)
    assert (delivered.target, delivered.part, delivered.weight, delivered.carried) == (3, DELIVERY, 0.5, (True, False))
    assert (delivered.about, delivered.k, delivered.t_ms, delivered.values[0]) == (2, 41, 1500, 0.25)
    assert delivered.message().target_component == 1 and sent.message().target_component == 0


def test_a_message_carries_at_most_32_values():
    with pytest.raises(ValueError, match="at most 32"):
        StateVector(1, 7, 99, OWN, 0, 0, (0.0,) * 33, about=1).message()


SETUP = dict(target_system=1, target_component=1, mission_id=7, protocol=protocol_id("sampled-first-order"),
             agent_count=4, start_offset=0.0, rotate_speed=0.2, safety_height=0.5, length=0, values=[0.0] * 32)
VECTOR = dict(target_system=1, target_component=1, mission_id=7, protocol=99, part=ROUND, k=0, t=0, t_next=1000,
              about=0, count=1, graph=0, weight=math.nan, length=1, values=[0.2] + [0.0] * 31)


@pytest.mark.parametrize("kind, fields, change, field, problem", [
    (M.MAVLink_concord_setup_message, SETUP, {"mission_id": 0}, "mission_id", "bad_setup"),
    (M.MAVLink_concord_setup_message, SETUP, {"rotate_speed": 2.0}, "rotate_speed", "bad_setup"),
    (M.MAVLink_concord_setup_message, SETUP, {"start_offset": -1.0}, "start_offset", "bad_setup"),
    (M.MAVLink_concord_setup_message, SETUP, {"length": 33}, "length", "bad_setup"),
    (M.MAVLink_concord_setup_message, SETUP, {"length": 1, "values": [math.inf] + [0.0] * 31}, "values", "bad_setup"),
    (M.MAVLink_concord_state_vector_message, VECTOR, {"t_next": 0}, "t_next", "bad_field"),
    (M.MAVLink_concord_state_vector_message, VECTOR, {"t_next": int(MAX_PERIOD_S * 1000) + 1}, "t_next",
     "bad_field"),
    (M.MAVLink_concord_state_vector_message, VECTOR, {"values": [math.inf] + [0.0] * 31}, "values", "bad_field"),
    (M.MAVLink_concord_state_vector_message, VECTOR, {"values": [1e13] + [0.0] * 31}, "values", "bad_field"),
    (M.MAVLink_concord_state_vector_message, VECTOR, {"part": 9}, "part", "bad_field"),
    (M.MAVLink_concord_state_vector_message, VECTOR, {"part": OWN, "about": 0}, "about", "bad_field"),
    (M.MAVLink_concord_state_vector_message, VECTOR, {"part": NEIGHBOUR, "about": 2, "weight": 0.0}, "weight",
     "bad_weight"),
    (M.MAVLink_concord_state_vector_message, VECTOR, {"part": BROADCAST, "about": 2, "length": 2,
                                                      "values": [math.nan] * 32}, "carries no value", "bad_field"),
    (M.MAVLink_concord_state_vector_message, VECTOR, {"part": DELIVERY, "about": 2, "weight": -1.0}, "weight",
     "bad_weight"),
    (M.MAVLink_concord_status_message, dict(mission_id=7, state=9, k=0, target_x=0.0, target_y=0.0, checks=0,
                                           broadcasts=0), {}, "state", "bad_field"),
])
def test_a_field_that_cannot_be_used_is_refused_by_name(kind, fields, change, field, problem):
    with pytest.raises(ConsensusMessageError, match=field) as error:
        decode(kind(**{**fields, **change}))
    assert error.value.problem == problem


def test_a_value_not_carried_needs_no_number():
    item = decode(M.MAVLink_concord_state_vector_message(**{**VECTOR, "part": BROADCAST, "about": 2, "length": 2,
                                                            "values": [math.nan, 1.0] + [0.0] * 30}))
    assert item.carried == (False, True) and math.isnan(item.values[0])


def test_other_messages_are_not_consensus_messages():
    assert decode(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)) is None


_VALUES = st.one_of(st.integers(-(2**40), 2**40), st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([None, "x", b"\x00", np.int64(3), np.float32(0.5), True, [1.0, 2.0], []]))


@given(st.data())
def test_no_field_value_raises_anything_but_a_refusal(data):
    kind = data.draw(st.sampled_from([M.MAVLink_concord_setup_message, M.MAVLink_concord_state_vector_message,
                                      M.MAVLink_concord_status_message]))
    msg = kind(**{name: data.draw(_VALUES) for name in kind.fieldnames})
    try:
        decode(msg)
    except ConsensusMessageError as error:
        assert error.problem in ("bad_setup", "unknown_protocol", "bad_field", "bad_weight")
