"""Wheel speeds as servo PWM widths (mission.wire.actuators), both ways."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mission.wire.actuators import WHEEL_FULL_SCALE_MPS, pwm_us_to_wheel_speed, wheel_speed_to_pwm_us
from sitl.vehicle_rover import RoverVehicle


def test_full_scale_is_the_simulated_qbots_wheel_limit():
    assert WHEEL_FULL_SCALE_MPS == RoverVehicle().drive.robot.max_wheel_speed_mps == 0.5


def test_neutral_full_scale_and_clipping():
    assert wheel_speed_to_pwm_us(0.0) == 1500.0
    assert wheel_speed_to_pwm_us(WHEEL_FULL_SCALE_MPS) == 2000.0
    assert wheel_speed_to_pwm_us(-WHEEL_FULL_SCALE_MPS) == 1000.0
    assert wheel_speed_to_pwm_us(0.1) == pytest.approx(1600.0)
    assert wheel_speed_to_pwm_us(3.0) == 2000.0 and wheel_speed_to_pwm_us(-3.0) == 1000.0
    assert pwm_us_to_wheel_speed(1500) == 0.0 and pwm_us_to_wheel_speed(1750) == pytest.approx(0.25)
    assert pwm_us_to_wheel_speed(2500) == WHEEL_FULL_SCALE_MPS and pwm_us_to_wheel_speed(0) == -WHEEL_FULL_SCALE_MPS
    assert math.isnan(wheel_speed_to_pwm_us(math.nan)) and math.isnan(pwm_us_to_wheel_speed(math.nan))
    assert isinstance(wheel_speed_to_pwm_us(0.2), float) and isinstance(pwm_us_to_wheel_speed(1200), float)


def test_arrays_elementwise():
    v = np.array([[-1.0, -0.25, 0.0], [0.25, 0.5, 1.0]])
    pwm = wheel_speed_to_pwm_us(v)
    assert pwm.shape == v.shape
    assert pwm == pytest.approx(np.array([[1000, 1250, 1500], [1750, 2000, 2000]]))
    assert pwm_us_to_wheel_speed(pwm) == pytest.approx(np.clip(v, -0.5, 0.5))
    assert wheel_speed_to_pwm_us([0.5, -0.5]) == pytest.approx([2000, 1000])


@given(st.floats(-WHEEL_FULL_SCALE_MPS, WHEEL_FULL_SCALE_MPS))
def test_speed_to_pwm_and_back(v):
    pwm = wheel_speed_to_pwm_us(v)
    assert 1000.0 <= pwm <= 2000.0
    assert pwm_us_to_wheel_speed(pwm) == pytest.approx(v, abs=1e-12)
    # what the wire carries is whole microseconds: 1 µs is 1 mm/s
    assert abs(pwm_us_to_wheel_speed(round(pwm)) - v) <= 0.5 * WHEEL_FULL_SCALE_MPS / 500 + 1e-12


@given(st.one_of(st.floats(-1e6, 1e6), st.sampled_from([math.nan, math.inf, -math.inf])))
def test_a_float_is_carried_as_an_array_of_it_would_be(v):
    """The float path (a robot's telemetry) gives the array path's numbers to the bit."""
    got, want = wheel_speed_to_pwm_us(v), float(wheel_speed_to_pwm_us(np.array([v]))[0])
    assert type(got) is float and (got == want or (math.isnan(got) and math.isnan(want)))


@given(st.floats(1000.0, 2000.0))
def test_pwm_to_speed_and_back(pwm):
    assert wheel_speed_to_pwm_us(pwm_us_to_wheel_speed(pwm)) == pytest.approx(pwm, abs=1e-9)


@given(st.floats(-10, 10), st.floats(-10, 10))
def test_monotonic_and_clipped(a, b):
    lo, hi = sorted((a, b))
    assert wheel_speed_to_pwm_us(lo) <= wheel_speed_to_pwm_us(hi)
    assert abs(pwm_us_to_wheel_speed(wheel_speed_to_pwm_us(a))) <= WHEEL_FULL_SCALE_MPS


def test_a_motor_pulse_width_is_its_duty_of_the_50_hz_period():
    from mission.wire.actuators import PWM_PERIOD_US, pwm_us_to_duty_pct

    assert PWM_PERIOD_US == 20000.0
    assert np.allclose(pwm_us_to_duty_pct([1000, 1500, 2000]), [5.0, 7.5, 10.0])  # (5.12): 5–10 %
    assert np.isnan(pwm_us_to_duty_pct(0)) and np.isnan(pwm_us_to_duty_pct(np.nan))  # unused, unknown


@given(st.floats(-WHEEL_FULL_SCALE_MPS, WHEEL_FULL_SCALE_MPS), st.floats(-WHEEL_FULL_SCALE_MPS, WHEEL_FULL_SCALE_MPS))
def test_a_rovers_servo_widths_are_its_own_wheels(left, right):
    rover = RoverVehicle()
    rover.wheel_speeds = (np.array([left]), np.array([right]))
    widths = rover.servo_pwm_us
    assert len(widths) == 2 and all(isinstance(w, int) for w in widths)
    assert pwm_us_to_wheel_speed(np.array(widths)) == pytest.approx([left, right], abs=0.5 * WHEEL_FULL_SCALE_MPS / 500)
