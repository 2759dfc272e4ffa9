"""A quadrotor's vehicle backend: the nonlinear Qball-X4 plant (:mod:`sitl.quadrotor`,
1 kHz RK4) with the lab's sensors and the LQR or ISMC flight controller
(:mod:`sitl.flight`) at 200 Hz, answering :class:`sitl.vehicle.VehicleBackend`."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from mission.maths.linear_agents import G_MPS2
from mission.vocabulary import Controller, Kind
from mission.wire.actuators import PWM_PERIOD_US
from sitl.autopilot_types import NO_PAYLOAD, QBALL_X4, Airframe, Truth
from sitl.battery import Battery, quad_current_a, thrust_sag

QUAD_DT_S = 0.005  #: sitl.flight.CONTROL_RATE_HZ = 200 (checked by a test)
#: control ticks between updates of the motors' thrust from the pack (0.1 s: the sag moves
#: about 0.006 % of thrust in that time, and a thrust gain set at 200 Hz would cost a third of a step)
SAG_EVERY_TICKS = 20
HOVER_THRUST_TAU_S = 2.0  #: time constant of the hover thrust estimate's low-pass
ARRIVE_Z_M = 0.15  #: a quadrotor within this of its target altitude has reached it
_IDLE_CURRENT_A = quad_current_a((0.0, 0.0, 0.0, 0.0))  #: what a disarmed quadrotor draws: its avionics


class QuadVehicle:
    """One Qball-X4 and its flight controller.

    ``fly``, ``land`` and ``idle`` set what the controller does from the next step on;
    ``step(t_s)`` runs one 200 Hz control update and the
    physics up to the next one. Positions are the measured frame centre (ENU, m).
    ``head_for`` flies to a target through a *carrot*, a setpoint that moves towards it at
    the speed asked and climbs at most ``MPC_Z_VEL_MAX_UP``. ``draw`` takes the motors'
    current from the pack, and their thrust follows its voltage (:func:`sitl.battery.thrust_sag`).

    The flight test (:mod:`sitl.waypoint_trial`) flies this same vehicle on its own
    ``sensors`` (the lab's capture), ``flight`` controller and ``motor_gains`` (each motor's
    thrust gain about K_m, before the sag); a vehicle process takes the defaults.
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
                 airframe: Airframe = QBALL_X4, *, sensors=None, flight=None,
                 motor_gains=(1.0, 1.0, 1.0, 1.0)) -> None:
        # Imported here so that a robot's process never loads numba and python-control
        # (≈ 150 MB); ``tuning`` is a sitl.flight_gains.Tuning (None: the defaults).
        from sitl.flight import ATTITUDE, FLY, IDLE, LAND, FlightController, Setpoint
        from sitl.flight_gains import Tuning
        from sitl.quadrotor import DUTY_MIN, INPUT_MAX, PHYSICS_DT_S, Payload, Quadrotors, hover_duty
        from sitl.quadrotor_sensors import LAB_NOISE, Measurement, Sensors

        self.airframe = airframe
        body = airframe.flight_envelope.body
        self._setpoint_type, self._duty_min, self._input_max = Setpoint, DUTY_MIN, INPUT_MAX
        self._measurement = Measurement
        self._modes = (FLY, LAND, IDLE, ATTITUDE)
        ox, oy, oz = (float(v) for v in payload[1])
        self.motor_gains = np.array(motor_gains, float).reshape(4)
        self.plant = Quadrotors(1, body, payload=Payload(float(payload[0]), (ox, oy, oz)),
                                pos_enu_m=np.asarray(pos_enu_m, float), yaw_rad=heading_rad,
                                thrust_gain=self.motor_gains)
        self._sag_in = 0  #: draws until the thrust next follows the pack
        #: the collective thrust fraction that hovers, as flown (:attr:`hover_thrust`)
        self.hover_thrust = (hover_duty(body.mass_kg, body) - DUTY_MIN) / INPUT_MAX
        self._hover_keep = math.exp(-SAG_EVERY_TICKS * self.dt_s / HOVER_THRUST_TAU_S)
        self._last_vz: float | None = None  #: the vertical velocity at the estimate's last sample
        self.sensors = Sensors(1, LAB_NOISE, seed=seed) if sensors is None else sensors
        self._lab_noise = LAB_NOISE
        self._lost_xy: tuple[float, float] | None = None  #: where the estimate froze when the fix was lost
        if flight is None:
            flight = FlightController(1, law, body, tuning=Tuning() if tuning is None else tuning)
        self.flight = flight
        self._meas: Measurement | None = None
        self._meas_rows: tuple[np.ndarray, int, float] | None = None  #: stepped together: :attr:`meas`'s rows
        self.meas = self.sensors.measure(0.0, self.plant)
        self.duty = np.full((1, 4), DUTY_MIN)
        self._substeps = round(self.dt_s / PHYSICS_DT_S)
        self.setpoint = Setpoint(np.asarray(pos_enu_m, float), heading_rad, IDLE)
        self.carrot = np.asarray(pos_enu_m, float).copy()  #: where ``head_for`` has the controller fly now
        self.climb_mps = self.descent_mps = 1.0  #: ``MPC_Z_VEL_MAX_UP`` and ``_DN``, set by ``retune``
        self.accel_mps2 = self.vertical_accel_mps2 = 0.0  #: ``MPC_ACC_HOR``, ``MPC_ACC_UP_MAX`` (0: none)
        self._together: _Together | None = None  #: the quadrotors it was last stepped with (:func:`step_each`)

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
        from sitl.flight_gains import Limits

        self.flight.rho, self.flight.delta = params["ISMC_RHO"], params["ISMC_DELTA"]
        self.climb_mps, self.descent_mps = params["MPC_Z_VEL_MAX_UP"], params["MPC_Z_VEL_MAX_DN"]
        self.accel_mps2, self.vertical_accel_mps2 = params["MPC_ACC_HOR"], params["MPC_ACC_UP_MAX"]
        self.flight.limits = Limits(math.radians(params["MPC_TILTMAX_AIR"]), self.climb_mps, self.descent_mps,
                                    params["MPC_LAND_SPEED"], params["MPC_LAND_ALT1"], params["MPC_THR_MIN"],
                                    params["MPC_THR_MAX"], self.airframe.flight_envelope.attitude_first,
                                    self.airframe.flight_envelope.tilt_in_norm)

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

    def draw(self, battery: Battery, dt_s: float, armed: bool) -> None:
        """Draw the motors' current (:func:`sitl.battery.quad_current_a`) from ``battery`` for
        ``dt_s``; every :data:`SAG_EVERY_TICKS` draws (the first at once) the motors' thrust
        gains become ``motor_gains`` × :func:`sitl.battery.thrust_sag` of the pack, and the
        hover thrust estimate takes the collective flown (:meth:`_learn_hover_thrust`)."""
        battery.step(dt_s, quad_current_a(self.motor_inputs) if armed else _IDLE_CURRENT_A)
        self._sag_in -= 1
        if self._sag_in <= 0:
            self._sag_in = SAG_EVERY_TICKS
            self.plant.set_thrust_gain(self.motor_gains * thrust_sag(battery))
            if self.setpoint.mode == self._modes[0] and not self.on_ground:
                self._learn_hover_thrust()
            else:
                self._last_vz = None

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
        sp, idle = self.setpoint, self._modes[2]
        if sp.mode is idle and sp.pos_enu_m is pos_enu_m and sp.yaw_rad is yaw_rad:
            return  # (asked the same as at the last tick, by the same objects: a disarmed vehicle's every tick)
        self.setpoint = self._setpoint_type(np.asarray(pos_enu_m, float), float(yaw_rad), idle)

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
        """One control update at ``t_s`` and the physics to ``t_s + dt_s`` (several
        vehicles' at once: :func:`step_each`)."""
        self._measured(self.sensors.measure(t_s, self.plant))
        self.duty = self.flight.update(t_s, self.meas, self.setpoint)
        self.plant.step(t_s, self.duty, substeps=self._substeps)

    def _measured(self, meas) -> None:
        """Take ``meas`` as the estimate (held where it was, not moving, with no position fix)."""
        self.meas = meas
        if self._lost_xy is not None:
            meas.pos_enu_m[0, :2] = self._lost_xy
            meas.vel_enu_mps[0, :2] = 0.0

    @property
    def meas(self):
        """The last :class:`sitl.quadrotor_sensors.Measurement` (stepped together: made from
        the group's rows when first asked, which a disarmed vehicle's tick never does)."""
        meas = self._meas
        if meas is None:
            assert self._meas_rows is not None
            rows, row, t_s = self._meas_rows
            meas = self._meas = self._measurement(t_s, *(rows[j, row:row + 1] for j in range(4)))
        return meas

    @meas.setter
    def meas(self, meas) -> None:
        self._meas, self._meas_rows = meas, None

    def _learn_hover_thrust(self) -> None:
        """PX4's hover thrust estimate, as a low-pass (:data:`HOVER_THRUST_TAU_S`, sampled every
        0.1 s) of the collective thrust the altitude loop flies (tilt taken out) while it flies
        to a point: what hovering takes on this pack with this payload, which an acceleration
        setpoint's thrust is scaled by (:mod:`sitl.modes.offboard`). As PX4's, each sample is
        taken back to zero vertical acceleration, × g / (g + a_z), a_z from the velocity
        estimate since the last sample, so a climb's start or a stop is not mistaken for hover."""
        roll, pitch = (float(a) for a in self.meas.euler_rad[0, :2])
        flown = sum(self.motor_inputs) / (4.0 * self._input_max) * math.cos(roll) * math.cos(pitch)
        vz = float(self.meas.vel_enu_mps[0, 2])
        if self._last_vz is not None:
            a_z = (vz - self._last_vz) / (SAG_EVERY_TICKS * self.dt_s)
            flown *= G_MPS2 / max(G_MPS2 + a_z, 0.5 * G_MPS2)
            self.hover_thrust = flown + (self.hover_thrust - flown) * self._hover_keep
        self._last_vz = vz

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

        x = self.plant.x[0].tolist()  # (floats: the frame centre's trigonometry is of scalars)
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
        return bool(self.flight.landed)

    @property
    def motor_inputs(self) -> list[float]:
        """u_i = duty − 0.05 ∈ [0, 0.05] of (5.12), (4,): what the battery model loads."""
        return [min(max(d - self._duty_min, 0.0), self._input_max) for d in self.duty[0].tolist()]  # floats: 200 Hz

    @property
    def servo_pwm_us(self) -> tuple[int, ...]:
        """The four motors' PWM pulse widths, µs (1000–2000)."""
        return tuple(int(round(d * PWM_PERIOD_US)) for d in self.duty[0].tolist())

    @property
    def throttle(self) -> float:
        """Mean motor input over its range, 0..1."""
        return sum(self.motor_inputs) / (4 * self._input_max)

    @property
    def attitude_target_flu_rad(self) -> np.ndarray:
        """Roll, pitch and yaw the attitude loop was last asked for (3,), rad: φ_d, θ_d from
        the position loops (Fig. 5.2) or an ATTITUDE setpoint, and the setpoint's yaw."""
        theta_d, phi_d = self.flight.attitude_ref
        yaw = self.setpoint.yaw_rad
        return np.array([phi_d, theta_d, yaw if type(yaw) is float else float(np.ravel(yaw)[0])])

