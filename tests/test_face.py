"""The MAVLink face of one vehicle (sitl.face), against a small fake autopilot.

The face is fed datagrams built by a pymavlink codec of the Concord dialect (system 255,
component 190, like a ground station) and writes into in-memory links, so these tests
need no sockets; :class:`sitl.link.UdpLink` has its own tests over loopback at the end.
"""

from __future__ import annotations

import math
import socket
import struct
import time
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.dialect import concord as M
from mission.frames import GeoOrigin
from mission.vocabulary import ApiAccess
from mission.wire.actuators import WHEEL_FULL_SCALE_MPS, pwm_us_to_wheel_speed
from mission.wire.modes import Mode
from mission.wire.param_encoding import ParamSet, carried_bytes, param_bytes
from sitl.autopilot import Autopilot
from sitl.autopilot_types import (
    ACCEPTED,
    BatteryState,
    Command,
    ItemReached,
    MissionChanged,
    Result,
    StatusText,
    Telemetry,
    denied,
    unsupported,
)
from sitl.face import MAX_FRAMES_PER_DATAGRAM, Face
from sitl.face_streams import DEFAULT_RATES_HZ
from sitl.failures import Failures
from sitl.link import PEER_SWITCH_S, UdpLink
from sitl.missionplan import check_items
from sitl.params import INT32, ParamDef, ParamStore

SYSID = 3
DT = 0.005
KEY = bytes(range(32))


class FakeAutopilot:
    """The autopilot API the face uses, with just enough behaviour to check the face."""

    def __init__(self, kind: str = "quad") -> None:
        self.kind = kind
        self.dt_s = DT if kind == "quad" else 0.02
        self.origin = GeoOrigin()
        self.params = ParamStore([
            ParamDef("MIS_TAKEOFF_ALT", 1.0, minimum=0.2, maximum=3.0, description="m"),
            ParamDef("BAT1_N_CELLS", 3, kind=INT32, minimum=1, maximum=16, description="cells"),
            ParamDef("NAV_ACC_RAD", 0.2, minimum=0.02, maximum=10.0, description="m"),
        ])
        self.missions = {M.MAV_MISSION_TYPE_MISSION: [], M.MAV_MISSION_TYPE_FENCE: [], M.MAV_MISSION_TYPE_RALLY: []}
        self.armed, self.mode = False, Mode.HOLD
        self.commands: list[Command] = []
        self.setpoints: list[tuple] = []
        self.yaw_rates: list[float | None] = []
        self.accels: list = []
        self.attitudes: list[tuple] = []
        self.sticks: list[tuple] = []
        self.targets: list = []
        self.gcs_beats: list[float] = []
        self.concord_in: list = []
        self.outbox: list = []
        self.events: list = []
        self.ticks = 0
        self.pos = np.array([1.0, 2.0, 3.0])
        self.vel = np.array([0.5, -0.25, 0.1])
        self.euler = np.array([0.0, 0.0, 0.0])
        self.rates = np.array([0.1, 0.2, 0.3])
        self.servo = (1500, 1510, 1520, 1530) if kind == "quad" else (1500, 1500)
        self.home: np.ndarray | None = np.zeros(3)
        self.sensors_failed = 0
        self.failures = Failures.none(kind)
        self.target = None  #: the attitude target a quadrotor reports (None: a robot)
        self.orbit = None
        self.mission_seq = 0
        self.telemetry_calls = 0

    def tick(self, t_s: float) -> None:
        self.ticks += 1

    def command(self, t_s: float, cmd: Command) -> Result:
        self.commands.append(cmd)
        if cmd.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if cmd.params[0] == 1 and self.mode is Mode.MANUAL:
                return denied("Arming denied: manual")
            self.armed = cmd.params[0] == 1
            return ACCEPTED
        if cmd.command == M.MAV_CMD_DO_SET_MODE:
            return self.set_mode(t_s, Mode.from_custom(int(cmd.params[1]), int(cmd.params[2])))
        if cmd.command == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            return self.set_current(t_s, int(cmd.params[0]))
        if cmd.command == M.MAV_CMD_INJECT_FAILURE:
            self.failures, result = self.failures.inject(self.kind, *(int(p) for p in cmd.params[:3]))
            return result
        return unsupported(f"command {cmd.command} not supported")

    def set_mode(self, t_s: float, mode: Mode | None) -> Result:
        if mode is None:
            return unsupported("unknown mode")
        self.mode = mode
        return ACCEPTED

    def offboard_setpoint(self, t_s, pos_ned_m=None, yaw_rad=None, vel_ned_mps=None, yaw_rate_rps=None,
                          accel_ned_mps2=None) -> None:
        self.setpoints.append((pos_ned_m, yaw_rad, vel_ned_mps))
        self.yaw_rates.append(yaw_rate_rps)
        self.accels.append(accel_ned_mps2)

    def manual_control(self, t_s, pitch, roll, throttle, yaw) -> None:
        self.sticks.append((pitch, roll, throttle, yaw))

    def follow_target(self, report) -> None:
        self.targets.append(report)

    def offboard_attitude(self, t_s, thrust, euler_frd_rad=None, rates_frd_rps=None) -> None:
        self.attitudes.append((thrust, euler_frd_rad, rates_frd_rps))

    def gcs_heartbeat(self, t_s: float, wall_s: float | None = None) -> None:
        self.gcs_beats.append(t_s)

    def telemetry(self, full: bool = True) -> Telemetry:
        self.telemetry_calls += 1
        items = self.missions[M.MAV_MISSION_TYPE_MISSION]
        return Telemetry(
            time_s=0.0, pos_enu_m=self.pos.copy(), vel_enu_mps=self.vel.copy(), euler_flu_rad=self.euler.copy(),
            rates_flu_rps=self.rates.copy(), specific_force_flu_mps2=np.array([0.0, 0.0, 9.8]),
            armed=self.armed, mode=self.mode,
            landed_state=M.MAV_LANDED_STATE_ON_GROUND, home_enu_m=None if self.home is None else self.home.copy(),
            battery=BatteryState(12.3, 4.5, 0.8, 500.0, (4.1, 4.1, 4.1), M.MAV_BATTERY_CHARGE_STATE_OK),
            servo_pwm_us=self.servo, throttle_pct=58.0,
            mission_seq=self.mission_seq, mission_total=len(items), mission_state=M.MISSION_STATE_NOT_STARTED,
            sensors_failed=self.sensors_failed, prearm_ok=True, failsafe=None, orbit=self.orbit,
            attitude_target_flu_rad=self.target)

    def drain_events(self) -> list:
        events, self.events = self.events, []
        return events

    def replace_mission(self, mission_type: int, items) -> str | None:
        problem = check_items(items, self.kind, mission_type)
        if problem is None:
            self.missions[mission_type] = list(items)
        return problem

    def clear_mission(self, mission_type: int) -> None:
        self.missions[mission_type] = []

    def set_current(self, t_s: float, seq: int) -> Result:
        if not 0 <= seq < len(self.missions[M.MAV_MISSION_TYPE_MISSION]):
            return Result(M.MAV_RESULT_FAILED, f"no mission item {seq}")
        self.mission_seq = seq
        return ACCEPTED

    def on_concord(self, t_s: float, msg) -> None:
        self.concord_in.append(msg)

    def concord_outbox(self) -> list:
        out, self.outbox = self.outbox, []
        return out


class Memory:
    """A link that keeps what the face writes."""

    def __init__(self) -> None:
        self.out: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.out.append(data)


class Rig:
    """A face on two memory links, a fake autopilot and a ground-station codec."""

    def __init__(self, kind: str = "quad", signing_key: bytes | None = None, speedup: float = 1.0,
                 api_access: ApiAccess | None = None) -> None:
        self.ap = FakeAutopilot(kind)
        self.links = [Memory(), Memory()]
        self.face = Face(self.ap, SYSID, self.links, signing_key=signing_key, speedup=speedup, api_access=api_access)
        self.gcs = M.MAVLink(None, 255, 190)
        self.parser = [M.MAVLink(None, 255, 190), M.MAVLink(None, 255, 190)]
        for p in self.parser:
            p.robust_parsing = True
        self.t = 0.0
        self.step = 0

    def frame(self, msg) -> bytes:
        return msg.pack(self.gcs)

    def send(self, msg, link: int = 0) -> None:
        self.face.receive(link, msg if isinstance(msg, bytes) else self.frame(msg), self.t)

    def run(self, seconds: float) -> None:
        for _ in range(int(round(seconds / self.ap.dt_s))):
            self.t = self.step * self.ap.dt_s
            self.ap.tick(self.t)
            self.face.tick(self.t)
            self.step += 1
        self.t = self.step * self.ap.dt_s

    def received(self, link: int = 0, kind: str | None = None) -> list:
        """Messages the face wrote on ``link`` since the last call (of type ``kind`` only, if given)."""
        out = []
        for data in self.links[link].out:  # a datagram holds one or more frames
            out.extend(self.parser[link].parse_buffer(data) or [])
        self.links[link].out.clear()
        return [m for m in out if kind is None or m.get_type() == kind]


