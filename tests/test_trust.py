"""A fleet that knows its own (issue 27): ``concord up --headless`` on Chapter 6's mission with
an intruder at work, signed (the default) and with ``--no-signing``.

Each case: (a) a forger already speaking for system 2 on the GCS port, (b) a stray
``concord sitl quad`` (system 1) sending to the same port, (c) junk and replayed datagrams
at the world's port, (d) forged world messages (a FLOW, a REACHED for vehicle 2, grants to
every socket of every vehicle, a phantom robot's JOIN and reports) by an intruder who has
read the source but not the run's secret, (e) a forged disarm on the quadrotor's API port.
Every run reaches consensus at the instant ``concord mission simulate`` does and within
2 cm of it, loses no vehicle, sends the intruder nothing (for (e): no answer to its
command), and its summary.json counts what was refused.
"""

from __future__ import annotations

import json
import random
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from gcs.launcher import child_environment, free_udp_ports
from mission.wire import ports
from tests import intruders as I

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "mission" / "examples" / "ch6-ismc.toml"
SIGNING = {"signed": [], "unsigned": ["--no-signing"]}
QUAD = 4  #: the mission's quadrotor (instance 3)


@pytest.fixture(scope="module")
def reference() -> dict:
    done = subprocess.run([sys.executable, "-m", "concord", "mission", "simulate", str(MISSION), "--json"],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


class Up:
    """``concord up --headless --speedup max`` on the mission, on ports chosen here, its
    output read as it comes (:meth:`wait_for`)."""

    def __init__(self, tmp_path: Path, *flags: str, gcs_port: int | None = None, api_base: int | None = None) -> None:
        self.gcs_port = gcs_port or free_udp_ports(1)[0]
        self.api_base = api_base or free_udp_ports(1)[0]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "concord", "up", str(MISSION), "--headless", "--speedup", "max", "--runs-dir",
             str(tmp_path / "runs"), "--gcs-port", str(self.gcs_port), "--api-ports", str(self.api_base), *flags],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=child_environment())
        self.lines: list[str] = []
        self._changed = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._changed:
                self.lines.append(line.rstrip("\n"))
                self._changed.notify_all()

    def wait_for(self, text: str, timeout_s: float = 60.0) -> str:
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                for line in self.lines:
                    if text in line:
                        return line
                left = deadline - time.monotonic()
                assert left > 0 and self.proc.poll() is None, f"never said {text!r}:\n" + "\n".join(self.lines)
                self._changed.wait(min(left, 0.1))

    @property
    def world_port(self) -> int:
        line = self.wait_for("in lockstep with the world at udpin:")
        return int(line.split("udpin:127.0.0.1:")[1].split(",")[0])

    def finish(self) -> tuple[int, str, str, dict, Path]:
        err = self.proc.stderr.read()
        code = self.proc.wait(timeout=120)
        time.sleep(0.05)
        out = "\n".join(self.lines)
        folder = Path(self.lines[-1])
        return code, out, err, json.loads((folder / "summary.json").read_text()), folder


def assert_clean(code: int, out: str, err: str, summary: dict, reference: dict) -> None:
    """Consensus at simulate's instant and within 2 cm of it, no vehicle lost, exit 0."""
    assert code == 0, out[-3000:] + err[-3000:]
    assert summary["reached"] and summary["reason"] == "consensus" and "Traceback" not in err
    assert summary["reached_at_s"] == pytest.approx(reference["reached_at_s"], abs=1e-9)
    final = np.array([summary["final"][k] for k in sorted(reference["final"])])
    expected = np.array([reference["final"][k] for k in sorted(reference["final"])])
    assert np.abs(final - expected).max() < 0.02
    assert summary["lost"] == [] and summary["outages"] == []


class Listener(I.Intruder):
    """(e)'s intruder: bound to the quadrotor's API port, it hears the vehicle's telemetry
    there (as anyone who binds it does) and answers every sender with a forced disarm."""

    def __init__(self, port: int) -> None:
        super().__init__(lambda: [], lambda: [], bind=port)
        self.heard: list[tuple[str, int]] = []

    def run(self) -> None:
        while not self._halt.is_set():
            try:
                data, sender = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                time.sleep(0.005)
                continue
            except OSError:
                break
            self.received.append(data)
            if sender not in self.heard:
                self.heard.append(sender)
            for frame in I.forged_disarm(QUAD):
                self.sock.sendto(frame, sender)
                self.sent += 1


