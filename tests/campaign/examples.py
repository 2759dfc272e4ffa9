"""MAVSDK-Python's published examples, unmodified, against Concord quadrotors:
``python -m tests.campaign examples EXAMPLES_DIR``.

EXAMPLES_DIR is a copy of MAVSDK-Python's ``examples/`` folder (BSD-3, kept outside this
repository; docs/testing.md says how to get one). Each example runs against a fresh
``concord sitl quad`` whose API link sends to 127.0.0.1:14540, where every example listens,
once per client library (``--clients``):

- ``mavsdk3``: the classic API as it was published, ``mavsdk>=3,<4``;
- ``grpc4``: the same API carried on as ``mavsdk-grpc`` 4.0.x, which is imported as
  ``mavsdk_grpc``. Its README's migration is the import line alone, so the example runs
  from a copy whose ``mavsdk`` imports name ``mavsdk_grpc``; nothing else in it changes.

Each client gets a venv of its own, made once under ``~/.cache/concord``. An example
passes when it ends as it ends against PX4 SITL (:data:`EXAMPLES`, :data:`CLIENT_EXPECTED`):
``exit`` — it exits 0 within its limit; ``runs`` — it never ends by design (a goto that
stays, a telemetry printer, a stick loop) and is still running, without a traceback, at its
limit; ``refused`` — its client library refuses it before sending anything. The
examples a Concord vehicle cannot apply to are :data:`NOT_APPLICABLE` with the hardware
they need.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from tests.campaign.px4 import Vehicle
from tests.campaign.results import Results

API_PORT = 14540  #: where every example listens (udpin://0.0.0.0:14540)
CLIENTS = {"mavsdk3": "mavsdk>=3,<4", "grpc4": "mavsdk-grpc>=4.0,<4.1"}  #: name → the pip requirement


@dataclass(frozen=True)
class Expected:
    """How an example ends against PX4 SITL: ``exit`` (0), ``runs`` (until stopped) or
    ``refused`` (its client library refuses it before the vehicle hears of it: ``marker`` in
    what it prints), and the wall seconds it is given at 1x."""

    end: str
    limit_s: float
    marker: str = ""


EXAMPLES: dict[str, Expected] = {
    "takeoff_and_land": Expected("exit", 120),
    "telemetry_takeoff_and_land": Expected("exit", 240),
    "goto": Expected("runs", 90),
    "mission": Expected("exit", 600),
    "mission_import": Expected("exit", 60),
    "mission_raw": Expected("exit", 60),
    "geofence": Expected("exit", 60),
    "offboard_position_ned": Expected("exit", 180),
    "offboard_velocity_ned": Expected("exit", 180),
    "offboard_position_velocity_ned": Expected("exit", 180),
    "offboard_velocity_body": Expected("exit", 180),
    "offboard_attitude": Expected("exit", 180),
    "do_orbit": Expected("exit", 240),
    "follow_me_example": Expected("exit", 180),
    "manual_control": Expected("runs", 60),
    "failure_injection": Expected("exit", 240),
    "all_params": Expected("exit", 60),
    "firmware_version": Expected("exit", 60),
    "send_status_message": Expected("exit", 60),
    "tune": Expected("exit", 60),
    "highres_imu": Expected("runs", 30),
    "mavlink_direct_receive": Expected("runs", 30),
    "mavlink_direct_send": Expected("exit", 60),
    "telemetry": Expected("runs", 30),
    "telemetry_flight_mode": Expected("runs", 30),
    "telemetry_is_armed_is_in_air": Expected("runs", 30),
    "telemetry_status_text": Expected("runs", 30),
}

#: (client, example) → how it ends with that client, where that differs from :data:`EXAMPLES`
CLIENT_EXPECTED: dict[tuple[str, str], Expected] = {
    # mavsdk_server 4 refuses the radius-0 circle the example sends (its comment says an older
    # MAVSDK required one): nothing reaches the vehicle (its fence plan stays empty), as with PX4
    ("grpc4", "geofence"): Expected("refused", 30, "GeofenceError: INVALID_ARGUMENT"),
}

#: example → the hardware (or the person) it needs that Concord does not simulate
NOT_APPLICABLE: dict[str, str] = {
    "calibration": "a person turning a real vehicle's sensors",
    "camera": "a camera",
    "camera_params": "a camera",
    "gimbal": "a gimbal",
    "gripper": "a gripper",
    "winch": "a winch",
    "transponder": "an ADS-B transponder",
    "rtk_base_ublox": "a u-blox RTK base station on a serial port",
    "rtcm": "an RTK correction stream",
    "logfile_download": "a flight log on an SD card (Concord answers NO_LOGFILES)",
    "ftp_download_file": "a file system served over MAVLink FTP",
    "ftp_list_dir": "a file system served over MAVLink FTP",
    "shell": "a NuttX shell",
    "px4_ev_automation": "an external-vision estimator (EKF2_EV_CTRL)",
    "px4_ev_automation_keyboard": "an external-vision estimator and a person at a keyboard",
    "show_debug_output": "PX4's debug messages (DEBUG_VECT, NAMED_VALUE_FLOAT from a module)",
    "upload_params": "a parameter file given on its command line",
}

_MAVSDK_IMPORT = re.compile(r"^(\s*)(from|import)\s+mavsdk\b", re.MULTILINE)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("examples", type=Path, help="a copy of MAVSDK-Python's examples/ folder")
    parser.add_argument("--clients", default=",".join(CLIENTS), help=f"comma-separated, of {', '.join(CLIENTS)}")
    parser.add_argument("-k", dest="only", default=None, help="only the examples whose name contains this")
    parser.add_argument("--speedup", type=float, default=1.0, help="the vehicle's --speedup (default 1)")
    parser.add_argument("--python", type=Path, default=None,
                        help="the client's Python, for one client (default: a venv made per client)")
    parser.add_argument("--vehicle-arg", action="append", default=[],
                        help="one more argument for concord sitl quad, e.g. --vehicle-arg=--airframe=x500")


@dataclass
class Outcome:
    example: str
    client: str
    result: str  #: passed, failed or not applicable
    why: str = ""
    wall_s: float = 0.0


def client_venv(client: str) -> Path:
    """The venv of one client library, made if it is not there yet."""
    where = Path.home() / ".cache" / "concord" / f"mavsdk-examples-{client}"
    python = where / "bin" / "python"
    if not python.exists():
        print(f"making {client}'s venv in {where} ({CLIENTS[client]})", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(where)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q", CLIENTS[client]], check=True)
    return python


def as_client(source: str, client: str) -> str:
    """The example's text for ``client``: mavsdk-grpc's migration (the import names
    ``mavsdk_grpc``) for ``grpc4``, itself otherwise."""
    if client != "grpc4":
        return source
    return _MAVSDK_IMPORT.sub(lambda m: f"{m.group(1)}{m.group(2)} mavsdk_grpc"
                              + (" as mavsdk" if m.group(2) == "import" else ""), source)


def _signal_group(pgid: int, sig: int) -> None:
    try:
        os.killpg(pgid, sig)
    except ProcessLookupError:
        pass


def _tail(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return " | ".join(lines[-2:])[-240:]


def run_example(python: Path, examples: Path, name: str, client: str, args: argparse.Namespace) -> Outcome:
    """One example against a fresh vehicle, from a copy of the folder (its data files beside it)."""
    expected = CLIENT_EXPECTED.get((client, name), EXAMPLES[name])
    limit = expected.limit_s / max(1.0, args.speedup) + (30 if expected.end == "exit" else 0)
    start = time.monotonic()
    try:
        vehicle = Vehicle(args.speedup, args.vehicle_arg, port=API_PORT)
    except RuntimeError as error:
        return Outcome(name, client, "failed", " ".join(str(error).split())[-240:])
    with tempfile.TemporaryDirectory(prefix="concord-examples-") as tmp:
        for data in examples.iterdir():
            if data.is_file():
                shutil.copy(data, tmp)
        script = Path(tmp) / f"{name}.py"
        script.write_text(as_client((examples / f"{name}.py").read_text(), client))
        # its own process group: the example starts a mavsdk_server, which must go with it (a
        # server left behind holds 14540 and gRPC's 50051, and the next example talks to it)
        proc = subprocess.Popen([str(python), script.name], cwd=tmp, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True, start_new_session=True)
        try:
            out, _ = proc.communicate(timeout=limit)
            ended = True
        except subprocess.TimeoutExpired:
            _signal_group(proc.pid, signal.SIGTERM)
            try:
                out, _ = proc.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                _signal_group(proc.pid, signal.SIGKILL)
                out, _ = proc.communicate()
            ended = False
        finally:
            _signal_group(proc.pid, signal.SIGKILL)  # whatever of the example is left (its server)
            vehicle.stop()
    wall = time.monotonic() - start
    traceback = "Traceback" in out
    if expected.end == "refused":
        ok = expected.marker in out
        why = "" if ok else f"not refused by the client ({expected.marker!r} not printed): " + _tail(out)
    elif expected.end == "exit":
        ok = ended and proc.returncode == 0
        why = "" if ok else (f"exit {proc.returncode}: " if ended
                             else f"still running after {limit:g} s: ") + _tail(out)
    else:
        ok = not ended and not traceback
        why = "" if ok else (f"ended (exit {proc.returncode}): " if ended else "a traceback: ") + _tail(out)
    return Outcome(name, client, "passed" if ok else "failed", why, wall)


def run(args: argparse.Namespace) -> Results:
    examples = args.examples.resolve()
    clients = [c.strip() for c in args.clients.split(",") if c.strip()]
    results = Results(f"examples: MAVSDK-Python's examples ({examples}) unmodified against concord sitl quad "
                      f"at {args.speedup:g}x, clients {', '.join(clients)}")
    unknown = [c for c in clients if c not in CLIENTS]
    if unknown or not examples.is_dir() or (args.python and len(clients) != 1):
        problem = f"unknown clients {unknown}" if unknown else \
            f"no folder {examples}" if not examples.is_dir() else "--python with more than one client"
        results.add("arguments", problem, f"clients of {', '.join(CLIENTS)}, a folder", False)
        return results
    present = sorted(p.stem for p in examples.glob("*.py") if not args.only or args.only in p.stem)
    for client in clients:
        python = args.python or client_venv(client)
        outcomes = []
        for name in present:
            if name in NOT_APPLICABLE:
                outcome = Outcome(name, client, "not applicable", NOT_APPLICABLE[name])
            elif name in EXAMPLES:
                outcome = run_example(python, examples, name, client, args)
            else:
                outcome = Outcome(name, client, "failed", "new example: say how it ends against PX4 SITL")
            outcomes.append(outcome)
            print(f"  {client:>7}  {outcome.result:>14}  {name}  ({outcome.wall_s:.0f} s)  {outcome.why}", flush=True)
        counted = [o for o in outcomes if o.result != "not applicable"]
        passed = sum(o.result == "passed" for o in counted)
        results.add(client, f"{passed}/{len(counted)} ({len(outcomes) - len(counted)} not applicable)", "all",
                    passed == len(counted))
        for o in counted:
            if o.result != "passed":
                results.add(f"  {client}: {o.example}", o.why[:160], "", False)
    missing = sorted(set(EXAMPLES) - set(present)) if not args.only else []
    if missing:
        results.add("examples the folder lacks", ", ".join(missing), "none", False)
    return results