def long(target: int, command: int, *params: float, component: int = 1):
    p = list(params) + [0.0] * (7 - len(params))
    return M.MAVLink_command_long_message(target, component, command, 0, *p)


def acks(msgs) -> list:
    return [m for m in msgs if m.get_type() == "COMMAND_ACK"]


# --- heartbeat and streams ------------------------------------------------------------


def test_heartbeat_says_px4_vehicle_from_component_1_on_both_links():
    rig = Rig("quad")
    rig.run(DT)
    for link in (0, 1):
        (hb,) = rig.received(link, "HEARTBEAT")
        assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4)
        assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode == Mode.HOLD.custom_mode and hb.system_status == M.MAV_STATE_STANDBY
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (SYSID, 1)
    rover = Rig("rover")
    rover.run(0.02)
    assert rover.received(0, "HEARTBEAT")[0].type == M.MAV_TYPE_GROUND_ROVER


def test_default_stream_rates_in_sim_time():
    rig = Rig("quad")
    rig.run(10.0)
    counts = Counter(m.get_type() for m in rig.received(0))
    expected = {M.mavlink_map[mid].msgname: round(10 * hz) for mid, hz in DEFAULT_RATES_HZ.items()
                if hz and mid not in (M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS,  # only while orbiting
                                      M.MAVLINK_MSG_ID_ATTITUDE_TARGET)}  # only with an attitude loop
    assert counts == Counter(expected)
    for name in ("HEARTBEAT", "SYS_STATUS", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "GPS_RAW_INT",
                 "EXTENDED_SYS_STATE", "BATTERY_STATUS", "VFR_HUD", "HOME_POSITION", "SERVO_OUTPUT_RAW",
                 "MISSION_CURRENT"):
        assert counts[name] >= 5, name
    rover = Rig("rover")
    rover.run(10.0)
    assert Counter(m.get_type() for m in rover.received(0)) == Counter(expected)  # the same streams


def test_the_api_link_streams_at_px4s_onboard_rates_once_a_client_is_heard():
    """PX4 SITL's API port is an "onboard" link: MAVSDK takes the autopilot's clock from its
    50 Hz ATTITUDE_QUATERNION. A rate the client set itself stays; the GCS link is unchanged."""
    rig = Rig("quad")
    rig.send(long(SYSID, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 500000), link=1)
    rig.received(1)
    rig.run(2.0)
    api = Counter(m.get_type() for m in rig.received(1))
    gcs = Counter(m.get_type() for m in rig.received(0))
    assert api["ATTITUDE_QUATERNION"] == 100 and api["ATTITUDE"] == 200 and api["GLOBAL_POSITION_INT"] == 100
    assert api["LOCAL_POSITION_NED"] == 4  # asked for at 2 Hz: not raised to 30
    assert gcs["ATTITUDE_QUATERNION"] == 2 * DEFAULT_RATES_HZ[M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION]


def test_telemetry_is_fetched_only_when_a_stream_is_due():
    rig = Rig("quad")
    rig.run(10.0)
    fastest = max(DEFAULT_RATES_HZ.values())
    assert rig.ap.telemetry_calls <= 10 * fastest + 20  # the fastest stream sets the pace, not the 200 Hz tick


def test_frames_are_converted_to_ned_and_global():
    rig = Rig("quad")
    rig.ap.euler = np.array([0.1, 0.2, 0.0])  # heading 0: facing East (+x)
    rig.run(DT)
    msgs = rig.received(0)
    get = {m.get_type(): m for m in msgs}
    att, lpos, gpos = get["ATTITUDE"], get["LOCAL_POSITION_NED"], get["GLOBAL_POSITION_INT"]
    assert att.roll == pytest.approx(0.1) and att.pitch == pytest.approx(-0.2)
    assert att.yaw == pytest.approx(math.pi / 2)  # East is yaw +90° in NED
    assert (att.rollspeed, att.pitchspeed, att.yawspeed) == pytest.approx((0.1, -0.2, -0.3))
    assert (lpos.x, lpos.y, lpos.z) == pytest.approx((2.0, 1.0, -3.0))
    assert (lpos.vx, lpos.vy, lpos.vz) == pytest.approx((-0.25, 0.5, -0.1))
    lat, lon, alt = GeoOrigin().to_global(np.array([1.0, 2.0, 3.0]))
    assert gpos.lat == round(float(lat) * 1e7) and gpos.lon == round(float(lon) * 1e7)
    assert gpos.alt == 491000 and gpos.relative_alt == 3000 and gpos.hdg == 9000
    assert (gpos.vx, gpos.vy, gpos.vz) == (-25, 50, -10)
    q = get["ATTITUDE_QUATERNION"]
    assert q.q1**2 + q.q2**2 + q.q3**2 + q.q4**2 == pytest.approx(1.0)
    gps = get["GPS_RAW_INT"]
    assert gps.fix_type == M.GPS_FIX_TYPE_3D_FIX and gps.satellites_visible >= 8
    servo = get["SERVO_OUTPUT_RAW"]
    assert (servo.servo1_raw, servo.servo4_raw) == (1500, 1530)
    bat = get["BATTERY_STATUS"]
    assert list(bat.voltages[:4]) == [4100, 4100, 4100, 65535] and bat.current_battery == 450


def test_sys_status_health_follows_the_failed_sensors():
    rig = Rig("quad")
    rig.run(DT)
    (ok,) = rig.received(0, "SYS_STATUS")
    need = M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG \
        | M.MAV_SYS_STATUS_SENSOR_GPS
    assert ok.onboard_control_sensors_present & need == need and ok.onboard_control_sensors_health & need == need
    assert ok.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert ok.voltage_battery == 12300 and ok.battery_remaining == 80
    rig.ap.sensors_failed = need
    rig.run(1.0)
    (bad,) = rig.received(0, "SYS_STATUS")
    assert bad.onboard_control_sensors_health & need == 0


def test_new_home_is_sent_at_once():
    rig = Rig("quad")
    rig.run(0.1)
    rig.received(0)
    rig.ap.home = np.array([5.0, 0.0, 0.0])
    rig.run(0.1)
    homes = rig.received(0, "HOME_POSITION")
    assert len(homes) == 1 and homes[0].y == pytest.approx(5.0)


def test_set_message_interval_per_link_and_get_message_interval():
    rig = Rig("quad")
    rig.run(DT)
    rig.received(0), rig.received(1)
    rig.send(long(SYSID, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 500000))
    rig.send(long(SYSID, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GPS_RAW_INT, -1))
    rig.send(long(SYSID, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE))
    rig.send(long(SYSID, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GPS_RAW_INT))
    rig.send(long(SYSID, M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 100000))
    msgs = rig.received(0)
    assert [a.result for a in acks(msgs)] == [0, 0, 0, 0, M.MAV_RESULT_UNSUPPORTED]
    intervals = {m.message_id: m.interval_us for m in msgs if m.get_type() == "MESSAGE_INTERVAL"}
    assert intervals == {M.MAVLINK_MSG_ID_ATTITUDE: 500000, M.MAVLINK_MSG_ID_GPS_RAW_INT: -1}
    rig.run(10.0)
    counts = Counter(m.get_type() for m in rig.received(0))
    assert counts["ATTITUDE"] == 20 and counts["GPS_RAW_INT"] == 0
    other = Counter(m.get_type() for m in rig.received(1))
    default = DEFAULT_RATES_HZ[M.MAVLINK_MSG_ID_ATTITUDE]
    assert other["ATTITUDE"] == 10 * default and other["GPS_RAW_INT"] == 10 * DEFAULT_RATES_HZ[24]
    rig.send(long(SYSID, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 0))  # back to the default
    rig.run(1.0)
    assert Counter(m.get_type() for m in rig.received(0))["ATTITUDE"] == default