@dataclass
class Attacked:
    """One run of the mission with every intruder of the module docstring at work."""

    code: int
    out: str
    err: str
    summary: dict
    folder: Path
    forger: I.Intruder  #: (a)
    stray: str  #: (b): its GCS source address
    stray_out: str
    flood: I.Intruder  #: (c)
    replay: I.Intruder | None  #: (c), where raw sockets are allowed
    replayed: int
    world: I.Intruder  #: (d)
    grants: I.Intruder  #: (d)
    listener: Listener  #: (e)
    secrets: set[str]  #: the run's two keys, read off the vehicles' key files during the run
    key_folder: Path


def attack(tmp_path: Path, flags: list[str]) -> Attacked:
    """``concord up`` with the five intruders: (a), (b) and (e) at work before it starts,
    (c) and (d) once the world's port is known (it is a free one)."""
    gcs_port, stray_api, api_base = free_udp_ports(3)
    forger = I.Intruder(lambda: [("127.0.0.1", gcs_port)], lambda: I.forged_heartbeats(2))
    forger.start()
    stray = subprocess.Popen([sys.executable, "-m", "concord", "sitl", "quad", f"--gcs-url=udpout:127.0.0.1:{gcs_port}",
                              f"--api-url=udpout:127.0.0.1:{stray_api}"], stdout=subprocess.PIPE, text=True,
                             env=child_environment())
    ready = stray.stdout.readline()
    assert ready.endswith("ready\n"), ready
    listener = Listener(ports.api_port(QUAD - 1, api_base, gcs_port))  # the quadrotor: the 4th agent
    listener.start()
    time.sleep(0.3)  # they speak first
    up = Up(tmp_path, *flags, gcs_port=gcs_port, api_base=api_base)
    port = up.world_port
    capture = I.capture(port)
    rng = random.Random(7)
    flood = I.Intruder(lambda: [("127.0.0.1", port)], lambda: I.junk(rng), period_s=0.02)

    def vehicle_sockets():  # the fleet's (the stray sends to the same GCS port: not it)
        return [("127.0.0.1", p) for pid in I.pids_with("sitl", f"--gcs-url=udpout:127.0.0.1:{gcs_port} ")
                if pid != stray.pid for p in I.udp_ports_of(pid)]

    world = I.Intruder(lambda: [("127.0.0.1", port)],
                       lambda: I.forged_world_traffic() + I.forged_phantom_reports(random.randrange(10**7)))
    grants = I.Intruder(vehicle_sockets, lambda: [g for i in (1, 2, 3, 4) for g in I.forged_grants(i)], period_s=0.1)
    for intruder in (flood, world, grants):
        intruder.start()
    up.wait_for("vehicles ready")
    (pid, *_) = I.pids_with("sitl", f"--gcs-url=udpout:127.0.0.1:{gcs_port} ", "--world=")
    cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().decode().replace("\0", " ").split()
    files = [Path(a.split("=", 1)[1]) for a in cmdline if a.startswith(("--signing-key=", "--world-key="))]
    secrets = {f.read_text().strip() for f in files}
    replay, replayed = None, []
    up.wait_for("started: every vehicle to CONSENSUS")
    if capture is not None:
        time.sleep(0.3)
        intruders = {flood.address[1], world.address[1]}  # what they send is not the run's own traffic
        replayed = [d for sport, dport, d in list(capture.datagrams)
                    if dport == port and sport not in intruders and d[:1] == b"\xfd"][:200]
        replay = I.Intruder(lambda: [("127.0.0.1", port)], lambda: replayed, period_s=0.2)
        replay.start()
    code, out, err, summary, folder = up.finish()
    for intruder in (forger, listener, flood, world, grants, replay):
        if intruder is not None:
            intruder.stop()
    if capture is not None:
        capture.stop()
    stray.terminate()
    stray_out = stray.communicate(timeout=10)[0]
    return Attacked(code, out, err, summary, folder, forger, ready.split(" from ")[1].split(",")[0], stray_out,
                    flood, replay, len(replayed), world, grants, listener, secrets, files[0].parent)