def step_each(t_s: float, vehicles: Sequence[QuadVehicle]) -> None:
    """``vehicle.step(t_s)`` of each of ``vehicles``, the same numbers, with the sensors',
    flight controllers' and plants' kernels run once for each group of them that can share
    them (one airframe, one tuning, alike filters: the components' ``batch_key``): a host's
    quadrotors in a world's lockstep, whose steps one at a time are mostly the Python around
    the kernels. A group keeps its rows (:class:`_Together`) from tick to tick while it stays
    the same; the others step alone."""
    groups: dict[tuple, list[QuadVehicle]] = {}
    last: tuple | None = None  # the key of the last vehicle's group, ``group``
    group: list[QuadVehicle] = []
    for v in vehicles:
        key = (v.sensors.batch_key(t_s), v.flight.batch_key(t_s), v.plant.batch_key(), v._substeps)
        if key == last:  # (the common case, a host's quadrotors one after another in one group)
            group.append(v)
        elif None in key:
            v.step(t_s)
        else:
            group, last = groups.setdefault(key, []), key
            group.append(v)
    for group in groups.values():
        if len(group) == 1:
            group[0].step(t_s)
            continue
        together = group[0]._together
        if together is None or together.vehicles != group or not together.intact():
            together = _Together(group)
        together.step(t_s)