def test_request_message_sends_it_once_or_says_unsupported():
    rig = Rig("quad")
    rig.send(long(SYSID, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
    rig.send(long(SYSID, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION))
    rig.send(long(SYSID, M.MAV_CMD_REQUEST_MESSAGE, 12345))
    msgs = rig.received(0)
    (version,) = [m for m in msgs if m.get_type() == "AUTOPILOT_VERSION"]
    for cap in (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
                M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT, M.MAV_PROTOCOL_CAPABILITY_MAVLINK2):
        assert version.capabilities & cap
    assert version.uid & 0xFF == SYSID
    assert [m.get_type() for m in msgs].count("HOME_POSITION") == 1
    assert [a.result for a in acks(msgs)] == [0, 0, M.MAV_RESULT_UNSUPPORTED]
    rig.ap.home = None
    rig.send(long(SYSID, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION))
    assert acks(rig.received(0))[0].result == M.MAV_RESULT_FAILED
    rig.send(long(0, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1))  # broadcast is fine for this one
    assert "AUTOPILOT_VERSION" in [m.get_type() for m in rig.received(0)]


@pytest.mark.parametrize("kind", ["quad", "rover"])
def test_servo_output_raw_interval_and_request_for_both_kinds(kind):
    rig = Rig(kind)
    servo = M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW
    rig.send(long(SYSID, M.MAV_CMD_GET_MESSAGE_INTERVAL, servo))
    rig.send(long(SYSID, M.MAV_CMD_SET_MESSAGE_INTERVAL, servo, 50000))  # 20 Hz
    rig.send(long(SYSID, M.MAV_CMD_REQUEST_MESSAGE, servo))
    msgs = rig.received(0)
    assert [a.result for a in acks(msgs)] == [0, 0, 0]
    assert [m.interval_us for m in msgs if m.get_type() == "MESSAGE_INTERVAL"] == [200000]
    assert len([m for m in msgs if m.get_type() == "SERVO_OUTPUT_RAW"]) == 1
    rig.run(2.0)
    assert len(rig.received(0, "SERVO_OUTPUT_RAW")) == 40
    rig.send(long(SYSID, M.MAV_CMD_SET_MESSAGE_INTERVAL, servo, -1))
    rig.run(2.0)
    assert not rig.received(0, "SERVO_OUTPUT_RAW") and len(rig.received(1, "SERVO_OUTPUT_RAW")) == 20


def _wheels_back(servo) -> tuple[float, float]:
    assert (servo.servo3_raw, servo.servo8_raw, servo.port) == (0, 0, 0)  # only the two wheels
    return pwm_us_to_wheel_speed(servo.servo1_raw), pwm_us_to_wheel_speed(servo.servo2_raw)


RESOLUTION_MPS = WHEEL_FULL_SCALE_MPS / 500  #: 1 µs of PWM


def test_a_rovers_servo_outputs_are_its_two_wheels():
    rig = Rig("rover")
    rig.ap.servo = (1250, 2000)
    rig.send(long(SYSID, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW))
    (servo,) = rig.received(0, "SERVO_OUTPUT_RAW")
    assert (servo.servo1_raw, servo.servo2_raw) == (1250, 2000)
    assert _wheels_back(servo) == pytest.approx((-0.25, 0.5))


def test_a_driven_rovers_servo_outputs_follow_its_wheels():
    ap = Autopilot("rover", start=(0.0, 0.0, 0.0))
    link = Memory()
    face = Face(ap, SYSID, [link])
    parser = M.MAVLink(None, 255, 190)
    assert ap.arm(0.0).accepted
    ap.fly_to((-0.5, 1.0, 0.0), speed_mps=0.4)  # turns left (nose first), then runs
    seen = set()
    for step in range(int(6.0 / ap.dt_s)):
        t = step * ap.dt_s
        ap.tick(t)
        face.tick(t)
        msgs = [m for data in link.out for m in parser.parse_buffer(data) or []]
        link.out.clear()
        for servo in (m for m in msgs if m.get_type() == "SERVO_OUTPUT_RAW"):
            actual = tuple(float(w[0]) for w in ap.vehicle.wheel_speeds)
            assert _wheels_back(servo) == pytest.approx(actual, abs=RESOLUTION_MPS / 2 + 1e-9)
            seen.add("turning" if actual[0] == -actual[1] != 0 else "running" if actual[0] == actual[1] != 0 else "")
    assert {"turning", "running"} <= seen


# --- commands -------------------------------------------------------------------------


def test_commands_for_us_are_acked_to_the_sender_others_ignored():
    rig = Rig("quad")
    rig.send(long(SYSID + 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    rig.send(long(0, M.MAV_CMD_COMPONENT_ARM_DISARM, 1))  # PX4 does not arm on a broadcast
    assert rig.received(0) == []
    # one for a component this system does not have (MAVSDK's winch is 169) is answered
    # UNSUPPORTED in that component's name, so that the client need not time out
    rig.send(long(SYSID, M.MAV_CMD_DO_WINCH, 1, component=M.MAV_COMP_ID_WINCH))
    received = rig.received(0)
    (ack,) = acks(received)
    assert (ack.command, ack.result, ack.get_srcComponent()) == (M.MAV_CMD_DO_WINCH, 3, M.MAV_COMP_ID_WINCH)
    assert any("no WINCH component here" in m.text for m in received if m.get_type() == "STATUSTEXT")
    assert not rig.ap.armed and rig.face.counters["not_for_us"] == 3
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    assert acks(rig.received(0))[0].get_srcComponent() == 1  # and its own answers are its own again
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 0))
    rig.run(0.5)
    rig.received(0)
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    (ack,) = acks(rig.received(0))
    assert (ack.command, ack.result, ack.target_system, ack.target_component) == (400, 0, 255, 190)
    assert rig.ap.armed
    rig.run(DT)  # an accepted command that changes the state brings the next HEARTBEAT forward
    (hb,) = rig.received(0, "HEARTBEAT")
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == M.MAV_STATE_ACTIVE
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1))  # armed already: no news, no extra HEARTBEAT
    rig.run(DT)
    assert rig.received(0, "HEARTBEAT") == []


def test_refused_command_gets_its_reason_as_statustext():
    rig = Rig("quad")
    rig.ap.mode = Mode.MANUAL
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    msgs = rig.received(0)
    assert acks(msgs)[0].result == M.MAV_RESULT_DENIED
    assert [m.text for m in msgs if m.get_type() == "STATUSTEXT"] == ["Arming denied: manual"]
    rig.send(long(SYSID, 31337))
    msgs = rig.received(0)
    assert acks(msgs)[0].result == M.MAV_RESULT_UNSUPPORTED and "31337" in msgs[-1].text


def test_command_int_keeps_x_y_as_received_and_set_mode_both_ways():
    rig = Rig("quad")
    rig.send(M.MAVLink_command_int_message(SYSID, 1, 0, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, 0.5,
                                           473977420, 85455940, 500.0))
    cmd = rig.ap.commands[-1]
    assert cmd.is_int and cmd.frame == 0 and cmd.params[4:] == (473977420.0, 85455940.0, 500.0)
    assert cmd.params[3] == pytest.approx(0.5)
    rig.send(long(SYSID, M.MAV_CMD_DO_SET_MODE, 129, 4, 4))
    assert rig.ap.mode is Mode.MISSION
    rig.received(0)
    rig.send(M.MAVLink_set_mode_message(SYSID, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Mode.RETURN.custom_mode))
    assert rig.ap.mode is Mode.RETURN
    (ack,) = acks(rig.received(0))
    assert (ack.command, ack.result) == (M.MAV_CMD_DO_SET_MODE, 0)


def test_offboard_setpoints_decode_type_mask():
    rig = Rig("quad")

    def setpoint(mask, frame=M.MAV_FRAME_LOCAL_NED, x=1.0, yaw=0.5):
        return M.MAVLink_set_position_target_local_ned_message(0, SYSID, 1, frame, mask, x, 2.0, -3.0, 0.1, 0.2,
                                                               0.3, 0, 0, 0, yaw, 0)

    rig.send(setpoint(2552))  # MAVSDK's position + yaw
    pos, yaw, vel = rig.ap.setpoints[-1]
    assert list(pos) == [1.0, 2.0, -3.0] and yaw == pytest.approx(0.5) and vel is None
    rig.send(setpoint(0b0000_1111_1100_0111))  # velocity + yaw
    pos, yaw, vel = rig.ap.setpoints[-1]
    assert pos is None and list(vel) == pytest.approx([0.1, 0.2, 0.3])
    rig.send(setpoint(2552 | 1024))  # yaw ignored too
    assert rig.ap.setpoints[-1][1] is None
    rig.ap.pos = np.array([7.0, 8.0, 5.0])
    rig.send(setpoint(2552 | 4))  # z ignored: it stays at its height (NED z −5)
    pos, _, _ = rig.ap.setpoints[-1]
    assert list(pos) == [1.0, 2.0, -5.0]
    rig.send(setpoint(0b0000_1111_1100_0111 | 16))  # vy ignored: no motion along it
    assert list(rig.ap.setpoints[-1][2]) == pytest.approx([0.1, 0.0, 0.3])
    n = len(rig.ap.setpoints)
    rig.send(setpoint(2552, frame=M.MAV_FRAME_LOCAL_ENU))
    rig.send(setpoint(2552, x=math.nan))
    rig.send(setpoint(2552, x=1e6))
    rig.send(setpoint(2552 | 1, x=math.nan))  # an ignored NaN is fine
    assert len(rig.ap.setpoints) == n + 1
    assert all(np.isfinite(rig.ap.setpoints[-1][0]))
    assert len(rig.received(0, "STATUSTEXT")) == 3


