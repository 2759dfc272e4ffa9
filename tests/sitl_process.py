"""Real ``concord sitl`` vehicle processes for the integration tests (MAVProxy, pymavlink, fuzz).

:class:`SitlProcess` starts one vehicle on loopback with both of its links sending
(``udpout``) to two ports of its own, picked from a range derived from this process's
pid and checked free, so tests never touch PX4's 14540/14550 nor each other. A client
listens on :attr:`SitlProcess.gcs_client_url` / :attr:`SitlProcess.api_client_url`
(``udpin:127.0.0.1:PORT``, pymavlink's form). The ``sitl_vehicle`` fixture is a factory
that stops (SIGTERM, then SIGKILL) every vehicle it started at teardown.

The child runs without ``PYTHONDONTWRITEBYTECODE`` (so the big generated dialect is
imported from its ``.pyc``); its stdout and stderr are drained by a thread into
:attr:`SitlProcess.output`, so a failing test can show them.
"""

from __future__ import annotations

import itertools
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path

import pytest
from pymavlink import mavutil

ROOT = Path(__file__).resolve().parents[1]
READY_TIMEOUT_S = 30.0
_PORT_LOW, _PORT_SPAN = 20000, 30000  # 20000..49999: above PX4's ports, below the ephemeral range
_ports = itertools.count()

#: parameters every test vehicle gets (by kind): sim time runs X times faster, so a client's
#: 1 Hz heartbeat is X sim seconds apart, and an armed quad on the ground would disarm itself
QUIET_PARAMS = {"quad": {"COM_DL_LOSS_T": 3600, "COM_DISARM_PRFLT": 3600}, "rover": {"COM_DL_LOSS_T": 3600}}


def _free(port: int) -> bool:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def free_ports(n: int) -> list[int]:
    """``n`` UDP ports on loopback, from a pid-derived range, free when asked."""
    base = _PORT_LOW + (os.getpid() * 37) % _PORT_SPAN
    found: list[int] = []
    while len(found) < n:
        port = _PORT_LOW + (base - _PORT_LOW + next(_ports)) % _PORT_SPAN
        if port not in (14540, 14550) and _free(port):
            found.append(port)
    return found


