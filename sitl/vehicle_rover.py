"""A ground robot's vehicle backend: the Qbot's differential drive (:mod:`sitl.robot`,
exact arcs) under a Rotate&Run scheme (:mod:`sitl.rotate_run`) at 50 Hz, answering
:class:`sitl.vehicle.VehicleBackend`. Going to a point uses Chapter 6's rotate–move–stop
(nose or tail first, never turning more than 90°, Section 3.3.1), at the speed asked."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from mission.vocabulary import Kind
from mission.wire.actuators import wheel_speed_to_pwm_us
from sitl.autopilot_types import NO_PAYLOAD, QBOT, Airframe
from sitl.battery import Battery, rover_current_a
from sitl.robot import DiffDrive
from sitl.rotate_run import RotateMoveStop, RotateRun, RotateRunConfig

ROVER_DT_S = 0.02


class RoverVehicle:
    """One Qbot: its pose, wheels, and the Rotate&Run scheme in charge.

    ``goto(t, target, speed)`` plans a rotate–move–stop towards a point; ``stop()`` ends
    any plan; a consensus mission installs its own scheme with ``use(scheme)`` and
    updates it directly. ``step(t_s)`` asks the scheme for wheel speeds and drives the
    arc of one tick.
    """

    kind = Kind.ROVER
    dt_s = ROVER_DT_S
    tuning_params: tuple[str, ...] = ("RR_ROT_SPEED", "RR_HEAD_TOL")
    on_ground = True  #: it never leaves the floor
    touched_down = True

    @classmethod
    def from_params(cls, pos_enu_m, heading_rad: float, params: Mapping[str, float], seed: int = 0,
                    payload: tuple[float, tuple[float, float, float]] = NO_PAYLOAD,
                    airframe: Airframe = QBOT) -> RoverVehicle:
        """One set up from the autopilot's parameters (the Rotate&Run's v̄ and ε); a robot
        carries no payload (the autopilot refuses one)."""
        return cls(pos_enu_m, heading_rad, _rotate_run_config(params))

    def __init__(self, pos_enu_m=(0.0, 0.0, 0.0), heading_rad: float = 0.0,
                 config: RotateRunConfig = RotateRunConfig(control_period_s=ROVER_DT_S)) -> None:
        self.pose = np.array([[pos_enu_m[0], pos_enu_m[1], heading_rad]], float)
        self.wheel_speeds = (np.zeros(1), np.zeros(1))
        self.drive = DiffDrive()
        self.config = config
        self.scheme: RotateRun = RotateMoveStop(1, config)
        self._goal: tuple[float, float, float] | None = None
        self.traction = (1.0, 1.0)  #: the share of each wheel's speed that moves the robot (left, right)

    def fail(self, position: int, motors: tuple[int, ...]) -> None:
        """Apply injected failures (:mod:`sitl.failures`) to the wheels (left, right): OFF
        does not move the robot, WRONG slips. (The position fix is the autopilot's: the
        robot's pose has no sensor model.)"""
        from sitl.failures import OFF, WHEEL_SLIP_TRACTION, WRONG

        share = {OFF: 0.0, WRONG: WHEEL_SLIP_TRACTION}
        self.traction = (share.get(motors[0], 1.0), share.get(motors[1], 1.0))

    def pushed_to(self, x: float, y: float) -> None:
        """Its centre moved to (x, y) by the bumpers (the world's contacts); the heading stays."""
        self.pose[0, 0], self.pose[0, 1] = x, y

    def retune(self, params: Mapping[str, float]) -> None:
        """Take the Rotate&Run parameters of ``params`` (plans made from now on use them)."""
        self.config = _rotate_run_config(params)

    def use(self, scheme: RotateRun) -> None:
        """Hand the wheels to ``scheme`` (a consensus mission's Rotate&Run)."""
        self.scheme, self._goal = scheme, None

    def goto(self, t_s: float, target_xy, speed_mps: float) -> None:
        """Rotate towards ``target_xy`` (m) and run there at ``speed_mps``; a repeated
        call with the same goal keeps the plan it has."""
        speed = float(np.clip(speed_mps, 1e-3, self.drive.robot.max_wheel_speed_mps))
        goal = (float(target_xy[0]), float(target_xy[1]), speed)
        if goal == self._goal and isinstance(self.scheme, RotateMoveStop):
            return
        if not isinstance(self.scheme, RotateMoveStop):
            self.scheme = RotateMoveStop(1, self.config)
        self.scheme.update(t_s, self.pose, np.array([goal[:2]]), speed_mps=speed)
        self._goal = goal

    def stop(self) -> None:
        """Stand still until the next plan."""
        if self._goal is None and isinstance(self.scheme, RotateMoveStop) and all(self.scheme.done.tolist()):
            return
        self.scheme, self._goal = RotateMoveStop(1, self.config), None

    def idle(self, pos_enu_m, yaw_rad: float) -> None:
        """Stand still (disarmed, or holding)."""
        self.stop()

    land = idle  #: a robot is on the floor already

    def head_from_here(self) -> None:
        """Nothing to do: each ``head_for`` plans from the robot's pose."""

    def head_for(self, t_s: float, target_enu_m: np.ndarray, speed_mps: float, yaw_rad: float, motion=None,
                 end_speed_mps: float = 0.0) -> None:
        """Drive to ``target_enu_m`` by rotate–move–stop (:meth:`goto`); no yaw or motion to
        follow, and it stops at each point (rotate–move–stop has no speed to pass it at)."""
        self.goto(t_s, target_enu_m[:2], speed_mps)

    def reached(self, target_enu_m: np.ndarray, radius_m: float) -> bool:
        """Within ``radius_m`` of the target and standing."""
        pos = self.pos_enu_m
        return bool(np.linalg.norm(pos[:2] - target_enu_m[:2]) <= radius_m and not self.moving)

    def passing(self, target_enu_m: np.ndarray) -> bool:
        """A robot passes no point without stopping there: :meth:`reached`, within 5 cm."""
        return self.reached(target_enu_m, 0.05)

    def draw(self, battery: Battery, dt_s: float, armed: bool) -> None:
        """Draw the wheels' current (:func:`sitl.battery.rover_current_a`) from ``battery`` for ``dt_s``."""
        battery.step(dt_s, rover_current_a(self.wheel_abs_mps))

    def step(self, t_s: float) -> None:
        """The scheme's wheel speeds at ``t_s`` and the arc they drive over one tick (nothing
        to compute for a robot standing still with no plan: the common case, kept cheap)."""
        if all(self.scheme.done.tolist()) and not self.moving:  # (a list: numpy's all() costs 1.5 us, twice a tick)
            return
        command = self.scheme.wheels(t_s, self.pose)
        if self.traction != (1.0, 1.0):  # an injected wheel failure: the wheel turns, the robot moves less
            spun = self.drive.clip(command[0]), self.drive.clip(command[1])
            moved = (spun[0] * self.traction[0], spun[1] * self.traction[1])
            self.pose, _ = self.drive.step(self.pose, moved, self.dt_s, self.wheel_speeds)
            self.wheel_speeds = spun
            return
        self.pose, self.wheel_speeds = self.drive.step(self.pose, command, self.dt_s, self.wheel_speeds)

    @property
    def pos_enu_m(self) -> np.ndarray:
        """Position (3,), m; z is 0."""
        return np.array([self.pose[0, 0], self.pose[0, 1], 0.0])

    @property
    def vel_enu_mps(self) -> np.ndarray:
        """Velocity (3,), m/s."""
        v = self.drive.velocity(self.pose, self.wheel_speeds)[0]
        return np.array([v[0], v[1], 0.0])

    @property
    def euler_flu_rad(self) -> np.ndarray:
        """Level; yaw is the heading θ (from +x, anticlockwise), rad."""
        return np.array([0.0, 0.0, self.pose[0, 2]])

    @property
    def rates_flu_rps(self) -> np.ndarray:
        """Yaw rate from the wheel difference, rad/s."""
        v_l, v_r = (float(w[0]) for w in self.wheel_speeds)
        return np.array([0.0, 0.0, (v_r - v_l) / self.drive.wheel_base_m])

    @property
    def servo_pwm_us(self) -> tuple[int, ...]:
        """The wheels' PWM pulse widths (left, right), µs: 1500 stands still, 1000 and 2000
        are full speed back and forth (:func:`mission.wire.actuators.wheel_speed_to_pwm_us`)."""
        return tuple(int(round(float(wheel_speed_to_pwm_us(float(w[0]))))) for w in self.wheel_speeds)

    @property
    def heading_rad(self) -> float:
        """θ, rad."""
        return float(self.pose[0, 2])

    @property
    def specific_force_flu_mps2(self) -> np.ndarray:
        """What an accelerometer reads (3,), body FLU, m/s²: g up, and v ω towards the
        centre of a turn."""
        v = 0.5 * sum(float(w[0]) for w in self.wheel_speeds)
        return np.array([0.0, v * float(self.rates_flu_rps[2]), 9.80665])

    @property
    def wheel_speeds(self) -> tuple[np.ndarray, np.ndarray]:
        """The wheels' speeds (left, right), each (1,), m/s."""
        return self._wheel_speeds

    @wheel_speeds.setter
    def wheel_speeds(self, speeds: tuple[np.ndarray, np.ndarray]) -> None:
        self._wheel_speeds = speeds
        self._wheels_abs = (abs(float(speeds[0][0])), abs(float(speeds[1][0])))  # (what every tick asks of them)

    @property
    def moving(self) -> bool:
        """Whether either wheel turns."""
        left, right = self._wheels_abs
        return left > 1e-9 or right > 1e-9

    @property
    def wheel_abs_mps(self) -> float:
        """|v_l| + |v_r|, m/s: what the battery model loads."""
        left, right = self._wheels_abs
        return left + right

    hover_thrust = 0.0  #: a robot does not fly

    @property
    def throttle(self) -> float:
        """Mean wheel speed over its limit, 0..1."""
        return self.wheel_abs_mps / (2.0 * self.drive.robot.max_wheel_speed_mps)

    @property
    def attitude_target_flu_rad(self) -> None:
        """A robot has no attitude loop."""
        return None

def _rotate_run_config(params: Mapping[str, float]) -> RotateRunConfig:
    """A robot's Rotate&Run configuration from ``RR_ROT_SPEED`` (v̄) and ``RR_HEAD_TOL`` (ε, degrees)."""
    return RotateRunConfig(rotate_speed_mps=params["RR_ROT_SPEED"],
                           heading_tol_rad=math.radians(params["RR_HEAD_TOL"]), control_period_s=ROVER_DT_S)
