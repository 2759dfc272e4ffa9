"""The fleet model (gcs.fleet_model): each vehicle's state from its MAVLink messages.

The messages go through a real pack/decode cycle (what a GcsLink hands over); the states
they describe are built in the arena frame and converted to MAVLink's with
mission.frames, so each test checks the way back. The last test runs real vehicles.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.fleet_model import CHUNK_TIMEOUT_S, FleetModel, Series, StatusText
from gcs.launcher import FREE, Fleet, FleetSpec
from gcs.link import GcsLink
from mission.dialect import concord as M
from mission.frames import GeoOrigin, enu_to_ned, euler_flu_to_frd, flu_to_frd, wrap_pi
from mission.wire.actuators import wheel_speed_to_pwm_us
from mission.wire.modes import Mode
from mission.wire.param_encoding import ParamValue, param_bytes

UNKNOWN16 = 65535


class Vehicle:
    """Packs messages as one vehicle and hands them, decoded, to a model."""

    def __init__(self, model: FleetModel, sysid: int = 1) -> None:
        self.model, self.sysid = model, sysid
        self.codec = M.MAVLink(None, sysid, 1)
        self.reader = M.MAVLink(None, 255, 190)

    def send(self, msg, now: float = 0.0) -> None:
        """One message, through the wire format."""
        self.send_frame(msg.pack(self.codec), now)

    def send_frame(self, buf: bytes, now: float = 0.0) -> None:
        """One packed frame, decoded as a GcsLink would."""
        self.codec.seq = (self.codec.seq + 1) & 0xFF
        self.model.update(self.sysid, self.reader.decode(bytearray(buf)), now)

    def param_value(self, name: str, value: float, param_type: int, count: int, index: int) -> None:
        """PARAM_VALUE with param_value's four bytes exactly as a PX4 sends them (integers
        bytewise: no trip through a Python float, which would change a signalling NaN)."""
        self.send(ParamValue(name, param_bytes(value, param_type), param_type, count, index))

    def heartbeat(self, mav_type=M.MAV_TYPE_QUADROTOR, mode: Mode | None = Mode.HOLD, armed=False,
                  status=M.MAV_STATE_STANDBY, autopilot=M.MAV_AUTOPILOT_PX4, now: float = 0.0) -> None:
        """A PX4-like HEARTBEAT."""
        base = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED if mode is not None else 0) | (128 if armed else 0)
        custom = mode.custom_mode if mode is not None else 0
        self.send(M.MAVLink_heartbeat_message(mav_type, autopilot, base, custom, status, 3), now)

    def pose(self, pos_enu, vel_enu, euler_flu, t_s: float, now: float = 0.0) -> None:
        """LOCAL_POSITION_NED and ATTITUDE of an arena-frame state, as the vehicle's face builds them."""
        ms = int(t_s * 1000)
        p, v = enu_to_ned(np.asarray(pos_enu)), enu_to_ned(np.asarray(vel_enu))
        r, pi, y = euler_flu_to_frd(*euler_flu)
        rates = flu_to_frd(np.array([0.1, 0.2, 0.3]))
        self.send(M.MAVLink_attitude_message(ms, r, pi, y, *rates), now)
        self.send(M.MAVLink_local_position_ned_message(ms, *p, *v), now)


@pytest.fixture
def model():
    """An empty model."""
    return FleetModel()


def test_heartbeat_gives_kind_mode_and_armed(model):
    quad, rover, other = Vehicle(model, 1), Vehicle(model, 2), Vehicle(model, 3)
    quad.heartbeat(M.MAV_TYPE_QUADROTOR, Mode.CONSENSUS, armed=True, status=M.MAV_STATE_ACTIVE)
    rover.heartbeat(M.MAV_TYPE_GROUND_ROVER, Mode.HOLD)
    other.heartbeat(M.MAV_TYPE_FIXED_WING, None)
    q, r, o = model.vehicles[1], model.vehicles[2], model.vehicles[3]
    assert (q.kind, q.mode, q.armed, q.mode_label, q.failsafe) == ("quad", Mode.CONSENSUS, True, "CONSENSUS", False)
    assert (r.kind, r.mode, r.armed) == ("rover", Mode.HOLD, False)
    assert (o.kind, o.mode, o.mav_type, o.mode_label) == (None, None, M.MAV_TYPE_FIXED_WING, "?")
    quad.heartbeat(status=M.MAV_STATE_CRITICAL, now=1.0)
    assert q.failsafe and q.last_heartbeat == 1.0 and not q.armed


