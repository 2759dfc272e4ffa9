"""``concord sitl`` as a real process on loopback: ready line, heartbeats, commands,
signing, parameters, signals, bad flags, and a parent that dies.

Every test listens on ports the kernel picks (never 14540/14550) and has a hard timeout.
"""

from __future__ import annotations

import os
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

ROOT = Path(__file__).resolve().parents[1]
READY = re.compile(r"^concord sitl (quad|rover): system (\d+), GCS (\S+), API (\S+), ([\d.]+)x, ready$")
KEY_HEX = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff"


def _env() -> dict:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # let the vehicle's .pyc files be written (start-up time)
    return env


def _listen() -> mavutil.mavfile:
    """A pymavlink ground station on a free loopback port."""
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190,
                                      dialect="common")
    return conn


def _port(conn) -> int:
    return conn.port.getsockname()[1]


class Vehicle:
    """A ``python -m concord sitl`` child with a GCS and an API listener of its own."""

    def __init__(self, kind: str = "rover", *extra: str, speedup: float = 5.0) -> None:
        self.gcs, self.api = _listen(), _listen()
        self.argv = [sys.executable, "-m", "concord", "sitl", kind, f"--gcs-url=udpout:127.0.0.1:{_port(self.gcs)}",
                     f"--api-url=udpout:127.0.0.1:{_port(self.api)}", f"--speedup={speedup:g}", *extra]
        self.t0 = time.monotonic()
        self.proc = subprocess.Popen(self.argv, cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)
        self.ready = self.proc.stdout.readline().rstrip("\n")
        self.ready_s = time.monotonic() - self.t0

    def heartbeat(self, conn=None, timeout: float = 10.0):
        return (conn or self.gcs).recv_match(type="HEARTBEAT", blocking=True, timeout=timeout)

    def wait(self, conn, kind: str, timeout: float = 5.0, **fields):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = conn.recv_match(type=kind, blocking=True, timeout=deadline - time.monotonic())
            if msg is not None and all(getattr(msg, k) == v for k, v in fields.items()):
                return msg
        return None

    def stop(self, sig: int = signal.SIGTERM) -> tuple[int, str, str, float]:
        t = time.monotonic()
        self.proc.send_signal(sig)
        out, err = self.proc.communicate(timeout=10)
        return self.proc.returncode, out, err, time.monotonic() - t

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()
        self.gcs.close()
        self.api.close()


@pytest.fixture
def vehicles():
    made: list[Vehicle] = []

    def make(*args, **kwargs) -> Vehicle:
        v = Vehicle(*args, **kwargs)
        made.append(v)
        return v

    yield make
    for v in made:
        v.close()


def _run(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "concord", "sitl", *args], cwd=ROOT, env=_env(), text=True,
                          capture_output=True, timeout=timeout)


@pytest.mark.timeout(60)
def test_rover_ready_line_heartbeats_and_clean_stop(vehicles):
    v = vehicles("rover", "--instance=4")
    m = READY.match(v.ready)
    assert m, v.ready
    assert m.groups() == ("rover", "5", f"udpout:127.0.0.1:{_port(v.gcs)}", f"udpout:127.0.0.1:{_port(v.api)}", "5")
    for conn in (v.gcs, v.api):
        hb = v.heartbeat(conn)
        assert hb is not None and hb.get_srcSystem() == 5 and hb.get_srcComponent() == 1
        assert (hb.type, hb.autopilot) == (mavutil.mavlink.MAV_TYPE_GROUND_ROVER, mavutil.mavlink.MAV_AUTOPILOT_PX4)
    assert v.wait(v.gcs, "GLOBAL_POSITION_INT") is not None
    code, out, err, took = v.stop()
    assert code == 0 and took < 1.0, (err, took)
    (summary,) = out.strip().splitlines()
    assert summary.startswith("concord sitl rover: system 5 stopped (SIGTERM)") and "late" in summary
    assert "Traceback" not in err