@pytest.fixture(scope="module", params=list(SIGNING))
def attacked(request, tmp_path_factory) -> Attacked:
    """The attacked run, signed (the default) and with --no-signing."""
    return attack(tmp_path_factory.mktemp(f"attacked-{request.param}"), SIGNING[request.param])


@pytest.mark.timeout(150)
def test_an_attacked_run_is_the_simulator_s_run(attacked, reference):
    """All five at once: consensus at simulate's instant and within 2 cm, no vehicle lost."""
    assert_clean(attacked.code, attacked.out, attacked.err, attacked.summary, reference)


def test_a_forger_speaking_first_for_system_2_is_refused_and_never_answered(attacked):
    """(a) HEARTBEATs and positions for system 2 on the GCS port before the fleet starts."""
    where = f"127.0.0.1:{attacked.forger.address[1]}"
    refused = attacked.summary["refused"]["by_source"][where]
    assert (refused["claimed"] == [2] and refused["datagrams"] > 10
            and refused["reason"] == "not a vehicle of this fleet")
    assert f"datagrams from {where} claiming system 2: not a vehicle of this fleet" in attacked.out
    assert attacked.forger.received == [] and attacked.forger.sent > 10


def test_a_stray_vehicle_on_the_gcs_port_is_not_adopted(attacked):
    """(b) A ``concord sitl quad`` (system 1) left running, sending to the GCS port."""
    refused = attacked.summary["refused"]["by_source"][attacked.stray]
    assert refused["claimed"] == [1] and refused["datagrams"] > 5
    assert "received 0 frames" in attacked.stray_out  # nothing ever reached it


def test_junk_and_replays_at_the_world_port_change_nothing(attacked):
    """(c) Garbage up to 64 KB at 400 datagrams a second, and the run's own world traffic
    replayed (captured on ``lo`` where raw sockets are allowed)."""
    world = attacked.summary["world"]
    assert world["by_reason"].get("oversize", 0) > 0 and world["by_reason"].get("not a signed frame", 0) > 0
    assert world["by_source"][f"127.0.0.1:{attacked.flood.address[1]}"] > 100
    if attacked.replay is not None:
        assert attacked.replayed and world["by_reason"].get("replayed", 0) > 0
        assert attacked.replay.received == []
    assert attacked.flood.received == []


def test_forged_world_messages_move_no_vehicle_and_add_no_participant(attacked):
    """(d) A FLOW holding vehicle 1's grants, a REACHED for vehicle 2, grants to every socket
    of every vehicle (a teleport and 10⁴ s to run), a phantom robot joining and answering."""
    assert "vehicle 200" not in attacked.out and "in the world's lockstep again" not in attacked.out
    reasons = attacked.summary["world"]["by_reason"]
    assert reasons.get("bad signature", 0) > 0 and reasons.get("unsigned", 0) > 0
    assert reasons.get("not from its peer's address", 0) > 0
    assert attacked.world.received == [] and attacked.grants.received == [] and attacked.grants.sent > 0


def test_a_forged_disarm_on_the_api_port_is_refused_and_reported(attacked):
    """(e) Whoever binds the quadrotor's API port (nobody listens there under ``concord up``)
    hears its telemetry, and answers it with a forced disarm: refused, unanswered, reported."""
    listener = attacked.listener
    assert listener.heard and listener.sent > 0
    assert I.command_acks(listener.received) == []
    assert attacked.summary["outside"]["refused"] > 0 and attacked.summary["outside"]["taken"] == 0
    assert f"vehicle {QUAD}: refused" in attacked.out and "COMPONENT_ARM_DISARM from its API link" in attacked.out