def test_a_heartbeat_that_is_not_an_autopilots_changes_nothing(model):
    v = Vehicle(model, 1)
    v.heartbeat(M.MAV_TYPE_QUADROTOR, Mode.MISSION, armed=True)
    v.heartbeat(M.MAV_TYPE_GCS, None, autopilot=M.MAV_AUTOPILOT_INVALID)  # e.g. a camera or a GCS
    s = model.vehicles[1]
    assert (s.kind, s.mode, s.armed) == ("quad", Mode.MISSION, True)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=3, max_size=3), st.lists(st.floats(-5, 5), min_size=3, max_size=3),
       st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-math.pi, math.pi))
def test_position_velocity_and_attitude_come_back_in_the_arena_frame(pos, vel, roll, pitch, heading):
    model = FleetModel()
    Vehicle(model).pose(pos, vel, (roll, pitch, heading), t_s=12.5)
    v = model.vehicles[1]
    assert v.pos_enu_m == pytest.approx(pos, abs=1e-4)
    assert v.vel_enu_mps == pytest.approx(vel, abs=1e-5)
    assert v.attitude[:2] == pytest.approx((roll, pitch), abs=1e-6)
    assert abs(wrap_pi(v.heading_rad - heading)) < 1e-6
    assert v.attitude[2] == v.heading_rad
    assert v.rates_flu_rps == pytest.approx([0.1, 0.2, 0.3], abs=1e-6)
    assert v.time_boot_s == 12.5


def test_heading_is_anticlockwise_from_east(model):
    # a robot facing North (+y): MAVLink yaw 0; facing East: yaw π/2 clockwise
    v = Vehicle(model)
    v.send(M.MAVLink_attitude_message(0, 0, 0, 0.0, 0, 0, 0))
    assert model.vehicles[1].heading_rad == pytest.approx(math.pi / 2)
    v.send(M.MAVLink_attitude_message(0, 0, 0, math.pi / 2, 0, 0, 0))
    assert model.vehicles[1].heading_rad == pytest.approx(0.0, abs=1e-6)


def test_global_position_and_home(model):
    origin = GeoOrigin()
    model = FleetModel(origin=origin)
    v = Vehicle(model)
    lat, lon, alt = origin.to_global(np.array([3.0, -4.0, 1.5]))
    yaw_cdeg = 9000  # East: heading 0
    v.send(M.MAVLink_global_position_int_message(5000, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                                                 int(float(alt) * 1000), 1500, 10, 20, -30, yaw_cdeg))
    s = model.vehicles[1]
    assert s.global_position == pytest.approx((float(lat), float(lon), float(alt), 1.5), abs=1e-6)
    assert s.pos_enu_m == pytest.approx([3.0, -4.0, 1.5], abs=0.02)  # no LOCAL_POSITION_NED yet: from the origin
    assert s.vel_enu_mps == pytest.approx([0.2, 0.1, 0.3])
    assert s.heading_rad == pytest.approx(0.0, abs=1e-6)
    v.pose([1, 1, 1], [0, 0, 0], (0, 0, 2.0), t_s=6)
    v.send(M.MAVLink_global_position_int_message(7000, 0, 0, 0, 0, 0, 0, 0, 0))
    assert s.pos_enu_m == pytest.approx([1, 1, 1], abs=1e-6)  # LOCAL_POSITION_NED wins once it came
    assert s.heading_rad == pytest.approx(2.0)  # and ATTITUDE for the heading
    assert s.time_boot_s == 7.0
    v.send(M.MAVLink_home_position_message(0, 0, 0, 1.0, 2.0, -0.5, [1, 0, 0, 0], 0, 0, 0, 0))
    assert s.home_enu_m == pytest.approx([2.0, 1.0, 0.5])