def test_body_frame_velocities_turn_with_the_heading_and_carry_a_yaw_rate():
    """MAVSDK's set_velocity_body: MAV_FRAME_BODY_NED, velocities forward/right/down, yaw
    ignored and a yaw rate used (its type_mask 0b0000_0101_1100_0111)."""
    rig = Rig("quad")
    rig.ap.euler = np.array([0.0, 0.0, 0.0])  # heading East: MAVLink yaw π/2
    body = M.MAVLink_set_position_target_local_ned_message(0, SYSID, 1, M.MAV_FRAME_BODY_NED, 0b0000_0101_1100_0111,
                                                           0, 0, 0, 1.0, 0.5, -0.2, 0, 0, 0, 0, 0.3)
    rig.send(body)
    pos, yaw, vel = rig.ap.setpoints[-1]
    assert pos is None and yaw is None and rig.ap.yaw_rates[-1] == pytest.approx(0.3)
    assert list(vel) == pytest.approx([-0.5, 1.0, -0.2])  # forward is East, right is South
    n = len(rig.ap.setpoints)
    body.yaw_rate = math.inf
    rig.send(body)
    assert len(rig.ap.setpoints) == n and "yaw rate" in rig.received(0, "STATUSTEXT")[-1].text


def test_global_setpoints_become_local_ones_in_each_altitude_frame():
    """MAVSDK's set_position_global: SET_POSITION_TARGET_GLOBAL_INT with yaw (mask 2552)."""
    rig = Rig("quad")
    rig.ap.home = np.array([0.0, 0.0, 0.5])
    lat, lon, _ = rig.ap.origin.to_global(np.array([2.0, 1.0, 0.0]))  # 2 m east, 1 m north
    for frame, alt, up in ((M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 3.0, 3.5),
                           (M.MAV_FRAME_GLOBAL_INT, rig.ap.origin.alt_m + 3.0, 3.0),
                           (M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, 3.0, 3.0)):
        rig.send(M.MAVLink_set_position_target_global_int_message(
            0, SYSID, 1, frame, 2552, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), alt,
            0, 0, 0, 0, 0, 0, 0.25, 0))
        pos, yaw, vel = rig.ap.setpoints[-1]
        assert list(pos) == pytest.approx([1.0, 2.0, -up], abs=0.02) and yaw == pytest.approx(0.25) and vel is None
    n = len(rig.ap.setpoints)
    rig.send(M.MAVLink_set_position_target_global_int_message(0, SYSID, 1, M.MAV_FRAME_GLOBAL_INT, 2552,
                                                              int(95e7), 0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0))
    rig.send(M.MAVLink_set_position_target_global_int_message(0, SYSID, 1, M.MAV_FRAME_LOCAL_NED, 2552,
                                                              0, 0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0))
    assert len(rig.ap.setpoints) == n
    texts = [m.text for m in rig.received(0, "STATUSTEXT")]
    assert any("position out of range" in t for t in texts) and any("only GLOBAL_INT" in t for t in texts)


def test_an_orbit_is_reported_while_it_is_flown():
    """ORBIT_EXECUTION_STATUS at 2 Hz while orbiting (QGroundControl draws the circle)."""
    from sitl.autopilot_types import Orbit

    rig = Rig("quad")
    rig.ap.orbit = Orbit(np.array([3.0, 0.0, 2.0]), 2.0, 1.0, False, 0)
    rig.run(2.0)
    statuses = rig.received(0, "ORBIT_EXECUTION_STATUS")
    assert len(statuses) == 4
    lat, lon, alt = rig.ap.origin.to_global(np.array([3.0, 0.0, 2.0]))
    s = statuses[-1]
    assert s.radius == -2.0  # anticlockwise
    assert (s.x, s.y) == (round(float(lat) * 1e7), round(float(lon) * 1e7)) and s.z == pytest.approx(float(alt))
    rig.ap.orbit = None
    rig.run(2.0)
    assert rig.received(0, "ORBIT_EXECUTION_STATUS") == []


def test_highres_imu_on_request_reads_like_an_imu_in_frd():
    """MAVSDK's highres_imu example asks for HIGHRES_IMU at 200 Hz (set_rate_imu)."""
    rig = Rig("quad")
    rig.send(long(SYSID, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HIGHRES_IMU, 5000))
    assert acks(rig.received(0))[0].result == M.MAV_RESULT_ACCEPTED
    rig.run(0.1)
    imus = rig.received(0, "HIGHRES_IMU")
    assert len(imus) == pytest.approx(20, abs=2)
    imu = imus[-1]
    assert (imu.xacc, imu.yacc, imu.zacc) == pytest.approx((0.0, 0.0, -9.8))  # the floor pushes up: −z in FRD
    assert (imu.xgyro, imu.ygyro, imu.zgyro) == pytest.approx((0.1, -0.2, -0.3))  # FLU rates as FRD
    assert math.hypot(imu.xmag, imu.ymag, imu.zmag) == pytest.approx(math.hypot(0.216, 0.017, 0.423), rel=1e-5)
    assert imu.pressure_alt == pytest.approx(rig.ap.origin.alt_m + 3.0)
    assert 900 < imu.abs_pressure < 1013.25


def test_a_request_for_a_message_it_does_not_make_names_it():
    """MAVSDK's gimbal plugin asks for GIMBAL_MANAGER_INFORMATION: UNSUPPORTED, by name."""
    rig = Rig("quad")
    rig.send(long(SYSID, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_GIMBAL_MANAGER_INFORMATION))
    received = rig.received(0)
    assert acks(received)[0].result == M.MAV_RESULT_UNSUPPORTED
    text = "".join(m.text for m in received if m.get_type() == "STATUSTEXT")  # 50-character chunks
    assert "REQUEST_MESSAGE: GIMBAL_MANAGER_INFORMATION not available" in text


def test_a_log_list_request_hears_there_are_no_onboard_logs():
    """MAVSDK's logfile_download asks for the log list: one LOG_ENTRY, num_logs 0."""
    rig = Rig("quad")
    rig.send(M.MAVLink_log_request_list_message(SYSID, 1, 0, 0xFFFF))
    (entry,) = rig.received(0, "LOG_ENTRY")
    assert (entry.num_logs, entry.last_log_num) == (0, 0)


def test_messages_a_vehicle_does_not_act_on_are_said_once():
    """RC overrides (MAVProxy's rc command): ignored, with the reason once."""
    rig = Rig("quad")
    for _ in range(20):
        rig.send(M.MAVLink_rc_channels_override_message(SYSID, 1, *[1500] * 8))
    texts = [m.text for m in rig.received(0, "STATUSTEXT")]
    assert texts == ["RC_CHANNELS_OVERRIDE ignored: no RC in simulation"]


def test_manual_control_reaches_the_autopilot_as_fractions_of_full_stick():
    """MAVSDK's ManualControl: x, y, r of ±1000, z (throttle) 0…1000; INT16_MAX is an axis not given."""
    rig = Rig("quad")
    rig.send(M.MAVLink_manual_control_message(SYSID, 500, -1000, 750, 250, 0))
    rig.send(M.MAVLink_manual_control_message(SYSID, 32767, 0, 32767, 0, 0))
    rig.send(M.MAVLink_manual_control_message(SYSID + 1, 1000, 0, 500, 0, 0))  # another vehicle's
    assert rig.ap.sticks == [(0.5, -1.0, 0.75, 0.25), (0.0, 0.0, 0.5, 0.0)]
    rig.send(M.MAVLink_manual_control_message(SYSID, 1001, 0, 500, 0, 0))
    assert len(rig.ap.sticks) == 2 and "beyond +-1000" in rig.received(0, "STATUSTEXT")[-1].text


def test_follow_target_reaches_the_autopilot_in_the_arena_frame():
    """MAVSDK's FollowMe: FOLLOW_TARGET with NaN velocities, or with no position (NaN's integer)."""
    rig = Rig("quad")
    lat, lon, alt = rig.ap.origin.to_global(np.array([3.0, -2.0, 1.5]))  # 3 m east, 2 m south
    nan3 = [math.nan] * 3
    rig.send(M.MAVLink_follow_target_message(0, 1, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                                             float(alt), [2.0, 0.5, -1.0], nan3, [1, *nan3], nan3, nan3, 0))
    rig.send(M.MAVLink_follow_target_message(0, 1, -2**31, -2**31, math.nan, nan3, nan3, [1, *nan3], nan3, nan3, 0))
    first, second = rig.ap.targets
    assert list(first.position) == pytest.approx([3.0, -2.0, 1.5], abs=0.02)  # 1e-7 degrees is 1 cm
    assert list(first.velocity) == pytest.approx([0.5, 2.0, 1.0])  # NED north 2, east 0.5, down −1 → ENU
    assert second.position is None and second.velocity is None


