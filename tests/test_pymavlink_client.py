"""pymavlink clients against real ``concord sitl`` processes on loopback (issue 4's acceptance).

What a plain pymavlink script does with a PX4 SITL: ``wait_heartbeat``, ``mode_mapping()``
and ``set_mode`` by name, parameters (list and read, PX4's bytewise INT32 encoding, set),
a mission upload with ``mavwp`` from a "QGC WPL 110" file and its download; a parameter
set over MAVLink surviving ``kill -9`` and a restart with the same ``--state-dir``; and
MAVLink 2 signing: unsigned commands do nothing, signed ones work.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pytest
from pymavlink import mavutil, mavwp

from mission.frames import GeoOrigin
from mission.wire.keys import write_key
from tests.sitl_process import (  # noqa: F401  (sitl_vehicle is the fixture)
    clock_modes,
    command,
    connect,
    int_bits,
    int_carried,
    read_param,
    set_param,
    sitl_vehicle,
    wait_for,
)

INT32 = mavutil.mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavutil.mavlink.MAV_PARAM_TYPE_REAL32
ACCEPTED = mavutil.mavlink.MAV_RESULT_ACCEPTED
ARMED = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED


# --- heartbeat, modes ---------------------------------------------------------------------


@pytest.mark.timeout(60)
@pytest.mark.parametrize("kind, mav_type", [("quad", mavutil.mavlink.MAV_TYPE_QUADROTOR),
                                            ("rover", mavutil.mavlink.MAV_TYPE_GROUND_ROVER)])
@clock_modes("lockstep")
def test_heartbeat_mode_mapping_and_set_mode_by_name(sitl_vehicle, kind, mav_type, lockstep):
    vehicle = sitl_vehicle(kind, speedup=2.0, sysid=7, lockstep=lockstep)
    conn = connect(vehicle.gcs_client_url)
    hb = conn.messages["HEARTBEAT"]
    assert (hb.autopilot, hb.type, hb.get_srcSystem(), hb.get_srcComponent()) == (
        mavutil.mavlink.MAV_AUTOPILOT_PX4, mav_type, vehicle.sysid, 1)
    assert conn.target_system == vehicle.sysid
    mapping = conn.mode_mapping()
    assert mapping is mavutil.px4_map
    assert conn.flightmode == "LOITER"  # PX4's Hold, what a vehicle on the ground starts in
    for name in ("POSCTL", "LOITER"):
        assert name in mapping
        conn.set_mode(name)
        ack = wait_for(conn, "COMMAND_ACK", lambda m: m.command == mavutil.mavlink.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == ACCEPTED, ack
        hb = wait_for(conn, "HEARTBEAT", lambda m, name=name: mavutil.mode_string_v10(m) == name, 5.0)
        assert hb is not None, f"no HEARTBEAT in {name}"
        assert conn.flightmode == name
    conn.close()


# --- parameters ---------------------------------------------------------------------------


@pytest.mark.timeout(60)
@clock_modes("free-running")
def test_param_fetch_all_read_and_set_with_px4_int_encoding(sitl_vehicle, lockstep):
    vehicle = sitl_vehicle("quad", speedup=2.0, lockstep=lockstep)
    conn = connect(vehicle.gcs_client_url)
    conn.param_fetch_all()
    values: dict[str, object] = {}
    count = None
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and (count is None or len(values) < count):
        msg = wait_for(conn, "PARAM_VALUE", timeout_s=1.0)
        if msg is not None:
            values[msg.param_id] = msg
            count = msg.param_count
    assert count and len(values) == count, f"{len(values)} of {count} parameters"
    assert sorted(m.param_index for m in values.values()) == list(range(count))
    for name in ("MIS_TAKEOFF_ALT", "COM_DL_LOSS_T", "BAT1_N_CELLS", "FLT_LAW"):
        assert name in values
    cells, law = values["BAT1_N_CELLS"], values["FLT_LAW"]
    assert cells.param_type == INT32 and int_bits(cells.param_value) == 3  # one 3S pack
    assert law.param_type == INT32 and int_bits(law.param_value) == 1  # ISMC at boot
    assert values["MIS_TAKEOFF_ALT"].param_type == REAL32
    assert values["MIS_TAKEOFF_ALT"].param_value == pytest.approx(1.0)
    assert values["COM_DL_LOSS_T"].param_value == pytest.approx(3600)  # our --param
    # mavutil's own table holds what it was sent (for INT32: the bytewise float)
    assert conn.params["MIS_TAKEOFF_ALT"] == pytest.approx(1.0)

    # read by name and by index
    msg = read_param(conn, "FLT_LAW")
    assert msg is not None and msg.param_type == INT32 and int_bits(msg.param_value) == 1
    conn.mav.param_request_read_send(conn.target_system, conn.target_component, b"", values["FLT_LAW"].param_index)
    msg = wait_for(conn, "PARAM_VALUE", lambda m: m.param_id == "FLT_LAW", 3.0)
    assert msg is not None and int_bits(msg.param_value) == 1

    # set: a REAL32 (pymavlink's default type), an INT32 the PX4 way
    echo = set_param(conn, "MIS_TAKEOFF_ALT", 1.5, REAL32)
    assert echo is not None and echo.param_value == pytest.approx(1.5)
    echo = set_param(conn, "BAT1_N_CELLS", int_carried(4), INT32)
    assert echo is not None and echo.param_type == INT32 and int_bits(echo.param_value) == 4
    msg = read_param(conn, "BAT1_N_CELLS")
    assert int_bits(msg.param_value) == 4
    # an out-of-range value is refused: the echo carries the value in force
    echo = set_param(conn, "MIS_TAKEOFF_ALT", 1000.0, REAL32)
    assert echo is not None and echo.param_value == pytest.approx(1.5)
    conn.close()


@pytest.mark.timeout(90)
def test_param_set_survives_kill_9_and_restart(sitl_vehicle, tmp_path):
    state = tmp_path / "state"
    vehicle = sitl_vehicle("quad", speedup=2.0, state_dir=state)
    conn = connect(vehicle.gcs_client_url)
    assert read_param(conn, "MIS_TAKEOFF_ALT").param_value == pytest.approx(1.0)
    assert set_param(conn, "MIS_TAKEOFF_ALT", 2.25, REAL32).param_value == pytest.approx(2.25)
    assert int_bits(set_param(conn, "FLT_LAW", int_carried(0), INT32).param_value) == 0
    vehicle.kill()  # kill -9: no clean shutdown, no chance to save anything late
    assert vehicle.process.returncode == -9
    conn.close()
    again = vehicle.restart()  # the same command line: same --state-dir, ports and system id
    conn = connect(again.gcs_client_url)
    assert read_param(conn, "MIS_TAKEOFF_ALT").param_value == pytest.approx(2.25)
    assert int_bits(read_param(conn, "FLT_LAW").param_value) == 0
    assert read_param(conn, "NAV_ACC_RAD").param_value == pytest.approx(0.2)  # untouched default
    # a burst of sets cut by kill -9 part-way: the restarted vehicle has one of the values
    # (the files are replaced atomically), never a broken file
    sent = [round(0.5 + 0.05 * i, 2) for i in range(40)]
    for value in sent:
        conn.param_set_send("MIS_TAKEOFF_ALT", value, REAL32)
    time.sleep(0.05)
    again.kill()
    assert again.process.returncode == -9
    conn.close()
    third = again.restart()
    conn = connect(third.gcs_client_url)
    value = read_param(conn, "MIS_TAKEOFF_ALT").param_value
    assert round(value, 2) in [2.25, *sent], value
    assert int_bits(read_param(conn, "FLT_LAW").param_value) == 0
    conn.close()
    third.stop()
    saved = json.loads((Path(state) / f"vehicle-{third.sysid}" / "params.json").read_text())  # whole, valid
    assert round(saved["MIS_TAKEOFF_ALT"], 2) == round(value, 2)


# --- missions -----------------------------------------------------------------------------


def write_wpl(path, origin: GeoOrigin) -> list[tuple]:
    """A "QGC WPL 110" mission: home, takeoff to 1 m, three waypoints a few metres off, RTL.
    Returns the rows (seq, current, frame, command, p1..p4, x, y, z, autocontinue)."""
    lat, lon, alt = origin.lat_deg, origin.lon_deg, origin.alt_m
    dlat, dlon = 3.0 / 111_320.0, 3.0 / (111_320.0 * math.cos(math.radians(lat)))  # ≈ 3 m
    rows = [
        (0, 1, 0, 16, 0, 0, 0, 0, lat, lon, alt, 1),  # home (absolute altitude)
        (1, 0, 3, 22, 0, 0, 0, 0, lat, lon, 1.0, 1),  # NAV_TAKEOFF to 1 m above home
        (2, 0, 3, 16, 0, 0.3, 0, 0, lat + dlat, lon, 1.0, 1),
        (3, 0, 3, 16, 1.5, 0.3, 0, 0, lat + dlat, lon + dlon, 1.5, 1),
        (4, 0, 3, 16, 0, 0.3, 0, 0, lat, lon + dlon, 1.0, 1),
        (5, 0, 3, 20, 0, 0, 0, 0, 0, 0, 0, 1),  # NAV_RETURN_TO_LAUNCH
    ]
    rows = [tuple(v if isinstance(v, int) else round(float(v), 8) for v in r) for r in rows]
    lines = ["QGC WPL 110"]
    for r in rows:
        lines.append("\t".join(str(v) if isinstance(v, int) else f"{v:.8f}" for v in r))
    path.write_text("\n".join(lines) + "\n")
    return rows


def item_int(item, mission_type: int = 0):
    """The MISSION_ITEM_INT for a mavwp MISSION_ITEM (lat/lon × 1e7 in global frames)."""
    scale = 1e7 if item.frame in (0, 3, 5, 6, 10, 11) else 1.0
    return mavutil.mavlink.MAVLink_mission_item_int_message(
        item.target_system, item.target_component, item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4,
        int(round(item.x * scale)), int(round(item.y * scale)), item.z, mission_type)


def upload(conn, loader: mavwp.MAVWPLoader, timeout_s: float = 15.0):
    """The mission upload a pymavlink script does; the final MISSION_ACK (or None)."""
    conn.waypoint_clear_all_send()
    ack = wait_for(conn, "MISSION_ACK", timeout_s=5.0)
    assert ack is not None and ack.type == mavutil.mavlink.MAV_MISSION_ACCEPTED, ack
    conn.waypoint_count_send(loader.count())
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = wait_for(conn, ["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], timeout_s=2.0)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            return msg
        item = loader.wp(msg.seq)
        conn.mav.send(item_int(item) if msg.get_type() == "MISSION_REQUEST_INT" else item)
    return None


def download(conn, timeout_s: float = 15.0) -> list:
    """MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT each → MISSION_ITEM_INT; ACK."""
    conn.waypoint_request_list_send()
    count = wait_for(conn, "MISSION_COUNT", timeout_s=5.0)
    assert count is not None, "no MISSION_COUNT"
    items = []
    for seq in range(count.count):
        msg = None
        for _ in range(3):
            conn.mav.mission_request_int_send(conn.target_system, conn.target_component, seq)
            msg = wait_for(conn, "MISSION_ITEM_INT", lambda m, seq=seq: m.seq == seq, 2.0)
            if msg is not None:
                break
        assert msg is not None, f"no MISSION_ITEM_INT {seq}"
        items.append(msg)
    conn.mav.mission_ack_send(conn.target_system, conn.target_component, mavutil.mavlink.MAV_MISSION_ACCEPTED)
    return items


@pytest.mark.timeout(60)
def test_mission_upload_with_mavwp_from_qgc_wpl_file_and_download(sitl_vehicle, tmp_path):
    vehicle = sitl_vehicle("quad", speedup=2.0)
    conn = connect(vehicle.gcs_client_url)
    path = tmp_path / "mission.waypoints"
    rows = write_wpl(path, GeoOrigin())
    loader = mavwp.MAVWPLoader(target_system=conn.target_system, target_component=conn.target_component)
    assert loader.load(str(path)) == len(rows)
    ack = upload(conn, loader)
    assert ack is not None and ack.type == mavutil.mavlink.MAV_MISSION_ACCEPTED, ack
    items = download(conn)
    assert len(items) == len(rows)
    for item, row in zip(items, rows):
        seq, _current, frame, cmd, p1, p2, p3, p4, x, y, z, auto = row
        assert (item.seq, item.frame, item.command, item.autocontinue) == (seq, frame, cmd, auto)
        assert (item.param1, item.param2, item.param3, item.param4) == pytest.approx((p1, p2, p3, p4))
        scale = 1e7 if frame in (0, 3) else 1.0
        assert (item.x, item.y) == (round(x * scale), round(y * scale))
        assert item.z == pytest.approx(z, abs=1e-4)
        assert item.mission_type == 0
    # the legacy form works too: MISSION_ITEM (float) answers, as older scripts send
    legacy = mavwp.MAVWPLoader(target_system=conn.target_system, target_component=conn.target_component)
    legacy.load(str(path))
    conn.waypoint_clear_all_send()
    wait_for(conn, "MISSION_ACK", timeout_s=5.0)
    conn.waypoint_count_send(legacy.count())
    deadline, ack = time.monotonic() + 20, None
    while time.monotonic() < deadline and ack is None:
        msg = wait_for(conn, ["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], timeout_s=2.0)
        if msg is not None and msg.get_type() == "MISSION_ACK":
            ack = msg
        elif msg is not None:
            conn.mav.send(legacy.wp(msg.seq))  # always the float form
    assert ack is not None and ack.type == mavutil.mavlink.MAV_MISSION_ACCEPTED, ack
    again = download(conn)
    assert [m.command for m in again] == [r[3] for r in rows]
    assert again[2].x == pytest.approx(round(rows[2][8] * 1e7), abs=20)  # float32 latitude ≈ 0.4 m
    conn.close()


@pytest.mark.timeout(60)
def test_a_corrupt_parameter_file_is_set_aside_and_said_on_stderr_and_to_the_ground_station(sitl_vehicle, tmp_path):
    """Issue 11: a params.json that does not hold usable values is renamed, the vehicle
    starts on its defaults, says so on stderr, and tells the first ground station it hears."""
    state = tmp_path / "state"
    (state / "vehicle-1").mkdir(parents=True)
    (state / "vehicle-1" / "params.json").write_text('{"MIS_TAKEOFF_ALT": NaN}')
    vehicle = sitl_vehicle("quad", speedup=2.0, state_dir=state)
    assert "unusable" in vehicle.tail() and "renamed params.json.corrupt-" in vehicle.tail()
    assert sum(p.name.startswith("params.json.corrupt-") for p in (state / "vehicle-1").iterdir()) == 1
    conn = connect(vehicle.gcs_client_url)
    assert wait_for(conn, "STATUSTEXT", lambda m: "params:" in m.text, 2.0) is None  # nobody heard yet
    conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    text = wait_for(conn, "STATUSTEXT", lambda m: m.text.startswith("params: "), 5.0)
    assert text is not None and text.severity == mavutil.mavlink.MAV_SEVERITY_WARNING
    assert read_param(conn, "MIS_TAKEOFF_ALT").param_value == pytest.approx(1.0)  # the default
    conn.close()


# --- signing --------------------------------------------------------------------------------


def armed_states(conn, duration_s: float = 1.0) -> set[bool]:
    """The armed flags of the vehicle HEARTBEATs seen for ``duration_s`` (at least one)."""
    states, deadline = set(), time.monotonic() + duration_s
    while time.monotonic() < deadline or not states:
        hb = wait_for(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == conn.target_system, 3.0)
        assert hb is not None, "no HEARTBEAT"
        states.add(bool(hb.base_mode & ARMED))
    return states


def becomes_armed(conn, want: bool = True, timeout_s: float = 3.0) -> bool:
    """Whether a vehicle HEARTBEAT with armed == ``want`` arrives within ``timeout_s``."""
    return wait_for(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == conn.target_system
                    and bool(m.base_mode & ARMED) == want, timeout_s) is not None


def signed(msg, key: bytes, link_id: int = 3) -> bytes:
    """``msg`` packed as a MAVLink 2 frame from system 255 signed with ``key`` (timestamp: now)."""
    codec = mavutil.mavlink.MAVLink(None, 255, 190)
    codec.signing.secret_key, codec.signing.sign_outgoing, codec.signing.link_id = key, True, link_id
    codec.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    return msg.pack(codec)


@pytest.mark.timeout(60)
@clock_modes("lockstep")
def test_signing_unsigned_arm_does_nothing_signed_arm_works(sitl_vehicle, tmp_path, lockstep):
    key = bytes(range(1, 33))
    key_file = tmp_path / "signing.key"
    write_key(key_file, key)
    vehicle = sitl_vehicle("quad", speedup=2.0, signing_key=key_file, lockstep=lockstep)
    conn = connect(vehicle.gcs_client_url)  # the vehicle's heartbeats (signed) come through
    hb = conn.messages["HEARTBEAT"]
    assert hb.get_header().incompat_flags & mavutil.mavlink.MAVLINK_IFLAG_SIGNED, "the vehicle signs what it sends"
    assert armed_states(conn) == {False}
    arm = mavutil.mavlink.MAVLink_command_long_message(vehicle.sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    # unsigned MAVLink 2 arm: nothing happens, no ACCEPTED ack
    ack = command(conn, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=2.0)
    assert ack is None or ack.result != ACCEPTED, ack
    assert armed_states(conn) == {False}
    # unsigned MAVLink 1 arm: the same
    conn.write(arm.pack(conn.mav, force_mavlink1=True))
    assert wait_for(conn, "COMMAND_ACK", timeout_s=1.5) is None
    assert armed_states(conn) == {False}
    # signed with another key: the same
    conn.write(signed(arm, bytes(32 * [7])))
    assert wait_for(conn, "COMMAND_ACK", timeout_s=1.5) is None
    assert armed_states(conn) == {False}
    # signed with the key: armed (and the answer is signed)
    conn.setup_signing(key, sign_outgoing=True)
    good = signed(arm, key)
    conn.write(good)
    ack = wait_for(conn, "COMMAND_ACK", lambda m: m.command == 400, 3.0)
    assert ack is not None and ack.result == ACCEPTED, ack
    assert ack.get_signed()
    assert becomes_armed(conn, True)
    # signed through pymavlink's own signing: parameters, disarm
    assert read_param(conn, "MIS_TAKEOFF_ALT") is not None
    ack = command(conn, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, timeout_s=3.0)
    assert ack is not None and ack.result == ACCEPTED, ack
    assert becomes_armed(conn, False)
    # the good frame replayed (its timestamp is no longer new on its stream): nothing
    conn.write(good)
    assert wait_for(conn, "COMMAND_ACK", lambda m: m.command == 400, 1.5) is None
    assert armed_states(conn) == {False}
    conn.close()
    assert vehicle.stop() == 0
    summary = vehicle.summary()
    assert "bad signature" in summary, vehicle.tail()
    bad = int(summary.split("bad signature ")[1].split(",")[0].rstrip(")"))
    assert bad >= 4, summary  # unsigned v2, unsigned v1, wrong key, replay (each at least once)