def test_battery_from_sys_status_and_battery_status(model):
    v = Vehicle(model)
    present = M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_PREARM_CHECK
    v.send(M.MAVLink_sys_status_message(present, present, present & ~M.MAV_SYS_STATUS_PREARM_CHECK, 123, 11100, 250,
                                        87, 150, 7, 0, 0, 0, 0))
    s = model.vehicles[1]
    assert (s.battery_v, s.battery_a, s.battery_pct, s.load_pct) == pytest.approx((11.1, 2.5, 87, 12.3))
    assert (s.sensors_ok, s.prearm_ok, s.comm_errors, s.comm_drop_pct) == (True, False, 7, pytest.approx(1.5))
    v.send(M.MAVLink_battery_status_message(0, 0, 0, 2512, [4100, 4000, 4050] + [UNKNOWN16] * 7, 300, 420, -1, 80,
                                            0, 1, [0, 0, 0, 0], 0, 0))
    assert s.battery_cells_v == pytest.approx((4.1, 4.0, 4.05))
    assert (s.battery_pct, s.battery_a, s.battery_consumed_mah, s.battery_temp_c) == pytest.approx((80, 3, 420, 25.12))
    assert s.battery_v == pytest.approx(11.1)  # SYS_STATUS's own
    # unknown values stay unknown
    other = Vehicle(model, 2)
    other.send(M.MAVLink_sys_status_message(0, 0, 0, 0, UNKNOWN16, -1, -1, 0, 0, 0, 0, 0, 0))
    t = model.vehicles[2]
    assert math.isnan(t.battery_v) and math.isnan(t.battery_pct) and math.isnan(t.battery_a)
    other.send(M.MAVLink_battery_status_message(0, 0, 0, 32767, [3900, 3900] + [UNKNOWN16] * 8, -1, -1, -1, -1,
                                                0, 0, [0] * 4, 0, 0))
    assert t.battery_v == pytest.approx(7.8) and math.isnan(t.battery_temp_c) and math.isnan(t.battery_pct)


def test_landed_mission_consensus_pwm_and_acks(model):
    v = Vehicle(model)
    v.send(M.MAVLink_extended_sys_state_message(0, M.MAV_LANDED_STATE_IN_AIR))
    v.send(M.MAVLink_mission_current_message(2, 5, 3, 1))
    v.send(M.MAVLink_concord_status_message(42, M.CONCORD_STATE_RUNNING, 7, 1.5, -0.5, 3, 2), now=4.0)
    v.send(M.MAVLink_servo_output_raw_message(0, 0, 1500, 1510, 1520, 1530, 0, 0, 0, 0))
    v.send(M.MAVLink_command_ack_message(400, 0, 0, 0, 255, 190), now=5.0)
    s = model.vehicles[1]
    assert s.landed_state == M.MAV_LANDED_STATE_IN_AIR and s.in_air is True
    assert (s.mission_seq, s.mission_total, s.mission_state) == (2, 5, 3)
    c = s.consensus
    assert (c.mission_id, c.state_name, c.k, c.target_enu_m, c.checks, c.broadcasts, c.time) == (
        42, "RUNNING", 7, (1.5, -0.5), 3, 2, 4.0)
    assert s.pwm_us[:4] == (1500, 1510, 1520, 1530)
    assert s.acks[400].accepted and s.acks[400].time == 5.0
    assert set(s.last_seen) >= {"EXTENDED_SYS_STATE", "CONCORD_STATUS", "COMMAND_ACK"}