def test_the_run_s_keys_are_in_no_command_line_log_or_run_folder_and_go_with_the_run(attacked):
    if "--no-signing" in attacked.err:
        assert "--no-signing: nothing is signed" in attacked.err and len(attacked.secrets) == 1  # the world's alone
    else:
        assert len(attacked.secrets) == 2
    assert not attacked.key_folder.exists()
    seen = attacked.out + attacked.err + "".join(p.read_bytes().hex() + p.read_text(errors="replace")
                                                 for p in attacked.folder.iterdir())
    assert not any(k in seen for k in attacked.secrets)


@pytest.mark.timeout(150)
def test_a_second_fleet_given_the_running_world_s_port_is_refused_and_touches_nothing(tmp_path, reference):
    """(f) ``concord fleet up --world-port P`` while a mission's world holds P: exit 2 at once,
    one line, no vehicle started; the mission runs on untouched."""
    up = Up(tmp_path)
    port = up.world_port
    up.wait_for("vehicles ready")
    second = subprocess.run([sys.executable, "-m", "concord", "fleet", "up", "--rovers", "2", "--world-port", str(port),
                             "--gcs-port", str(up.gcs_port), "--api-ports", "free"],
                            capture_output=True, text=True, timeout=30, env=child_environment())
    assert second.returncode == 2 and "starting" not in second.stdout
    assert f"the world's port {port} on 127.0.0.1 is taken" in second.stderr and len(second.stderr.splitlines()) == 1
    code, out, err, summary, _ = up.finish()
    assert_clean(code, out, err, summary, reference)


@pytest.mark.timeout(150)
def test_a_stopped_world_ends_the_mission_within_its_bound_naming_it(tmp_path):
    """(g) The world SIGSTOPped mid-mission: the ground station ends the mission within 5 s
    (and a boundary) of wall time, saying which process, with a summary of the usual fields."""
    import os
    import signal as sig

    up = Up(tmp_path, "--speedup", "2")
    up.wait_for("started: every vehicle to CONSENSUS")
    (world,) = I.pids_with("concord world", f"--listen=udpin:127.0.0.1:{up.world_port}")
    os.kill(world, sig.SIGSTOP)
    stopped = time.monotonic()
    try:
        line = up.wait_for("has given the ground station no time", timeout_s=30)
        assert time.monotonic() - stopped < 8.0 and f"pid {world}" in line and "ending the mission" in line
        code, out, err, summary, _ = up.finish()
    finally:
        try:
            os.kill(world, sig.SIGCONT)
        except ProcessLookupError:  # stopped with the fleet
            pass
    assert code == 1 and not summary["reached"] and summary["reason"] == "failed" and "Traceback" not in err
    assert set(summary["final"]) == {"1", "2", "3", "4"} and summary["t_end"] is not None and "lost" in summary


@pytest.mark.parametrize("mode, text, says", [
    (0o644, "42" * 32, "are too open: a key file must be readable by its owner alone (chmod 600"),
    (0o600, "42" * 31, "must hold the 32-byte secret as 64 hex digits"),
    (0o600, "not a key at all", "must hold the 32-byte secret as 64 hex digits"),
    (None, None, "cannot read"),
])
@pytest.mark.parametrize("command", [["up", "--headless"], ["fleet", "up", "--rovers", "1"]])
def test_a_bad_key_file_is_one_line_and_exit_2_before_anything_starts(tmp_path, capsys, mode, text, says, command):
    from concord.cli import main

    key = tmp_path / "key.hex"
    if text is not None:
        key.write_text(text)
        key.chmod(mode)
    runs = ["--runs-dir", str(tmp_path / "runs")] if command[0] == "up" else []
    assert main([*command, "--signing-key", str(key), *runs]) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "runs").exists()


def test_a_taken_gcs_port_is_one_line_and_exit_2(tmp_path):
    import socket

    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(("127.0.0.1", 0))
    done = subprocess.run([sys.executable, "-m", "concord", "up", "--headless", "--gcs-port",
                           str(holder.getsockname()[1]), "--runs-dir", str(tmp_path / "runs")],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    holder.close()
    assert done.returncode == 2 and "cannot listen on" in done.stderr and "try --gcs-port free" in done.stderr
    assert "starting" not in done.stdout and "Traceback" not in done.stderr
