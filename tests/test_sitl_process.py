"""``concord sitl`` as a real process on loopback: ready line, heartbeats, commands,
signing, parameters, signals, bad flags, and a parent that dies.

The vehicles are started by the ``sitl_vehicle`` fixture (the plugin's ``sitl_fleet`` on
free ports, never 14540/14550); the tests of bad flags and of a dying parent run the
command themselves, since the command line and the process tree are what they test.
Every test has a hard timeout.
"""

from __future__ import annotations

import math
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from gcs.launcher import child_environment
from mission.wire.vehicle_args import read_counts_line
from tests.sitl_process import sitl_vehicle  # noqa: F401  (a fixture)

ROOT = Path(__file__).resolve().parents[1]
READY = re.compile(r"^concord sitl (quad|rover): system (\d+), GCS (\S+) from 127\.0\.0\.1:\d+, API (\S+), ([\d.]+)x, "
                   r"ready$")
KEY_HEX = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff"


def _listen(url: str = "udpin:127.0.0.1:0") -> mavutil.mavfile:
    """A pymavlink ground station (system 255, component 190) listening at ``url``."""
    return mavutil.mavlink_connection(url, source_system=255, source_component=190, dialect="common")


def _port(conn) -> int:
    return conn.port.getsockname()[1]


def _heartbeat(conn, timeout: float = 10.0):
    return conn.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout)


