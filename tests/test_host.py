"""``concord sitl --count N``: several vehicles in one process, each its own MAVLink system
with its own links, free-running and in a world's lockstep; and the flags it refuses.

Every process is started on loopback ports nobody holds (never 14540/14550) with a hard
timeout, and stopped at the end of its test.
"""

from __future__ import annotations

import itertools
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from gcs.launcher import child_environment, free_udp_ports
from mission.wire import ports
from mission.wire.hosts import HOST_SPACING_M, hosted
from mission.wire.vehicle_args import VehicleArgs, read_counts_line

ROOT = Path(__file__).resolve().parents[1]
SITL = [sys.executable, "-m", "concord", "sitl"]
ARMED = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_a_hosts_vehicles_are_consecutive_instances_each_with_its_own_system_ports_and_start(tmp_path):
    first = VehicleArgs.from_argv(["rover", "--instance=7", "--start=1,2", f"--state-dir={tmp_path}"])
    fleet = hosted(first, 3)
    assert [v.instance for v in fleet] == [7, 8, 9] and [v.sysid for v in fleet] == [8, 9, 10]
    assert [v.api_port for v in fleet] == [ports.api_port(i) for i in (7, 8, 9)]
    assert [(v.x_m, v.y_m) for v in fleet] == [(1.0, 2.0), (1.0, 2.0 + HOST_SPACING_M), (1.0, 2.0 + 2 * HOST_SPACING_M)]
    assert [v.state_dir for v in fleet] == [str(tmp_path / str(i)) for i in (7, 8, 9)]
    assert {v.gcs_url for v in fleet} == {first.gcs_url}
    assert hosted(first, 1) == [first]  # a host of one is the lone vehicle, its state dir as given
    given = VehicleArgs.from_argv(["quad", "--sysid=100"])
    assert [v.sysid for v in hosted(given, 2, sysid_given=True)] == [100, 101]
    assert [v.sysid for v in hosted(VehicleArgs.from_argv(["quad", "--instance=242"]), 4)] == [243, 244, 246, 247]
    with pytest.raises(ValueError, match="system 255"):
        hosted(VehicleArgs.from_argv(["quad", "--instance=240"]), 20)
    with pytest.raises(ValueError, match="--api-url"):
        hosted(first, 2, api_given=True)
    with pytest.raises(ValueError, match="cannot all listen"):
        hosted(VehicleArgs.from_argv(["rover", "--gcs-url=udpin:127.0.0.1:9"]), 2)


def test_a_hosts_vehicles_in_one_world_share_one_world_socket(tmp_path):
    """So the world's grants to them come in one datagram, and their reports go in one."""
    from mission.wire.keys import fresh_key, write_key
    from sitl.host import host_of

    key = write_key(tmp_path / "world.key", fresh_key())
    world_port, gcs_port = free_udp_ports(2)
    first = VehicleArgs.from_argv(["rover", f"--instance={_instances(3)}", "--sysid=21", f"--world-key={key}",
                                   f"--world=udpout:127.0.0.1:{world_port}", f"--gcs-url=udpout:127.0.0.1:{gcs_port}"])
    host = host_of(hosted(first, 3, sysid_given=True))
    try:
        assert len({id(v.world) for v in host.vehicles}) == 1 and host.vehicles[0].world is not None
        assert [v.owns_world for v in host.vehicles] == [True, False, False]  # it closes it, and counts for it
        assert len({v.links[0].local_address for v in host.vehicles}) == 3  # but each its own GCS socket
    finally:
        host.close()
    assert host.vehicles[0].world.sock.fileno() == -1


@pytest.mark.timeout(60)
def test_bad_counts_are_one_line_and_exit_2():
    cases = [["--count=0"], ["--count=251"], ["--count=many"], ["--count=2", "--api-url=udpout:127.0.0.1:9"],
             ["--count=2", "--gcs-url=udpin:127.0.0.1:9"], ["--count=20", "--instance=240"],
             ["--count=3", "--instance=65000"]]
    for args in cases:
        result = subprocess.run([*SITL, "rover", *args], cwd=ROOT, env=child_environment(), text=True,
                                capture_output=True, timeout=30)
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2 and len(lines) == 1, (args, result)
        assert lines[0].startswith("concord sitl: error:"), (args, result)
        assert result.stdout == ""


def _instances(n: int) -> int:
    """A first instance whose ``n`` API ports nobody holds (away from 14540…; its system
    ids are then given with ``--sysid``)."""
    for first in itertools.count(5000 + os.getpid() % 20000, 37):
        if all(free_udp_ports_at(ports.api_port(first + k)) for k in range(n)):
            return first
    raise AssertionError("unreachable")


