"""The autopilot of one vehicle: its state machine over the modes, arming, landing, and
what a mode may ask of it (it is the modes' :class:`~sitl.modes.base.Host`).

A pure state machine over simulated time: the process calls :meth:`Autopilot.tick` once
per control tick with the simulated time, and hands it every command, setpoint and
heartbeat the MAVLink face decodes; it never reads a clock or touches a socket. It looks
like PX4 to clients (modes, command semantics, parameter names where PX4 has one) and
drives a :mod:`sitl.vehicle` backend through its :class:`~sitl.guidance.Guidance`. What
each mode does is said in its module of :mod:`sitl.modes`; the commands are in
:mod:`sitl.autopilot_commands`, the failsafes in :mod:`sitl.autopilot_failsafes`, the
parameters in :mod:`sitl.autopilot_params`, PX4's land detector in :mod:`sitl.land_detector`
and the geofence in :mod:`sitl.fence`.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np

from mission.clock import lost
from mission.dialect import concord as mav
from mission.dialect.concord import CONCORD_STATE_READY
from mission.frames import GeoOrigin
from mission.vocabulary import Controller, Kind
from mission.wire.modes import Mode
from sitl.autopilot_commands import carry_out
from sitl.autopilot_failsafes import FailsafeWatch
from sitl.autopilot_params import ParamWatch, build_params
from sitl.autopilot_types import (
    ACCEPTED,
    MAX_DISTANCE_M,
    Action,
    Command,
    Event,
    Failsafe,
    Onboard,
    Phase,
    Result,
    StatusText,
    Telemetry,
    airframe_for,
    denied,
    finite_vector,
    unsupported,
)
from sitl.failures import Failures
from sitl.fence import fence_problem
from sitl.guidance import Guidance
from sitl.land_detector import LandDetector
from sitl.missionplan import AMSL_FRAMES, RELATIVE_FRAMES, MissionItem
from sitl.modes import MODES, FlightMode
from sitl.modes.base import ConsensusSide, Sticks
from sitl.modes.follow import FollowMode, TargetReport
from sitl.modes.mission import MissionMode
from sitl.modes.offboard import OffboardMode
from sitl.modes.orbit import OrbitMode
from sitl.modes.rtl import ReturnMode
from sitl.modes.takeoff import TakeoffMode
from sitl.outputs import ActuatorSet
from sitl.params import ParamStore
from sitl.vehicle import BACKENDS, VehicleBackend  # light: QuadVehicle loads numba when built

M = TypeVar("M", bound=FlightMode)


class Autopilot:
    """One vehicle's autopilot.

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
    airframe
        An airframe's name of :data:`~sitl.autopilot_types.AIRFRAMES` (None: the kind's default).
    """

    def __init__(self, kind: Kind, start=(0.0, 0.0, 0.0), origin: GeoOrigin = GeoOrigin(),
                 controller: Controller = Controller.ISMC, state_dir=None, overrides: dict[str, float] | None = None,
                 seed: int = 0, payload_kg: float = 0.0,
                 payload_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0), airframe: str | None = None) -> None:
        if kind not in tuple(Kind):
            raise ValueError("kind is 'quad' or 'rover'")
        self.kind, self.origin = Kind(kind), origin
        self.airframe = airframe_for(self.kind, airframe)
        if payload_kg and not self.airframe.flies:
            raise ValueError("a payload is a quadrotor's: a ground robot carries none")
        self.params = ParamStore(build_params(self.kind, controller, self.airframe), state_dir)
        for name, value in (overrides or {}).items():
            self.params.set(name, value)
        x, y, heading = (float(v) for v in start)
        px, py, pz = (float(v) for v in payload_offset_m)
        self.vehicle: VehicleBackend = BACKENDS[self.kind].from_params(
            (x, y, 0.0), heading, self.params.values, seed, payload=(payload_kg, (px, py, pz)), airframe=self.airframe)
        self.dt_s = self.vehicle.dt_s
        self.battery = ParamWatch.new_battery(self.kind, self.params.values)
        self.t_s = 0.0
        self.armed = False
        self.mode = Mode.HOLD
        self.home_enu_m = np.array([x, y, 0.0])
        self.guidance = Guidance(self.vehicle, self.airframe, self.params, heading)  #: the modes' setpoint sink
        self.actuators = ActuatorSet()  #: what DO_SET_ACTUATOR set, for the spare outputs
        self.failsafe: Failsafe | None = None
        self.failures = Failures.none(self.kind)  #: what MAV_CMD_INJECT_FAILURE has failed
        #: the vehicle's side of a consensus mission (set by :func:`sitl.consensus.install`)
        self.consensus: ConsensusSide | None = None
        self.concord_ignored = 0
        self.watch = FailsafeWatch(self)  #: the failsafes' state
        self._events: list[Event] = []
        self._sticks: Sticks | None = None  #: the last MANUAL_CONTROL
        self._sticks_wall_s: float | None = None  #: the wall time of the tick they came in
        self.wall_s: float | None = None  #: the wall time of this tick, if the caller says
        self.land_detector = LandDetector(self)
        self.param_watch = ParamWatch(self)  #: carries parameter changes into the vehicle and battery
        self.modes: dict[Mode, FlightMode] = {}  #: every mode's flight mode (one object may fly several)
        for cls in MODES:
            flown = cls(self)
            self.modes.update(dict.fromkeys(cls.modes, flown))
        self.mission: MissionMode = self._mode(Mode.MISSION, MissionMode)  #: the plans uploaded and their executor
        self.takeoff: TakeoffMode = self._mode(Mode.TAKEOFF, TakeoffMode)
        self.rtl: ReturnMode = self._mode(Mode.RETURN, ReturnMode)
        self.orbit: OrbitMode = self._mode(Mode.ORBIT, OrbitMode)
        self.offboard: OffboardMode = self._mode(Mode.OFFBOARD, OffboardMode)
        self.follow: FollowMode = self._mode(Mode.FOLLOW, FollowMode)

    def _mode(self, mode: Mode, cls: type[M]) -> M:
        flown = self.modes[mode]
        assert isinstance(flown, cls)
        return flown

    # --- parameters -------------------------------------------------------------------

    def param(self, name: str) -> float:
        """A parameter's value now."""
        return self.params.values[name]

    # --- events ---------------------------------------------------------------------

    def say(self, severity: int, text: str) -> None:
        """A STATUSTEXT for the face to send."""
        self._events.append(StatusText(severity, text))

    def emit(self, event: Event) -> None:
        """An event for the face (MISSION_ITEM_REACHED, MISSION_CURRENT now)."""
        self._events.append(event)

    def drain_events(self) -> list[Event]:
        """Events since the last call (STATUSTEXT, MISSION_ITEM_REACHED, MISSION_CURRENT now)."""
        events, self._events = self._events, []
        return events

    # --- state ------------------------------------------------------------------------

    @property
    def flying(self) -> bool:
        """A quadrotor off the floor (never true for a robot)."""
        return self.airframe.flies and not self.vehicle.on_ground

    @property
    def on_ground(self) -> bool:
        """On the floor (a robot always is)."""
        return self.vehicle.on_ground

    @property
    def position_enu_m(self) -> np.ndarray:
        """Where the vehicle is (a copy), m."""
        return np.array(self.vehicle.pos_enu_m, float)

    @property
    def velocity_enu_mps(self) -> np.ndarray:
        return np.array(self.vehicle.vel_enu_mps, float)

    @property
    def hover_thrust(self) -> float:
        """The collective thrust fraction that hovers (a quadrotor's estimate; 0 for a robot)."""
        return self.vehicle.hover_thrust

    @property
    def euler_flu_rad(self) -> np.ndarray:
        """Roll, pitch, yaw of the body (FLU) in the arena (ENU), rad."""
        return np.array(self.vehicle.euler_flu_rad, float)

    @property
    def battery_failsafe(self) -> bool:
        return self.battery.failsafe

    def landed_state(self) -> int:
        """MAV_LANDED_STATE as PX4 reports it (a robot is always on the ground)."""
        g = self.guidance
        climbing = g.action == Action.FLY and g.phase in (Phase.TAKEOFF, Phase.MISSION_TAKEOFF)
        if not self.airframe.flies or not self.armed:
            return mav.MAV_LANDED_STATE_ON_GROUND
        if self.vehicle.on_ground:
            return mav.MAV_LANDED_STATE_TAKEOFF if g.action == Action.FLY else mav.MAV_LANDED_STATE_ON_GROUND
        if g.action == Action.LAND:
            return mav.MAV_LANDED_STATE_LANDING
        return mav.MAV_LANDED_STATE_TAKEOFF if climbing else mav.MAV_LANDED_STATE_IN_AIR

    def sensors_ok(self) -> bool:
        """The simulated sensors are healthy unless a sensor failure was injected."""
        return self.failures.unhealthy == 0

    def prearm_problem(self) -> str | None:
        """Why arming would be refused now, or None."""
        if not self.sensors_ok():
            return "sensors not healthy"
        if self.battery.failsafe or self.battery.voltage_v < self.param("BAT_WARN_V"):
            return f"battery low ({self.battery.voltage_v:.1f} V)"
        if self.flying:
            return "not on the ground"
        return self.modes[self.mode].problem(self.mode)

    def telemetry(self, full: bool = True) -> Telemetry:
        """A snapshot of what the face streams; not ``full``: without sitl.face_streams.FULL's truth and outputs."""
        v, items, servo = self.vehicle, self.missions[mav.MAV_MISSION_TYPE_MISSION], self.vehicle.servo_pwm_us
        outputs = self.actuators.pulses(servo, self.params.values, self.armed) if full else ()
        return Telemetry(
            time_s=self.t_s, pos_enu_m=np.array(v.pos_enu_m, float), vel_enu_mps=np.array(v.vel_enu_mps, float),
            euler_flu_rad=np.array(v.euler_flu_rad, float), rates_flu_rps=np.array(v.rates_flu_rps, float),
            specific_force_flu_mps2=v.specific_force_flu_mps2, armed=self.armed, mode=self.mode,
            landed_state=self.landed_state(), home_enu_m=self.home_enu_m.copy(), battery=self.battery.state,
            servo_pwm_us=servo, outputs_us=tuple(outputs), throttle_pct=100.0 * v.throttle,
            mission_seq=self.mission_seq, mission_total=len(items),
            mission_state=self.mission_state, prearm_ok=self.armed or self.prearm_problem() is None,
            failsafe=self.failsafe, orbit=self.orbit.circle if self.mode is Mode.ORBIT else None,
            attitude_target_flu_rad=v.attitude_target_flu_rad, truth=getattr(v, "truth", None) if full else None,
            sensors_failed=self.failures.unhealthy, sensors_stuck=self.failures.stuck, full=full,
        )

    # --- inputs -----------------------------------------------------------------------

    def gcs_heartbeat(self, t_s: float, wall_s: float | None = None) -> None:
        """A HEARTBEAT from a ground station arrived (at wall time ``wall_s``, if known)."""
        self.watch.gcs_heartbeat(t_s, wall_s)

    def offboard_setpoint(self, t_s: float, pos_ned_m=None, yaw_rad=None, vel_ned_mps=None,
                          yaw_rate_rps: float | None = None, accel_ned_mps2=None) -> str | None:
        """A SET_POSITION_TARGET_*: :meth:`sitl.modes.offboard.OffboardMode.setpoint`."""
        return self.offboard.setpoint(t_s, pos_ned_m, yaw_rad, vel_ned_mps, yaw_rate_rps, accel_ned_mps2)

    def offboard_attitude(self, t_s: float, thrust: float, euler_frd_rad=None, rates_frd_rps=None) -> str | None:
        """A SET_ATTITUDE_TARGET: :meth:`sitl.modes.offboard.OffboardMode.attitude`."""
        return self.offboard.attitude(t_s, thrust, euler_frd_rad, rates_frd_rps)

    def follow_target(self, report: TargetReport) -> None:
        """A FOLLOW_TARGET: :meth:`sitl.modes.follow.FollowMode.report` (a robot ignores it)."""
        if self.airframe.flies:
            self.follow.report(report)

    def manual_control(self, t_s: float, pitch: float, roll: float, throttle: float, yaw: float) -> str | None:
        """A MANUAL_CONTROL's sticks (fractions of full deflection); why not taken, or None."""
        sticks = Sticks.checked(t_s, pitch, roll, throttle, yaw)
        if sticks is None:
            return "sticks out of range"
        self._sticks, self._sticks_wall_s = sticks, self.wall_s
        return None

    def sticks(self, t_s: float) -> Sticks | None:
        """The last sticks if they came within ``COM_RC_LOSS_T`` (simulated time, or the wall
        time of their client: :func:`~mission.clock.lost`), else None."""
        s = self._sticks
        if s is None or lost(self.param("COM_RC_LOSS_T"), s.t_s, self._sticks_wall_s, t_s, self.wall_s):
            return None
        return s

    def on_concord(self, t_s: float, msg: mav.MAVLink_message) -> None:
        """A Concord dialect message for this vehicle, for its consensus side."""
        if self.consensus is None:
            self.concord_ignored += 1
            return
        self.consensus.handle(t_s, msg)

    def concord_outbox(self) -> list[mav.MAVLink_message]:
        """Concord messages the consensus side wants sent to the ground station."""
        return [] if self.consensus is None else self.consensus.outbox(self.t_s)

    def command(self, t_s: float, cmd: Command) -> Result:
        """Carry out a COMMAND_LONG / COMMAND_INT (:mod:`sitl.autopilot_commands`); the
        result is what COMMAND_ACK says."""
        return carry_out(self, t_s, cmd)

    def set_failures(self, failures: Failures) -> None:
        """Make ``failures`` the injected failures (said when they change)."""
        was = self.failures
        self.failures = failures
        self.vehicle.fail(failures.position, failures.motors)
        if failures != was:
            self.say(mav.MAV_SEVERITY_WARNING, f"Failures: {failures.describe()}")

    # --- where points are, and the fence ----------------------------------------------

    def command_position(self, cmd: Command) -> np.ndarray:
        """The arena point of a command's latitude, longitude and altitude (in degrees,
        :meth:`Command.in_degrees`, already within range): NaN keeps the present horizontal
        position, or the present altitude; the altitude is above home in a relative frame,
        else AMSL."""
        lat, lon, alt = cmd.params[4], cmd.params[5], cmd.params[6]
        here = None if math.isnan(lat) or math.isnan(lon) else (lat, lon)
        return self._point(here, None if math.isnan(alt) else alt, cmd.frame in RELATIVE_FRAMES)

    def item_position(self, item: MissionItem) -> np.ndarray:
        """The arena point of a mission item (lat/lon 0, 0 means where the vehicle is; the
        altitude is above home in a relative frame, AMSL in a global one, else the present)."""
        where = None if item.here else (item.x / 1e7, item.y / 1e7)
        known = item.frame in RELATIVE_FRAMES or item.frame in AMSL_FRAMES
        return self._point(where, item.z if known else None, item.frame in RELATIVE_FRAMES)

    def _point(self, lat_lon: tuple[float, float] | None, alt_m: float | None, relative: bool) -> np.ndarray:
        """An arena point from a latitude and longitude (None: here) and an altitude (None:
        the present); a robot's is on the floor."""
        target = self.position_enu_m
        if lat_lon is not None:
            target[:2] = self.origin.to_arena(lat_lon[0], lat_lon[1], self.origin.alt_m)[:2]
        if not self.airframe.flies:
            target[2] = 0.0
        elif alt_m is not None:
            target[2] = alt_m + self.home_enu_m[2] if relative else alt_m - self.origin.alt_m
        return target

    def fence_problem(self, target_enu_m: np.ndarray) -> str | None:
        """Why the arena point is out of bounds (:func:`sitl.fence.fence_problem`), or None."""
        return fence_problem(target_enu_m, self.home_enu_m, self.params.values, self.airframe.flies)

    # --- arming and modes -------------------------------------------------------------

    def arm(self, t_s: float) -> Result:
        """Arm after the pre-arm checks; home is set where it arms (as PX4 does)."""
        if self.armed:
            return ACCEPTED
        problem = self.prearm_problem()
        if problem is not None:
            return denied(f"Arming denied: {problem}")
        self.armed = True
        self.land_detector.armed(t_s)
        self.home_enu_m = self.position_enu_m  # a robot's z is the floor's
        self.say(mav.MAV_SEVERITY_INFO, "Armed")
        self.enter(t_s, self.mode)
        return ACCEPTED

    def disarm(self, t_s: float, force: bool = False, why: str = "") -> Result:
        """Disarm; a flying quadrotor only when forced (it falls)."""
        if not self.armed:
            return ACCEPTED
        if self.flying and not force:
            return denied("Disarming denied: in the air (force with 21196)")
        self.armed = False
        self.guidance.stand()
        self.say(mav.MAV_SEVERITY_INFO, f"Disarmed{': ' + why if why else ''}")
        return ACCEPTED

    def entry_problem(self, mode: Mode) -> str | None:
        """Why ``mode`` cannot be entered now, or None: a failsafe that ends flying (battery,
        position) takes only landing (a robot: holding), and each mode has its own."""
        if self.failsafe is not None and self.failsafe.ends_flight and mode not in self.airframe.failsafe_modes:
            return f"{self.failsafe} failsafe"
        return self.modes[mode].problem(mode)

    def set_mode(self, t_s: float, mode: Mode | None) -> Result:
        """Switch to ``mode`` if it can be entered now."""
        if mode is None:
            return unsupported("unknown mode")
        if mode is self.mode:
            if mode is Mode.CONSENSUS and self.consensus is not None and self.consensus.state == CONCORD_STATE_READY:
                self.consensus.start(t_s)  # a new consensus mission loaded while in the mode
            return ACCEPTED
        problem = self.entry_problem(mode)
        if problem is not None:
            return denied(f"{mode.label}: {problem}")
        if mode in (Mode.TAKEOFF, Mode.CONSENSUS) and not self.armed:
            return denied(f"{mode.label}: arm first")  # entering CONSENSUS starts its mission clock
        return self.enter(t_s, mode)

    def enter(self, t_s: float, mode: Mode) -> Result:
        """Start ``mode`` from the present state, without the entry checks (a mode's own
        end, a failsafe, a re-plan after arming)."""
        if mode is not self.mode:
            self.modes[self.mode].leave(t_s)
        self.mode = mode
        flown = self.modes[mode]
        self.guidance.reset(keep_plan=flown.keeps_plan)
        flown.start(t_s, mode)
        return ACCEPTED

    def fly_to(self, target_enu_m, speed_mps: float | None = None) -> None:
        """Head for ``target_enu_m`` at ``speed_mps`` (the cruise speed if None): what a
        consensus mission's quadrotor side calls at its ticks. A non-finite target, or one
        outside the fence, is ignored."""
        target = finite_vector(target_enu_m, MAX_DISTANCE_M)
        if target is None or target is False or self.fence_problem(target) is not None:
            return
        if speed_mps is not None and math.isfinite(speed_mps) and speed_mps > 0:
            self.guidance.speed = float(speed_mps)
        self.guidance.fly(target)

    def onboard(self) -> Onboard:
        """What the consensus side reads of the vehicle."""
        v = self.vehicle
        return Onboard(self.position_enu_m, v.pose, float(self.params.values.get("MPC_XY_CRUISE", 1.0)), v.config,
                       v.dt_s)

    def tick(self, t_s: float, wall_s: float | None = None) -> None:
        """One control tick at ``t_s`` (wall time ``wall_s``: only outside clients' input losses look at it);
        a host in lockstep steps its quadrotors together between the two halves (sitl.process.step_together)."""
        self.tick_start(t_s, wall_s)
        self.vehicle.step(t_s)
        self.tick_end(t_s)

    def tick_start(self, t_s: float, wall_s: float | None = None) -> None:
        """A tick up to the vehicle's step: parameters, failsafes, the mode, guidance."""
        self.t_s, self.wall_s = t_s, wall_s
        self.param_watch.tick()
        self.watch.tick(t_s, wall_s)
        if self.armed:
            self.modes[self.mode].step(t_s)
        self.guidance.command(t_s, self.armed)

    def tick_end(self, t_s: float) -> None:
        """A tick after the vehicle's step: the battery's draw, the land detector."""
        self.vehicle.draw(self.battery, self.dt_s, self.armed)
        if self.armed and self.airframe.flies:
            self.land_detector.after_step(t_s)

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