def test_param_values_real_and_bytewise_integers(model):
    v = Vehicle(model)
    v.heartbeat()
    s = model.vehicles[1]
    assert s.params == {} and s.param_types == {} and s.params_total is None
    cases = [
        ("MIS_TAKEOFF_ALT", 1.25, M.MAV_PARAM_TYPE_REAL32),
        ("BAT1_N_CELLS", 3, M.MAV_PARAM_TYPE_INT32),
        ("NEG_ONE", -1, M.MAV_PARAM_TYPE_INT32),  # all bits set: a quiet NaN as a float
        ("SNAN_BITS", 0x7F800001, M.MAV_PARAM_TYPE_INT32),  # a signalling NaN as a float
        ("BIG", 2**32 - 1, M.MAV_PARAM_TYPE_UINT32),
        ("SMALL", -300, M.MAV_PARAM_TYPE_INT16),
        ("WORD", 65000, M.MAV_PARAM_TYPE_UINT16),
        ("TINY", -5, M.MAV_PARAM_TYPE_INT8),
        ("BYTE", 200, M.MAV_PARAM_TYPE_UINT8),
        ("ZERO", 0, M.MAV_PARAM_TYPE_INT32),  # MAVLink 2 cuts the zeros off the payload's end
    ]
    for index, (name, value, kind) in enumerate(cases):
        v.param_value(name, value, kind, len(cases), index)
    assert s.params == {name: value for name, value, _ in cases}
    assert all(isinstance(x, float) for x in s.params.values())
    assert s.param_types == {name: kind for name, _, kind in cases}
    assert s.params_total == len(cases) == len(s.params)
    # an echo changes one value; another component's parameters are not the autopilot's
    v.send(M.MAVLink_param_value_message(b"MIS_TAKEOFF_ALT", 2.0, M.MAV_PARAM_TYPE_REAL32, len(cases), 0))
    camera = M.MAVLink(None, 1, 100)
    v.send_frame(M.MAVLink_param_value_message(b"CAM_MODE", 1.0, M.MAV_PARAM_TYPE_REAL32, 1, 0).pack(camera))
    assert s.params["MIS_TAKEOFF_ALT"] == 2.0 and "CAM_MODE" not in s.params and s.params_total == len(cases)
    assert model.errors == 0


@given(st.integers(-(2**31), 2**31 - 1))
def test_every_int32_comes_back_from_its_bytes(value):
    model = FleetModel()
    Vehicle(model).param_value("P", value, M.MAV_PARAM_TYPE_INT32, 1, 0)
    assert model.vehicles[1].params["P"] == value


def test_a_rovers_wheel_speeds_from_its_servo_outputs(model):
    rover, quad = Vehicle(model, 1), Vehicle(model, 2)
    rover.heartbeat(M.MAV_TYPE_GROUND_ROVER)
    quad.heartbeat(M.MAV_TYPE_QUADROTOR)
    r, q = model.vehicles[1], model.vehicles[2]
    assert all(math.isnan(w) for w in r.wheel_mps)
    left, right = (int(round(float(wheel_speed_to_pwm_us(x)))) for x in (-0.2, 0.35))
    rover.send(M.MAVLink_servo_output_raw_message(0, 0, left, right, 0, 0, 0, 0, 0, 0))
    quad.send(M.MAVLink_servo_output_raw_message(0, 0, 1500, 1510, 1520, 1530, 0, 0, 0, 0))
    assert r.wheel_mps == pytest.approx((-0.2, 0.35)) and r.pwm_us[:3] == (left, right, 0)
    assert all(math.isnan(w) for w in q.wheel_mps)
    rover.pose([0, 0, 0], [0, 0, 0], (0, 0, 0), t_s=1.0)
    quad.pose([0, 0, 1], [0, 0, 0], (0, 0, 0), t_s=1.0)
    assert (r.history.last()["wheel_l"], r.history.last()["wheel_r"]) == pytest.approx((-0.2, 0.35))
    assert math.isnan(q.history.last()["wheel_l"]) and math.isnan(q.history.last()["wheel_r"])
    rover.send(M.MAVLink_servo_output_raw_message(0, 0, 0, 1500, 0, 0, 0, 0, 0, 0))  # 0: unused
    assert math.isnan(r.wheel_mps[0]) and r.wheel_mps[1] == 0.0


def test_statustext_history_with_severity_and_time(model):
    v = Vehicle(model)
    v.send(M.MAVLink_attitude_message(2500, 0, 0, 0, 0, 0, 0))
    v.send(M.MAVLink_statustext_message(M.MAV_SEVERITY_WARNING, b"Battery low", 0, 0), now=3.0)
    (text,) = model.vehicles[1].statustexts
    assert text == StatusText(3.0, M.MAV_SEVERITY_WARNING, "Battery low", 2.5)
    assert text.severity_name == "WARNING"
    assert model.texts[-1] == (1, text)