def child_env() -> dict[str, str]:
    """This environment without PYTHONDONTWRITEBYTECODE, with the repo importable."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    return env


class SitlProcess:
    """One ``concord sitl`` process (see the module docstring); :meth:`start` it."""

    def __init__(self, kind: str = "quad", *, speedup: float = 2.0, params: dict | None = None,
                 state_dir: str | os.PathLike | None = None, signing_key: str | os.PathLike | None = None,
                 sysid: int = 1, ports: tuple[int, int] | None = None) -> None:
        self.kind, self.speedup, self.sysid = kind, speedup, sysid
        self.params = {**QUIET_PARAMS[kind], **(params or {})}
        self.state_dir, self.signing_key = state_dir, signing_key
        self.gcs_port, self.api_port = ports or free_ports(2)
        self.process: subprocess.Popen | None = None
        self.output: deque[str] = deque(maxlen=400)
        self._ready = threading.Event()
        self.ready_line = ""

    @property
    def gcs_client_url(self) -> str:
        """Where a GCS listens for this vehicle's GCS link (pymavlink URL)."""
        return f"udpin:127.0.0.1:{self.gcs_port}"

    @property
    def api_client_url(self) -> str:
        """Where an API client listens for this vehicle's API link (pymavlink URL)."""
        return f"udpin:127.0.0.1:{self.api_port}"

    def argv(self) -> list[str]:
        """The vehicle's command line."""
        argv = [sys.executable, "-m", "concord", "sitl", self.kind, "--sysid", str(self.sysid),
                "--gcs-url", f"udpout:127.0.0.1:{self.gcs_port}", "--api-url", f"udpout:127.0.0.1:{self.api_port}",
                "--speedup", f"{self.speedup:g}"]
        if self.state_dir is not None:
            argv += ["--state-dir", str(self.state_dir)]
        if self.signing_key is not None:
            argv += ["--signing-key", str(self.signing_key)]
        for name, value in self.params.items():
            argv += ["--param", f"{name}={value}"]
        return argv

    def start(self, timeout_s: float = READY_TIMEOUT_S) -> SitlProcess:
        """Start the process and wait for its ready line (fails the test if it does not come)."""
        self._ready.clear()
        self.ready_line = ""
        self.process = subprocess.Popen(self.argv(), cwd=ROOT, env=child_env(), stdin=subprocess.DEVNULL,
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
        threading.Thread(target=self._drain, args=(self.process,), daemon=True).start()
        if not self._ready.wait(timeout_s):
            self.kill()
            pytest.fail(f"vehicle not ready in {timeout_s} s:\n{self.tail()}")
        if self.process.poll() is not None:
            pytest.fail(f"vehicle exited with {self.process.returncode}:\n{self.tail()}")
        return self

    def _drain(self, process: subprocess.Popen) -> None:
        for line in process.stdout:
            line = line.rstrip("\n")
            self.output.append(line)
            if "ready" in line and not self._ready.is_set():
                self.ready_line = line
                self._ready.set()
        self._ready.set()  # exited: let start() see it

    def tail(self, lines: int = 40) -> str:
        """The last lines the vehicle printed (stdout and stderr)."""
        return "\n".join(list(self.output)[-lines:])

    def running(self) -> bool:
        """Whether the process is alive."""
        return self.process is not None and self.process.poll() is None

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGTERM and wait (SIGKILL after ``timeout_s``); the exit status."""
        p = self.process
        if p is None:
            return None
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)
        time.sleep(0.05)  # let the drain thread read the summary line
        return p.returncode

    def kill(self) -> None:
        """SIGKILL (``kill -9``) and reap."""
        p = self.process
        if p is not None and p.poll() is None:
            p.kill()
            p.wait(5)

    def summary(self) -> str:
        """The vehicle's exit summary line ("... stopped (...) ..."), or "" before it stops."""
        return next((line for line in reversed(self.output) if " stopped (" in line), "")


@pytest.fixture
def sitl_vehicle():
    """Factory: ``sitl_vehicle(kind, **SitlProcess options)`` → a started vehicle; all stop at teardown."""
    started: list[SitlProcess] = []

    def start(kind: str = "quad", **options) -> SitlProcess:
        vehicle = SitlProcess(kind, **options)
        started.append(vehicle)
        return vehicle.start()

    yield start
    for vehicle in started:
        vehicle.stop()


# --- pymavlink client helpers ------------------------------------------------------------


def connect(url: str, timeout_s: float = 15.0):
    """A pymavlink GCS (system 255) listening at ``url``, after the vehicle's first heartbeat."""
    conn = mavutil.mavlink_connection(url, source_system=255, source_component=190)
    hb = conn.wait_heartbeat(timeout=timeout_s)
    assert hb is not None, f"no HEARTBEAT on {url} in {timeout_s} s"
    return conn


def wait_for(conn, types, condition=lambda m: True, timeout_s: float = 10.0):
    """The first message of ``types`` satisfying ``condition`` within ``timeout_s``, or None."""
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        msg = conn.recv_match(type=types, blocking=True, timeout=min(left, 0.5))
        if msg is not None and condition(msg):
            return msg
    return None


def int_bits(carried: float) -> int:
    """The INT32 a PX4 PARAM_VALUE carries bytewise in its float."""
    return struct.unpack("<i", struct.pack("<f", carried))[0]


def int_carried(value: int) -> float:
    """The float that carries ``value`` bytewise (PX4's INT32 encoding)."""
    return struct.unpack("<f", struct.pack("<i", value))[0]


def read_param(conn, name: str, timeout_s: float = 5.0):
    """PARAM_REQUEST_READ by name (retried once a second) → the PARAM_VALUE, or None."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.param_fetch_one(name)
        msg = wait_for(conn, "PARAM_VALUE", lambda m: m.param_id == name, 1.0)
        if msg is not None:
            return msg
    return None


def set_param(conn, name: str, carried: float, kind: int, timeout_s: float = 5.0):
    """PARAM_SET (retried once a second) → the echoed PARAM_VALUE, or None."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.param_set_send(name, carried, kind)
        msg = wait_for(conn, "PARAM_VALUE", lambda m: m.param_id == name, 1.0)
        if msg is not None:
            return msg
    return None


def command(conn, cmd: int, *params: float, timeout_s: float = 3.0):
    """COMMAND_LONG to the vehicle → its COMMAND_ACK, or None."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(conn.target_system, conn.target_component, cmd, 0, *p)
    return wait_for(conn, "COMMAND_ACK", lambda m: m.command == cmd, timeout_s)
