"""MAVProxy, driven through its standard input, on a real vehicle's GCS link (issue 4's acceptance).

MAVProxy (the ``mavproxy`` package's ``mavproxy.py``) runs as a ground station would:
``--master=udpin:127.0.0.1:PORT`` where the vehicle's GCS link sends, its commands written
to its stdin one line at a time (its interactive shell reads a pipe like a terminal;
``--daemon``/``--non-interactive`` would not read stdin at all), state and logs in a
temporary ``--state-basedir`` and ``HOME``, and only the modules it needs (no console, no
map). Its output is matched against what it prints for a person; what it did is checked
independently on the vehicle's other (API) link with pymavlink.

Mode changes by name need :mod:`tests.mavproxy_px4modes` (loaded with ``--load-module``):
stock MAVProxy 1.8.75 + pymavlink 2.4.50 cannot send ``mode NAME`` to any PX4 autopilot
(see that module); :func:`test_stock_mavproxy_mode_by_name` records that as a strict xfail,
so it shows up the day MAVProxy or pymavlink fixes it.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from gcs.launcher import child_environment
from tests.sitl_process import clock_modes, connect, int_bits, read_param, sitl_vehicle, wait_for  # noqa: F401

HERE = Path(__file__).resolve().parent
MAVPROXY = shutil.which("mavproxy.py", path=os.path.dirname(sys.executable)) or shutil.which("mavproxy.py")
MODULES = "param,mode,arm,cmdlong,misc"
ARMED = mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED

pytestmark = pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py is not installed")


class MAVProxy:
    """One ``mavproxy.py`` process: :meth:`send` a command line, :meth:`expect` its output."""

    def __init__(self, master: str, workdir: Path, *, load: tuple[str, ...] = ()) -> None:
        workdir.mkdir(parents=True, exist_ok=True)
        argv = [MAVPROXY, f"--master={master}", "--source-system=255", f"--state-basedir={workdir}",
                f"--default-modules={MODULES}"]
        argv += [f"--load-module={m}" for m in load]
        env = child_environment()  # (writes its .pyc files)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(HERE), env.get("PYTHONPATH", "")) if p)
        env["HOME"] = str(workdir)  # no ~/.mavinit.scr or ~/.mavproxy of the user's
        env.pop("DISPLAY", None)
        self.process = subprocess.Popen(argv, cwd=workdir, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT)
        self.text = ""
        self.mark = 0  #: where the next expect() starts looking
        self._changed = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        while chunk := self.process.stdout.read1(65536):
            with self._changed:
                self.text += chunk.decode("utf-8", "replace").replace("\r", "\n")
                self._changed.notify_all()
        with self._changed:
            self._changed.notify_all()

    def send(self, line: str) -> None:
        """Type one command line."""
        with self._changed:
            self.mark = len(self.text)
        self.process.stdin.write(line.encode() + b"\n")
        self.process.stdin.flush()

    def expect(self, pattern: str, timeout_s: float = 10.0) -> re.Match:
        """The first match of ``pattern`` in the output since the last :meth:`send` (fails
        the test, with the output, if it does not come within ``timeout_s``)."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                found = regex.search(self.text, self.mark)
                if found is not None:
                    return found
                left = deadline - time.monotonic()
                if left <= 0 or self.process.poll() is not None:
                    pytest.fail(f"MAVProxy never printed {pattern!r}; its output:\n{self.text[-3000:]}")
                self._changed.wait(min(left, 0.2))

    def close(self) -> None:
        """``exit``, then SIGTERM/SIGKILL if it lingers."""
        if self.process.poll() is None:
            try:
                self.send("exit")
                self.process.stdin.close()  # end of input stops its shell too
            except (BrokenPipeError, OSError):
                pass
            try:
                self.process.wait(5)
            except subprocess.TimeoutExpired:
                self.process.terminate()
                try:
                    self.process.wait(3)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait(3)


@pytest.fixture
def mavproxy(tmp_path):
    """Factory: ``mavproxy(master_url, load=())`` → a running :class:`MAVProxy`; closed at teardown."""
    started: list[MAVProxy] = []

    def start(master: str, load: tuple[str, ...] = ()) -> MAVProxy:
        mp = MAVProxy(master, tmp_path / f"mavproxy{len(started)}", load=load)
        started.append(mp)
        return mp

    yield start
    for mp in started:
        mp.close()


def vehicle_mode(api, name: str, timeout_s: float = 5.0):
    """A vehicle HEARTBEAT on the API link in mode ``name`` (pymavlink's PX4 name), or None."""
    return wait_for(api, "HEARTBEAT", lambda m: m.get_srcSystem() == api.target_system
                    and mavutil.mode_string_v10(m) == name, timeout_s)