def test_a_long_statustext_is_joined_from_its_chunks_even_split_inside_a_character(model):
    v = Vehicle(model)
    long = "Préflight check failed: " + "é" * 40 + " — end"
    raw = long.encode()
    # MAVLink's rule: 50-byte chunks (a character may straddle two), the last one shorter
    chunks = [raw[i : i + 50] for i in range(0, len(raw), 50)]
    assert len(chunks) > 1 and len(chunks[-1]) < 50
    assert any(c[-1] & 0xC0 == 0xC0 for c in chunks[:-1])  # some chunk ends inside a character
    for seq, chunk in enumerate(chunks):
        v.send(M.MAVLink_statustext_message(M.MAV_SEVERITY_CRITICAL, chunk, 77, seq), now=1.0)
        if seq < len(chunks) - 1:
            assert not model.vehicles[1].statustexts
    (text,) = model.vehicles[1].statustexts
    assert text.text == long and text.severity == M.MAV_SEVERITY_CRITICAL


def test_a_text_that_fills_its_last_chunk_ends_with_an_empty_one(model):
    v = Vehicle(model)
    for seq, chunk in enumerate((b"a" * 50, b"b" * 50, b"")):
        v.send(M.MAVLink_statustext_message(6, chunk, 9, seq), now=2.0)
    assert [t.text for t in model.vehicles[1].statustexts] == ["a" * 50 + "b" * 50]


def test_an_unfinished_chunked_text_is_kept_as_far_as_it_got(model):
    v = Vehicle(model)
    v.send(M.MAVLink_statustext_message(4, b"x" * 50, 5, 0), now=1.0)
    model.flush_texts(1.0 + CHUNK_TIMEOUT_S / 2)
    assert not model.vehicles[1].statustexts
    model.flush_texts(1.0 + CHUNK_TIMEOUT_S + 0.1)
    (text,) = model.vehicles[1].statustexts
    assert text.text == "x" * 50 + "…"


def test_history_rows_follow_the_vehicles_clock(model):
    model = FleetModel(history_len=50, history_period_s=0.1)
    v = Vehicle(model)
    v.send(M.MAVLink_servo_output_raw_message(0, 0, 1100, 1200, 1300, 1400, 0, 0, 0, 0))
    for k in range(200):  # 200 Hz of vehicle time: one row in 20
        t = k * 0.005
        v.pose([t, 2 * t, 0.5], [1, 2, 0], (0.01, 0.02, 0.5), t_s=t, now=100 + t / 5)
    h = model.vehicles[1].history
    assert len(h) == 10
    cols = h.arrays()
    assert cols["boot_s"] == pytest.approx(np.arange(10) * 0.1, abs=1e-9)
    assert cols["x"] == pytest.approx(cols["boot_s"], abs=1e-4)
    assert cols["y"] == pytest.approx(2 * cols["boot_s"], abs=1e-4)
    assert cols["t"] == pytest.approx(100 + cols["boot_s"] / 5)
    assert set(cols["pwm3"]) == {1300.0}
    assert cols["heading"] == pytest.approx(0.5) and cols["pitch"] == pytest.approx(0.02)
    assert h.last()["x"] == pytest.approx(0.9, abs=1e-4)


def test_series_is_a_bounded_ring_in_time_order():
    s = Series(capacity=4)
    assert len(s) == 0 and s.last() is None and len(s.column("x")) == 0
    width = len(Series.COLUMNS)
    for k in range(10):
        s.append((k,) * width)
        assert len(s) == min(k + 1, 4)
        assert list(s.column("t")) == list(range(max(0, k - 3), k + 1))
    s.clear()
    assert len(s) == 0
    with pytest.raises(KeyError):
        s.column("nope")
    with pytest.raises(ValueError):
        Series(0)


@given(st.integers(1, 300), st.integers(0, 700))
def test_a_series_grows_as_it_fills_and_is_the_same_ring(capacity, rows):
    """It holds room for 64 rows at first and doubles up to its capacity (a vehicle heard
    rarely holds little: issue 32, 1000 vehicles), the same rows in the same order."""
    s = Series(capacity=capacity)
    width = len(Series.COLUMNS)
    for k in range(rows):
        s.append((k,) * width)
    kept = list(range(max(0, rows - capacity), rows))
    assert list(s.column("t")) == kept and s.appended == rows and len(s) == len(kept)
    assert (s.last() or {}).get("t") == (kept[-1] if kept else None)
    assert s._data.shape[0] <= max(64, 2 * rows, 1) and s._data.shape[0] <= max(capacity, 1)


