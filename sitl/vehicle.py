"""One vehicle's model and its low-level controller, stepped at the vehicle's control tick.

These are the backends an :class:`~sitl.autopilot.Autopilot` drives: it decides *where*
the vehicle should be (a setpoint, or a consensus scheme's plan) and the backend turns
that into motor duties or wheel speeds and advances the physics. Both answer
:class:`VehicleBackend`, so what differs between flying and driving is said here, once,
and the autopilot does not branch on the kind. Pure: time is passed in.

- :class:`QuadVehicle`: the nonlinear Qball-X4 plant (:mod:`sitl.quadrotor`, 1 kHz RK4)
  with the lab's sensors and the LQR or ISMC flight controller (:mod:`sitl.flight`) at
  200 Hz.
- :class:`RoverVehicle`: the Qbot's differential drive (:mod:`sitl.robot`, exact arcs)
  under a Rotate&Run scheme at 50 Hz; going to a point uses Chapter 6's rotate–move–stop
  (nose or tail first, never turning more than 90°, Section 3.3.1), at the speed asked.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Protocol, runtime_checkable

import numpy as np

from mission.actuators import PWM_PERIOD_US, wheel_speed_to_pwm_us
from mission.vocabulary import Controller, Kind
from sitl.autopilot_types import QBALL_X4, QBOT, Airframe, Truth
from sitl.battery import quad_current_a, rover_current_a
from sitl.robot import DiffDrive
from sitl.rotate_run import RotateMoveStop, RotateRun, RotateRunConfig

ROVER_DT_S = 0.02
QUAD_DT_S = 0.005  #: sitl.flight.CONTROL_RATE_HZ = 200 (checked by a test)
ARRIVE_Z_M = 0.15  #: a quadrotor within this of its target altitude has reached it
_MOTORS_OFF = (0.0, 0.0, 0.0, 0.0)  #: motor inputs of a disarmed quadrotor
NO_PAYLOAD = (0.0, (0.0, 0.0, 0.0))  #: (kg, body FLU offset m)


@runtime_checkable
class VehicleBackend(Protocol):
    """What an autopilot asks of its vehicle, whether it flies or drives.

    ``idle``, ``land``, ``head_for`` and ``stop`` set what its controller does from the
    next ``step``; parameters reach it through ``retune``. Positions are ENU metres.
    """

    kind: Kind
    dt_s: float  #: its control tick, s
    tuning_params: tuple[str, ...]  #: the parameters ``retune`` reads

    @property
    def pose(self) -> np.ndarray | None:
        """A robot's (1, 3) pose for its Rotate&Run schemes (None: it flies)."""

    @property
    def config(self) -> RotateRunConfig | None:
        """A robot's Rotate&Run configuration (None: it flies)."""


    @property
    def pos_enu_m(self) -> np.ndarray: ...
    @property
    def vel_enu_mps(self) -> np.ndarray: ...
    @property
    def euler_flu_rad(self) -> np.ndarray: ...
    @property
    def rates_flu_rps(self) -> np.ndarray: ...
    @property
    def specific_force_flu_mps2(self) -> np.ndarray: ...
    @property
    def servo_pwm_us(self) -> tuple[int, ...]: ...
    @property
    def throttle(self) -> float: ...
    @property
    def attitude_target_flu_rad(self) -> np.ndarray | None: ...
    @property
    def on_ground(self) -> bool: ...
    @property
    def touched_down(self) -> bool: ...

    def retune(self, params: Mapping[str, float]) -> str | None:
        """Take changed parameters; a warning to say, or None."""

    def idle(self, pos_enu_m, yaw_rad: float) -> None:
        """Motors idle, wheels still."""

    def land(self, pos_enu_m, yaw_rad: float) -> None:
        """Come down below ``pos_enu_m`` (a robot stands)."""

    def head_from_here(self) -> None:
        """The next ``head_for`` starts from where the vehicle is."""

    def head_for(self, t_s: float, target_enu_m: np.ndarray, speed_mps: float, yaw_rad: float, motion=None,
                 end_speed_mps: float = 0.0) -> None:
        """One tick towards ``target_enu_m`` at ``speed_mps``, to pass it at ``end_speed_mps``."""

    def reached(self, target_enu_m: np.ndarray, radius_m: float) -> bool:
        """Whether it is at ``target_enu_m``, within ``radius_m`` horizontally."""

    def passing(self, target_enu_m: np.ndarray) -> bool:
        """Whether what it follows has got to ``target_enu_m`` (a waypoint flown through)."""

    def stop(self) -> None:
        """End any plan of its own."""

    def current_a(self, armed: bool) -> float:
        """The battery current it draws now, A."""

    def fail(self, position: int, motors: tuple[int, ...]) -> None:
        """Apply injected failures (:mod:`sitl.failures`)."""

    def pushed_to(self, x: float, y: float) -> None:
        """Moved on the floor to (x, y) by the world's contacts."""

    def step(self, t_s: float) -> None:
        """One control tick at ``t_s`` and the physics to the next."""