@pytest.mark.timeout(90)
@clock_modes("free-running")
def test_mavproxy_sees_mode_changes_modes_arms_and_reads_and_sets_parameters(sitl_vehicle, mavproxy, lockstep):
    vehicle = sitl_vehicle("quad", speedup=2.0, lockstep=lockstep)
    api = connect(vehicle.api_client_url)  # the independent witness
    mp = mavproxy(vehicle.gcs_client_url, load=("mavproxy_px4modes",))
    # it finds the vehicle, knows it is PX4 (the prompt is the mode's name) and fetches parameters
    mp.expect(rf"Detected vehicle {vehicle.sysid}:1", 20)
    mp.expect(r"Mode LOITER", 10)
    mp.expect(r"LOITER> ", 10)
    count = int(mp.expect(r"Received (\d+) parameters", 20).group(1))
    assert count >= 20
    mp.send("mode")
    mp.expect(r"Available modes:.*\bPOSCTL\b.*\bRTL\b")

    # parameters: read (REAL32 and PX4's bytewise INT32), set, and the vehicle has the new value
    mp.send("param show MIS_TAKEOFF_ALT")
    mp.expect(r"MIS_TAKEOFF_ALT\s+1\.0\b")
    mp.send("param show BAT1_N_CELLS")
    mp.expect(r"BAT1_N_CELLS\s+3\b")
    mp.send("param set MIS_TAKEOFF_ALT 1.5")
    time.sleep(0.5)
    mp.send("param show MIS_TAKEOFF_ALT")
    mp.expect(r"MIS_TAKEOFF_ALT\s+1\.5\b")
    assert read_param(api, "MIS_TAKEOFF_ALT").param_value == pytest.approx(1.5)
    mp.send("param set BAT1_N_CELLS 4")
    time.sleep(0.5)
    msg = read_param(api, "BAT1_N_CELLS")
    assert msg.param_type == mavutil.mavlink.MAV_PARAM_TYPE_INT32 and int_bits(msg.param_value) == 4
    mp.send("param show BAT1_N_CELLS")
    mp.expect(r"BAT1_N_CELLS\s+4\b")

    # modes by name, seen by MAVProxy (its "Mode X" line and prompt) and by the vehicle
    mp.send("mode POSCTL")
    mp.expect(r"Mode POSCTL")
    assert vehicle_mode(api, "POSCTL") is not None
    # arming, then PX4's Takeoff mode by name (to MIS_TAKEOFF_ALT, set above), Hold, Return
    mp.send("arm throttle")
    mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
    mp.expect(r"\bARMED\b")
    assert wait_for(api, "HEARTBEAT", lambda m: m.base_mode & ARMED, 5.0)
    mp.send("mode TAKEOFF")
    mp.expect(r"Mode TAKEOFF")
    assert vehicle_mode(api, "TAKEOFF") is not None
    assert wait_for(api, "LOCAL_POSITION_NED", lambda m: m.z < -1.3, 30.0), "did not climb to 1.5 m"
    mp.expect(r"Mode LOITER", 30)  # PX4's Takeoff ends in Hold
    mp.send("mode POSCTL")
    mp.expect(r"Mode POSCTL")
    assert vehicle_mode(api, "POSCTL") is not None
    mp.send("LOITER")  # the typed-name shortcut goes the same way
    mp.expect(r"Mode LOITER")
    assert vehicle_mode(api, "LOITER") is not None
    mp.send("mode RTL")
    mp.expect(r"Mode RTL")
    assert vehicle_mode(api, "RTL") is not None
    mp.expect(r"\bDISARMED\b", 60)  # home, landed, disarmed
    assert wait_for(api, "HEARTBEAT", lambda m: not m.base_mode & ARMED, 5.0)
    hb = api.messages["HEARTBEAT"]
    assert wait_for(api, "EXTENDED_SYS_STATE",
                    lambda m: m.landed_state == mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND, 5.0), hb
    api.close()


@pytest.mark.timeout(60)
@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="MAVProxy 1.8.75 + pymavlink 2.4.50: `mode NAME` passes px4_map's "
                          "(base, main, sub) tuple to set_mode_px4, which packs it as a float and sends nothing "
                          "(a client bug; a real PX4 SITL meets it too). tests/mavproxy_px4modes.py works around it.")
def test_stock_mavproxy_mode_by_name(sitl_vehicle, mavproxy):
    vehicle = sitl_vehicle("quad", speedup=2.0)
    api = connect(vehicle.api_client_url)
    mp = mavproxy(vehicle.gcs_client_url)
    mp.expect(r"Mode LOITER", 20)
    mp.send("mode POSCTL")
    assert vehicle_mode(api, "POSCTL", 5.0) is not None, mp.text[-500:]