def test_a_restarted_vehicle_counts_a_reboot(model):
    v = Vehicle(model)
    v.pose([0, 0, 0], [0, 0, 0], (0, 0, 0), t_s=50.0)
    v.send(M.MAVLink_attitude_message(49_900, 0, 0, 0, 0, 0, 0))  # slightly older: not a reboot
    assert model.vehicles[1].time_boot_s == 50.0 and model.vehicles[1].reboots == 0
    v.pose([0, 0, 0], [0, 0, 0], (0, 0, 0), t_s=0.2)
    assert model.vehicles[1].time_boot_s == 0.2 and model.vehicles[1].reboots == 1


def test_nonsense_in_a_message_is_counted_never_raised(model):
    class Odd:
        def get_type(self):
            return "ATTITUDE"

        def get_msgId(self):  # noqa: N802 (pymavlink's name)
            return M.MAVLINK_MSG_ID_ATTITUDE

    model.update(1, Odd(), 0.0)  # no fields at all
    assert model.errors == 1 and 1 in model.vehicles
    v = Vehicle(model, 2)
    v.send(M.MAVLink_local_position_ned_message(0, math.nan, math.inf, 0, 0, 0, 0))
    assert math.isnan(model.vehicles[2].pos_enu_m[1])


def test_positions_and_remove(model):
    Vehicle(model, 1).pose([1, 2, 3], [0, 0, 0], (0, 0, 0), 1.0)
    Vehicle(model, 2).pose([4, 5, 6], [0, 0, 0], (0, 0, 0), 1.0)
    assert model.positions() == pytest.approx(np.array([[1, 2, 3], [4, 5, 6]]), abs=1e-5)
    out = model.positions([2, 9])
    assert out[0] == pytest.approx([4, 5, 6], abs=1e-5) and np.isnan(out[1]).all()
    model.remove(1)
    assert list(model.vehicles) == [2] and model.get(1) is None


# --- real vehicles ------------------------------------------------------------------------


@pytest.mark.timeout(120)
def test_the_model_of_a_real_fleet_follows_a_driven_rover():
    spec = FleetSpec.from_counts(1, 1, speedup=5.0, gcs_port=FREE, api_ports=FREE)
    params = {"quad": {"COM_DL_LOSS_T": 600, "COM_DISARM_PRFLT": 600}, "rover": {"COM_DL_LOSS_T": 600}}
    spec = FleetSpec(tuple(dataclasses.replace(v, params=params[v.kind]) for v in spec.vehicles))
    quad, rover = spec.vehicles
    link = GcsLink(f"udpin:127.0.0.1:{quad.gcs_port}")
    model = FleetModel()
    fleet = Fleet(spec, ready_timeout_s=60)

    def pump(seconds, until):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            now = time.monotonic()
            for sysid, msg in link.poll(now):
                model.update(sysid, msg, now)
            link.tick(now)
            if until():
                return True
            time.sleep(0.01)
        return False

    try:
        fleet.start()
        assert pump(20, lambda: all((v := model.get(s.sysid)) is not None and v.kind and v.landed_state is not None
                                    and len(v.history) > 2 for s in spec.vehicles))
        q, r = model.vehicles[quad.sysid], model.vehicles[rover.sysid]
        assert (q.kind, r.kind) == ("quad", "rover")
        assert q.in_air is False and not q.armed and not r.armed
        assert q.pos_enu_m[:2] == pytest.approx([quad.x_m, quad.y_m], abs=0.05)
        assert r.pos_enu_m[:2] == pytest.approx([rover.x_m, rover.y_m], abs=0.05)
        assert len(q.pwm_us) == 8 and r.pwm_us[:3] == (1500, 1500, 0)  # the rover's: its wheels, standing
        assert r.wheel_mps == (0.0, 0.0) and all(math.isnan(w) for w in q.wheel_mps)
        # drive the rover 1 m East (DO_REPOSITION, as MAVSDK's goto_location sends it)
        link.arm(rover.sysid)
        assert pump(10, lambda: r.armed)
        assert r.acks[M.MAV_CMD_COMPONENT_ARM_DISARM].accepted
        goal = np.array([rover.x_m + 1.0, rover.y_m, 0.0])
        lat, lon, alt = GeoOrigin().to_global(goal)  # the vehicles' default arena origin
        link.send(rover.sysid, M.MAVLink_command_int_message(
            rover.sysid, 1, M.MAV_FRAME_GLOBAL, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan,
            int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), float(alt)))
        assert pump(30, lambda: np.hypot(*(r.pos_enu_m[:2] - goal[:2])) < 0.1)
        assert abs(wrap_pi(r.heading_rad - 0.0)) < 0.2 or abs(wrap_pi(r.heading_rad - math.pi)) < 0.2  # along x
        xs = r.history.column("x")
        assert xs[0] == pytest.approx(rover.x_m, abs=0.05) and xs[-1] == pytest.approx(goal[0], abs=0.1)
        wheels = np.column_stack([r.history.column("wheel_l"), r.history.column("wheel_r")])
        wheels = wheels[~np.isnan(wheels).any(axis=1)]  # rows before its first SERVO_OUTPUT_RAW
        assert len(wheels) > 10 and np.all(np.abs(wheels) <= 0.5) and np.abs(wheels).max() > 0.1  # it ran
        assert np.isnan(q.history.column("wheel_l")).all()
        assert np.all(np.diff(r.history.column("boot_s")) > 0)
        boot = r.time_boot_s
        assert pump(5, lambda: r.time_boot_s > boot + 2.0)  # its clock runs at the speedup
        assert model.errors == 0
    finally:
        fleet.stop()
        link.close()


