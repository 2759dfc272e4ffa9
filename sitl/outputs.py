"""A vehicle's eight PWM outputs as PX4's control allocation maps them.

Outputs 1–4 (a robot's 1–2) are its motors (wheels). A spare output is what its
``PWM_MAIN_FUNCn`` says: 0 nothing (no pulse, 0), 301–306 "peripheral via actuator set 1–6", driven by
MAV_CMD_DO_SET_ACTUATOR (as a command or a mission item): a value −1…1 is a pulse of
``PWM_MIN_US`` … ``PWM_MAX_US``; an actuator never set, or a vehicle disarmed, gives the
disarmed pulse. ACTUATOR_OUTPUT_STATUS and SERVO_OUTPUT_RAW report all eight.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from sitl.params import INT32, ParamDef

OUTPUTS = 8  #: PWM outputs, as an x500's flight controller has on its main port
MOTOR_1 = 101  #: PX4's output function of motor 1 (motor n is 100 + n)
ACTUATOR_SET_1 = 301  #: PX4's "peripheral via actuator set 1" (set n is 300 + n)
ACTUATORS = 6  #: DO_SET_ACTUATOR's actuators (params 1–6) of the one set index, 0
PWM_MIN_US, PWM_MAX_US = 1000.0, 2000.0  #: an actuator's −1 and +1
DISARMED_US = 900.0  #: a spare output's pulse when disarmed or never set (PX4's PWM_MAIN_DISn)
FUNCTION_PARAMS = [f"PWM_MAIN_FUNC{n}" for n in range(1, OUTPUTS + 1)]  #: output n's is item n - 1


def output_params(motors: int) -> list[ParamDef]:
    """``PWM_MAIN_FUNC1``…``8``: the motors' fixed to theirs, the spare ones free (0: off)."""
    defs = [ParamDef(FUNCTION_PARAMS[n - 1], MOTOR_1 + n - 1, kind=INT32, minimum=MOTOR_1 + n - 1,
                     maximum=MOTOR_1 + n - 1, description=f"Output {n}: motor {n} (fixed)")
            for n in range(1, motors + 1)]
    defs += [ParamDef(FUNCTION_PARAMS[n - 1], 0, kind=INT32, minimum=0, maximum=ACTUATOR_SET_1 + ACTUATORS - 1,
                      description=f"Output {n}: 0 off, 301-306 actuator set 1-6 (DO_SET_ACTUATOR)")
             for n in range(motors + 1, OUTPUTS + 1)]
    return defs


class ActuatorSet:
    """The values DO_SET_ACTUATOR has set (NaN: never), and the pulses they give."""

    def __init__(self) -> None:
        self.values = [math.nan] * ACTUATORS

    def set(self, values: Sequence[float]) -> str | None:
        """Take DO_SET_ACTUATOR's six values (NaN: leave that one); why not, or None."""
        if any(math.isfinite(v) and abs(v) > 1.0 for v in values) or any(math.isinf(v) for v in values):
            return "actuator values are -1 to 1 (NaN: unchanged)"
        self.values = [old if math.isnan(new) else float(new) for old, new in zip(self.values, values)]
        return None

    def pulses(self, motors_us: Sequence[float], params: Mapping[str, float], armed: bool) -> list[float]:
        """The eight outputs, µs: the motors' pulses, then each spare one's by its function."""
        out = [float(v) for v in motors_us]
        for n in range(len(out) + 1, OUTPUTS + 1):
            actuator = int(params.get(FUNCTION_PARAMS[n - 1], 0)) - ACTUATOR_SET_1
            if not 0 <= actuator < ACTUATORS:
                out.append(0.0)
                continue
            value = self.values[actuator]
            out.append(PWM_MIN_US + (value + 1.0) / 2.0 * (PWM_MAX_US - PWM_MIN_US)
                       if armed and math.isfinite(value) else DISARMED_US)
        return out
