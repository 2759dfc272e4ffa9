"""The vocabulary between the autopilot and its MAVLink face: commands, results, the
telemetry snapshot and the events the face turns into messages (the modes are
:mod:`mission.wire.modes`, which the ground station reads too); and between the autopilot and
its consensus side (:mod:`sitl.consensus`): what that side reads of the vehicle
(:class:`Onboard`) and what it asks of it (:data:`Drive`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np

from mission.dialect import concord as mavlink
from mission.maths.linear_agents import QballX4
from mission.vocabulary import AirframeName, Kind
from mission.wire.modes import Mode
from sitl.battery import BatteryState

if TYPE_CHECKING:
    from sitl.rotate_run import RotateRun, RotateRunConfig


class Action(StrEnum):
    """What the autopilot has its vehicle's controller do, from the next step on."""

    IDLE = "idle"  #: motors idle, wheels still
    FLY = "fly"  #: to a target (the carrot), at a speed
    LAND = "land"  #: down where it is (a quadrotor)
    ATTITUDE = "attitude"  #: an attitude and thrust held directly (offboard attitude, rates, acceleration)
    SCHEME = "scheme"  #: a robot's wheels are a consensus mission's Rotate&Run scheme's


@dataclass(frozen=True)
class Envelope:
    """A quadrotor airframe's rigid body and PX4's limits for it: each field is the
    default of the parameter named, and where marked also its most."""

    body: QballX4  #: mass, inertia, motors (the plant and the controller's design model)
    cruise_mps: float  #: MPC_XY_CRUISE
    tilt_deg: float  #: MPC_TILTMAX_AIR (most)
    climb_mps: float  #: MPC_Z_VEL_MAX_UP (most)
    descent_mps: float  #: MPC_Z_VEL_MAX_DN (most)
    land_speed_mps: float  #: MPC_LAND_SPEED (most: the descent rate)
    land_slow_m: float  #: MPC_LAND_ALT1: a landing slows to MPC_LAND_SPEED below it
    accel_mps2: float  #: MPC_ACC_HOR: a move brakes to its target at this (0: it does not)
    vertical_accel_mps2: float  #: MPC_ACC_UP_MAX: a climb or descent brakes at this (0: it does not)
    thrust_min: float  #: MPC_THR_MIN, a fraction of the motors' range
    thrust_max: float  #: MPC_THR_MAX (most)
    attitude_first: bool  #: its mixer serves the tilt before the thrust (sitl.flight_gains.Limits)
    tilt_in_norm: bool  #: its tilt is limited in whichever direction, not θ_d and φ_d each (sitl.flight_gains.Limits)
    takeoff_alt_m: float  #: MIS_TAKEOFF_ALT
    return_alt_m: float  #: RTL_RETURN_ALT


@dataclass(frozen=True)
class Airframe:
    """What the autopilot does differently for each airframe, said once (:data:`AIRFRAMES`),
    instead of a branch on the kind or the name at every use."""

    kind: Kind
    name: AirframeName  #: ``--airframe``'s word for it
    cruise_param: str  #: the parameter that sets its cruise speed
    max_speed_mps: float  #: the fastest any command may ask of it (a quadrotor's MPC_XY_VEL_MAX)
    come_down: Mode  #: the mode a failsafe that ends flying puts it in
    failsafe_modes: tuple[Mode, ...]  #: the modes it may still be put in then
    envelope: Envelope | None = None  #: a quadrotor's body and limits (None: it drives)

    @property
    def flies(self) -> bool:
        """It leaves the floor: takes off, lands, hovers."""
        return self.envelope is not None

    @property
    def flight_envelope(self) -> Envelope:
        """A quadrotor's body and limits (ValueError for one that drives)."""
        if self.envelope is None:
            raise ValueError(f"a {self.name} does not fly")
        return self.envelope


#: Quanser's Qball-X4 (the thesis's, and the default quadrotor): an indoor arena vehicle,
#: 1 m/s cruise and 0.3 m/s climb as flown in the lab, each move at full speed to its end.
QBALL_X4 = Airframe(Kind.QUAD, AirframeName.QBALL_X4, "MPC_XY_CRUISE", 2.0, Mode.LAND, (Mode.LAND,), Envelope(
    QballX4(), cruise_mps=1.0, tilt_deg=math.degrees(0.3), climb_mps=0.3, descent_mps=0.3, land_speed_mps=0.3,
    land_slow_m=0.0, accel_mps2=0.0, vertical_accel_mps2=0.0, thrust_min=0.0, thrust_max=1.0, attitude_first=True,
    tilt_in_norm=False, takeoff_alt_m=1.0, return_alt_m=1.0))