def test_acceleration_setpoints_reach_the_autopilot_in_ned():
    """MAVSDK's set_acceleration_ned: position, velocity and yaw rate ignored (2111)."""
    rig = Rig("quad")
    accel = M.MAVLink_set_position_target_local_ned_message(0, SYSID, 1, M.MAV_FRAME_LOCAL_NED, 2111,
                                                            0, 0, 0, 0, 0, 0, 1.0, -0.5, 0.2, 0.3, 0)
    rig.send(accel)
    assert rig.ap.setpoints[-1] == (None, pytest.approx(0.3), None)
    assert list(rig.ap.accels[-1]) == pytest.approx([1.0, -0.5, 0.2])
    rig.send(M.MAVLink_set_position_target_local_ned_message(0, SYSID, 1, M.MAV_FRAME_LOCAL_NED, 2111 | 512,
                                                             0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0))
    assert rig.ap.accels[-1] is None  # forces (FORCE_SET) are not taken as accelerations
    n = len(rig.ap.setpoints)
    rig.send(M.MAVLink_set_position_target_local_ned_message(0, SYSID, 1, M.MAV_FRAME_LOCAL_NED, 2111,
                                                             0, 0, 0, 0, 0, 0, 50.0, 0, 0, 0, 0))
    assert len(rig.ap.setpoints) == n and "acceleration" in rig.received(0, "STATUSTEXT")[-1].text


def test_attitude_targets_decode_the_quaternion_or_the_body_rates():
    """MAVSDK's set_attitude (rates ignored, type_mask 7) and set_attitude_rate (attitude
    ignored, 128); a thrust must come with either, and an unusable quaternion is refused."""
    from mission.frames import quaternion

    rig = Rig("quad")
    q = quaternion(math.radians(30), math.radians(-10), math.radians(90))
    rig.send(M.MAVLink_set_attitude_target_message(0, SYSID, 1, 7, q, 0, 0, 0, 0.6))
    thrust, euler, rates = rig.ap.attitudes[-1]
    assert thrust == pytest.approx(0.6) and rates is None
    assert euler == pytest.approx((math.radians(30), math.radians(-10), math.radians(90)), abs=1e-6)
    rig.send(M.MAVLink_set_attitude_target_message(0, SYSID, 1, 128 | 2, (1, 0, 0, 0), 0.1, 0.5, -0.2, 0.7))
    assert rig.ap.attitudes[-1] == (pytest.approx(0.7), None, pytest.approx([0.1, 0.0, -0.2]))
    n = len(rig.ap.attitudes)
    rig.send(M.MAVLink_set_attitude_target_message(0, SYSID, 1, 7 | 64, q, 0, 0, 0, 0.6))  # thrust ignored
    rig.send(M.MAVLink_set_attitude_target_message(0, SYSID, 1, 7, (0, 0, 0, 0), 0, 0, 0, 0.6))
    rig.send(M.MAVLink_set_attitude_target_message(0, SYSID, 1, 128, (1, 0, 0, 0), math.nan, 0, 0, 0.6))
    assert len(rig.ap.attitudes) == n
    texts = [m.text for m in rig.received(0, "STATUSTEXT")]
    assert any("need a thrust" in t for t in texts) and any("quaternion" in t for t in texts)
    assert any("body rates" in t for t in texts)


# --- parameters -----------------------------------------------------------------------


def test_param_list_is_spread_over_ticks_with_count_and_index():
    rig = Rig("quad")
    rig.run(DT)
    rig.received(0)
    rig.send(M.MAVLink_param_request_list_message(SYSID, 1))
    assert rig.received(0, "PARAM_VALUE") == []
    rig.run(5 * DT)
    values = rig.received(0, "PARAM_VALUE")
    assert [v.param_index for v in values] == [0, 1, 2] and {v.param_count for v in values} == {3}
    cells = values[1]
    assert (cells.param_id == "BAT1_N_CELLS" and cells.param_type == INT32
            and carried_bytes(cells) == param_bytes(3, INT32))
    assert rig.received(1, "PARAM_VALUE") == []


def test_param_read_by_name_and_index():
    rig = Rig("quad")
    rig.send(M.MAVLink_param_request_read_message(SYSID, 1, b"NAV_ACC_RAD", -1))
    rig.send(M.MAVLink_param_request_read_message(SYSID, 1, b"", 0))
    rig.send(M.MAVLink_param_request_read_message(SYSID, 1, b"NO_SUCH", -1))
    rig.send(M.MAVLink_param_request_read_message(SYSID, 1, b"", 99))
    values = rig.received(0, "PARAM_VALUE")
    assert [(v.param_id, v.param_index) for v in values] == [("NAV_ACC_RAD", 2), ("MIS_TAKEOFF_ALT", 0)]
    assert values[0].param_value == pytest.approx(0.2)


def test_param_set_echoes_the_stored_value_on_every_link():
    rig = Rig("quad")
    rig.send(M.MAVLink_param_set_message(SYSID, 1, b"MIS_TAKEOFF_ALT", 2.5, M.MAV_PARAM_TYPE_REAL32))
    rig.send(ParamSet(SYSID, 1, "BAT1_N_CELLS", param_bytes(6, INT32), INT32))  # PX4 bytewise
    assert rig.ap.params.get("MIS_TAKEOFF_ALT") == 2.5 and rig.ap.params.get("BAT1_N_CELLS") == 6
    rig.send(M.MAVLink_param_set_message(SYSID, 1, b"BAT1_N_CELLS", 4.0, M.MAV_PARAM_TYPE_REAL32))  # pymavlink's way
    assert rig.ap.params.get("BAT1_N_CELLS") == 4
    for link in (0, 1):
        echoes = rig.received(link, "PARAM_VALUE")
        assert [e.param_id for e in echoes] == ["MIS_TAKEOFF_ALT", "BAT1_N_CELLS", "BAT1_N_CELLS"]
        assert carried_bytes(echoes[-1]) == param_bytes(4, INT32)


def test_a_changed_parameter_is_announced_again_at_the_next_tick_as_px4_does():
    """MAVSDK's Failure plugin watches SYS_FAILURE_EN and hears only the PARAM_VALUE after the echo."""
    rig = Rig("quad")
    rig.send(M.MAVLink_param_set_message(SYSID, 1, b"MIS_TAKEOFF_ALT", 2.5, M.MAV_PARAM_TYPE_REAL32))
    rig.run(DT)
    for link in (0, 1):
        assert [e.param_id for e in rig.received(link, "PARAM_VALUE")] == ["MIS_TAKEOFF_ALT"] * 2
    rig.send(M.MAVLink_param_set_message(SYSID, 1, b"MIS_TAKEOFF_ALT", 2.5, M.MAV_PARAM_TYPE_REAL32))  # no change
    rig.run(DT)
    assert len(rig.received(0, "PARAM_VALUE")) == 1


def test_param_set_bad_name_gives_no_value_bad_value_gives_the_old_one():
    rig = Rig("quad")
    rig.send(M.MAVLink_param_set_message(SYSID, 1, b"NO_SUCH", 1.0, M.MAV_PARAM_TYPE_REAL32))
    msgs = rig.received(0)
    assert [m.get_type() for m in msgs] == ["STATUSTEXT"] and "NO_SUCH" in msgs[0].text
    for value in (99.0, math.nan):
        rig.send(M.MAVLink_param_set_message(SYSID, 1, b"MIS_TAKEOFF_ALT", value, M.MAV_PARAM_TYPE_REAL32))
    msgs = rig.received(0)
    assert [m.param_value for m in msgs if m.get_type() == "PARAM_VALUE"] == [1.0, 1.0]
    assert sum(m.get_type() == "STATUSTEXT" for m in msgs) == 2
    assert rig.ap.params.get("MIS_TAKEOFF_ALT") == 1.0


# --- missions -------------------------------------------------------------------------


def _items(n: int) -> list:
    return [M.MAVLink_mission_item_int_message(SYSID, 1, i, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                               M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0.5, 0, math.nan,
                                               473977420 + 100 * i, 85455940, 1.0) for i in range(n)]


def _upload(rig: Rig, items: list) -> list:
    """Upload ``items``; the messages that answered the last one."""
    rig.send(M.MAVLink_mission_count_message(SYSID, 1, len(items)))
    for item in items:
        (request,) = rig.received(0, "MISSION_REQUEST_INT")
        assert request.seq == item.seq
        rig.send(item)
    return rig.received(0)


