"""What SERVO_OUTPUT_RAW carries: the Qbot's wheel speeds and the Qball-X4's motor duties
as servo PWM widths.

A rover's servo1 is its left wheel and servo2 its right (the vehicle sends them, the
ground station reads them back): 1500 µs is standing still, 1000 µs and 2000 µs are
full speed backward and forward, :data:`WHEEL_FULL_SCALE_MPS`, the Qbot's wheel limit
(Section 2.3), linear in between. A quadrotor's servo1..4 are its motors' pulses of the
50 Hz PWM (Section 2.2.2, (5.12)): width = duty × :data:`PWM_PERIOD_US`, so a duty of
5–10 % is 1000–2000 µs. The functions take floats or numpy arrays.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mission.maths.linear_agents import Qbot

WHEEL_FULL_SCALE_MPS = Qbot().max_wheel_speed_mps  #: |v| ≤ 0.5 m/s: the speed at 1000 / 2000 µs
PWM_NEUTRAL_US = 1500.0  #: a wheel standing still
PWM_HALF_RANGE_US = 500.0  #: from standing still to full speed
PWM_MIN_US, PWM_MAX_US = PWM_NEUTRAL_US - PWM_HALF_RANGE_US, PWM_NEUTRAL_US + PWM_HALF_RANGE_US
PWM_PERIOD_US = 20000.0  #: the motors' 50 Hz PWM period
#: a motor's duty at zero and at full throttle, % (1000 and 2000 µs of the period): its saturation
DUTY_MIN_PCT, DUTY_MAX_PCT = 100.0 * PWM_MIN_US / PWM_PERIOD_US, 100.0 * PWM_MAX_US / PWM_PERIOD_US


def pwm_us_to_duty_pct(pwm_us: npt.ArrayLike) -> np.ndarray:
    """A motor's duty, %, from its pulse width ``pwm_us`` (µs): 100 × width / period (NaN
    stays NaN; 0 µs, MAVLink's unused output, is NaN too)."""
    pwm = np.asarray(pwm_us, dtype=float)
    return np.where(pwm > 0, 100.0 * pwm / PWM_PERIOD_US, np.nan)


def wheel_speed_to_pwm_us(v_mps: npt.ArrayLike) -> np.ndarray | float:
    """The PWM width, µs, that carries wheel speed ``v_mps`` (m/s, forward positive):
    1500 + 500 v / :data:`WHEEL_FULL_SCALE_MPS`, clipped to 1000..2000 (NaN stays NaN); a
    float for a float, in floats (a robot's telemetry asks for two at every report)."""
    if type(v_mps) is float:
        return min(max(PWM_NEUTRAL_US + PWM_HALF_RANGE_US * v_mps / WHEEL_FULL_SCALE_MPS, PWM_MIN_US), PWM_MAX_US)
    pwm: np.ndarray | float = np.clip(PWM_NEUTRAL_US + PWM_HALF_RANGE_US * np.asarray(v_mps, dtype=float)
                                      / WHEEL_FULL_SCALE_MPS, PWM_MIN_US, PWM_MAX_US)
    return pwm


def pwm_us_to_wheel_speed(pwm_us: npt.ArrayLike) -> np.ndarray | float:
    """The wheel speed, m/s, a PWM width ``pwm_us`` (µs) carries: the inverse of
    :func:`wheel_speed_to_pwm_us`, with widths outside 1000..2000 read as the nearest end
    (so at most full speed either way; NaN stays NaN)."""
    pwm = np.clip(np.asarray(pwm_us, dtype=float), PWM_MIN_US, PWM_MAX_US)
    speed: np.ndarray | float = (pwm - PWM_NEUTRAL_US) * (WHEEL_FULL_SCALE_MPS / PWM_HALF_RANGE_US)
    return speed