def _wait(conn, kind: str, timeout: float = 5.0, **fields):
    """The first ``kind`` message whose ``fields`` have the given values, or None."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=kind, blocking=True, timeout=deadline - time.monotonic())
        if msg is not None and all(getattr(msg, k) == v for k, v in fields.items()):
            return msg
    return None


@pytest.fixture
def listen():
    """Factory: ``listen(url)`` → a :func:`_listen` ground station, closed at teardown."""
    made: list = []

    def make(url: str) -> mavutil.mavfile:
        made.append(_listen(url))
        return made[-1]

    yield make
    for conn in made:
        conn.close()


def _run(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "concord", "sitl", *args], cwd=ROOT, env=child_environment(),
                          text=True, capture_output=True, timeout=timeout)


def test_instance_gives_the_default_system_id_and_ports():
    from mission.wire.vehicle_args import VehicleArgs
    from sitl import process

    vehicle = process.SitlInstance(VehicleArgs.from_argv(["rover", "--instance=4"]))  # sockets open, nothing sent
    try:
        source = vehicle.links[0].local_address[1]
        assert vehicle.ready_line() == ("concord sitl rover: system 5, GCS udpout:127.0.0.1:14550 "
                                        f"from 127.0.0.1:{source}, API udpout:127.0.0.1:14544, 1x, ready")
    finally:
        vehicle.close()


@pytest.mark.timeout(60)
def test_rover_ready_line_heartbeats_and_clean_stop(sitl_vehicle, listen):
    v = sitl_vehicle("rover", speedup=5.0, instance=4, sysid=5)
    gcs, api = listen(v.gcs_client_url), listen(v.api_client_url)
    m = READY.match(v.ready_line)
    assert m, v.ready_line
    assert m.groups() == ("rover", "5", f"udpout:127.0.0.1:{v.gcs_port}", f"udpout:127.0.0.1:{v.api_port}", "5")
    for conn in (gcs, api):
        hb = _heartbeat(conn)
        assert hb is not None and hb.get_srcSystem() == 5 and hb.get_srcComponent() == 1
        assert (hb.type, hb.autopilot) == (mavutil.mavlink.MAV_TYPE_GROUND_ROVER, mavutil.mavlink.MAV_AUTOPILOT_PX4)
    assert _wait(gcs, "GLOBAL_POSITION_INT") is not None
    code = v.stop()
    err = "\n".join(v.stderr)
    assert code == 0 and v.stop_s < 1.0, (err, v.stop_s)
    ready, summary, counts = v.stdout  # nothing else on stdout
    assert ready == v.ready_line
    assert summary.startswith("concord sitl rover: system 5 stopped (SIGTERM)") and "late" in summary
    assert read_counts_line(counts) == {"api": {"refused": {}, "refused_from": {}},
                                        "gcs": {"refused": {}, "refused_from": {}}}
    assert "Traceback" not in err


@pytest.mark.timeout(60)
def test_quad_answers_commands_and_sigint_stops_it(sitl_vehicle, listen):
    v = sitl_vehicle("quad", speedup=5.0, sysid=7, x_m=1.0, y_m=2.0, heading_rad=math.radians(90))
    gcs, api = listen(v.gcs_client_url), listen(v.api_client_url)
    assert READY.match(v.ready_line), v.ready_line
    assert "--start=1,2,90" in v.spec.argv()
    hb = _heartbeat(gcs)
    assert hb.type == mavutil.mavlink.MAV_TYPE_QUADROTOR and hb.get_srcSystem() == 7
    assert _heartbeat(api) is not None  # (a udpin listener answers whoever spoke last)
    api.mav.command_long_send(7, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    version = _wait(api, "AUTOPILOT_VERSION")
    assert version is not None and version.capabilities & mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    ack = _wait(api, "COMMAND_ACK", command=mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE)
    assert ack.result == 0 and (ack.target_system, ack.target_component) == (255, 190)
    pos = _wait(api, "LOCAL_POSITION_NED")
    assert (pos.x, pos.y) == pytest.approx((2.0, 1.0), abs=0.05)  # --start is ENU: x East, y North
    att = _wait(api, "ATTITUDE")
    assert abs(att.yaw) < 0.05  # heading 90° (facing +y, North) is yaw 0
    code = v.stop(signal.SIGINT)
    assert code == 0 and v.stop_s < 1.0 and "stopped (SIGINT)" in v.summary()


@pytest.mark.timeout(60)
def test_param_flag_and_param_protocol(sitl_vehicle, listen, tmp_path):
    v = sitl_vehicle("rover", speedup=5.0, params={"NAV_ACC_RAD": 0.5}, state_dir=tmp_path)
    assert "--param=NAV_ACC_RAD=0.5" in v.spec.argv()
    gcs = listen(v.gcs_client_url)
    assert READY.match(v.ready_line), v.ready_line
    _heartbeat(gcs)
    gcs.mav.param_request_read_send(1, 1, b"NAV_ACC_RAD", -1)
    value = _wait(gcs, "PARAM_VALUE", param_id="NAV_ACC_RAD")
    assert value.param_value == pytest.approx(0.5)
    gcs.mav.param_set_send(1, 1, b"NAV_ACC_RAD", 0.75, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    echo = _wait(gcs, "PARAM_VALUE", param_id="NAV_ACC_RAD")
    assert echo.param_value == pytest.approx(0.75)
    v.kill()  # kill -9: the value was written when it was set
    again = sitl_vehicle("rover", speedup=5.0, state_dir=tmp_path)  # without the --param
    gcs = listen(again.gcs_client_url)
    _heartbeat(gcs)
    gcs.mav.param_request_read_send(1, 1, b"NAV_ACC_RAD", -1)
    assert _wait(gcs, "PARAM_VALUE", param_id="NAV_ACC_RAD").param_value == pytest.approx(0.75)


@pytest.mark.timeout(60)
def test_signing_unsigned_command_changes_nothing_signed_one_works(sitl_vehicle, listen, tmp_path):
    key_file = tmp_path / "key"
    key_file.write_text(KEY_HEX + "\n")
    key_file.chmod(0o600)
    v = sitl_vehicle("rover", speedup=5.0, signing_key=key_file)
    gcs = listen(v.gcs_client_url)
    assert READY.match(v.ready_line), v.ready_line
    hb = _heartbeat(gcs)
    assert hb is not None and hb._signed is False  # the listener has no key: it cannot check, but reads it
    arm = mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    gcs.mav.command_long_send(1, 1, arm, 0, 1, 0, 0, 0, 0, 0, 0)
    assert _wait(gcs, "COMMAND_ACK", timeout=1.5) is None
    hb = _heartbeat(gcs)
    assert not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    gcs.setup_signing(bytes.fromhex(KEY_HEX), sign_outgoing=True, link_id=3)
    gcs.mav.command_long_send(1, 1, arm, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = _wait(gcs, "COMMAND_ACK", command=arm)
    assert ack is not None and ack.result == 0 and ack._signed
    code = v.stop()
    assert code == 0 and "bad signature 1" in v.summary()


@pytest.mark.timeout(60)
def test_a_flood_neither_stalls_the_loop_nor_silences_the_vehicle(sitl_vehicle, listen):
    v = sitl_vehicle("rover", speedup=2.0)
    gcs = listen(v.gcs_client_url)
    _heartbeat(gcs)
    (address,) = gcs.clients  # where the vehicle sends from
    mav = mavutil.mavlink.MAVLink(None, 255, 190)
    frames = [mavutil.mavlink.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav),
              mavutil.mavlink.MAVLink_param_request_read_message(1, 1, b"NAV_ACC_RAD", -1).pack(mav),
              bytes(range(7, 67))]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    start, sent, beats = time.monotonic(), 0, 0
    while time.monotonic() - start < 3.0:
        for _ in range(200):
            sock.sendto(frames[sent % 3], address)
            sent += 1
        while (msg := gcs.recv_match(blocking=False)) is not None:
            beats += msg.get_type() == "HEARTBEAT"
    sock.close()
    assert beats >= 4  # 2 Hz of heartbeats (1 Hz sim at 2×) kept coming through the flood
    code = v.stop()
    summary = v.summary()
    sim, wall = (float(x) for x in re.search(r"after ([\d.]+) s simulated in ([\d.]+) s", summary).groups())
    assert code == 0 and sim >= 0.9 * 2.0 * wall, summary  # sim time kept its pace
    gcs_link = read_counts_line(v.stdout[-1])["gcs"]  # a stranger's: dropped unread, counted by source
    assert gcs_link["refused"]["not from its peer's address"] > 100 and len(gcs_link["refused_from"]) == 1


@pytest.mark.timeout(60)
def test_bad_flags_are_one_line_and_exit_2(tmp_path):
    bad_key = tmp_path / "bad"
    bad_key.write_text("not hex")
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    cases = [
        ["rover", f"--api-url=udpin:127.0.0.1:{taken.getsockname()[1]}"],  # a port someone else has
        ["boat"], ["rover", "--bogus"], ["rover", "--speedup=0"], ["rover", "--start=1"], ["rover", "--home=91,0,0"],
        ["rover", "--sysid=255"], ["rover", "--gcs-url=tcp:127.0.0.1:5760"], ["rover", f"--signing-key={bad_key}"],
        ["rover", "--param=NAV_ACC_RAD"], ["rover", "--param=NO_SUCH_PARAM=1", "--gcs-url=udpout:127.0.0.1:9",
                                            "--api-url=udpout:127.0.0.1:10"],
        ["rover", "--gcs-url=udpin:192.0.2.1:9"],  # an address this machine does not have
        ["rover", "--param=NAV_ACC_RAD=1e39"],  # beyond a float32
        ["rover", "--instance=99999"],  # its API port would be beyond 65535
        ["rover", "--airframe=x500"], ["quad", "--airframe=x501"],  # a quadrotor's airframe; none such
    ]
    for args in cases:
        result = _run(*args)
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2 and len(lines) == 1, (args, result)
        assert lines[0].startswith("concord sitl: error:"), (args, result)
        assert result.stdout == ""
    taken.close()


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie waiting for a reaper counts as gone)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.timeout(60)
def test_the_vehicle_exits_when_its_parent_is_killed(tmp_path):
    gcs = _listen()
    wrapper = textwrap.dedent(f"""
        import subprocess, sys, time
        child = subprocess.Popen([sys.executable, "-m", "concord", "sitl", "rover",
                                  "--gcs-url=udpout:127.0.0.1:{_port(gcs)}", "--api-url=udpout:127.0.0.1:9"],
                                 stdout=subprocess.PIPE, text=True)
        child.stdout.readline()
        print(child.pid, flush=True)
        time.sleep(60)
    """)
    parent = subprocess.Popen([sys.executable, "-c", wrapper], cwd=ROOT, env=child_environment(),
                              stdout=subprocess.PIPE, text=True)
    try:
        child = int(parent.stdout.readline())
        assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and _alive(child):
            time.sleep(0.05)
        assert not _alive(child), "the vehicle outlived its parent"
    finally:
        parent.kill()
        gcs.close()
