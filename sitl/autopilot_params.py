"""The autopilot's parameters: every tunable of a vehicle, PX4's names where PX4 has one."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from mission.dialect import concord as mav
from mission.vocabulary import Controller, Kind
from sitl.autopilot_types import DEFAULT_AIRFRAME, MAX_DISTANCE_M, Airframe
from sitl.battery import Battery, pack_for
from sitl.failures import Failures
from sitl.outputs import output_params
from sitl.params import INT32, ParamDef

if TYPE_CHECKING:
    from sitl.autopilot import Autopilot

BATTERY_PARAMS = ("BAT1_CAPACITY", "BAT1_N_CELLS", "BAT_WARN_V", "BAT_FS_V")
MAX_ALTITUDE_M = 1000.0  #: no target or home higher, whatever the fence (GF_MAX_VER_DIST's maximum)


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
        # PX4's mavlink -r / MAV_0_RATE: a swarm's launcher gives each vehicle its share of what
        # one ground station can take in (gcs.launcher.plan.FLEET_GCS_BYTES_S)
        ParamDef("MAV_0_RATE", 0.0, minimum=0.0, maximum=4_000_000.0,
                 description="GCS link data rate, B/s of simulated time (0: unlimited): streams but HEARTBEAT "
                 "slowed in proportion when they need more"),
        ParamDef("MAV_1_RATE", 0.0, minimum=0.0, maximum=4_000_000.0,
                 description="API link data rate, B/s of simulated time (0: unlimited), as MAV_0_RATE"),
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
    from sitl.flight import ISMC_DELTA, ISMC_RHO
    from sitl.flight_gains import Tuning

    t, e = Tuning(), airframe.flight_envelope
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
        ParamDef("MPC_MAN_TILT_MAX", 35.0, minimum=1.0, maximum=35.0,
                 description="Altitude mode: tilt at full stick, deg"),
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


class ParamWatch:
    """Carries ``ap``'s parameter changes into its controller, battery and failures, once a
    tick (ParamStore replaces its ``values`` at every set, so an unchanged one is skipped)."""

    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap
        self._seen = ap.params.values
        self._key = self._tuning()

    @staticmethod
    def new_battery(kind: Kind, params: Mapping[str, float]) -> Battery:
        """A full battery of ``kind``'s pack as the ``BAT_*`` parameters describe it."""
        capacity, cells, warn, failsafe = (params[n] for n in BATTERY_PARAMS)
        return Battery(pack_for(kind), capacity_mah=capacity, cells=int(cells), warn_v=warn, failsafe_v=failsafe)

    def _tuning(self) -> tuple:
        values = self.ap.params.values
        return tuple(values[n] for n in (*self.ap.vehicle.tuning_params, *BATTERY_PARAMS))

    def tick(self) -> None:
        """Carry any change since the last tick: failures restored, the controller retuned, the battery rebuilt."""
        ap = self.ap
        if ap.params.values is self._seen:
            return
        self._seen = values = ap.params.values
        if values["SYS_FAILURE_EN"] == 0 and ap.failures != Failures.none(ap.kind):
            ap.set_failures(Failures.none(ap.kind))  # says "Failures: none"
        key = self._tuning()
        if key == self._key:
            return
        old, self._key = self._key, key
        warning = ap.vehicle.retune(values)
        if warning is not None:
            ap.say(mav.MAV_SEVERITY_WARNING, warning)
        if old[-4:] != key[-4:]:
            capacity, cells, warn, failsafe = (values[n] for n in BATTERY_PARAMS)
            ap.battery.reconfigure(capacity_mah=capacity, cells=int(cells), warn_v=warn, failsafe_v=failsafe)