#: Holybro's X500, PX4's default simulated quadrotor, with PX4's defaults for it: 2 kg on a
#: 0.5 m frame, 5 m/s cruise, 12 m/s at most, 45° of tilt, 3 m/s up and 1.5 m/s down, landing at
#: 0.7 m/s below 10 m, braking to a target at 3 m/s² (4 vertically). Its motors give 8.5 N
#: each (a thrust-to-weight of 1.7) through a lag of
#: 40 ms, slower than the real motor's 12.5 ms so that the Qball-X4's 60 rad/s estimate of the
#: actuator state p̂ (sitl.flight) still sees it; its yaw torque is 1.6 % of its thrust; air
#: drag is PX4's SIH's, 1 N per m/s (so a steady tilt flies at a steady speed). It
#: returns at 30 m, PX4's RTL_DESCEND_ALT: Concord's return has one altitude and no cone. Its
#: collective thrust stays within 12 % (PX4's MPC_THR_MIN) and 90 % of the motors' range, and
#: its tilt is limited in norm, as PX4's is (the Qball-X4's θ_d and φ_d each). Both mixers
#: serve the tilt before the thrust, as PX4's desaturates for attitude.
X500 = Airframe(Kind.QUAD, AirframeName.X500, "MPC_XY_CRUISE", 12.0, Mode.LAND, (Mode.LAND,), Envelope(
    QballX4(mass_kg=2.0, arm_m=0.25, ixx_kgm2=0.0217, iyy_kgm2=0.0217, izz_kgm2=0.040, thrust_gain_n=170.0,
            yaw_gain_nm=2.7, actuator_bandwidth_rps=25.0, cage_diameter_m=0.85, linear_drag_kg_per_s=1.0),
    cruise_mps=5.0, tilt_deg=45.0, climb_mps=3.0, descent_mps=1.5, land_speed_mps=0.7, land_slow_m=10.0,
    accel_mps2=3.0, vertical_accel_mps2=4.0, thrust_min=0.12, thrust_max=0.9, attitude_first=True, tilt_in_norm=True,
    takeoff_alt_m=2.5,
    return_alt_m=30.0))
#: Quanser's Qbot (the only ground robot).
QBOT = Airframe(Kind.ROVER, AirframeName.QBOT, "GND_SPEED_TRIM", 0.5, Mode.HOLD, (Mode.LAND, Mode.HOLD))

AIRFRAMES: dict[str, Airframe] = {a.name: a for a in (QBALL_X4, X500, QBOT)}  #: by ``--airframe`` name
DEFAULT_AIRFRAME = {Kind.QUAD: QBALL_X4, Kind.ROVER: QBOT}  #: what a kind flies without ``--airframe``
NO_PAYLOAD = (0.0, (0.0, 0.0, 0.0))  #: a vehicle backend's payload (kg, body FLU offset m): none


def airframe_for(kind: Kind, name: str | None) -> Airframe:
    """The airframe ``name`` (None: the kind's default); ValueError if a ``kind`` is none such."""
    found = DEFAULT_AIRFRAME[kind] if name is None else AIRFRAMES.get(name)
    if found is None or found.kind != kind:
        known = ", ".join(a.name for a in AIRFRAMES.values() if a.kind == kind)
        raise ValueError(f"--airframe: a {kind} is one of {known}, not {name!r}")
    return found


class Failsafe(StrEnum):
    """A failsafe in force (PX4's words in its messages)."""

    GCS_LINK = "gcs link"  #: no ground station heard for COM_DL_LOSS_T: hold, then land (quad)
    BATTERY = "battery"  #: below BAT_FS_V: a quadrotor lands, a robot holds
    POSITION = "position"  #: the position fix lost: a quadrotor lands level, a robot holds

    @property
    def ends_flight(self) -> bool:
        """Only landing (and, for a robot, holding) is taken while it holds."""
        return self is not Failsafe.GCS_LINK


class Phase(StrEnum):
    """A step within a mode: take-off, return-to-launch, or a mission's item."""

    TAKEOFF = "takeoff"  #: climbing to the take-off altitude (TAKEOFF)
    MISSION_TAKEOFF = "mission-takeoff"  #: a mission's NAV_TAKEOFF item
    CLIMB = "climb"  #: return: to climb to the return altitude first
    CLIMBING = "climbing"  #: return: climbing
    RETURN = "return"  #: return: flying home
    HOME = "home"  #: return: a robot is home
    LAND = "land"  #: return: landing at home
    APPROACH = "approach"  #: a mission's landing: over the landing point first


