"""Frame conversions: known values and round trips."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mission.frames import (
    GeoOrigin,
    enu_to_ned,
    enu_to_ned_floats,
    euler_flu_to_frd,
    euler_frd_to_flu,
    flu_to_frd,
    flu_to_frd_floats,
    heading_to_yaw,
    ned_to_enu,
    ned_to_frd,
    quaternion,
    quaternion_to_euler,
    wrap_pi,
    yaw_to_heading,
)

finite = st.floats(-1e4, 1e4)
angle = st.floats(-np.pi, np.pi, exclude_max=True)


def test_known_values():
    np.testing.assert_allclose(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_allclose(flu_to_frd([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    assert heading_to_yaw(0.0) == pytest.approx(np.pi / 2)  # facing East
    assert heading_to_yaw(np.pi / 2) == pytest.approx(0.0)  # facing North
    assert heading_to_yaw(np.pi) == pytest.approx(-np.pi / 2)  # facing West
    assert euler_flu_to_frd(0.1, 0.2, 0.0) == pytest.approx((0.1, -0.2, np.pi / 2))


def test_batched_vectors():
    v = np.arange(12.0).reshape(4, 3)
    np.testing.assert_allclose(ned_to_enu(enu_to_ned(v)), v)


@given(finite, finite, finite)
def test_vector_round_trips(a, b, c):
    v = np.array([a, b, c])
    np.testing.assert_allclose(ned_to_enu(enu_to_ned(v)), v)
    np.testing.assert_allclose(flu_to_frd(flu_to_frd(v)), v)


@given(finite, finite, finite, st.floats(-1e3, 1e3))
def test_the_float_forms_give_the_array_forms_numbers(a, b, c, heading):
    """What a face packs, in floats, is what the array forms give, to the last bit."""
    assert enu_to_ned_floats(np.array([a, b, c])) == tuple(enu_to_ned(np.array([a, b, c])).tolist())
    assert flu_to_frd_floats([a, b, c]) == tuple(flu_to_frd(np.array([a, b, c])).tolist())
    assert wrap_pi(heading) == float(wrap_pi(np.array([heading]))[0])
    assert heading_to_yaw(heading) == float(heading_to_yaw(np.array([heading]))[0])
    assert isinstance(heading_to_yaw(np.float64(heading)), float)


@given(angle, angle, angle)
def test_angle_round_trips(roll, pitch, yaw):
    assert wrap_pi(yaw_to_heading(heading_to_yaw(yaw)) - yaw) == pytest.approx(0.0, abs=1e-9)
    back = euler_frd_to_flu(*euler_flu_to_frd(roll, pitch, yaw))
    assert back[:2] == pytest.approx((roll, pitch))
    assert wrap_pi(back[2] - yaw) == pytest.approx(0.0, abs=1e-9)


@given(angle, st.floats(-1.5, 1.5), angle, st.floats(0.1, 10.0))
def test_quaternions_round_trip_at_any_length(roll, pitch, yaw, length):
    q = [length * c for c in quaternion(roll, pitch, yaw)]
    back = quaternion_to_euler(q)
    assert wrap_pi(back[0] - roll) == pytest.approx(0.0, abs=1e-6)
    assert back[1] == pytest.approx(pitch, abs=1e-6)
    assert wrap_pi(back[2] - yaw) == pytest.approx(0.0, abs=1e-6)


def test_a_world_vector_in_the_body():
    np.testing.assert_allclose(ned_to_frd([1.0, 0.0, 0.0], 0.0, 0.0, np.pi / 2), [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(ned_to_frd([0.0, 0.0, 1.0], 0.0, 0.3, 0.0), [-np.sin(0.3), 0.0, np.cos(0.3)])
    np.testing.assert_allclose(ned_to_frd([0.0, 0.0, 1.0], 0.3, 0.0, 0.0), [0.0, np.sin(0.3), np.cos(0.3)])


@given(angle, st.floats(-1.5, 1.5), angle)
def test_the_body_rotation_keeps_lengths_and_undoes_with_its_transpose(roll, pitch, yaw):
    v = np.array([0.2, -0.5, 0.4])
    body = ned_to_frd(v, roll, pitch, yaw)
    assert np.linalg.norm(body) == pytest.approx(np.linalg.norm(v))
    w, x, y, z = quaternion(roll, pitch, yaw)  # the same rotation as a quaternion, applied to body
    q = np.array([x, y, z])
    back = body + 2 * w * np.cross(q, body) + 2 * np.cross(q, np.cross(q, body))
    np.testing.assert_allclose(back, v, atol=1e-9)


def test_unusable_quaternions_have_no_angles():
    assert quaternion_to_euler((0, 0, 0, 0)) is None
    assert quaternion_to_euler((np.nan, 0, 0, 1)) is None
    assert quaternion_to_euler((1, 0, 0, 0)) == (0.0, 0.0, 0.0)


def test_geo_known_offsets():
    origin = GeoOrigin(47.0, 8.0, 500.0)
    lat, lon, alt = origin.to_global(np.array([0.0, 111.19, 2.0]))
    assert lat == pytest.approx(47.001, abs=1e-5)
    assert lon == pytest.approx(8.0, abs=1e-9)
    assert alt == pytest.approx(502.0)
    lat, lon, _ = origin.to_global(np.array([100.0, 0.0, 0.0]))
    assert lat == pytest.approx(47.0, abs=1e-6)
    assert lon > 8.0
    np.testing.assert_allclose(origin.to_arena(47.0, 8.0, 500.0), [0.0, 0.0, 0.0], atol=1e-9)


@given(st.floats(-1000, 1000), st.floats(-1000, 1000), st.floats(-50, 50), st.floats(-80, 80), st.floats(-179, 179))
def test_geo_round_trip(e, n, u, lat0, lon0):
    origin = GeoOrigin(lat0, lon0, 100.0)
    back = origin.to_arena(*origin.to_global(np.array([e, n, u])))
    np.testing.assert_allclose(back, [e, n, u], atol=1e-6)
