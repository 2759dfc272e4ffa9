"""PX4's bytewise parameter encoding, shared by the vehicles and the ground station."""

import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mission.dialect import concord as M
from mission.wire.param_encoding import ParamSet, ParamValue, carried_bytes, param_bytes, param_from_bytes

INT32, REAL32 = M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32

#: integer MAV_PARAM_TYPE → the values it holds
INT_RANGES = {
    M.MAV_PARAM_TYPE_UINT8: (0, 2**8 - 1), M.MAV_PARAM_TYPE_INT8: (-(2**7), 2**7 - 1),
    M.MAV_PARAM_TYPE_UINT16: (0, 2**16 - 1), M.MAV_PARAM_TYPE_INT16: (-(2**15), 2**15 - 1),
    M.MAV_PARAM_TYPE_UINT32: (0, 2**32 - 1), M.MAV_PARAM_TYPE_INT32: (-(2**31), 2**31 - 1),
}  # fmt: skip


def test_int32_travels_bytewise_in_the_float():
    assert param_bytes(5, INT32) == struct.pack("<i", 5)
    assert param_bytes(2.5, REAL32) == struct.pack("<f", 2.5)
    assert param_from_bytes(struct.pack("<i", 5), INT32) == 5


@given(st.sampled_from(sorted(INT_RANGES)), st.data())
def test_integer_parameters_round_trip_through_their_bytes(param_type, data):
    lo, hi = INT_RANGES[param_type]
    value = data.draw(st.integers(lo, hi))
    raw = param_bytes(value, param_type)
    assert len(raw) == 4 and param_from_bytes(raw, param_type) == value
    with pytest.raises(ValueError):
        param_bytes(hi + 1, param_type)


@pytest.mark.parametrize(("value", "param_type", "reason"), [
    (1.5, INT32, "whole number"), (2**31, INT32, "INT32"), (math.nan, REAL32, "finite"),
    (math.inf, INT32, "finite"), (1e39, REAL32, "REAL32"),
])  # fmt: skip
def test_values_a_type_cannot_hold_are_refused_with_the_reason(value, param_type, reason):
    with pytest.raises(ValueError, match=reason):
        param_bytes(value, param_type)


def _frame_round_trip(msg):
    frame = msg.pack(M.MAVLink(None, srcSystem=1, srcComponent=1))
    return M.MAVLink(None).parse_char(frame)


# -8388607 … -4194305 are the int32s whose bytes spell a float32 signalling NaN: through a
# Python float they would come out quieted, another number.
@given(st.one_of(st.integers(-(2**31), 2**31 - 1), st.integers(-8388607, -4194305)))
def test_every_int32_crosses_a_frame_exactly_both_ways(value):
    raw = param_bytes(value, INT32)
    echoed = _frame_round_trip(ParamValue("COM_DL_LOSS_T", raw, INT32, 3, 1))
    assert carried_bytes(echoed) == raw and param_from_bytes(carried_bytes(echoed), INT32) == value
    assert echoed.param_index == 1 and echoed.param_count == 3 and echoed.param_id == "COM_DL_LOSS_T"
    asked = _frame_round_trip(ParamSet(7, 1, "COM_DL_LOSS_T", raw, INT32))
    assert param_from_bytes(carried_bytes(asked), INT32) == value
    assert (asked.target_system, asked.target_component, asked.param_type) == (7, 1, INT32)


def test_a_message_not_from_a_frame_carries_its_float():
    msg = M.MAVLink_param_value_message(b"X", 2.5, REAL32, 1, 0)
    assert param_from_bytes(carried_bytes(msg), REAL32) == 2.5