def free_udp_ports_at(port: int) -> bool:
    """Whether nobody holds UDP ``port`` on loopback."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((ports.LOOPBACK, port))
        except OSError:
            return False
    return True


class _Process:
    """A process whose stdout lines are read as they come (its first ``ready`` lines awaited)."""

    def __init__(self, argv: list[str]) -> None:
        self.popen = subprocess.Popen(argv, cwd=ROOT, env=child_environment(), text=True, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE)
        self.lines: list[str] = []

    def ready(self, n: int, timeout: float = 30.0) -> list[str]:
        deadline = time.monotonic() + timeout
        while sum(line.endswith("ready") for line in self.lines) < n:
            assert time.monotonic() < deadline and self.popen.poll() is None, (self.lines, self.popen.stderr.read())
            self.lines.append(self.popen.stdout.readline().rstrip("\n"))
        return self.lines

    def stop(self) -> tuple[int, list[str], str]:
        self.popen.send_signal(signal.SIGTERM)
        out, err = self.popen.communicate(timeout=10)
        return self.popen.returncode, self.lines + out.splitlines(), err

    def kill(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
            self.popen.communicate()


def _listen(port: int) -> mavutil.mavfile:
    return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                      dialect="common")


@pytest.mark.timeout(90)
def test_three_rovers_in_one_process_are_three_vehicles_to_a_ground_station_and_their_api_clients():
    """Each is heard on the GCS port as its own system, sending from its own socket; arming one
    through its own API port arms it alone; SIGTERM stops all three with their exit lines."""
    (gcs_port,) = free_udp_ports(1)
    first = _instances(3)
    gcs = _listen(gcs_port)
    apis = [_listen(ports.api_port(first + k)) for k in range(3)]
    host = _Process([*SITL, "rover", "--count=3", f"--instance={first}", "--sysid=21", "--speedup=5",
                     f"--gcs-url=udpout:127.0.0.1:{gcs_port}"])
    try:
        ready = host.ready(3)
        sysids = [21, 22, 23]
        assert [int(re.search(r"system (\d+)", line).group(1)) for line in ready] == sysids
        assert len({re.search(r" from (\S+),", line).group(1) for line in ready}) == 3  # three GCS sockets
        heard: set[int] = set()
        deadline = time.monotonic() + 20
        while len(heard) < 3 and time.monotonic() < deadline:
            hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if hb is not None:
                heard.add(hb.get_srcSystem())
        assert sorted(heard) == sysids
        for api in apis:
            assert api.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None
        target = sysids[1]
        apis[1].mav.command_long_send(target, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        armed: dict[int, bool] = {}
        deadline = time.monotonic() + 20
        while (not armed.get(target) or len(armed) < 3) and time.monotonic() < deadline:
            hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if hb is not None:
                armed[hb.get_srcSystem()] = bool(hb.base_mode & ARMED)
        assert armed == {s: s == target for s in sysids}
        code, lines, err = host.stop()
    finally:
        host.kill()
        for conn in [gcs, *apis]:
            conn.close()
    assert code == 0 and "Traceback" not in err, err
    summaries = [line for line in lines if " stopped (SIGTERM)" in line]
    counts = [read_counts_line(line) for line in lines if ": counts " in line]
    assert len(summaries) == 3 and [f"system {s} stopped" in line for s, line in zip(sysids, summaries)] == [True] * 3
    assert len(counts) == 3 and all(c is not None and set(c) == {"gcs", "api"} for c in counts)


@pytest.mark.timeout(90)
def test_a_host_and_a_lone_vehicle_share_one_worlds_clock():
    """Two rovers in one host and a lone quadrotor join a world that waits for all three
    (as fast as it goes): the world's clock is theirs, so all three advance (20 simulated
    seconds each), and the host's two stop with their own exit lines."""
    world_port, gcs_port = free_udp_ports(2)
    first = _instances(3)
    world = _Process([sys.executable, "-m", "concord", "world", f"--listen=udpin:127.0.0.1:{world_port}",
                      "--speedup=max", "--participants=3", "--progress=0"])
    processes = [world]
    gcs = _listen(gcs_port)
    try:
        (line,) = world.ready(1)
        key = re.search(r"key (\S+?),", line)
        assert key, line
        joined = [f"--world=udpout:127.0.0.1:{world_port}", f"--world-key={key.group(1)}",
                  f"--gcs-url=udpout:127.0.0.1:{gcs_port}"]
        host = _Process([*SITL, "rover", "--count=2", f"--instance={first}", "--sysid=21", *joined])
        lone = _Process([*SITL, "quad", f"--instance={first + 2}", "--sysid=31", "--start=0,-2", *joined])
        processes += [host, lone]
        host.ready(2)
        lone.ready(1)
        stamps: dict[int, int] = {}
        deadline = time.monotonic() + 30
        while (len(stamps) < 3 or min(stamps.values()) < 20_000) and time.monotonic() < deadline:
            att = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=1)
            if att is not None:
                stamps[att.get_srcSystem()] = att.time_boot_ms
        assert len(stamps) == 3 and min(stamps.values()) >= 20_000, stamps  # 20 simulated seconds each
        results = [p.stop() for p in (host, lone)]
    finally:
        for p in processes:
            p.kill()
        gcs.close()
    assert all(code == 0 and "Traceback" not in err for code, _, err in results), results
    assert sum(" stopped (SIGTERM)" in line for line in results[0][1]) == 2