class _Together:
    """Quadrotors stepped together (:func:`step_each`): their sensors', controllers' and
    plants' states as rows of arrays (:class:`sitl.quadrotor_sensors.SensorRows`,
    :class:`sitl.flight_rows.FlightRows`, :class:`sitl.quadrotor.PlantRows`), one kernel call
    each a tick."""

    def __init__(self, vehicles: list[QuadVehicle]) -> None:
        from sitl.flight_rows import FlightRows
        from sitl.quadrotor import PlantRows
        from sitl.quadrotor_sensors import SensorRows

        self.vehicles = vehicles
        self.sensors = SensorRows([v.sensors for v in vehicles])
        self.flight = FlightRows([v.flight for v in vehicles])
        self.plants = PlantRows([v.plant for v in vehicles])
        self.com = np.concatenate([v.plant.mass.com_m for v in vehicles])
        for v in vehicles:
            v._together = self

    def intact(self) -> bool:
        """No vehicle's state has left its rows (stepped alone, or set) since the last step.
        (A sensor's filter leaves its rows only for another group's, whose plant rows its
        plant then takes too: the plants' check covers the sensors.)"""
        return self.plants.intact() and self.flight.intact()

    def step(self, t_s: float) -> None:
        """Every vehicle's :meth:`QuadVehicle.step`."""
        meas = self.sensors.measure(t_s, self.plants.x, self.com)
        for row, v in enumerate(self.vehicles):  # (each vehicle's Measurement made when it is asked for)
            v._meas, v._meas_rows = None, (meas, row, t_s)
            if v._lost_xy is not None:
                v._measured(v.meas)
        duty = self.flight.update(t_s, meas, [v.setpoint for v in self.vehicles])
        for row, v in enumerate(self.vehicles):
            v.duty = duty[row:row + 1]
        self.plants.step(t_s, duty, substeps=self.vehicles[0]._substeps)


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
    """The flight controller's :class:`sitl.flight_gains.Tuning` from the LQR and pole parameters."""
    from sitl.flight_gains import Tuning

    return Tuning(*(params[name] for name in ("LQR_OUT_Q_POS", "LQR_OUT_Q_VEL", "LQR_OUT_R", "LQR_IN_Q_ANG",
                                              "LQR_IN_R", "ALT_POLE", "YAW_POLE")))