INT32_MAX = 2**31 - 1  #: COMMAND_INT's "not given" in x and y
FORCE_DISARM = 21196  #: param2 of COMPONENT_ARM_DISARM that forces a disarm in the air
MAX_ACCEL_MPS2 = 19.6  #: offboard acceleration setpoints beyond 2 g are refused
MAX_DISTANCE_M = 10000.0  #: no target or home farther from the arena origin, whatever the fence
MAX_SPEED_MPS = 100.0  #: velocity setpoints faster than this are refused


@dataclass(frozen=True)
class Result:
    """The outcome of a command: a MAV_RESULT and, when not accepted, why (for STATUSTEXT)."""

    code: int
    reason: str = ""

    @property
    def accepted(self) -> bool:
        """Whether the command was accepted."""
        return self.code == mavlink.MAV_RESULT_ACCEPTED


ACCEPTED = Result(mavlink.MAV_RESULT_ACCEPTED)


def denied(reason: str) -> Result:
    """A command refused: a parameter out of its range, or not possible in the vehicle's
    present state (PX4 answers DENIED to both)."""
    return Result(mavlink.MAV_RESULT_DENIED, reason)


def unsupported(reason: str) -> Result:
    """A command this vehicle does not implement."""
    return Result(mavlink.MAV_RESULT_UNSUPPORTED, reason)


def failed(reason: str) -> Result:
    """A command that was valid but could not be carried out (e.g. bad parameters)."""
    return Result(mavlink.MAV_RESULT_FAILED, reason)


@dataclass(frozen=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT for this vehicle.

    ``params`` are param1..param7; for COMMAND_INT, params[4] and params[5] are its x and y
    exactly as received (integers, lat/lon × 1e7 in global frames) and params[6] its z.
    """

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int = 0
    is_int: bool = False

    def in_degrees(self) -> Command:
        """This command with x and y as latitude and longitude in degrees, whichever form
        it came in: COMMAND_INT's integers scaled by 1e-7, and its "no position" (INT32_MAX
        in x and y as the spec says, or 0, 0, which clients send for "here") as NaN, the
        COMMAND_LONG form of the same. One set of argument rules then serves both."""
        if not self.is_int:
            return self
        x, y = self.params[4], self.params[5]
        if self.command == mavlink.MAV_CMD_DO_SET_ACTUATOR:  # x, y are actuators 5, 6 (×1e7), each unset alone
            x, y = (math.nan if v == INT32_MAX else v * 1e-7 for v in (x, y))
        elif (x == y == 0) or (x == INT32_MAX and y == INT32_MAX):
            x = y = math.nan
        else:
            x, y = x * 1e-7, y * 1e-7
        return Command(self.command, self.params[:4] + (x, y, self.params[6]), self.frame, False)


@dataclass(frozen=True)
class OffboardSetpoint:
    """The last offboard setpoint, in the arena frame (ENU, body FLU); None: not given.

    Position, velocity and acceleration come from SET_POSITION_TARGET_LOCAL_NED, tilt or
    tilt rates with a thrust from SET_ATTITUDE_TARGET; a heading (or its rate) from either.
    """

    t_s: float  #: when it arrived (simulated time)
    position: np.ndarray | None = None  #: (3,) m
    velocity: np.ndarray | None = None  #: (3,) m/s
    acceleration: np.ndarray | None = None  #: (3,) m/s², only without position and velocity
    heading: float | None = None  #: rad, from +x anticlockwise
    heading_rate: float | None = None  #: rad/s, anticlockwise
    tilt: tuple[float, float] | None = None  #: roll, pitch, rad
    tilt_rates: tuple[float, float] | None = None  #: roll rate, pitch rate, rad/s
    thrust: float | None = None  #: collective, a fraction 0–1 of the motors' range

    @property
    def direct(self) -> bool:
        """Flown without the position loops (attitude, rates or acceleration)."""
        return self.thrust is not None or self.acceleration is not None


@dataclass
class Orbit:
    """A DO_ORBIT being flown: a circle in the arena frame and how to fly it."""

    center: np.ndarray  #: (3,) m; z is the orbit's altitude
    radius: float  #: m, > 0
    speed: float  #: m/s along the circle, > 0
    clockwise: bool  #: seen from above
    yaw_behaviour: int  #: ORBIT_YAW_BEHAVIOUR
    sweep: float = math.inf  #: rad to fly before holding (inf: until told otherwise)
    angle: float | None = None  #: rad from +x of the point flown to; None while approaching
    swept: float = 0.0  #: rad flown so far


@dataclass(frozen=True)
class Truth:
    """A vehicle's true state, no sensor or estimate in between (what PX4's SIH streams as
    ground truth): arena frame (ENU, body FLU)."""

    pos_enu_m: np.ndarray  #: (3,) the frame centre, m
    vel_enu_mps: np.ndarray  #: (3,) m/s
    euler_flu_rad: np.ndarray  #: (3,) roll, pitch, yaw (yaw from +x, anticlockwise)
    rates_flu_rps: np.ndarray  #: (3,) rad/s


@dataclass(frozen=True)
class Telemetry:
    """What the face reports, in the arena frame (ENU, body FLU); the face converts to NED/FRD."""

    time_s: float
    pos_enu_m: np.ndarray  #: (3,) m
    vel_enu_mps: np.ndarray  #: (3,) m/s
    euler_flu_rad: np.ndarray  #: (3,) roll, pitch, yaw; yaw is the arena heading (from +x, anticlockwise)
    rates_flu_rps: np.ndarray  #: (3,) rad/s
    specific_force_flu_mps2: np.ndarray  #: (3,) what an accelerometer reads, m/s²
    armed: bool
    mode: Mode
    landed_state: int  #: MAV_LANDED_STATE
    home_enu_m: np.ndarray | None
    battery: BatteryState
    servo_pwm_us: tuple[int, ...]  #: µs: the quad's four motors, the robot's two wheels (left, right)
    throttle_pct: float
    mission_seq: int
    mission_total: int
    mission_state: int  #: MISSION_STATE
    prearm_ok: bool
    failsafe: Failsafe | None  #: what failsafe is active, if any
    orbit: Orbit | None = None  #: the circle being flown in ORBIT
    attitude_target_flu_rad: np.ndarray | None = None  #: (3,) roll, pitch, yaw asked of the attitude loop (quadrotors)
    truth: Truth | None = None  #: the true state (None: what is measured is true)
    sensors_failed: int = 0  #: MAV_SYS_STATUS_SENSOR bits of the sensors that have failed (0: all healthy)
    sensors_stuck: int = 0  #: of those, the bits of the ones holding their last reading
    outputs_us: tuple[float, ...] = ()  #: µs: all eight PWM outputs, the motors' then the spare ones (sitl.outputs)
    #: whether ``truth`` and ``outputs_us`` were taken (:meth:`sitl.autopilot.Autopilot.telemetry`'s ``full``)
    full: bool = True


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT to send: MAV_SEVERITY and text (≤ 50 characters fit one message)."""

    severity: int
    text: str