class QuadVehicle:
    """One Qball-X4 and its flight controller.

    ``fly``, ``land`` and ``idle`` set what the controller does from the next step on;
    ``step(t_s)`` runs one 200 Hz control update and the
    physics up to the next one. Positions are the measured frame centre (ENU, m).
    ``head_for`` flies to a target through a *carrot*, a setpoint that moves towards it at
    the speed asked and climbs at most ``MPC_Z_VEL_MAX_UP``.
    """

    kind = Kind.QUAD
    dt_s = QUAD_DT_S
    tuning_params: tuple[str, ...] = (
                     "FLT_LAW", "ISMC_RHO", "ISMC_DELTA", "LQR_OUT_Q_POS", "LQR_OUT_Q_VEL", "LQR_OUT_R",
                     "LQR_IN_Q_ANG", "LQR_IN_R", "ALT_POLE", "YAW_POLE", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN",
                     "MPC_TILTMAX_AIR", "MPC_LAND_SPEED", "MPC_LAND_ALT1", "MPC_THR_MIN", "MPC_THR_MAX",
                     "MPC_ACC_HOR", "MPC_ACC_UP_MAX")
    pose = None
    config = None

    @classmethod
    def from_params(cls, pos_enu_m, heading_rad: float, params: Mapping[str, float], seed: int = 0,
                    payload: tuple[float, tuple[float, float, float]] = NO_PAYLOAD,
                    airframe: Airframe = QBALL_X4) -> QuadVehicle:
        """One ``airframe`` set up from the autopilot's parameters (``FLT_LAW``, the ISMC and
        LQR tuning, the limits), carrying ``payload`` (kg, body FLU offset in m)."""
        vehicle = cls(pos_enu_m, heading_rad, _law(params), _tuning(params), seed, payload, airframe)
        vehicle._take_gains(params)
        return vehicle

    def __init__(self, pos_enu_m=(0.0, 0.0, 0.0), heading_rad: float = 0.0, law: Controller = Controller.ISMC,
                 tuning=None, seed: int = 0, payload: tuple[float, tuple[float, float, float]] = NO_PAYLOAD,
                 airframe: Airframe = QBALL_X4) -> None:
        # Imported here so that a robot's process never loads numba and python-control
        # (≈ 150 MB); ``tuning`` is a sitl.flight.Tuning (None: the defaults).
        from sitl.flight import ATTITUDE, FLY, IDLE, LAND, FlightController, Setpoint, Tuning
        from sitl.quadrotor import DUTY_MIN, INPUT_MAX, PHYSICS_DT_S, Payload, Quadrotors
        from sitl.quadrotor_sensors import LAB_NOISE, Sensors

        self.airframe = airframe
        body = airframe.flight_envelope.body
        self._setpoint_type, self._duty_min, self._input_max = Setpoint, DUTY_MIN, INPUT_MAX
        self._modes = (FLY, LAND, IDLE, ATTITUDE)
        ox, oy, oz = (float(v) for v in payload[1])
        self.plant = Quadrotors(1, body, payload=Payload(float(payload[0]), (ox, oy, oz)),
                                pos_enu_m=np.asarray(pos_enu_m, float), yaw_rad=heading_rad)
        self.sensors = Sensors(1, LAB_NOISE, seed=seed)
        self._lab_noise = LAB_NOISE
        self._lost_xy: tuple[float, float] | None = None  #: where the estimate froze when the fix was lost
        self.flight = FlightController(1, law, body, tuning=Tuning() if tuning is None else tuning)
        self.meas = self.sensors.measure(0.0, self.plant)
        self.duty = np.full((1, 4), DUTY_MIN)
        self._substeps = round(self.dt_s / PHYSICS_DT_S)
        self.setpoint = Setpoint(np.asarray(pos_enu_m, float), heading_rad, IDLE)
        self.carrot = np.asarray(pos_enu_m, float).copy()  #: where ``head_for`` has the controller fly now
        self.climb_mps = self.descent_mps = 1.0  #: ``MPC_Z_VEL_MAX_UP`` and ``_DN``, set by ``retune``
        self.accel_mps2 = self.vertical_accel_mps2 = 0.0  #: ``MPC_ACC_HOR``, ``MPC_ACC_UP_MAX`` (0: none)

    def retune(self, params: Mapping[str, float]) -> str | None:
        """Take the flight parameters of ``params``; a warning to say if one must wait."""
        flight = self.flight
        self._take_gains(params)
        warning = None
        if _law(params) != flight.law:
            if self.on_ground:
                flight.law = _law(params)
            else:
                warning = "FLT_LAW changes once landed"
        flight.retune(_tuning(params))
        return warning

    def _take_gains(self, params: Mapping[str, float]) -> None:
        """The ISMC's ρ and δ (6.7) and the limits, which need no redesign."""
        from sitl.flight import Limits

        self.flight.rho, self.flight.delta = params["ISMC_RHO"], params["ISMC_DELTA"]
        self.climb_mps, self.descent_mps = params["MPC_Z_VEL_MAX_UP"], params["MPC_Z_VEL_MAX_DN"]
        self.accel_mps2, self.vertical_accel_mps2 = params["MPC_ACC_HOR"], params["MPC_ACC_UP_MAX"]
        self.flight.limits = Limits(math.radians(params["MPC_TILTMAX_AIR"]), self.climb_mps, self.descent_mps,
                                    params["MPC_LAND_SPEED"], params["MPC_LAND_ALT1"], params["MPC_THR_MIN"],
                                    params["MPC_THR_MAX"], self.airframe.flight_envelope.attitude_first)

    def head_from_here(self) -> None:
        """The next ``head_for`` starts its carrot where the vehicle is (on the floor if it sits there)."""
        self.carrot = np.array(self.pos_enu_m, float)
        if self.on_ground:
            self.carrot[2] = 0.0

    def head_for(self, t_s: float, target_enu_m: np.ndarray, speed_mps: float, yaw_rad: float, motion=None,
                 end_speed_mps: float = 0.0) -> None:
        """Move the carrot one tick towards ``target_enu_m`` and fly to it; braking
        (``MPC_ACC_HOR``) to reach it at ``end_speed_mps`` (a mission's waypoint flown through)."""
        # floats, not numpy: three numbers at 200 Hz
        (cx, cy, cz), (tx, ty, tz) = self.carrot.tolist(), target_enu_m.tolist()
        dx, dy, dz = tx - cx, ty - cy, tz - cz
        flat = math.hypot(dx, dy)
        reach = _braking(speed_mps, flat, self.accel_mps2, end_speed_mps) * self.dt_s
        if flat > reach:
            dx, dy = dx * reach / flat, dy * reach / flat
        rise = _braking(self.climb_mps if dz > 0.0 else self.descent_mps, abs(dz), self.vertical_accel_mps2) * self.dt_s
        self.carrot = np.array([cx + dx, cy + dy, cz + min(max(dz, -rise), rise)])
        self.fly(self.carrot, yaw_rad, motion)

    def reached(self, target_enu_m: np.ndarray, radius_m: float) -> bool:
        """Within ``radius_m`` horizontally and :data:`ARRIVE_Z_M` vertically, the carrot there."""
        pos = np.asarray(self.pos_enu_m, float)
        flat = np.linalg.norm(pos[:2] - target_enu_m[:2]) <= radius_m
        carrot_there = np.allclose(self.carrot, target_enu_m, atol=1e-6)
        return bool(flat and carrot_there and abs(pos[2] - target_enu_m[2]) <= ARRIVE_Z_M)

    def passing(self, target_enu_m: np.ndarray) -> bool:
        """The carrot is at ``target_enu_m``: a waypoint flown through is passed there, the
        vehicle a little behind it on its way to the next."""
        return bool(np.allclose(self.carrot, target_enu_m, atol=1e-6))

    def stop(self) -> None:
        """Nothing to end: a quadrotor has no plan of its own, its setpoint is set every tick."""

    def current_a(self, armed: bool) -> float:
        """The battery current, A (:func:`sitl.battery.quad_current_a`)."""
        return quad_current_a(self.motor_inputs if armed else _MOTORS_OFF)

    def fly(self, pos_enu_m, yaw_rad: float, motion=None) -> None:
        """Fly to ``pos_enu_m`` (m) facing ``yaw_rad``; a setpoint that moves gives its
        ``motion``, (velocity m/s, acceleration m/s² in ENU, yaw rate rad/s), and is
        tracked without lag."""
        if motion is None:  # the common case, kept cheap: the controller skips unused fields
            self.setpoint = self._setpoint_type(np.asarray(pos_enu_m, float), float(yaw_rad), self._modes[0])
            return
        velocity, acceleration, yaw_rate = motion
        self.setpoint = self._setpoint_type(np.asarray(pos_enu_m, float), float(yaw_rad), self._modes[0],
                                            velocity=velocity, acceleration=acceleration, yaw_rate=yaw_rate)

    def land(self, pos_enu_m, yaw_rad: float) -> None:
        """Land below ``pos_enu_m`` facing ``yaw_rad``; the motors idle once down."""
        self.setpoint = self._setpoint_type(np.asarray(pos_enu_m, float), float(yaw_rad), self._modes[1])

    def idle(self, pos_enu_m, yaw_rad: float) -> None:
        """Motors at 5 % duty (disarmed, or sitting on the floor)."""
        self.setpoint = self._setpoint_type(np.asarray(pos_enu_m, float), float(yaw_rad), self._modes[2])

    def attitude(self, roll_rad: float, pitch_rad: float, yaw_rad: float, thrust: float) -> None:
        """Hold roll and pitch (FLU, rad) and ``yaw_rad`` with the collective ``thrust`` (a
        fraction 0–1 of the motors' range): no position or altitude loop."""
        self.setpoint = self._setpoint_type(self.setpoint.pos_enu_m, float(yaw_rad), self._modes[3],
                                            (float(roll_rad), float(pitch_rad), float(thrust)))

    def pushed_to(self, x: float, y: float) -> None:
        """Its frame moved on the floor to (x, y) by a robot it met (the world's contacts)."""
        self.plant.x[0, 0], self.plant.x[0, 1] = x, y

    def fail(self, position: int, motors: tuple[int, ...]) -> None:
        """Apply injected failures (:mod:`sitl.failures`): the position fix (OK, OFF,
        GARBAGE) and each motor (OK, OFF, WRONG), from the next step on."""
        from sitl.failures import GARBAGE, OFF, POSITION_NOISE_M, WEAK_MOTOR_INPUT, WRONG

        noise = self._lab_noise
        if position == GARBAGE:
            noise = type(noise)(POSITION_NOISE_M, noise.angle_rad, noise.rate_rps)
        if noise != self.sensors.noise:
            self.sensors.set_noise(noise)
        if position != OFF:
            self._lost_xy = None
        elif self._lost_xy is None:
            self._lost_xy = (float(self.meas.pos_enu_m[0, 0]), float(self.meas.pos_enu_m[0, 1]))
        bias = {OFF: -self._input_max, WRONG: WEAK_MOTOR_INPUT}
        self.plant.set_input_bias([bias.get(m, 0.0) for m in motors])

    def step(self, t_s: float) -> None:
        """One control update at ``t_s`` and the physics to ``t_s + dt_s``."""
        self.meas = self.sensors.measure(t_s, self.plant)
        if self._lost_xy is not None:  # no fix: the estimate stays where it was, not moving
            self.meas.pos_enu_m[0, :2] = self._lost_xy
            self.meas.vel_enu_mps[0, :2] = 0.0
        self.duty = self.flight.update(t_s, self.meas, self.setpoint)
        self.plant.step(t_s, self.duty, substeps=self._substeps)

    @property
    def pos_enu_m(self) -> np.ndarray:
        """Measured position (3,), m."""
        return self.meas.pos_enu_m[0]

    @property
    def vel_enu_mps(self) -> np.ndarray:
        """Estimated velocity (3,), m/s."""
        return self.meas.vel_enu_mps[0]

    @property
    def euler_flu_rad(self) -> np.ndarray:
        """Roll, pitch, yaw (3,), rad (yaw from +x, anticlockwise)."""
        return self.meas.euler_rad[0]

    @property
    def rates_flu_rps(self) -> np.ndarray:
        """Gyroscope p, q, r (3,), rad/s."""
        return self.meas.rates_rps[0]

    @property
    def on_ground(self) -> bool:
        """Resting on the floor."""
        return bool(self.plant.landed[0])

    @property
    def truth(self) -> Truth:
        """The plant's state without the sensors: the frame centre, the centre of mass's
        velocity, the attitude and body rates."""
        from sitl.quadrotor import EULER, POS, RATES, VEL

        x = self.plant.x[0]
        return Truth(np.array(self.plant.frame_centre(*x[POS], *x[EULER]), float), np.array(x[VEL], float),
                     np.array(x[EULER], float), np.array(x[RATES], float))

    @property
    def specific_force_flu_mps2(self) -> np.ndarray:
        """What an accelerometer reads (3,), body FLU, m/s²: the floor's push g when resting,
        else the rotors' thrust K_m Σ v_i over the mass (5.10), along the body's z."""
        if self.on_ground:
            return np.array([0.0, 0.0, 9.80665])
        thrust = self.plant.params.thrust_gain_n * float(self.plant.x[0, 12:16].sum())
        return np.array([0.0, 0.0, thrust / float(self.plant.mass.mass_kg[0])])

    @property
    def touched_down(self) -> bool:
        """A LAND command has put it down (its motors idle)."""
        return bool(self.flight.state.landed)

    @property
    def motor_inputs(self) -> list[float]:
        """u_i = duty − 0.05 ∈ [0, 0.05] of (5.12), (4,): what the battery model loads."""
        return [min(max(d - self._duty_min, 0.0), self._input_max) for d in self.duty[0].tolist()]  # floats: 200 Hz

    @property
    def servo_pwm_us(self) -> tuple[int, ...]:
        """The four motors' PWM pulse widths, µs (1000–2000)."""
        return tuple(int(round(d * PWM_PERIOD_US)) for d in self.duty[0])

    @property
    def throttle(self) -> float:
        """Mean motor input over its range, 0..1."""
        return sum(self.motor_inputs) / (4 * self._input_max)

    @property
    def attitude_target_flu_rad(self) -> np.ndarray:
        """Roll, pitch and yaw the attitude loop was last asked for (3,), rad: φ_d, θ_d from
        the position loops (Fig. 5.2) or an ATTITUDE setpoint, and the setpoint's yaw."""
        theta_d, phi_d = (float(np.ravel(r)[0]) for r in self.flight.state.attitude_ref)
        return np.array([phi_d, theta_d, float(np.ravel(self.setpoint.yaw_rad)[0])])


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
        if self._goal is None and isinstance(self.scheme, RotateMoveStop) and self.scheme.done.all():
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

    def current_a(self, armed: bool) -> float:
        """The battery current, A (:func:`sitl.battery.rover_current_a`)."""
        return rover_current_a(self.wheel_abs_mps)

    def step(self, t_s: float) -> None:
        """The scheme's wheel speeds at ``t_s`` and the arc they drive over one tick (nothing
        to compute for a robot standing still with no plan: the common case, kept cheap)."""
        if self.scheme.done.all() and not self.moving:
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
        are full speed back and forth (:func:`mission.actuators.wheel_speed_to_pwm_us`)."""
        pulses = np.atleast_1d(wheel_speed_to_pwm_us([float(w[0]) for w in self.wheel_speeds]))
        return tuple(int(round(float(w))) for w in pulses)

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
    def moving(self) -> bool:
        """Whether either wheel turns."""
        return any(abs(float(w[0])) > 1e-9 for w in self.wheel_speeds)

    @property
    def wheel_abs_mps(self) -> float:
        """|v_l| + |v_r|, m/s: what the battery model loads."""
        return sum(abs(float(w[0])) for w in self.wheel_speeds)

    @property
    def throttle(self) -> float:
        """Mean wheel speed over its limit, 0..1."""
        return self.wheel_abs_mps / (2.0 * self.drive.robot.max_wheel_speed_mps)

    @property
    def attitude_target_flu_rad(self) -> None:
        """A robot has no attitude loop."""
        return None


#: the backend for each kind of vehicle
BACKENDS: dict[Kind, type[QuadVehicle] | type[RoverVehicle]] = {Kind.QUAD: QuadVehicle, Kind.ROVER: RoverVehicle}


def _braking(speed_mps: float, distance_m: float, accel_mps2: float, end_speed_mps: float = 0.0) -> float:
    """How fast a carrot ``distance_m`` from its target moves so that it could be down to
    ``end_speed_mps`` there at ``accel_mps2`` (0: at ``speed_mps`` to the end)."""
    if accel_mps2 <= 0.0:
        return speed_mps
    return min(speed_mps, math.sqrt(end_speed_mps * end_speed_mps + 2.0 * accel_mps2 * distance_m))


def _law(params: Mapping[str, float]) -> Controller:
    """The attitude law ``FLT_LAW`` names."""
    return Controller.ISMC if params["FLT_LAW"] == 1 else Controller.LQR


def _tuning(params: Mapping[str, float]):
    """The flight controller's :class:`sitl.flight.Tuning` from the LQR and pole parameters."""
    from sitl.flight import Tuning

    return Tuning(*(params[name] for name in ("LQR_OUT_Q_POS", "LQR_OUT_Q_VEL", "LQR_OUT_R", "LQR_IN_Q_ANG",
                                              "LQR_IN_R", "ALT_POLE", "YAW_POLE")))


def _rotate_run_config(params: Mapping[str, float]) -> RotateRunConfig:
    """A robot's Rotate&Run configuration from ``RR_ROT_SPEED`` (v̄) and ``RR_HEAD_TOL`` (ε, degrees)."""
    return RotateRunConfig(rotate_speed_mps=params["RR_ROT_SPEED"],
                           heading_tol_rad=math.radians(params["RR_HEAD_TOL"]), control_period_s=ROVER_DT_S)


def distance_m(a, b) -> float:
    """Euclidean distance of two points, m."""
    return float(math.dist(tuple(a), tuple(b)))