def test_mission_upload_download_clear_and_set_current():
    rig = Rig("quad")
    (ack,) = _upload(rig, _items(3))
    assert ack.type == M.MAV_MISSION_ACCEPTED and (ack.target_system, ack.target_component) == (255, 190)
    assert len(rig.ap.missions[M.MAV_MISSION_TYPE_MISSION]) == 3
    rig.send(M.MAVLink_mission_request_list_message(SYSID, 1))
    (count,) = rig.received(0, "MISSION_COUNT")
    assert count.count == 3
    rig.send(M.MAVLink_mission_request_int_message(SYSID, 1, 2))
    (item,) = rig.received(0, "MISSION_ITEM_INT")
    assert (item.seq, item.x) == (2, 473977620)
    rig.send(M.MAVLink_mission_ack_message(SYSID, 1, 0))
    rig.send(M.MAVLink_mission_set_current_message(SYSID, 1, 1))
    (current,) = rig.received(0, "MISSION_CURRENT")
    assert (current.seq, current.total) == (1, 3)
    rig.send(M.MAVLink_mission_clear_all_message(SYSID, 1))
    assert rig.received(0, "MISSION_ACK")[0].type == M.MAV_MISSION_ACCEPTED
    assert rig.ap.missions[M.MAV_MISSION_TYPE_MISSION] == []


def test_a_refused_upload_keeps_the_old_mission_and_says_why():
    rig = Rig("rover")
    _upload(rig, _items(2))
    bad = _items(2)
    bad[1] = M.MAVLink_mission_item_int_message(SYSID, 1, 1, 2, M.MAV_CMD_DO_DIGICAM_CONTROL, 0, 1, 0, 0, 0, 0, 0, 0, 0)
    answer = _upload(rig, bad)
    (ack,) = [m for m in answer if m.get_type() == "MISSION_ACK"]
    assert ack.type == M.MAV_MISSION_UNSUPPORTED
    assert len(rig.ap.missions[M.MAV_MISSION_TYPE_MISSION]) == 2
    text = "".join(m.text for m in answer if m.get_type() == "STATUSTEXT")
    assert "item 1 (DO_DIGICAM_CONTROL): command not supported" in text


def test_mission_request_is_resent_in_wall_time_whatever_the_speedup():
    rig = Rig("quad", speedup=10.0)
    rig.send(M.MAVLink_mission_count_message(SYSID, 1, 2))
    assert len(rig.received(0, "MISSION_REQUEST_INT")) == 1
    rig.run(1.0)  # 0.1 s of wall time: no resend yet
    assert rig.received(0, "MISSION_REQUEST_INT") == []
    rig.run(2.0)  # 0.3 s of wall time: asked again
    again = [m for m in rig.received(0) if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
    assert len(again) == 1 and again[0].seq == 0


def test_mission_events_become_messages():
    rig = Rig("quad")
    rig.ap.events = [ItemReached(2), MissionChanged(), MissionChanged(), StatusText(M.MAV_SEVERITY_INFO, "x" * 120)]
    rig.run(DT)
    msgs = rig.received(0)
    assert [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"] == [2]
    assert sum(m.get_type() == "MISSION_CURRENT" for m in msgs) == 2  # the event's, and the 1 Hz stream's
    texts = [m for m in msgs if m.get_type() == "STATUSTEXT"]
    assert [len(m.text) for m in texts] == [50, 50, 20] and [m.chunk_seq for m in texts] == [0, 1, 2]
    assert len({m.id for m in texts}) == 1 and texts[0].id != 0


# --- time, ping, concord --------------------------------------------------------------


def test_timesync_and_ping_answers():
    rig = Rig("quad")
    rig.run(1.0)
    rig.received(0)
    rig.send(M.MAVLink_timesync_message(0, 123456789))
    rig.send(M.MAVLink_timesync_message(5, 6))  # an answer, not a request
    rig.send(M.MAVLink_ping_message(42, 7, 0, 0))
    rig.send(M.MAVLink_ping_message(42, 8, SYSID, 1))  # someone's reply to our ping: ignored
    msgs = rig.received(0)
    (ts,) = [m for m in msgs if m.get_type() == "TIMESYNC"]
    assert ts.ts1 == 123456789 and ts.tc1 == pytest.approx(1e9, rel=1e-3)
    (ping,) = [m for m in msgs if m.get_type() == "PING"]
    assert (ping.time_usec, ping.seq, ping.target_system, ping.target_component) == (42, 7, 255, 190)


def test_gcs_heartbeat_reaches_the_autopilot_other_heartbeats_do_not():
    rig = Rig("quad")
    rig.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3), link=1)
    rig.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 0, 3))
    assert len(rig.ap.gcs_beats) == 1


def test_concord_messages_in_and_out():
    rig = Rig("quad")
    values = [4.0, 2.4] + [0.0] * 30
    setup = M.MAVLink_concord_setup_message(SYSID, 1, 7, 3, 4, 0.0, 0.2, 0.5, 2, values)
    rig.send(setup)
    rig.send(M.MAVLink_concord_setup_message(SYSID + 1, 1, 7, 3, 4, 0.0, 0.2, 0.5, 2, values))
    rig.send(M.MAVLink_concord_state_vector_message(0, 0, 7, 3, M.CONCORD_VECTOR_DELIVERY, 1, 100, 0, 1, 0, 0, 1.0,
                                                    2, [0.5, 0.5] + [0.0] * 30))
    assert [m.get_type() for m in rig.ap.concord_in] == ["CONCORD_SETUP", "CONCORD_STATE_VECTOR"]
    rig.ap.outbox = [M.MAVLink_concord_status_message(7, 2, 0, 0.0, 0.0, 0, 0)]
    rig.run(DT)
    assert len(rig.received(0, "CONCORD_STATUS")) == 1 and rig.received(1, "CONCORD_STATUS") == []


# --- signing --------------------------------------------------------------------------


def _signed_gcs(link_id: int = 0) -> M.MAVLink:
    gcs = M.MAVLink(None, 255, 190)
    gcs.signing.secret_key, gcs.signing.sign_outgoing, gcs.signing.link_id = KEY, True, link_id
    gcs.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    return gcs


def test_signing_unsigned_command_does_nothing_signed_one_works():
    rig = Rig("quad", signing_key=KEY)
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    assert not rig.ap.armed and rig.face.counters["bad_signature"] == 1 and acks(rig.received(0)) == []
    wrong = M.MAVLink(None, 255, 190)
    wrong.signing.secret_key, wrong.signing.sign_outgoing = bytes(32), True
    wrong.signing.timestamp = 2**40
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).pack(wrong))
    assert not rig.ap.armed and rig.face.counters["bad_signature"] == 2
    # the forged frame's huge timestamp must not lock the real sender out
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).pack(_signed_gcs()))
    assert rig.ap.armed and acks(rig.received(0))[0].result == 0
    rig.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))  # an unsigned HEARTBEAT is taken ...
    assert rig.ap.gcs_beats == [] and rig.face.counters["bad_signature"] == 2  # ... but is no ground station
    rig.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3).pack(_signed_gcs()))
    assert len(rig.ap.gcs_beats) == 1  # a signed one is


def test_without_a_key_any_ground_station_heartbeat_counts():
    rig = Rig("quad")
    rig.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    assert len(rig.ap.gcs_beats) == 1


def test_signing_outgoing_frames_are_signed_and_verify():
    rig = Rig("quad", signing_key=KEY)
    rig.run(DT)
    raw = rig.links[1].out[0]
    assert raw[0] == 0xFD and raw[2] & M.MAVLINK_IFLAG_SIGNED and raw[-13] == 1  # link id of the API link
    checker = _signed_gcs()
    msg = checker.parse_char(raw)
    assert msg is not None and msg._signed