@pytest.mark.timeout(60)
def test_quad_answers_commands_and_sigint_stops_it(vehicles):
    v = vehicles("quad", "--sysid=7", "--start=1,2,90")
    assert READY.match(v.ready), v.ready
    hb = v.heartbeat()
    assert hb.type == mavutil.mavlink.MAV_TYPE_QUADROTOR and hb.get_srcSystem() == 7
    assert v.heartbeat(v.api) is not None  # (a udpin listener answers whoever spoke last)
    v.api.mav.command_long_send(7, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    version = v.wait(v.api, "AUTOPILOT_VERSION")
    assert version is not None and version.capabilities & mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    ack = v.wait(v.api, "COMMAND_ACK", command=mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE)
    assert ack.result == 0 and (ack.target_system, ack.target_component) == (255, 190)
    pos = v.wait(v.api, "LOCAL_POSITION_NED")
    assert (pos.x, pos.y) == pytest.approx((2.0, 1.0), abs=0.05)  # --start is ENU: x East, y North
    att = v.wait(v.api, "ATTITUDE")
    assert abs(att.yaw) < 0.05  # heading 90° (facing +y, North) is yaw 0
    code, out, err, took = v.stop(signal.SIGINT)
    assert code == 0 and took < 1.0 and "stopped (SIGINT)" in out


@pytest.mark.timeout(60)
def test_param_flag_and_param_protocol(vehicles, tmp_path):
    v = vehicles("rover", "--param=NAV_ACC_RAD=0.5", f"--state-dir={tmp_path}")
    assert READY.match(v.ready), v.ready
    v.heartbeat()
    v.gcs.mav.param_request_read_send(1, 1, b"NAV_ACC_RAD", -1)
    value = v.wait(v.gcs, "PARAM_VALUE", param_id="NAV_ACC_RAD")
    assert value.param_value == pytest.approx(0.5)
    v.gcs.mav.param_set_send(1, 1, b"NAV_ACC_RAD", 0.75, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    echo = v.wait(v.gcs, "PARAM_VALUE", param_id="NAV_ACC_RAD")
    assert echo.param_value == pytest.approx(0.75)
    v.proc.kill()  # kill -9: the value was written when it was set
    v.proc.communicate()
    again = vehicles("rover", f"--state-dir={tmp_path}")
    again.heartbeat()
    again.gcs.mav.param_request_read_send(1, 1, b"NAV_ACC_RAD", -1)
    assert again.wait(again.gcs, "PARAM_VALUE", param_id="NAV_ACC_RAD").param_value == pytest.approx(0.75)


@pytest.mark.timeout(60)
def test_signing_unsigned_command_changes_nothing_signed_one_works(vehicles, tmp_path):
    key_file = tmp_path / "key"
    key_file.write_text(KEY_HEX + "\n")
    v = vehicles("rover", f"--signing-key={key_file}")
    assert READY.match(v.ready), v.ready
    hb = v.heartbeat()
    assert hb is not None and hb._signed is False  # the listener has no key: it cannot check, but reads it
    arm = mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    v.gcs.mav.command_long_send(1, 1, arm, 0, 1, 0, 0, 0, 0, 0, 0)
    assert v.wait(v.gcs, "COMMAND_ACK", timeout=1.5) is None
    hb = v.heartbeat()
    assert not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    v.gcs.setup_signing(bytes.fromhex(KEY_HEX), sign_outgoing=True, link_id=3)
    v.gcs.mav.command_long_send(1, 1, arm, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = v.wait(v.gcs, "COMMAND_ACK", command=arm)
    assert ack is not None and ack.result == 0 and ack._signed
    code, out, _, _ = v.stop()
    assert code == 0 and "bad signature 1" in out


@pytest.mark.timeout(60)
def test_a_flood_neither_stalls_the_loop_nor_silences_the_vehicle(vehicles):
    v = vehicles("rover", speedup=2.0)
    v.heartbeat()
    (address,) = v.gcs.clients  # where the vehicle sends from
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
        while (msg := v.gcs.recv_match(blocking=False)) is not None:
            beats += msg.get_type() == "HEARTBEAT"
    sock.close()
    assert beats >= 4  # 2 Hz of heartbeats (1 Hz sim at 2×) kept coming through the flood
    code, out, _, _ = v.stop()
    summary = out.strip().splitlines()[-1]
    sim, wall = (float(x) for x in re.search(r"after ([\d.]+) s simulated in ([\d.]+) s", summary).groups())
    assert code == 0 and sim >= 0.9 * 2.0 * wall, summary  # sim time kept its pace
    assert "garbage 0," not in summary, summary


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
    parent = subprocess.Popen([sys.executable, "-c", wrapper], cwd=ROOT, env=_env(), stdout=subprocess.PIPE, text=True)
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
