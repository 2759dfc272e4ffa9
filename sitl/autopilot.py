"""The autopilot of one vehicle: modes, arming, commands, missions, failsafes, parameters.

A pure state machine over simulated time: the process calls :meth:`Autopilot.tick` once
per control tick with the simulated time, and hands it every command, setpoint and
heartbeat the MAVLink face decodes; it never reads a clock or touches a socket. It looks
like PX4 to clients (modes, command semantics, parameter names where PX4 has one, see
:func:`build_params`) and drives a :mod:`sitl.vehicle` backend.

Guidance: every mode reduces to an action (:class:`~sitl.autopilot_types.Action`) — fly
to a target, land at a point, stand idle, hold an attitude, or leave a robot's wheels to
a consensus scheme — that the vehicle backend (:class:`sitl.vehicle.VehicleBackend`)
carries out: a quadrotor flies to its target through a *carrot*, a setpoint that moves
towards the target at the cruise speed horizontally and the climb/descent rate
vertically, so that a goto far away never asks the LQR outer loop for a large step; a
robot is given the target itself (rotate–move–stop at the cruise speed). What differs
between flying and driving is said there and in :class:`~sitl.autopilot_types.Airframe`;
the modes that keep state of their own are in :mod:`sitl.modes`.

Choices where PX4 and the issue leave room, by mode:

- POSITION, ALTITUDE and MANUAL are flown from MANUAL_CONTROL's sticks
  (:mod:`sitl.modes.manual`); without sticks POSITION holds where it is, like PX4's
  Position mode with centred sticks, and the other two are refused.
- TAKEOFF climbs above the point where it is to ``MIS_TAKEOFF_ALT`` above home (or the
  AMSL altitude a NAV_TAKEOFF command gives), then switches to HOLD. A robot answers
  TAKEOFF UNSUPPORTED: there is no altitude to take off to.
- LAND descends and disarms ``COM_DISARM_LAND`` s after touchdown; a robot stops and
  disarms at once (it is on the ground already). In every other mode a quadrotor that has
  flown and rests on the floor with its motors near idle (an offboard descent, a setpoint
  on the floor) is landed too, and disarms the same way, as PX4's land detector does.
- RETURN climbs to ``RTL_RETURN_ALT`` (if lower), flies home and lands; a robot drives
  home and stops there.
- MISSION runs the stored items from the current one (:mod:`sitl.modes.mission`); a quadrotor
  armed on the ground first takes off to the first item's altitude. At the end it holds
  (mission_state COMPLETE), or has landed if the mission ends with a landing.
- OFFBOARD needs a setpoint no older than ``COM_OF_LOSS_T`` to enter; losing them holds.
- CONSENSUS is the vehicle's side of a consensus mission (:attr:`consensus`).

Failsafes: below ``BAT_FS_V`` (latched) a quadrotor lands and a robot holds; with no GCS
heartbeat for ``COM_DL_LOSS_T`` s — counted only once a GCS has been seen and while
armed — a quadrotor holds, and lands after ``COM_DLL_HOLD_T`` more seconds; a robot holds.
The silence must last ``COM_DL_LOSS_T`` of simulated time and, when the caller passes the
wall time, of wall time too: a client heartbeating at 1 Hz of its own (wall) time keeps
the link at any speedup, as it keeps a real PX4's. Flying out of the fence
(``GF_MAX_HOR_DIST``, ``GF_MAX_VER_DIST``) does ``GF_ACTION`` once, as PX4's geofence
failsafe: warn, hold, return, terminate (disarm) or land.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from mission.frames import GeoOrigin, heading_to_yaw
from mission.dialect import concord as mav
from mission.modes import Mode
from sitl.arguments import ALTITUDE, LATITUDE, LONGITUDE, Arg, Rules, argument_problem
from sitl.autopilot_types import (
    ACCEPTED,
    AIRFRAMES,
    FORCE_DISARM,
    DEFAULT_AIRFRAME,
    Action,
    Airframe,
    MAX_DISTANCE_M,
    MAX_SPEED_MPS,
    Command,
    Drive,
    Event,
    Failsafe,
    FlyTo,
    ItemReached,
    Onboard,
    Phase,
    Result,
    Stand,
    StatusText,
    Telemetry,
    denied,
    finite_vector,
    unsupported,
)
from mission.dialect.concord import CONCORD_STATE_READY
from mission.vocabulary import Controller, Kind
from sitl.battery import Battery, pack_for
from sitl.failures import OK, Failures
from sitl.missionplan import CHANGE_SPEED, ITEM_RULES, MAX_ITEMS, MissionItem, command_name
from sitl.modes.follow import FollowMode, TargetReport
from sitl.outputs import ActuatorSet, output_params
from sitl.modes.manual import PILOT_MODES, PilotModes
from sitl.modes.mission import RELATIVE_FRAMES, MissionMode
from sitl.modes.offboard import OffboardMode
from sitl.modes.orbit import MAX_ORBIT_RADIUS_M, OrbitMode
from sitl.modes.rtl import ReturnMode
from sitl.modes.takeoff import TakeoffMode
from sitl.params import INT32, ParamDef, ParamStore
from sitl.vehicle import BACKENDS, VehicleBackend  # light: QuadVehicle loads numba when built

MAX_ALTITUDE_M = 1000.0  #: no target or home higher, whatever the fence (GF_MAX_VER_DIST's maximum)
#: Why the commands for what a Qball-X4 or a Qbot does not carry are UNSUPPORTED (what
#: MAVSDK's camera, gimbal, gripper, winch and calibration examples send the autopilot)
NOT_HERE = {
    mav.MAV_CMD_DO_GRIPPER: "there is no gripper",
    mav.MAV_CMD_DO_WINCH: "there is no winch",
    mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: "there is no gimbal",
    mav.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE: "there is no gimbal",
    mav.MAV_CMD_DO_MOUNT_CONTROL: "there is no gimbal",
    mav.MAV_CMD_DO_SET_ROI_LOCATION: "there is no gimbal or camera to point",
    mav.MAV_CMD_DO_DIGICAM_CONTROL: "there is no camera",
    mav.MAV_CMD_DO_SET_CAM_TRIGG_DIST: "there is no camera",
    mav.MAV_CMD_IMAGE_START_CAPTURE: "there is no camera",
    mav.MAV_CMD_VIDEO_START_CAPTURE: "there is no camera",
    mav.MAV_CMD_SET_CAMERA_MODE: "there is no camera",
    mav.MAV_CMD_PREFLIGHT_CALIBRATION: "the simulated sensors need no calibration",
    mav.MAV_CMD_DO_PARACHUTE: "there is no parachute",
    mav.MAV_CMD_DO_SET_SERVO: "no free servo outputs: the motors (wheels) are the autopilot's",
}
LANDED_THROTTLE = 0.15  #: below this share of the motors' range, a quad on the floor has landed (hover ≈ 0.57)


def build_params(kind: Kind, controller: Controller = Controller.ISMC,
                 airframe: Airframe | None = None) -> list[ParamDef]:
    """Every tunable of a ``kind`` ("quad" or "rover") vehicle of ``airframe`` (None: the
    kind's default), PX4's names where PX4 has one.

    Ranges are PX4's where the vehicle can fly them (NAV_ACC_RAD, MIS_TAKEOFF_ALT,
    RTL_RETURN_ALT, the fence, SYS_FAILURE_EN), and the airframe's own where PX4 asks for
    more than it can give (speeds, tilt, climb and descent rates): a value beyond them is
    refused, as PX4 refuses a value out of its range. Defaults are the airframe's
    (:class:`~sitl.autopilot_types.Envelope`): a Qball-X4's are the indoor arena's."""
    airframe = airframe or DEFAULT_AIRFRAME[Kind(kind)]
    if airframe.kind != kind:
        raise ValueError(f"a {airframe.name} is not a {kind}")
    pack = pack_for(kind)
    common = [
        ParamDef("NAV_ACC_RAD", 0.2, minimum=0.02, maximum=200.0, description="Waypoint acceptance radius, m"),
        ParamDef("COM_DL_LOSS_T", 5.0, minimum=1.0, maximum=3600.0, description="GCS link loss timeout, s"),
        ParamDef("COM_OF_LOSS_T", 1.0, minimum=0.1, maximum=60.0, description="Offboard setpoint loss timeout, s"),
        ParamDef("BAT1_CAPACITY", pack.capacity_mah, minimum=1.0, maximum=100000.0,
                 description="Battery capacity, mAh"),
        ParamDef("BAT1_N_CELLS", pack.cells, kind=INT32, minimum=1, maximum=14,
                 description="Cells in series (BATTERY_STATUS carries 14)"),
        ParamDef("BAT_WARN_V", pack.warn_v, minimum=0.0, maximum=100.0, description="Low-battery warning, V"),
        ParamDef("BAT_FS_V", pack.failsafe_v, minimum=0.0, maximum=100.0, description="Battery failsafe, V"),
        # Far enough for the scripts people fly against PX4 SITL (MAVSDK's examples take off
        # to 10 m and fly missions at 25 m a few hundred metres out), and 120 m is the usual
        # legal ceiling for small drones; an indoor arena sets them lower.
        ParamDef("GF_MAX_HOR_DIST", 1000.0, minimum=0.0, maximum=MAX_DISTANCE_M,
                 description="Fence: farthest from home horizontally, m (0: no fence)"),
        ParamDef("GF_MAX_VER_DIST", 120.0, minimum=0.0, maximum=MAX_ALTITUDE_M,
                 description="Fence: highest above home, m (0: no fence)"),
        ParamDef("RTL_TYPE", 0, kind=INT32, minimum=0, maximum=6,
                 description="Return destination: 0, 3, 6 closest of home and rally points, 1 rally first, "
                 "5 rally only, 2, 4 home (sitl/modes/rtl.py)"),
        ParamDef("GF_AVOID_NODES", 100, kind=INT32, minimum=0, maximum=200,
                 description="Return: fly round the fence plan's zones (0: direct)"),
        ParamDef("GF_ACTION", 2, kind=INT32, minimum=0, maximum=5,
                 description="Fence breach: 0 none, 1 warn, 2 hold, 3 return, 4 terminate, 5 land"),
        ParamDef("SYS_FAILURE_EN", 0, kind=INT32, minimum=0, maximum=1,
                 description="Allow MAV_CMD_INJECT_FAILURE (0 also restores every failure)"),
        # PX4's bits; the vehicles here have no RC receiver, so an RC loss never happens and
        # there is nothing to except: kept for the scripts that set it (PX4's offboard tests)
        ParamDef("COM_RCL_EXCEPT", 0, kind=INT32, minimum=0, maximum=31,
                 description="RC loss exceptions: bit 0 Mission, 1 Hold, 2 Offboard (no RC here: never lost)"),
        ParamDef("COM_RC_LOSS_T", 0.5, minimum=0.0, maximum=35.0,
                 description="Sticks (MANUAL_CONTROL) older than this are lost, s"),
    ]
    common += output_params(2 if kind == Kind.ROVER else 4)
    if kind == Kind.ROVER:
        return common + [
            ParamDef("GND_SPEED_TRIM", 0.3, minimum=0.01, maximum=0.5, description="Cruise speed, m/s"),
            ParamDef("RR_ROT_SPEED", 0.2, minimum=0.01, maximum=0.5,
                     description="Wheel speed turning in place (v-bar), m/s"),
            ParamDef("RR_HEAD_TOL", 2.0, minimum=1.0, maximum=30.0, description="Heading tolerance (epsilon), deg"),
        ]
    from sitl.flight import ISMC_DELTA, ISMC_RHO, Tuning

    t, e = Tuning(), airframe.envelope
    return common + [
        # PX4's maximum (MAVSDK's telemetry_takeoff_and_land example asks for 10 m)
        ParamDef("MIS_TAKEOFF_ALT", e.takeoff_alt_m, minimum=0.2, maximum=80.0,
                 description="Takeoff altitude above home, m"),
        ParamDef("EKF2_HGT_REF", 1, kind=INT32, minimum=0, maximum=1,
                 description="Height source: 0 barometer, 1 GNSS (the position fix); the other if it fails"),
        ParamDef("RTL_RETURN_ALT", e.return_alt_m, minimum=0.0, maximum=150.0,
                 description="Return altitude above home, m"),
        # PX4's, and as in PX4 only a VTOL's: a multicopter returns the same either way
        ParamDef("RTL_APPR_FORCE", 0, kind=INT32, minimum=0, maximum=1,
                 description="VTOL only: return only to points with a landing approach"),
        ParamDef("MPC_XY_CRUISE", e.cruise_mps, minimum=0.05, maximum=airframe.max_speed_mps,
                 description="Cruise speed, m/s"),
        ParamDef("MPC_XY_VEL_MAX", airframe.max_speed_mps, minimum=0.05, maximum=airframe.max_speed_mps,
                 description="Fastest horizontal speed any command may ask, m/s"),
        ParamDef("MPC_TILTMAX_AIR", e.tilt_deg, minimum=1.0, maximum=e.tilt_deg,
                 description="Most tilt the position loops ask, deg"),
        ParamDef("MPC_Z_VEL_MAX_UP", e.climb_mps, minimum=0.05, maximum=e.climb_mps, description="Climb rate, m/s"),
        ParamDef("MPC_Z_VEL_MAX_DN", e.descent_mps, minimum=0.05, maximum=e.descent_mps,
                 description="Descent rate, m/s"),
        ParamDef("MPC_LAND_SPEED", e.land_speed_mps, minimum=0.05, maximum=e.descent_mps,
                 description="Landing speed below MPC_LAND_ALT1, m/s"),
        ParamDef("MPC_LAND_ALT1", e.land_slow_m, minimum=0.0, maximum=122.0,
                 description="Below this a landing slows to MPC_LAND_SPEED, m"),
        ParamDef("MPC_ACC_HOR", e.accel_mps2, minimum=0.0, maximum=15.0,
                 description="A move brakes to its target at this, m/s^2 (0: full speed to the end)"),
        ParamDef("MPC_ACC_UP_MAX", e.vertical_accel_mps2, minimum=0.0, maximum=15.0,
                 description="A climb or descent brakes at this, m/s^2 (0: full speed to the end)"),
        ParamDef("FLW_TGT_HT", 8.0, minimum=1.0, maximum=100.0,
                 description="Follow target: height above home, m (PX4's least is 8; the arena flies lower)"),
        ParamDef("FLW_TGT_DST", 8.0, minimum=1.0, maximum=100.0, description="Follow target: distance, m"),
        ParamDef("FLW_TGT_FA", 180.0, minimum=-180.0, maximum=180.0,
                 description="Follow target: angle from its course, deg clockwise (0 in front, 180 behind)"),
        ParamDef("FLW_TGT_ALT_M", 0, kind=INT32, minimum=0, maximum=2,
                 description="Follow target: altitude 0 above home, 1 above the terrain (flat), 2 above the target"),
        ParamDef("FLW_TGT_MAX_VEL", 5.0, minimum=0.0, maximum=20.0,
                 description="Follow target: fastest along the circle when the angle changes, m/s"),
        ParamDef("FLW_TGT_RS", 0.1, minimum=0.0, maximum=1.0,
                 description="Follow target: smoothing of the target's reports, 0 none to 1 most"),
        ParamDef("MPC_YAWRAUTO_MAX", 45.0, minimum=5.0, maximum=360.0,
                 description="Follow target: fastest turn to face the target, deg/s"),
        ParamDef("MPC_VEL_MANUAL", min(10.0, airframe.max_speed_mps), minimum=0.5, maximum=airframe.max_speed_mps,
                 description="Position mode: speed at full stick, m/s"),
        ParamDef("MPC_MAN_TILT_MAX", 35.0, minimum=1.0, maximum=35.0, description="Altitude mode: tilt at full stick, deg"),
        ParamDef("MPC_MAN_Y_MAX", 150.0, minimum=0.0, maximum=400.0, description="Yaw rate at full stick, deg/s"),
        ParamDef("MPC_HOLD_DZ", 0.1, minimum=0.0, maximum=1.0, description="Sticks within this of centre are centred"),
        ParamDef("MPC_THR_MIN", e.thrust_min, minimum=0.0, maximum=0.5, description="Least thrust in flight, 0-1"),
        ParamDef("MPC_THR_MAX", e.thrust_max, minimum=0.6, maximum=e.thrust_max, description="Most thrust, 0-1"),
        ParamDef("COM_DISARM_LAND", 2.0, minimum=0.0, maximum=20.0, description="Disarm after landing, s"),
        ParamDef("COM_DISARM_PRFLT", 10.0, minimum=0.0, maximum=3600.0,
                 description="Disarm when armed without takeoff, s (0: never)"),
        ParamDef("COM_DLL_HOLD_T", 10.0, minimum=0.0, maximum=3600.0,
                 description="Hold this long after GCS link loss before landing, s"),
        ParamDef("FLT_LAW", 1 if controller == Controller.ISMC else 0, kind=INT32, minimum=0, maximum=1,
                 description="Attitude law: 0 LQR, 1 ISMC (changes on the ground)"),
        ParamDef("ISMC_RHO", ISMC_RHO, minimum=0.0, maximum=0.05, description="ISMC gain rho (6.7), u units"),
        ParamDef("ISMC_DELTA", ISMC_DELTA, minimum=1e-6, maximum=1.0, description="ISMC boundary delta (6.7)"),
        ParamDef("LQR_OUT_Q_POS", t.outer_q_pos, minimum=1e-3, maximum=1e3, description="Outer LQR Q, position"),
        ParamDef("LQR_OUT_Q_VEL", t.outer_q_vel, minimum=0.0, maximum=1e3, description="Outer LQR Q, velocity"),
        ParamDef("LQR_OUT_R", t.outer_r, minimum=1e-2, maximum=1e4, description="Outer LQR R"),
        ParamDef("LQR_IN_Q_ANG", t.inner_q_angle, minimum=1.0, maximum=1e5, description="Inner LQR Q, angle"),
        ParamDef("LQR_IN_R", t.inner_r, minimum=1.0, maximum=1e7, description="Inner LQR R"),
        ParamDef("ALT_POLE", t.altitude_pole_rps, minimum=0.5, maximum=6.0, description="Altitude PID pole, rad/s"),
        ParamDef("YAW_POLE", t.yaw_pole_rps, minimum=0.5, maximum=8.0, description="Yaw PD pole, rad/s"),
    ]


class Autopilot:
    """One vehicle's autopilot; see the module docstring for what each mode does.

    Parameters
    ----------
    kind
        "quad" or "rover".
    start
        (x, y, heading_rad) in the arena frame: where it boots, and its first home.
    origin
        Where the arena's origin is on Earth (``--home``).
    controller
        The quadrotor's attitude law at boot, "ismc" or "lqr" (``FLT_LAW`` afterwards).
    state_dir
        Where parameters persist (None: nowhere).
    overrides
        Parameter values to apply at start (``--param``), as PARAM_SET would.
    seed
        The sensors' noise stream.
    payload_kg, payload_offset_m
        A quadrotor's payload (Section 6.4): a point mass at this body-frame (FLU) offset
        that its controller does not know of.
    """

    def __init__(self, kind: Kind, start=(0.0, 0.0, 0.0), origin: GeoOrigin = GeoOrigin(),
                 controller: Controller = Controller.ISMC, state_dir=None, overrides: dict[str, float] | None = None,
                 seed: int = 0, payload_kg: float = 0.0,
                 payload_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0), airframe: str | None = None) -> None:
        if kind not in tuple(Kind):
            raise ValueError("kind is 'quad' or 'rover'")
        self.kind, self.origin = Kind(kind), origin
        self.airframe = DEFAULT_AIRFRAME[self.kind] if airframe is None else AIRFRAMES.get(airframe)
        if self.airframe is None or self.airframe.kind != self.kind:
            known = ", ".join(a.name for a in AIRFRAMES.values() if a.kind == self.kind)
            raise ValueError(f"--airframe: a {self.kind} is one of {known}, not {airframe!r}")
        if payload_kg and not self.airframe.flies:
            raise ValueError("a payload is a quadrotor's: a ground robot carries none")
        self.params = ParamStore(build_params(kind, controller, self.airframe), state_dir)
        for name, value in (overrides or {}).items():
            self.params.set(name, value)
        x, y, heading = (float(v) for v in start)
        self.vehicle: VehicleBackend = BACKENDS[self.kind].from_params(
            (x, y, 0.0), heading, self.params.values, seed, payload=(payload_kg, tuple(payload_offset_m)),
            airframe=self.airframe)
        self.dt_s = self.vehicle.dt_s
        self.battery = self._new_battery()
        self.t_s = 0.0
        self.armed = False
        self.mode = Mode.HOLD
        self.home_enu_m = np.array([x, y, 0.0])
        self.mission = MissionMode(self)  #: the MISSION mode's executor and the plans uploaded
        self._events: list[Event] = []
        self._action = Action.IDLE  #: what the controller does from the next step on
        self._target = np.array([x, y, 0.0])
        self._yaw = heading
        self._speed = self._cruise()
        self._phase: Phase | None = None  #: the take-off's, the return's or the mission's step
        self._took_off = False
        self._touchdown_s: float | None = None
        self._armed_s = 0.0
        self._gcs_seen_s: float | None = None
        self._gcs_seen_wall_s: float | None = None  #: the wall time of that heartbeat, if known
        self._wall_s: float | None = None  #: the wall time of this tick, if the caller says
        self._link_lost_s: float | None = None
        self.offboard = OffboardMode(self)  #: OFFBOARD: the client's setpoints
        self.rtl = ReturnMode(self)  #: RETURN: home, then down
        self.orbit = OrbitMode(self)  #: ORBIT: the circle it flies
        self.pilot = PilotModes(self)  #: POSITION, ALTITUDE, MANUAL: the sticks
        self.follow = FollowMode(self)  #: FOLLOW: the target it follows
        self.actuators = ActuatorSet()  #: what DO_SET_ACTUATOR set, for the spare outputs
        self._anchor: np.ndarray | None = None  #: where a flown velocity's target has got to (:meth:`_fly_at`)
        self._breached = False  #: out of the fence, GF_ACTION done
        self._end_speed = 0.0  #: how fast the target is to be passed (:meth:`_fly`)
        self._motion = None  #: (velocity, acceleration, yaw rate) the target moves with (ENU): an orbit's
        self._attitude = (0.0, 0.0, 0.0)  #: roll, pitch (FLU, rad) and thrust fraction of the "attitude" action
        self._battery_warned = False
        self.failsafe: Failsafe | None = None
        self.failures = Failures.none(kind)  #: what MAV_CMD_INJECT_FAILURE has failed
        self._height_source: str | None = ""  #: the last said (:meth:`height_source`; "": not yet looked at)
        self._tuning_key = self._tuning_tuple()
        self._values_seen = self.params.values
        self.takeoff = TakeoffMode(self)  #: TAKEOFF: the altitude it climbs to
        #: the vehicle's side of a consensus mission: any object with ``handle(t, msg)``,
        #: ``outbox(t)``, ``tick(t, onboard)``, ``start(t)``, ``pause(t)`` and ``ready``
        #: (:class:`sitl.consensus.VehicleConsensus`, set by :func:`sitl.consensus.install`)
        self.consensus: Any = None
        self.concord_ignored = 0

    # --- parameters -------------------------------------------------------------------

    def _p(self, name: str) -> float:
        return self.params.values[name]

    def _cruise(self) -> float:
        return self._p(self.airframe.cruise_param)

    def _tuning_tuple(self) -> tuple:
        return tuple(self._p(n) for n in self.vehicle.tuning_params) + (
            self._p("BAT1_CAPACITY"), self._p("BAT1_N_CELLS"), self._p("BAT_WARN_V"), self._p("BAT_FS_V"))

    def _new_battery(self) -> Battery:
        return Battery(pack_for(self.kind), capacity_mah=self._p("BAT1_CAPACITY"), cells=int(self._p("BAT1_N_CELLS")),
                       warn_v=self._p("BAT_WARN_V"), failsafe_v=self._p("BAT_FS_V"))

    def _apply_params(self) -> None:
        """Carry parameter changes into the controller and the battery (checked every tick:
        ParamStore replaces its ``values`` dict at every set, so an unchanged one is skipped)."""
        if self.params.values is self._values_seen:
            return
        self._values_seen = self.params.values
        if self._p("SYS_FAILURE_EN") == 0 and self.failures != Failures.none(self.kind):
            self._set_failures(Failures.none(self.kind))  # says "Failures: none"
        key = self._tuning_tuple()
        if key == self._tuning_key:
            return
        old, self._tuning_key = self._tuning_key, key
        warning = self.vehicle.retune(self.params.values)
        if warning is not None:
            self._say(mav.MAV_SEVERITY_WARNING, warning)
        if old[-4:] != key[-4:]:
            self.battery.reconfigure(capacity_mah=self._p("BAT1_CAPACITY"), cells=int(self._p("BAT1_N_CELLS")),
                                     warn_v=self._p("BAT_WARN_V"), failsafe_v=self._p("BAT_FS_V"))

    # --- events ---------------------------------------------------------------------

    def _say(self, severity: int, text: str) -> None:
        self._events.append(StatusText(severity, text))

    def drain_events(self) -> list[Event]:
        """Events since the last call (STATUSTEXT, MISSION_ITEM_REACHED, MISSION_CURRENT now)."""
        events, self._events = self._events, []
        return events

    # --- state ------------------------------------------------------------------------

    @property
    def flying(self) -> bool:
        """A quadrotor off the floor (never true for a robot)."""
        return self.airframe.flies and not self.vehicle.on_ground

    def landed_state(self) -> int:
        """MAV_LANDED_STATE as PX4 reports it (a robot is always on the ground)."""
        climbing = self._action == Action.FLY and self._phase in (Phase.TAKEOFF, Phase.MISSION_TAKEOFF)
        if not self.airframe.flies or not self.armed:
            return mav.MAV_LANDED_STATE_ON_GROUND
        if self.vehicle.on_ground:
            return mav.MAV_LANDED_STATE_TAKEOFF if self._action == Action.FLY else mav.MAV_LANDED_STATE_ON_GROUND
        if self._action == Action.LAND:
            return mav.MAV_LANDED_STATE_LANDING
        return mav.MAV_LANDED_STATE_TAKEOFF if climbing else mav.MAV_LANDED_STATE_IN_AIR

    def sensors_ok(self) -> bool:
        """The simulated sensors are healthy unless a sensor failure was injected."""
        return self.failures.unhealthy == 0

    def height_source(self) -> str | None:
        """Where the altitude comes from: ``EKF2_HGT_REF``'s source (0 the barometer, 1 GNSS,
        the position fix) while it is healthy, else the other one, as PX4's estimator falls
        back; None with neither (a robot: "floor")."""
        if not self.airframe.flies:
            return "floor"
        healthy = {"barometer": self.failures.baro == OK, "GNSS": self.failures.position == OK}
        first = "barometer" if self._p("EKF2_HGT_REF") == 0 else "GNSS"
        second = "GNSS" if first == "barometer" else "barometer"
        return first if healthy[first] else second if healthy[second] else None

    def prearm_problem(self) -> str | None:
        """Why arming would be refused now, or None."""
        if not self.sensors_ok():
            return "sensors not healthy"
        if self.battery.failsafe or self.battery.state.voltage_v < self._p("BAT_WARN_V"):
            return f"battery low ({self.battery.state.voltage_v:.1f} V)"
        if self.flying:
            return "not on the ground"
        return self._mode_problem(self.mode)

    def telemetry(self) -> Telemetry:
        """A snapshot of everything the face streams."""
        v = self.vehicle
        items = self.missions[mav.MAV_MISSION_TYPE_MISSION]
        return Telemetry(
            time_s=self.t_s,
            pos_enu_m=np.array(v.pos_enu_m, float),
            vel_enu_mps=np.array(v.vel_enu_mps, float),
            euler_flu_rad=np.array(v.euler_flu_rad, float),
            rates_flu_rps=np.array(v.rates_flu_rps, float),
            specific_force_flu_mps2=v.specific_force_flu_mps2,
            armed=self.armed,
            mode=self.mode,
            landed_state=self.landed_state(),
            home_enu_m=self.home_enu_m.copy(),
            battery=self.battery.state,
            servo_pwm_us=v.servo_pwm_us,
            outputs_us=tuple(self.actuators.pulses(v.servo_pwm_us, self.params.values, self.armed)),
            throttle_pct=100.0 * v.throttle,
            mission_seq=self.mission_seq,
            mission_total=len(items),
            mission_state=self.mission_state,
            prearm_ok=self.armed or self.prearm_problem() is None,
            failsafe=self.failsafe,
            orbit=self.orbit.circle if self.mode is Mode.ORBIT else None,
            attitude_target_flu_rad=v.attitude_target_flu_rad,
            truth=getattr(v, "truth", None),
            sensors_failed=self.failures.unhealthy,
            sensors_stuck=self.failures.stuck,
        )

    # --- inputs -----------------------------------------------------------------------

    def gcs_heartbeat(self, t_s: float, wall_s: float | None = None) -> None:
        """A HEARTBEAT from a ground station arrived (at wall time ``wall_s``, if known)."""
        if self._link_lost_s is not None:
            self._say(mav.MAV_SEVERITY_INFO, "GCS link regained")
            self._link_lost_s = None
            if self.failsafe is Failsafe.GCS_LINK:
                self.failsafe = None
        self._gcs_seen_s, self._gcs_seen_wall_s = t_s, wall_s

    def offboard_setpoint(self, t_s: float, pos_ned_m=None, yaw_rad=None, vel_ned_mps=None,
                          yaw_rate_rps: float | None = None, accel_ned_mps2=None) -> str | None:
        """A SET_POSITION_TARGET_*: :meth:`sitl.modes.offboard.OffboardMode.setpoint`."""
        return self.offboard.setpoint(t_s, pos_ned_m, yaw_rad, vel_ned_mps, yaw_rate_rps, accel_ned_mps2)

    def follow_target(self, report: TargetReport) -> None:
        """A FOLLOW_TARGET: :meth:`sitl.modes.follow.FollowMode.report` (a robot ignores it)."""
        if self.airframe.flies:
            self.follow.report(report)

    def manual_control(self, t_s: float, pitch: float, roll: float, throttle: float, yaw: float) -> str | None:
        """A MANUAL_CONTROL's sticks: :meth:`sitl.modes.manual.PilotModes.take`."""
        return self.pilot.take(t_s, pitch, roll, throttle, yaw)

    def offboard_attitude(self, t_s: float, thrust: float, euler_frd_rad=None, rates_frd_rps=None) -> str | None:
        """A SET_ATTITUDE_TARGET: :meth:`sitl.modes.offboard.OffboardMode.attitude`."""
        return self.offboard.attitude(t_s, thrust, euler_frd_rad, rates_frd_rps)

    def on_concord(self, t_s: float, msg) -> None:
        """A Concord dialect message for this vehicle, for its consensus side."""
        if self.consensus is None:
            self.concord_ignored += 1
            return
        self.consensus.handle(t_s, msg)

    def concord_outbox(self) -> list:
        """Concord messages the consensus side wants sent to the ground station."""
        return [] if self.consensus is None else self.consensus.outbox(self.t_s)

    # --- commands ---------------------------------------------------------------------

    def command(self, t_s: float, cmd: Command) -> Result:
        """Carry out a COMMAND_LONG / COMMAND_INT; the result is what COMMAND_ACK says.

        The parameters are checked against the command's row of :attr:`_COMMANDS` first
        (:mod:`sitl.arguments`); a parameter out of its range is DENIED and nothing moves.
        """
        entry = self._COMMANDS.get(cmd.command)
        handler, rules = entry if entry is not None else (None, {})
        is_int, cmd = cmd.is_int, cmd.in_degrees()  # COMMAND_INT's x, y, z in a frame are a position, not unused
        problem = argument_problem(rules, cmd.params, cmd.command, cmd.frame, is_int)
        if entry is None and (problem is None or cmd.command not in ITEM_RULES):
            # a mission item's command PX4 does not take as a command: a parameter it cannot have is said first
            why = NOT_HERE.get(cmd.command, "not supported")
            return unsupported(f"{command_name(cmd.command)}: {why}")
        if problem is not None:
            return denied(f"{command_name(cmd.command)}: {problem}")
        return handler(self, t_s, cmd)

    def _cmd_set_mode(self, t_s: float, cmd: Command) -> Result:
        base, main, sub = (int(p) for p in cmd.params[:3])
        if not base & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return unsupported("only PX4 custom modes are supported")
        mode = Mode.from_custom(main, sub)
        if mode is None:
            return unsupported(f"no mode {main}/{sub}")
        return self.set_mode(t_s, mode)

    def _cmd_arm(self, t_s: float, cmd: Command) -> Result:
        if cmd.params[0] == 1.0:
            return self.arm(t_s)
        return self.disarm(t_s, cmd.params[1] == FORCE_DISARM)

    def _cmd_takeoff(self, t_s: float, cmd: Command) -> Result:
        """MAV_CMD_NAV_TAKEOFF: :meth:`sitl.modes.takeoff.TakeoffMode.command`."""
        return self.takeoff.command(t_s, cmd)

    def _cmd_land(self, t_s: float, cmd: Command) -> Result:
        return self.set_mode(t_s, Mode.LAND)

    def _cmd_rtl(self, t_s: float, cmd: Command) -> Result:
        return self.set_mode(t_s, Mode.RETURN)

    def _cmd_loiter(self, t_s: float, cmd: Command) -> Result:
        return self.set_mode(t_s, Mode.HOLD)

    def _cmd_reposition(self, t_s: float, cmd: Command) -> Result:
        target = self._command_position(cmd)
        problem = self._fence_problem(target)
        if problem is not None:
            return denied(f"reposition: {problem}")
        if not self.armed:
            return denied("reposition: not armed")
        if self.airframe.flies and not self.flying:
            return denied("reposition: take off first")
        result = self.set_mode(t_s, Mode.HOLD)
        if not result.accepted:
            return result
        speed = cmd.params[0]
        if speed > 0:  # NaN and -1: the cruise speed HOLD has just set
            self._speed = min(speed, self._speed_limit())
        yaw = cmd.params[3]
        if math.isfinite(yaw):
            self._yaw = float(heading_to_yaw(yaw))
        self._fly(target)
        return ACCEPTED

    def _cmd_orbit(self, t_s: float, cmd: Command) -> Result:
        """MAV_CMD_DO_ORBIT: :meth:`sitl.modes.orbit.OrbitMode.command`."""
        return self.orbit.command(t_s, cmd)

    def _cmd_inject_failure(self, t_s: float, cmd: Command) -> Result:
        """MAV_CMD_INJECT_FAILURE (:mod:`sitl.failures`), only with ``SYS_FAILURE_EN`` 1."""
        if self._p("SYS_FAILURE_EN") != 1:
            return denied("failure injection disabled (SYS_FAILURE_EN 0)")
        instance = 0 if math.isnan(cmd.params[2]) else int(cmd.params[2])
        failures, result = self.failures.inject(self.kind, int(cmd.params[0]), int(cmd.params[1]), instance)
        if result.accepted:
            self._set_failures(failures)
        return result

    def _set_failures(self, failures: Failures) -> None:
        was = self.failures
        self.failures = failures
        self.vehicle.fail(failures.position, failures.motors)
        if failures != was:
            self._say(mav.MAV_SEVERITY_WARNING, f"Failures: {failures.describe()}")

    def _cmd_change_speed(self, t_s: float, cmd: Command) -> Result:
        speed = cmd.params[1]
        if speed == -2.0:
            self._speed = self._cruise()
        elif speed != -1.0:
            self._speed = min(speed, self._speed_limit())  # faster than the vehicle can: its limit, as PX4
        return ACCEPTED

    def _cmd_set_home(self, t_s: float, cmd: Command) -> Result:
        if cmd.params[0] == 1.0:
            self.home_enu_m = np.array(self.vehicle.pos_enu_m, float)
            return ACCEPTED
        target = self._command_position(cmd)
        problem = self._fence_problem(target)
        if problem is not None:
            return denied(f"set home: {problem}")
        self.home_enu_m = target
        return ACCEPTED

    def _cmd_mission_current(self, t_s: float, cmd: Command) -> Result:
        seq = int(cmd.params[0])
        return self.set_current(t_s, self.mission.seq if seq == -1 else seq)

    def _cmd_mission_start(self, t_s: float, cmd: Command) -> Result:
        first = cmd.params[0]
        if first > 0:  # NaN and 0: from the current item
            result = self.set_current(t_s, int(first))
            if not result.accepted:
                return result
        return self.set_mode(t_s, Mode.MISSION)

    def _cmd_set_actuator(self, t_s: float, cmd: Command) -> Result:
        """MAV_CMD_DO_SET_ACTUATOR: the spare outputs' actuator set (:mod:`sitl.outputs`)."""
        problem = self.actuators.set(cmd.params[:6])
        return ACCEPTED if problem is None else denied(f"DO_SET_ACTUATOR: {problem}")

    def _cmd_storage(self, t_s: float, cmd: Command) -> Result:
        return ACCEPTED  # parameters are written at every change and read at start

    #: Every command the autopilot carries out: its handler and the rules of the parameters
    #: it uses (index 1–7 → :class:`sitl.arguments.Arg`; the others are ignored, as PX4 does).
    #: Positions then meet the fence (:meth:`_fence_problem`) in the handler.
    _COMMANDS: dict[int, tuple[Callable[[Autopilot, float, Command], Result], Rules]] = {
        mav.MAV_CMD_DO_SET_MODE: (_cmd_set_mode, {
            1: Arg("mode flags", 0, 255, integral=True),
            2: Arg("custom mode", 0, 255, integral=True),
            3: Arg("custom submode", 0, 255, integral=True)}),
        mav.MAV_CMD_COMPONENT_ARM_DISARM: (_cmd_arm, {
            1: Arg("arm", choices=(0.0, 1.0)),
            2: Arg("force", choices=(0.0, FORCE_DISARM), nan="not forced")}),
        mav.MAV_CMD_NAV_TAKEOFF: (_cmd_takeoff, {
            7: Arg("altitude", nan="MIS_TAKEOFF_ALT above home")}),
        mav.MAV_CMD_NAV_LAND: (_cmd_land, {}),
        mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: (_cmd_rtl, {}),
        mav.MAV_CMD_NAV_LOITER_UNLIM: (_cmd_loiter, {}),
        mav.MAV_CMD_DO_REPOSITION: (_cmd_reposition, {
            1: Arg("speed", 0.0, open_low=True, special=(-1.0,), nan="the cruise speed"),
            4: Arg("yaw", -2 * math.pi, 2 * math.pi, nan="the present heading"),
            5: LATITUDE, 6: LONGITUDE, 7: ALTITUDE}),
        mav.MAV_CMD_DO_ORBIT: (_cmd_orbit, {
            1: Arg("radius", -MAX_ORBIT_RADIUS_M, MAX_ORBIT_RADIUS_M, nan="the present or default radius"),
            2: Arg("velocity", -MAX_SPEED_MPS, MAX_SPEED_MPS, nan="the present or cruise speed"),
            3: Arg("yaw behaviour", choices=(0.0, 1.0, 2.0, 3.0, 4.0), nan="the present or front to centre"),
            4: Arg("orbits (rad)", 0.0, nan="until another mode"),
            5: LATITUDE, 6: LONGITUDE, 7: ALTITUDE}),
        mav.MAV_CMD_DO_CHANGE_SPEED: (_cmd_change_speed, CHANGE_SPEED),
        mav.MAV_CMD_INJECT_FAILURE: (_cmd_inject_failure, {
            1: Arg("failure unit", 0, 255, integral=True),
            2: Arg("failure type", 0, 255, integral=True),
            3: Arg("instance", 0, 255, integral=True, nan="all")}),
        mav.MAV_CMD_DO_SET_HOME: (_cmd_set_home, {
            1: Arg("use current", choices=(0.0, 1.0)),
            5: Arg("latitude", -90.0, 90.0, when=(1, 0.0)),
            6: Arg("longitude", -180.0, 180.0, when=(1, 0.0)),
            7: Arg("altitude", when=(1, 0.0))}),
        mav.MAV_CMD_DO_SET_MISSION_CURRENT: (_cmd_mission_current, {
            1: Arg("item", -1, MAX_ITEMS - 1, integral=True),
            2: Arg("reset", choices=(0.0, 1.0), nan="no reset")}),
        mav.MAV_CMD_MISSION_START: (_cmd_mission_start, {
            1: Arg("first item", 0, MAX_ITEMS - 1, integral=True, nan="the current item")}),
        mav.MAV_CMD_DO_SET_ACTUATOR: (_cmd_set_actuator, {
            **{n: Arg(f"actuator {n}", -1.0, 1.0, nan="unchanged") for n in range(1, 7)},
            7: Arg("actuator set index", choices=(0.0,), nan="0")}),
        mav.MAV_CMD_PREFLIGHT_STORAGE: (_cmd_storage, {
            1: Arg("parameter action (0 read, 1 write)", choices=(0.0, 1.0))}),
    }

    def _command_position(self, cmd: Command) -> np.ndarray:
        """The arena point of a command's latitude, longitude and altitude (in degrees,
        :meth:`Command.in_degrees`, already within range): NaN keeps the present horizontal
        position, or the present altitude. A robot's altitude is always the floor."""
        here = np.array(self.vehicle.pos_enu_m, float)
        lat, lon, alt = cmd.params[4], cmd.params[5], cmd.params[6]
        target = here.copy()
        if not (math.isnan(lat) or math.isnan(lon)):
            target[:2] = self.origin.to_arena(lat, lon, self.origin.alt_m)[:2]
        if not self.airframe.flies:
            target[2] = 0.0
        elif not math.isnan(alt):
            relative = cmd.frame in RELATIVE_FRAMES
            target[2] = alt + self.home_enu_m[2] if relative else alt - self.origin.alt_m
        return target

    def _fence_problem(self, target: np.ndarray) -> str | None:
        """Why the arena point ``target`` is out of bounds, or None.

        The fence is PX4's: at most ``GF_MAX_HOR_DIST`` from home horizontally and
        ``GF_MAX_VER_DIST`` above it (0 turns either off). Whatever they say, no point is
        more than :data:`MAX_DISTANCE_M` from the arena origin, higher than
        :data:`MAX_ALTITUDE_M` or below the floor; so a home moved with DO_SET_HOME, which
        meets the same test, cannot walk the fence away step by step.
        """
        return self._horizontal_problem(target) or self._vertical_problem(target)

    def _horizontal_problem(self, target: np.ndarray) -> str | None:
        fence = self._p("GF_MAX_HOR_DIST")
        away = float(np.hypot(*(target[:2] - self.home_enu_m[:2])))
        if float(np.hypot(target[0], target[1])) > MAX_DISTANCE_M:
            return f"more than {MAX_DISTANCE_M:g} m from the arena origin"
        if fence > 0 and away > fence:
            return f"{away:.0f} m from home, beyond the fence (GF_MAX_HOR_DIST {fence:g} m)"
        return None

    def _vertical_problem(self, target: np.ndarray) -> str | None:
        if not self.airframe.flies:
            return None
        fence, up = self._p("GF_MAX_VER_DIST"), float(target[2] - self.home_enu_m[2])
        if target[2] < 0.0:
            return f"altitude {target[2]:.1f} m is below the floor"
        if target[2] > MAX_ALTITUDE_M:
            return f"altitude {target[2]:.0f} m is above {MAX_ALTITUDE_M:g} m"
        if fence > 0 and up > fence:
            return f"{up:.0f} m above home, beyond the fence (GF_MAX_VER_DIST {fence:g} m)"
        return None

    # --- arming and modes -------------------------------------------------------------

    def arm(self, t_s: float) -> Result:
        """Arm after the pre-arm checks; home is set where it arms (as PX4 does)."""
        if self.armed:
            return ACCEPTED
        problem = self.prearm_problem()
        if problem is not None:
            return denied(f"Arming denied: {problem}")
        self.armed, self._armed_s, self._took_off = True, t_s, False
        self.home_enu_m = np.array(self.vehicle.pos_enu_m, float)  # a robot's z is the floor's
        self._say(mav.MAV_SEVERITY_INFO, "Armed")
        self._enter(t_s, self.mode)
        return ACCEPTED

    def disarm(self, t_s: float, force: bool = False, why: str = "") -> Result:
        """Disarm; a flying quadrotor only when forced (it falls)."""
        if not self.armed:
            return ACCEPTED
        if self.flying and not force:
            return denied("Disarming denied: in the air (force with 21196)")
        self.armed = False
        self._action = Action.IDLE
        self.vehicle.stop()
        self._say(mav.MAV_SEVERITY_INFO, f"Disarmed{': ' + why if why else ''}")
        return ACCEPTED

    def _failsafe_problem(self, mode: Mode) -> str | None:
        """Why a failsafe that ends flying (battery, position) keeps ``mode`` out, or None:
        only landing (and, for a robot, holding) is taken then."""
        if self.failsafe is not None and self.failsafe.ends_flight and mode not in self.airframe.failsafe_modes:
            return f"{self.failsafe} failsafe"
        return None

    def _mode_problem(self, mode: Mode) -> str | None:
        """Why ``mode`` cannot be entered now, or None."""
        if mode in PILOT_MODES:
            return self.pilot.problem(mode)
        if mode is Mode.FOLLOW:
            return self.follow.problem()
        if mode is Mode.TAKEOFF:
            return self.takeoff.problem()
        if mode is Mode.ORBIT:
            if not self.airframe.flies:
                return "not applicable to a ground rover"
            if not self.flying:
                return "take off first"
        if mode is Mode.MISSION and not self.mission.missions[mav.MAV_MISSION_TYPE_MISSION]:
            return "no mission"
        if mode is Mode.OFFBOARD and not self.offboard.fresh(self.t_s):
            return "no offboard setpoints"
        if mode is Mode.CONSENSUS and (self.consensus is None or not self.consensus.ready):
            return "no consensus mission set up"
        return None

    def set_mode(self, t_s: float, mode: Mode | None) -> Result:
        """Switch to ``mode`` if it can be entered now."""
        if mode is None:
            return unsupported("unknown mode")
        if mode is self.mode:
            if mode is Mode.CONSENSUS and self.consensus.state == CONCORD_STATE_READY:
                self.consensus.start(t_s)  # a new consensus mission loaded while in the mode
            return ACCEPTED
        problem = self._failsafe_problem(mode) or self._mode_problem(mode)
        if problem is not None:
            return denied(f"{mode.label}: {problem}")
        if mode in (Mode.TAKEOFF, Mode.CONSENSUS) and not self.armed:
            return denied(f"{mode.label}: arm first")  # entering CONSENSUS starts its mission clock
        self.takeoff.altitude_m = self.takeoff.default_altitude()
        if mode is Mode.ORBIT:
            self.orbit.circle = None  # the mode alone: circle where it is (DO_ORBIT brings its own)
        return self._enter(t_s, mode)

    def _enter(self, t_s: float, mode: Mode) -> Result:
        """Start ``mode`` from the present state (also re-plans after arming)."""
        if self.mode is Mode.MISSION and mode is not Mode.MISSION and self.mission.state == mav.MISSION_STATE_ACTIVE:
            self.mission.set_state(mav.MISSION_STATE_PAUSED)
        if self.mode is Mode.CONSENSUS and mode is not Mode.CONSENSUS and self.consensus is not None:
            self.consensus.pause(t_s)
        self.mode, self._phase = mode, None
        self._speed = self._cruise()
        self._motion = None
        here = np.array(self.vehicle.pos_enu_m, float)
        if mode is not Mode.CONSENSUS:
            self.vehicle.stop()  # a robot's own plan ends (a consensus scheme is the mission's)
        if mode in (Mode.HOLD, *PILOT_MODES):
            self._hold(here)
        elif mode is Mode.TAKEOFF:
            self.takeoff.start(here)
        elif mode is Mode.LAND:
            self._land(here)
            if not self.airframe.flies and self.armed:
                self.disarm(t_s, why="landed")  # a robot is on the ground already
        elif mode is Mode.RETURN:
            self.rtl.start()
        elif mode is Mode.MISSION:
            self.mission.start(t_s)
        elif mode is Mode.OFFBOARD:
            self.offboard.entered()
            self._hold(here)
        elif mode is Mode.ORBIT:
            self.orbit.approach(here)
        elif mode is Mode.FOLLOW:
            self.follow.start()
        elif mode is Mode.CONSENSUS:
            self._hold(here)
            self.consensus.start(t_s)
        return ACCEPTED

    # --- guidance ---------------------------------------------------------------------

    def _speed_limit(self) -> float:
        return self._p("MPC_XY_VEL_MAX") if self.airframe.flies else self.airframe.max_speed_mps

    def _fly(self, target: np.ndarray, end_speed_mps: float = 0.0) -> None:
        """Fly to ``target``, to be there at ``end_speed_mps`` (0: stopped; a mission's
        waypoint flown through is passed faster)."""
        if self._action != Action.FLY:
            self.vehicle.head_from_here()
        self._action, self._target = Action.FLY, np.asarray(target, float).copy()
        self._anchor, self._end_speed = None, end_speed_mps

    def _fly_at(self, velocity: np.ndarray, heading_rate: float = 0.0) -> None:
        """Fly at ``velocity`` (ENU, m/s; a quadrotor): the target is a point that moves at
        it from where this began (so a zero component holds that coordinate instead of
        following the vehicle's drift), never more than a metre ahead of the vehicle, with
        the velocity as feed-forward; the carrot is that point."""
        here = np.array(self.vehicle.pos_enu_m, float)
        anchor = here if self._anchor is None else self._anchor + velocity * self.dt_s
        ahead = anchor - here
        if (far := float(np.linalg.norm(ahead))) > 1.0:
            anchor = here + ahead / far
        self._speed = max(self._cruise(), 1.5 * float(np.hypot(velocity[0], velocity[1])))
        self._fly(anchor)
        self._anchor = anchor
        self.vehicle.carrot = anchor.copy()
        self._motion = ((float(velocity[0]), float(velocity[1]), 0.0), (0.0, 0.0, 0.0), heading_rate)

    def _drift(self, climb_mps: float, accel_enu: tuple[float, float], heading_rate: float) -> None:
        """Hold no position: accelerate at ``accel_enu`` (ENU, m/s²: a tilt) from the velocity
        it has, climbing at ``climb_mps`` (Altitude mode)."""
        v = self.vehicle
        self._fly_at(np.array([0.0, 0.0, climb_mps]), heading_rate)
        here = np.array(v.pos_enu_m, float)
        self._anchor[:2] = here[:2]
        self._target, v.carrot = self._anchor.copy(), self._anchor.copy()
        vel = v.vel_enu_mps
        self._motion = ((float(vel[0]), float(vel[1]), 0.0), (accel_enu[0], accel_enu[1], 0.0), heading_rate)

    def _hold(self, here: np.ndarray) -> None:
        """Hold where it is: hover, or stand still on the floor (a robot always does)."""
        if self.vehicle.on_ground:
            self._action = Action.IDLE
            self._target = here.copy()
            return
        self._fly(here)

    def _land(self, here: np.ndarray) -> None:
        self._action, self._target = Action.LAND, here.copy()
        self._touchdown_s = None

    def fly_to(self, target_enu_m, speed_mps: float | None = None) -> None:
        """Head for ``target_enu_m`` at ``speed_mps`` (the cruise speed if None): what a
        consensus mission's quadrotor side calls at its ticks. A non-finite target, or one
        outside the fence, is ignored."""
        target = finite_vector(target_enu_m, MAX_DISTANCE_M)
        if target is None or target is False or self._fence_problem(target) is not None:
            return
        if speed_mps is not None and math.isfinite(speed_mps) and speed_mps > 0:
            self._speed = float(speed_mps)
        self._fly(target)

    def _arrived(self, radius: float | None = None) -> bool:
        if self._action == Action.FLY and self._end_speed > 0.0:
            return self.vehicle.passing(self._target)  # flown through: the next leg begins there
        ok = radius is not None and math.isfinite(radius) and radius > 0
        return self.vehicle.reached(self._target, radius if ok else self._p("NAV_ACC_RAD"))

    def _guide(self, t_s: float) -> None:
        """Turn the action into the vehicle's command for this tick."""
        v, action = self.vehicle, self._action
        if not self.armed or action == Action.IDLE:
            v.idle(self._target, self._yaw)
        elif action == Action.LAND:
            v.land(self._target, self._yaw)
        elif action == Action.ATTITUDE:
            v.attitude(*self._attitude[:2], self._yaw, self._attitude[2])
        elif action == Action.FLY:
            v.head_for(t_s, self._target, self._speed, self._yaw, self._motion, self._end_speed)

    # --- the tick ---------------------------------------------------------------------

    def tick(self, t_s: float, wall_s: float | None = None) -> None:
        """One control tick at simulated time ``t_s`` (and wall time ``wall_s``, which only
        the GCS link's loss looks at)."""
        self.t_s, self._wall_s = t_s, wall_s
        self._apply_params()
        self._failsafes(t_s)
        if self.armed:
            self._progress(t_s)
        self._guide(t_s)
        self.vehicle.step(t_s)
        self._drain_battery()
        if self.armed:
            self._after_step(t_s)

    def _drain_battery(self) -> None:
        self.battery.step(self.dt_s, self.vehicle.current_a(self.armed))

    def _after_step(self, t_s: float) -> None:
        """Take-off, touchdown and auto-disarm bookkeeping once a flying vehicle has moved."""
        if not self.airframe.flies:
            return
        v = self.vehicle
        if not v.on_ground:
            self._took_off = True
        if self._action == Action.LAND:
            landed = v.touched_down
        else:  # PX4's land detector, in every mode: back on the floor with the motors near idle
            landed = self._took_off and v.on_ground and v.throttle < LANDED_THROTTLE
            if not landed:
                self._touchdown_s = None
        if landed:
            if self._touchdown_s is None:
                self._touchdown_s = t_s
                self._say(mav.MAV_SEVERITY_INFO, "Landing detected")
            if t_s - self._touchdown_s >= self._p("COM_DISARM_LAND"):
                self.disarm(t_s, why="landed")
                self._landed_done(t_s)
        wait = self._p("COM_DISARM_PRFLT")
        if self.armed and not self._took_off and self._action == Action.IDLE and wait > 0 and t_s - self._armed_s > wait:
            self.disarm(t_s, why="no takeoff")

    def _landed_done(self, t_s: float) -> None:
        """After a landing's disarm: a mission that ended with it is complete."""
        if self.mode is Mode.MISSION and self.mission.state == mav.MISSION_STATE_ACTIVE:
            self._events.append(ItemReached(self.mission.seq))
            self.mission.finish()

    def _progress(self, t_s: float) -> None:
        """Advance the phases of TAKEOFF, RETURN, MISSION, OFFBOARD and CONSENSUS."""
        mode = self.mode
        if mode is Mode.TAKEOFF:
            self.takeoff.step(t_s)
        elif mode is Mode.RETURN:
            self.rtl.step(t_s)
        elif mode is Mode.MISSION:
            self.mission.step(t_s)
        elif mode is Mode.OFFBOARD:
            self.offboard.step(t_s)
        elif mode is Mode.ORBIT:
            self.orbit.step(t_s)
        elif mode in PILOT_MODES:
            self.pilot.step(t_s)
        elif mode is Mode.FOLLOW:
            self.follow.step(t_s)
        elif mode is Mode.CONSENSUS and self.consensus is not None:
            self._carry_out(self.consensus.tick(t_s, self._onboard()))

    def _onboard(self) -> Onboard:
        """What the consensus side reads of the vehicle."""
        v = self.vehicle
        return Onboard(np.array(v.pos_enu_m, dtype=float), v.pose, float(self.params.values.get("MPC_XY_CRUISE", 1.0)),
                       v.config, v.dt_s)

    def _carry_out(self, drive: Drive) -> None:
        """Do what the consensus side asked: fly, stand, or hand the wheels to its scheme."""
        if isinstance(drive, FlyTo):
            self.fly_to(drive.position, drive.speed_mps)
        elif isinstance(drive, Stand):
            self._action = Action.IDLE
            self.vehicle.stop()
        else:
            self._action = Action.SCHEME
            if self.vehicle.scheme is not drive.scheme:
                self.vehicle.use(drive.scheme)

    # --- failsafes --------------------------------------------------------------------

    def _failsafes(self, t_s: float) -> None:
        source = self.height_source()
        if source != self._height_source:
            said, self._height_source = self._height_source, source
            if said != "":
                self._say(mav.MAV_SEVERITY_WARNING if source is not None else mav.MAV_SEVERITY_CRITICAL,
                          f"Height source: {source}" if source is not None else "Height source: none left")
        if self.failures.position_lost and self.failsafe is not Failsafe.POSITION and self.armed:
            self._come_down(t_s, Failsafe.POSITION, "Position lost")
        elif self.failsafe is Failsafe.POSITION and not self.failures.position_lost:
            self.failsafe = None
            self._say(mav.MAV_SEVERITY_INFO, "Position regained")
        battery = self.battery
        if battery.warning and not self._battery_warned:
            self._battery_warned = True
            self._say(mav.MAV_SEVERITY_WARNING, f"Low battery: {battery.state.voltage_v:.1f} V")
        if battery.failsafe and self.failsafe is not Failsafe.BATTERY and self.armed:
            self._come_down(t_s, Failsafe.BATTERY, "Battery failsafe")
        if self.armed and self.airframe.flies:
            self._fence_breach(t_s)
        if self._gcs_seen_s is None or not self.armed:
            return
        timeout = self._p("COM_DL_LOSS_T")
        silent = t_s - self._gcs_seen_s > timeout and (
            self._wall_s is None or self._gcs_seen_wall_s is None or self._wall_s - self._gcs_seen_wall_s > timeout)
        if self._link_lost_s is None and silent:
            self._link_lost_s = t_s
            if self.failsafe is None:
                self.failsafe = Failsafe.GCS_LINK
                self._say(mav.MAV_SEVERITY_CRITICAL, "GCS link lost: holding")
                if self.mode is not Mode.LAND:
                    self._enter(t_s, Mode.HOLD)
        if (self.failsafe is Failsafe.GCS_LINK and self.mode is Mode.HOLD and self.flying
                and t_s - self._link_lost_s > self._p("COM_DLL_HOLD_T")):
            self._say(mav.MAV_SEVERITY_CRITICAL, "GCS link still lost: landing")
            self._enter(t_s, Mode.LAND)

    def _fence_breach(self, t_s: float) -> None:
        """PX4's geofence failsafe: flying out of ``GF_MAX_HOR_DIST`` or above
        ``GF_MAX_VER_DIST`` does ``GF_ACTION`` once, until it is back inside."""
        here = np.array(self.vehicle.pos_enu_m, float)
        far, high = self._p("GF_MAX_HOR_DIST"), self._p("GF_MAX_VER_DIST")
        out = (far > 0 and float(np.hypot(*(here[:2] - self.home_enu_m[:2]))) > far) or (
            high > 0 and float(here[2] - self.home_enu_m[2]) > high)
        if not out or not self.flying:
            self._breached = out and self._breached
            return
        if self._breached:
            return
        self._breached = True
        action = int(self._p("GF_ACTION"))
        then = {1: "warning", 2: "holding", 3: "returning", 4: "terminating", 5: "landing"}.get(action)
        if then is None:
            return
        self._say(mav.MAV_SEVERITY_CRITICAL, f"Geofence breached: {then}")
        if action == 4:
            self.disarm(t_s, force=True, why="flight termination")
        elif action > 1:
            self._enter(t_s, {2: Mode.HOLD, 3: Mode.RETURN, 5: Mode.LAND}[action])

    def _come_down(self, t_s: float, failsafe: Failsafe, what: str) -> None:
        """Enter a failsafe that ends flying: a quadrotor lands, a robot holds."""
        self.failsafe = failsafe
        down = self.airframe.come_down
        self._say(mav.MAV_SEVERITY_CRITICAL, f"{what}: {'landing' if down is Mode.LAND else 'holding'}")
        self._enter(t_s, down)

    # --- missions (sitl.modes.mission) ----------------------------------------------------

    @property
    def missions(self) -> dict[int, list[MissionItem]]:
        """The plans uploaded, by MAV_MISSION_TYPE (mission, fence, rally)."""
        return self.mission.missions

    @property
    def mission_seq(self) -> int:
        """The current mission item."""
        return self.mission.seq

    @property
    def mission_state(self) -> int:
        """MISSION_STATE of the mission."""
        return self.mission.state

    def replace_mission(self, mission_type: int, items: list[MissionItem]) -> str | None:
        """Store an uploaded mission (fence, rally) whole, or say why not (nothing changes)."""
        return self.mission.replace(mission_type, items)

    def clear_mission(self, mission_type: int) -> None:
        """MISSION_CLEAR_ALL for one type (or MAV_MISSION_TYPE_ALL)."""
        self.mission.clear(mission_type)

    def set_current(self, t_s: float, seq: int) -> Result:
        """Make ``seq`` the current mission item (MISSION_SET_CURRENT, DO_SET_MISSION_CURRENT)."""
        return self.mission.set_current(t_s, seq)