@pytest.mark.parametrize("key", [KEY, None], ids=["signed", "unsigned"])
def test_a_read_only_api_link_takes_what_reads_and_drops_what_acts_unanswered_and_reported(key):
    """``concord up``'s API links: telemetry, intervals, parameters to read; an unsigned arm,
    mode, parameter, mission or setpoint is dropped without an answer, and the ground
    station hears of it (CONCORD_OUTSIDE_ACTION on the GCS link, once a second per kind)."""
    rig = Rig("quad", signing_key=key, api_access=ApiAccess.READ_ONLY)
    rig.send(long(SYSID, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION), link=1)
    rig.send(M.MAVLink_param_request_read_message(SYSID, 1, b"MIS_TAKEOFF_ALT", -1), link=1)
    got = rig.received(1)
    assert [a.result for a in acks(got)] == [M.MAV_RESULT_ACCEPTED] and any(m.get_type() == "PARAM_VALUE" for m in got)
    for _ in range(3):
        rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1), link=1)
    rig.send(M.MAVLink_param_set_message(SYSID, 1, b"MIS_TAKEOFF_ALT", 2.5, M.MAV_PARAM_TYPE_REAL32), link=1)
    rig.send(M.MAVLink_mission_count_message(SYSID, 1, 3, 0), link=1)
    rig.send(long(7, M.MAV_CMD_COMPONENT_ARM_DISARM, 1), link=1)  # for another system: not ours to refuse
    assert not rig.ap.armed and rig.ap.params.get("MIS_TAKEOFF_ALT") == 1.0 and rig.received(1) == []
    assert rig.face.api_refused() == {"COMMAND_LONG": 3, "PARAM_SET": 1, "MISSION_COUNT": 1}
    reports = rig.received(0, "CONCORD_OUTSIDE_ACTION")
    assert [(r.command, r.count, r.refused, r.link, r.source_system) for r in reports] == [
        (M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 1, 1, 255), (0, 1, 1, 1, 255), (0, 1, 1, 1, 255)]
    rig.run(1.1)  # the two more arms, in one report a second later
    (late,) = rig.received(0, "CONCORD_OUTSIDE_ACTION")
    assert (late.command, late.count, late.refused) == (M.MAV_CMD_COMPONENT_ARM_DISARM, 2, 1)
    arm = long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.send(arm.pack(_signed_gcs()) if key else arm)  # the GCS link's own: taken, not reported
    assert rig.ap.armed and rig.received(0, "CONCORD_OUTSIDE_ACTION") == []
    if key is not None:  # signed with the key, the API link takes it, and says so
        rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 0).pack(_signed_gcs(1)), link=1)
        assert not rig.ap.armed
        (taken,) = rig.received(0, "CONCORD_OUTSIDE_ACTION")
        assert (taken.refused, taken.signed, taken.result) == (0, 1, M.MAV_RESULT_ACCEPTED)


def test_an_open_api_link_takes_everything_and_reports_each_command():
    rig = Rig("quad", signing_key=KEY, api_access=ApiAccess.OPEN)
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1), link=1)
    assert rig.ap.armed and acks(rig.received(1))[0].result == M.MAV_RESULT_ACCEPTED
    (report,) = rig.received(0, "CONCORD_OUTSIDE_ACTION")
    assert (report.command, report.refused, report.signed, report.result) == (M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0,
                                                                             M.MAV_RESULT_ACCEPTED)
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1))  # the GCS link still wants the key
    assert rig.face.counters["bad_signature"] == 1


# --- robustness -----------------------------------------------------------------------


def test_bad_input_is_counted_by_kind():
    rig = Rig("quad")
    good = rig.frame(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 0))
    rig.send(b"\x00\x01garbage")
    rig.send(good[:-3] + bytes([good[-3] ^ 0xFF]) + good[-2:])  # payload changed: bad CRC
    rig.send(good[:8])  # truncated
    unknown = bytearray(good)
    unknown[7:10] = (43210).to_bytes(3, "little")
    rig.send(bytes(unknown))
    rig.send(good)  # and the good frame still works after all that
    c = rig.face.counters
    assert (c["garbage"], c["bad_crc"], c["truncated"], c["unknown_id"]) == (1, 1, 1, 1)
    assert len(acks(rig.received(0))) == 1


def test_a_datagram_packed_with_frames_is_cut_at_the_cap():
    rig = Rig("quad")
    beat = rig.frame(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    rig.send(beat * 100)
    assert len(rig.ap.gcs_beats) == MAX_FRAMES_PER_DATAGRAM and rig.face.counters["oversize"] == 1
    assert rig.face.counters["truncated"] == 0
    rig.send(beat)  # the next datagram starts clean
    assert len(rig.ap.gcs_beats) == MAX_FRAMES_PER_DATAGRAM + 1


def test_a_handler_that_raises_is_counted_and_the_next_message_handled():
    rig = Rig("quad")

    def boom(t_s, wall_s=None):
        raise RuntimeError("boom")

    rig.ap.gcs_heartbeat = boom
    rig.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3))
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    assert rig.face.counters["handler_error"] == 1 and rig.ap.armed
    assert any("boom" in m.text for m in rig.received(0, "STATUSTEXT"))


def test_heartbeats_go_on_when_the_autopilot_cannot_give_telemetry():
    rig = Rig("quad")
    rig.run(1.0)
    rig.received(0)

    def broken(full: bool = True):
        raise ValueError("cannot convert float NaN to integer")

    rig.ap.telemetry = broken
    rig.run(3.0)
    msgs = rig.received(0)
    assert sum(m.get_type() == "HEARTBEAT" for m in msgs) == 3 and rig.face.counters["telemetry_error"] > 0
    assert any("telemetry: ValueError" in m.text for m in msgs if m.get_type() == "STATUSTEXT")


def test_complaints_are_rate_limited():
    rig = Rig("quad")
    for _ in range(100):
        rig.send(M.MAVLink_param_set_message(SYSID, 1, b"NO_SUCH", 1.0, 9))
    assert len(rig.received(0, "STATUSTEXT")) == 5


def test_lateness_and_link_errors_are_reported():
    rig = Rig("quad")
    rig.face.reports.note_lateness(1.0, 3, 0.0034)  # the odd late step: counted, not announced
    rig.face.reports.note_lateness(6.0, 12, 0.0034)  # 9 of 1000 steps in 5 s: still under 1 %
    rig.face.reports.note_lateness(11.0, 40, 0.0034)  # 28 of 1000: falling behind
    rig.send(b"\x01\x02\x03")
    rig.run(1.0)
    msgs = rig.received(0)
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert [t for t in texts if "late steps" in t] == ["Falling behind: 40 late steps, worst 3.4 ms"]
    assert any(t.startswith("Link errors") and "garbage +1" in t for t in texts)
    status = [m for m in msgs if m.get_type() == "SYS_STATUS"][-1]
    assert status.errors_count1 == 40 and status.errors_comm == 1


_TEMPLATES = [
    long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1),
    long(SYSID, M.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 1000),
    long(SYSID, M.MAV_CMD_REQUEST_MESSAGE, 148),
    M.MAVLink_command_int_message(SYSID, 1, 0, 192, 0, 0, -1, 1, 0, 0, 1, 2, 3),
    M.MAVLink_param_set_message(SYSID, 1, b"MIS_TAKEOFF_ALT", 2.0, 9),
    M.MAVLink_param_request_read_message(SYSID, 1, b"", 1),
    M.MAVLink_param_request_list_message(SYSID, 1),
    M.MAVLink_mission_count_message(SYSID, 1, 3),
    _items(1)[0],
    M.MAVLink_mission_request_int_message(SYSID, 1, 0),
    M.MAVLink_mission_request_list_message(SYSID, 1),
    M.MAVLink_mission_set_current_message(SYSID, 1, 0),
    M.MAVLink_set_mode_message(SYSID, 1, Mode.MISSION.custom_mode),
    M.MAVLink_set_position_target_local_ned_message(0, SYSID, 1, 1, 2552, 1, 2, -3, 0, 0, 0, 0, 0, 0, 0, 0),
    M.MAVLink_timesync_message(0, 1),
    M.MAVLink_ping_message(1, 2, 0, 0),
    M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
    M.MAVLink_concord_state_vector_message(SYSID, 1, 1, 2, M.CONCORD_VECTOR_ROUND, 3, 4, 5, 0, 1, 0, 0.5, 1,
                                           [0.5] + [0.0] * 31),
]


def _reframe(payload: bytes, template, seed: int) -> bytes:
    """A frame of ``template``'s id carrying ``payload``, with a valid CRC (so it reaches the handler)."""
    cls = M.mavlink_map[template.get_msgId()]
    payload = (payload + bytes(cls.unpacker.size))[: cls.unpacker.size]
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seed & 0xFF, 255, 190,
                         cls.id & 0xFFFF, cls.id >> 16)
    crc = M.x25crc(header[1:] + payload)
    crc.accumulate(struct.pack("B", cls.crc_extra))
    return header + payload + struct.pack("<H", crc.crc)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.one_of(
    st.binary(max_size=300),
    st.tuples(st.integers(0, len(_TEMPLATES) - 1), st.binary(min_size=1, max_size=80), st.integers(0, 255)),
    st.tuples(st.integers(0, len(_TEMPLATES) - 1), st.integers(0, 400), st.integers(0, 255)),
), max_size=30))
def test_fuzz_random_and_mutated_frames_never_raise(inputs):
    rig = Rig("quad")
    for item in inputs:
        if isinstance(item, bytes):
            data = item
        elif isinstance(item[1], bytes):
            data = _reframe(item[1], _TEMPLATES[item[0]], item[2])
        else:
            frame = bytearray(rig.frame(_TEMPLATES[item[0]]))
            frame[item[1] % len(frame)] = item[2]
            data = bytes(frame)
        rig.face.receive(item[2] % 2 if not isinstance(item, bytes) else 0, data, rig.t)
        rig.run(DT)
    rig.run(1.0)
    assert rig.face.counters["handler_error"] == 0
    assert rig.face.counters["stream_error"] == 0
    assert rig.received(0, "HEARTBEAT")
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 0))
    assert acks(rig.received(0))