@dataclass(frozen=True)
class ItemReached:
    """MISSION_ITEM_REACHED for ``seq``."""

    seq: int


@dataclass(frozen=True)
class MissionChanged:
    """The current mission item or the mission state changed: send MISSION_CURRENT now."""


Event = StatusText | ItemReached | MissionChanged


@dataclass(frozen=True)
class Onboard:
    """What the consensus side reads of its vehicle at a tick."""

    position: np.ndarray  #: (3,) measured position, m, arena frame
    pose: np.ndarray | None  #: a robot's (1, 3) pose, as its scheme plans from it (None for a quadrotor)
    cruise_mps: float  #: the speed to fly at when the plan asks for less (MPC_XY_CRUISE)
    robot_config: RotateRunConfig | None = None  #: a robot's Rotate&Run configuration (its ε, v̄, wheels)
    dt_s: float = 0.0  #: the control tick, s


@dataclass(frozen=True)
class FlyTo:
    """A quadrotor flies to ``position`` (3,), m, at ``speed_mps``."""

    position: tuple[float, float, float]
    speed_mps: float


@dataclass(frozen=True)
class Stand:
    """A robot stands still."""


@dataclass(frozen=True)
class DriveScheme:
    """A robot's wheels follow ``scheme``, the mission's Rotate&Run (planned here)."""

    scheme: RotateRun


#: what :meth:`sitl.consensus.VehicleConsensus.tick` asks of the vehicle
Drive = FlyTo | Stand | DriveScheme


def finite_vector(vector, limit: float):
    """``vector`` as a (3,) float array if all finite and within ``limit``; None if None;
    False if it is unusable."""
    if vector is None:
        return None
    try:
        v = np.asarray(vector, float).reshape(3)
    except (TypeError, ValueError):
        return False
    return v if np.isfinite(v).all() and np.abs(v).max() <= limit else False