def test_an_attitude_target_comes_back_in_the_arena_frame(model):
    from mission.frames import euler_flu_to_frd, quaternion

    v = Vehicle(model)
    v.send(M.MAVLink_attitude_target_message(0, 7, quaternion(*euler_flu_to_frd(0.1, 0.2, 0.5)), 0, 0, 0, 0.5))
    assert model.vehicles[1].attitude_target == pytest.approx((0.1, 0.2, 0.5))
    v.send(M.MAVLink_attitude_target_message(0, 7, (0.0, 0.0, 0.0, 0.0), 0, 0, 0, 0.5))  # no attitude: kept
    assert model.vehicles[1].attitude_target == pytest.approx((0.1, 0.2, 0.5))


def test_a_large_fleet_shares_a_bounded_history():
    """Up to 100 vehicles each keeps HISTORY_LEN rows; beyond, each keeps its share of
    FLEET_HISTORY_ROWS (never under MIN_HISTORY_LEN), the newest rows of a history cut down."""
    from gcs.fleet_model.series import Series
    from gcs.history_budget import FLEET_HISTORY_ROWS, HISTORY_LEN, MIN_HISTORY_LEN

    series = Series(10)
    for k in range(7):
        series.append((float(k),) + (0.0,) * (len(Series.COLUMNS) - 1))
    series.limit(4)
    assert series.column("t").tolist() == [3.0, 4.0, 5.0, 6.0] and series.capacity == 4
    series.append((7.0,) + (0.0,) * (len(Series.COLUMNS) - 1))
    assert series.column("t").tolist() == [4.0, 5.0, 6.0, 7.0]

    model = FleetModel()
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 0, 3)
    for sysid in range(1, 101):
        model.update(sysid, hb, 0.0)
    assert {v.history.capacity for v in model.vehicles.values()} == {HISTORY_LEN}
    for sysid in range(101, 1001):
        model.update(sysid, hb, 0.0)
    capacities = {v.history.capacity for v in model.vehicles.values()}
    assert capacities == {max(MIN_HISTORY_LEN, FLEET_HISTORY_ROWS // 1000)} == {600}


@given(st.lists(st.one_of(st.integers(0, 150).map(lambda k: ("append", k)),
                          st.integers(1, 80).map(lambda c: ("limit", c))), max_size=60),
       st.integers(1, 200))
def test_a_history_limited_at_any_point_holds_the_newest_rows(steps, capacity):
    """Series against a list: appends and limits in any order (with the buffer still
    growing, full, or wrapped) keep the newest rows up to the capacity, oldest first."""
    from gcs.fleet_model.series import Series

    series, rows, cap, t = Series(capacity), [], capacity, 0.0
    for op, k in steps:
        if op == "append":
            for _ in range(k):
                series.append((t,) + (0.0,) * (len(Series.COLUMNS) - 1))
                rows, t = (rows + [t])[-cap:], t + 1.0
        else:
            series.limit(k)
            cap = min(cap, k)
            rows = rows[-cap:]
        assert series.column("t").tolist() == rows and len(series) == len(rows) and series.capacity == cap