def test_a_flood_of_valid_commands_is_cheap_per_message():
    rig = Rig("quad")
    frames = [rig.frame(_TEMPLATES[i % len(_TEMPLATES)]) for i in range(2000)]
    t0 = time.perf_counter()
    for data in frames:
        rig.face.receive(0, data, 0.0)
    per_frame = (time.perf_counter() - t0) / len(frames)
    assert per_frame < 1e-3


# --- UDP links over loopback ----------------------------------------------------------


def _listener() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(2.0)
    return s


def test_udpout_sends_to_target_and_answers_other_peers():
    gcs, other = _listener(), _listener()
    link = UdpLink(f"udpout:127.0.0.1:{gcs.getsockname()[1]}", "GCS")
    try:
        assert link.local_address[0] == "127.0.0.1"
        link.send(b"one")
        data, vehicle = gcs.recvfrom(100)
        assert data == b"one"
        other.sendto(b"hello", vehicle)
        deadline = time.monotonic() + 2
        while link.recv() is None and time.monotonic() < deadline:
            time.sleep(0.001)
        link.send(b"two")
        assert gcs.recvfrom(100)[0] == b"two" and other.recvfrom(100)[0] == b"two"
        assert len(link.peers()) == 2
    finally:
        link.close(), gcs.close(), other.close()


def test_udpin_answers_the_last_peer():
    probe = _listener()
    port = probe.getsockname()[1]
    probe.close()
    link = UdpLink(f"udpin:127.0.0.1:{port}", "API")
    client = _listener()
    try:
        link.send(b"nobody yet")  # no peer: dropped silently
        client.sendto(b"hi", ("127.0.0.1", port))
        deadline = time.monotonic() + 2
        while (data := link.recv()) is None and time.monotonic() < deadline:
            time.sleep(0.001)
        assert data == b"hi"
        link.send(b"back")
        assert client.recvfrom(100)[0] == b"back"
    finally:
        link.close(), client.close()


def _received(link, timeout_s: float = 2.0):
    deadline = time.monotonic() + timeout_s
    while (data := link.recv()) is None and time.monotonic() < deadline:
        time.sleep(0.001)
    return data


def test_udpin_keeps_its_peer_and_takes_another_only_after_silence():
    """Issue 11: one forged datagram used to take every reply of a udpin link. Its peer is
    kept while it speaks; a new one takes its place after PEER_SWITCH_S of silence and
    two datagrams in a row (a restarted ground station)."""
    probe = _listener()
    port = probe.getsockname()[1]
    probe.close()
    now = [0.0]
    link = UdpLink(f"udpin:127.0.0.1:{port}", "GCS", clock=lambda: now[0])
    gcs, forger = _listener(), _listener()
    try:
        gcs.sendto(b"hello", ("127.0.0.1", port))
        assert _received(link) == b"hello"
        forger.sendto(b"forged", ("127.0.0.1", port))
        assert _received(link) == b"forged"  # taken (a command may still be one) ...
        link.send(b"reply")
        assert gcs.recvfrom(100)[0] == b"reply" and link.foreign == 1  # ... but not answered
        now[0] = PEER_SWITCH_S + 0.1  # the ground station has gone quiet
        for _ in range(2):
            forger.sendto(b"again", ("127.0.0.1", port))
            assert _received(link) == b"again"
        link.send(b"to the new one")
        assert forger.recvfrom(100)[0] == b"to the new one" and link.peers() == [forger.getsockname()]
    finally:
        link.close(), gcs.close(), forger.close()


def test_face_over_real_sockets_with_pymavlink():
    from pymavlink import mavutil

    probe = _listener()
    port = probe.getsockname()[1]
    probe.close()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, dialect="common")
    link = UdpLink(f"udpout:127.0.0.1:{port}", "GCS")
    ap = FakeAutopilot("quad")
    face = Face(ap, SYSID, [link, Memory()])
    try:
        face.tick(0.0)
        hb = client.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
        assert hb is not None and hb.get_srcSystem() == SYSID
        client.mav.command_long_send(SYSID, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        deadline = time.monotonic() + 2
        while not ap.armed and time.monotonic() < deadline:
            data = link.recv()
            if data is not None:
                face.receive(0, data, 0.0)
        ack = client.recv_match(type="COMMAND_ACK", blocking=True, timeout=2)
        assert ap.armed and ack.result == 0
    finally:
        link.close()
        client.close()


def test_long_non_ascii_texts_are_split_at_50_bytes_and_join_back():
    rig = Rig("quad")
    text = "Schwebeflug über Zürich: Höhe gehalten, Bahn frei — ψ ≈ 0°"  # 64 bytes in UTF-8
    rig.ap.events = [StatusText(M.MAV_SEVERITY_INFO, text)]
    rig.run(DT)
    chunks = [m for m in rig.received(0) if m.get_type() == "STATUSTEXT"]
    frames = [bytes(m.get_msgbuf()) for m in chunks]
    raw = [f[10:10 + f[1]][1:51].rstrip(b"\0") for f in frames]  # MAVLink 2 header, severity, text[50]
    assert [len(r) for r in raw][:-1] == [50] * (len(raw) - 1)
    assert b"".join(raw).decode("utf-8") == text


def test_a_quadrotor_streams_its_attitude_target_in_frd_and_a_robot_does_not():
    """ATTITUDE_TARGET at 10 Hz, as PX4 streams it: φ_d = 0.1, θ_d = 0.2 (FLU) and heading 0
    (East) are roll 0.1, pitch −0.2, yaw +90° in FRD/NED; body rates ignored; the thrust the
    motors give."""
    from mission.frames import quaternion_to_euler

    rig = Rig("quad")
    rig.ap.target = np.array([0.1, 0.2, 0.0])
    rig.run(1.0)
    targets = rig.received(0, "ATTITUDE_TARGET")
    assert len(targets) == 10
    t = targets[-1]
    assert quaternion_to_euler(t.q) == pytest.approx((0.1, -0.2, math.pi / 2))
    assert t.type_mask == 7 and t.thrust == pytest.approx(0.58)
    rover = Rig("rover")
    rover.run(1.0)
    assert rover.received(0, "ATTITUDE_TARGET") == []


def test_the_gcs_link_keeps_within_mav_0_rate_and_every_heartbeat_still_goes():
    """PX4's data-rate budget (MAV_0_RATE, B/s of simulated time): every stream but HEARTBEAT
    slowed by one factor; none by default, and the API link never."""
    full, capped = Rig("rover"), Rig("rover")
    capped.ap.params = ParamStore([*capped.ap.params.definitions.values(), ParamDef("MAV_0_RATE", 300.0, minimum=0.0,
                                                                     maximum=4e6, description="B/s")])
    for rig in (full, capped):
        rig.run(20.0)
    sent = {id(rig): sum(len(d) for d in rig.links[0].out) for rig in (full, capped)}
    a, b = (Counter(m.get_type() for m in rig.received(0)) for rig in (full, capped))
    assert sent[id(capped)] <= 300 * 20 * 1.05 < sent[id(full)] / 4
    assert a["HEARTBEAT"] == b["HEARTBEAT"] == 20
    slow = capped.face.gcs.slow
    assert slow > 4 and abs(b["ATTITUDE"] - a["ATTITUDE"] / slow) <= 1 and b["LOCAL_POSITION_NED"] > 0
    assert full.face.gcs.slow == 1.0 and capped.face.links[1].slow == 1.0


def test_the_true_state_is_taken_only_for_the_messages_that_carry_it():
    """The snapshot a tick's streams are built from leaves out the true state and the eight
    PWM outputs (their two messages are off by default); a stream of HIL_STATE_QUATERNION
    gets a full one at each tick it is due."""
    from sitl.link import MemoryLink

    ap = Autopilot("quad")
    frames: list[bytes] = []
    face = Face(ap, 1, [MemoryLink("GCS", frames.append), MemoryLink("API", lambda d: None)], names=["GCS", "API"])
    taken: list[bool] = []
    snapshot = ap.telemetry

    def telemetry(full: bool = True) -> Telemetry:
        tel = snapshot(full)
        taken.append(tel.truth is not None and len(tel.outputs_us) == 8)
        return tel

    ap.telemetry = telemetry  # type: ignore[method-assign]
    t = 0.0
    for ticks in (400, 200):
        for _ in range(ticks):
            ap.tick(t)
            face.tick(t)
            t += ap.dt_s
        if ticks == 400:
            assert taken and not any(taken)
            face.schedule.set_rate(face.links[0], M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 10.0, t)
            frames.clear()
    assert sum(taken) == 10
    codec = M.MAVLink(None)
    assert [m.get_type() for data in frames for m in codec.parse_buffer(data) or ()].count("HIL_STATE_QUATERNION") == 10
