"""The six fault injections of issue 11, on real processes, each with what it must do measured.

1. ``commands``: absurd commands at a hovering quad (DO_REPOSITION to 1e38 m, DO_CHANGE_SPEED
   1e38, DO_SET_MODE 4.9, SET_MESSAGE_INTERVAL 1 µs, DO_SET_HOME at NaN, NAV_TAKEOFF in the
   air): each refused (the speed clamped), and the quad stays at 1 m with home where it was.
2. ``forgery``: during Chapter 6's mission a forger sends the quad's system id (heartbeats,
   positions, warnings) to the ground station from another address: nothing is sent back to
   it, its frames are counted as foreign, and the summary equals an undisturbed run's.
3. ``full-disk``: the ground station's writes limited mid-mission (``tests.test_full_disk``):
   exit status 3, one stderr line per file, summary.json on stderr.
4. ``corrupt-params``: params.json truncated, NaN, a string, 1e300, random bytes, a
   directory: each set aside as ``params.json.corrupt-<UTC>``, said on stderr, defaults used.
5. ``outage``: robot 2 SIGSTOPped for 5 s mid-mission at 2x, then SIGCONT: its loss is
   detected within 3 s of wall time, recorded in ``outages`` with its recovery, and the
   mission goes on to consensus.
6. ``unsigned-heartbeat``: a signed quad in the air whose ground station goes on sending
   only unsigned heartbeats: the GCS-loss failsafe still fires after ``COM_DL_LOSS_T`` (of
   simulated and of wall time: at 2x, after the wall seconds).

``python -m tests.campaign faults [--only NAME,...]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import socket
import tempfile
import time
from pathlib import Path

from gcs.launcher import Fleet
from mission.dialect import concord as M
from mission.wire.keys import write_key
from tests.campaign.results import Results
from tests.sitl_process import command, connect, one_vehicle_spec, read_param, wait_for
from tests.test_fuzz import ALT_M, take_off

FAULTS = ("commands", "forgery", "full-disk", "corrupt-params", "outage", "unsigned-heartbeat")
NAN = math.nan
KEY_HEX = "42" * 32
STOP_S = 5.0  #: how long the outage's robot is stopped, wall s


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--only", default=",".join(FAULTS), help=f"comma-separated, of: {', '.join(FAULTS)}")


def run(args: argparse.Namespace) -> Results:
    results = Results("faults: issue 11's six injections")
    wanted = [f.strip() for f in args.only.split(",") if f.strip()]
    unknown = set(wanted) - set(FAULTS)
    if unknown:
        results.add("faults named", ", ".join(sorted(unknown)), f"of {', '.join(FAULTS)}", False)
        return results
    with tempfile.TemporaryDirectory(prefix="concord-faults-") as tmp:
        for name in wanted:
            t0 = time.monotonic()
            try:
                RUNS[name](results, Path(tmp) / name)
            except Exception as error:  # a broken injection is a failed row, and the others still run
                results.add(f"{name}: ran", f"{type(error).__name__}: {error}", "no error", False)
            results.add(f"{name}: wall s", f"{time.monotonic() - t0:.1f}")
    return results


def one_vehicle(kind: str, **plan) -> Fleet:
    """One started ``concord sitl`` (:func:`tests.sitl_process.one_vehicle_spec`'s ``plan``);
    stop it with ``fleet.stop()``."""
    return Fleet(one_vehicle_spec(kind, **plan)).start()


def altitude(conn) -> float:
    msg = wait_for(conn, "LOCAL_POSITION_NED", timeout_s=3.0)
    return -msg.z if msg is not None else NAN


def home(conn):
    conn.mav.command_long_send(conn.target_system, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                               M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
    msg = wait_for(conn, "HOME_POSITION", timeout_s=3.0)
    return None if msg is None else (msg.latitude, msg.longitude, msg.altitude)


# --- 1 ----------------------------------------------------------------------------------


def commands(results: Results, tmp: Path) -> None:
    fleet = one_vehicle("quad")
    try:
        conn = connect(fleet.vehicles[0].gcs_url)
        take_off(conn)
        home_before = home(conn)
        lat, lon, alt = (v * 1e-7 if i < 2 else v * 1e-3 for i, v in enumerate(home_before))
        absurd = [
            ("DO_REPOSITION to 1e38 m", M.MAV_CMD_DO_REPOSITION, (-1, 1, 0, NAN, NAN, NAN, 1e38), False),
            ("DO_REPOSITION 2 km away", M.MAV_CMD_DO_REPOSITION, (-1, 1, 0, NAN, lat + 0.018, lon, alt + 1), False),
            ("DO_CHANGE_SPEED 1e38 (clamped)", M.MAV_CMD_DO_CHANGE_SPEED, (1, 1e38, -1), True),
            ("DO_CHANGE_SPEED NaN", M.MAV_CMD_DO_CHANGE_SPEED, (1, NAN, -1), False),
            ("DO_SET_MODE 4.9", M.MAV_CMD_DO_SET_MODE, (1, 4.9, 0), False),
            ("DO_SET_MODE 3.9 (would be POSITION)", M.MAV_CMD_DO_SET_MODE, (1, 3.9, 0), False),
            ("SET_MESSAGE_INTERVAL 1 us", M.MAV_CMD_SET_MESSAGE_INTERVAL, (M.MAVLINK_MSG_ID_ATTITUDE, 1), False),
            ("DO_SET_HOME at NaN", M.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0, NAN, NAN, NAN), False),
            ("DO_SET_HOME at 1e38 m", M.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0, lat, lon, 1e38), False),
            ("NAV_TAKEOFF in the air", M.MAV_CMD_NAV_TAKEOFF, (NAN,) * 7, False),
            ("NAV_TAKEOFF in the air, again", M.MAV_CMD_NAV_TAKEOFF, (NAN,) * 7, False),
        ]
        for what, cmd, params, accept in absurd:
            ack = command(conn, cmd, *params, timeout_s=3.0)
            result = "no ack" if ack is None else M.enums["MAV_RESULT"][ack.result].name.removeprefix("MAV_RESULT_")
            want = "ACCEPTED" if accept else "DENIED"
            results.add(f"commands: {what}", result, want, result == want)
        time.sleep(3.0)
        up = altitude(conn)
        results.add("commands: altitude 3 s later, m", f"{up:.2f}", f"{ALT_M} ± 0.2", abs(up - ALT_M) <= 0.2)
        results.add("commands: home unchanged", home(conn) == home_before, "True", home(conn) == home_before)
        conn.close()
    finally:
        fleet.stop()


# --- 2 ----------------------------------------------------------------------------------


def forgery(results: Results, tmp: Path) -> None:
    from tests.test_lockstep_process import WALL_FIELDS, finish, start, wait_for_running

    proc, _ = start(tmp, "reference")
    code, _, err, reference, _ = finish(proc)
    results.add("forgery: undisturbed run exit status", code, "0", code == 0)
    proc, gcs_port = start(tmp, "forged", "2")
    forger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    forger.bind(("127.0.0.1", 0))
    forger.setblocking(False)
    codec = M.MAVLink(None, 4, 1)  # the quad's system id and component
    frames = [codec.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, M.MAV_STATE_ACTIVE),
              codec.local_position_ned_encode(0, 50.0, 50.0, -3.0, 0, 0, 0),
              codec.global_position_int_encode(0, 0, 0, 0, 0, 0, 0, 0, 0),
              codec.statustext_encode(M.MAV_SEVERITY_CRITICAL, b"forged warning")]
    sent = received = 0
    try:
        wait_for_running(proc)
        end = time.monotonic() + 8.0
        while time.monotonic() < end and proc.poll() is None:
            for msg in frames:
                try:
                    forger.sendto(msg.pack(codec), ("127.0.0.1", gcs_port))
                    sent += 1
                except OSError:
                    pass
            try:
                while forger.recv(65535):
                    received += 1
            except (BlockingIOError, InterruptedError):
                pass
            time.sleep(0.002)
        code, out, err, summary, folder = finish(proc)
    finally:
        forger.close()
        if proc.poll() is None:
            proc.kill()
    results.add("forgery: forged frames sent", sent, "> 1000", sent > 1000)
    results.add("forgery: datagrams the station sent to the forger", received, "0", received == 0)
    results.add("forgery: exit status", code, "0", code == 0)
    foreign = summary.get("link", {}).get("foreign")
    results.add("forgery: frames the station counted foreign", foreign, f"≥ {sent // 2}",
                foreign is not None and foreign >= sent // 2)
    warned = "forged warning" in (folder / "events.log").read_text()
    results.add("forgery: a forged STATUSTEXT recorded", warned, "False", not warned)
    mission = {k: v for k, v in summary.items() if k != "link"}  # the link's counters count the forgery
    differ = sorted(k for k in set(mission) | set(reference) if k not in ("link", *WALL_FIELDS)
                    and mission.get(k) != reference.get(k))
    results.add("forgery: summary fields unlike the undisturbed run's", differ or "none", "none", not differ)


# --- 3 ----------------------------------------------------------------------------------


def full_disk(results: Results, tmp: Path) -> None:
    from tests.test_full_disk import run_on_a_full_disk

    tmp.mkdir(parents=True)
    code, stdout, stderr = run_on_a_full_disk(tmp)
    lines = stderr.splitlines()
    results.add("full-disk: exit status", code, "3", code == 3)
    results.add("full-disk: tracebacks", stderr.count("Traceback"), "0", "Traceback" not in stderr)
    results.add("full-disk: stderr lines", len(lines), "≤ 8", len(lines) <= 8)
    kept = [line for line in lines if line.startswith("{")]
    ok = len(kept) == 1 and json.loads(kept[0]).get("reached") is True
    results.add("full-disk: summary.json on stderr", ok, "True", ok)
    last = stdout.strip().splitlines()[-1] if stdout.strip() else ""
    results.add("full-disk: last line is the run folder", Path(last).is_dir(), "True", Path(last).is_dir())


# --- 4 ----------------------------------------------------------------------------------

CORRUPTIONS = {
    "truncated": b'{"MIS_TAKEOFF_ALT": 1.',
    "NaN": b'{"MIS_TAKEOFF_ALT": NaN}',
    "a string": b'{"MIS_TAKEOFF_ALT": "high"}',
    "1e300": b'{"MIS_TAKEOFF_ALT": 1e300}',
    "random bytes": bytes(range(256)) * 4,
    "a directory": None,
}


def corrupt_params(results: Results, tmp: Path) -> None:
    for what, content in CORRUPTIONS.items():
        state = tmp / re.sub(r"\W", "-", what)
        folder = state / "vehicle-1"
        folder.mkdir(parents=True)
        if content is None:
            (folder / "params.json").mkdir()
        else:
            (folder / "params.json").write_bytes(content)
        fleet = one_vehicle("quad", state_dir=state)
        try:
            vehicle = fleet.vehicles[0]
            conn = connect(vehicle.gcs_url)
            value = read_param(conn, "MIS_TAKEOFF_ALT")
            conn.close()
        finally:
            fleet.stop()
        said = any("renamed params.json.corrupt-" in line for line in vehicle.stderr)
        aside = sum(p.name.startswith("params.json.corrupt-") for p in folder.iterdir())
        default = value is not None and abs(value.param_value - 1.0) < 1e-6
        results.add(f"corrupt-params: {what}: said, set aside, defaults", f"{said}, {aside}, {default}",
                    "True, 1, True", said and aside == 1 and default)


# --- 5 ----------------------------------------------------------------------------------


def outage(results: Results, tmp: Path) -> None:
    from tests.test_lockstep_process import finish, start, vehicle_pid, wait_for_running

    proc, gcs_port = start(tmp, "outage", "2")
    try:
        wait_for_running(proc)
        pid = vehicle_pid(gcs_port, 2)
        os.kill(pid, signal.SIGSTOP)
        stopped = time.monotonic()
        detected = None
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if re.search(r"vehicle 2\b.*(lost|dropped)", line):
                detected = time.monotonic() - stopped
                break
        time.sleep(max(0.0, STOP_S - (time.monotonic() - stopped)))
        os.kill(pid, signal.SIGCONT)
        code, out, err, summary, folder = finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    results.add("outage: detected after, wall s", "never" if detected is None else f"{detected:.2f}", "< 3",
                detected is not None and detected < 3.0)
    outages = [o for o in summary["outages"] if o["sysid"] == 2]
    results.add("outage: entries in summary.json outages", len(outages), "1", len(outages) == 1)
    if outages:
        o = outages[0]
        recovered = o["recovered_s"] is not None
        results.add("outage: recovered, mission time s", o["recovered_s"], "not null", recovered)
        wall, seen = o["wall_s"], STOP_S - (detected or 0.0)  # lost from detection to recovery
        results.add("outage: wall s from loss to recovery", wall, f"{seen:.1f} ± 1",
                    wall is not None and abs(wall - seen) <= 1.0)
    results.add("outage: consensus reached (exit status)", code, "0", code == 0)
    results.add("outage: lost at the end", summary["lost"], "[]", summary["lost"] == [])


# --- 6 ----------------------------------------------------------------------------------


def unsigned_heartbeat(results: Results, tmp: Path) -> None:
    tmp.mkdir(parents=True)
    key_file = tmp / "key"
    write_key(key_file, bytes.fromhex(KEY_HEX))
    speedup, loss_s = 2.0, 3.0
    fleet = one_vehicle("quad", speedup=speedup, signing_key=key_file,
                        params={"COM_DL_LOSS_T": loss_s, "COM_DLL_HOLD_T": 3600})
    try:
        conn = connect(fleet.vehicles[0].gcs_url)
        conn.setup_signing(bytes.fromhex(KEY_HEX), sign_outgoing=True)
        conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        take_off(conn)
        conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        last_signed = time.monotonic()
        conn.mav.signing.sign_outgoing = False  # from here on: unsigned heartbeats only, 5 a second
        fired = None
        deadline = last_signed + 4 * loss_s / speedup + 5.0
        next_beat = 0.0
        while time.monotonic() < deadline and fired is None:
            if time.monotonic() >= next_beat:
                conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_beat = time.monotonic() + 0.2
            msg = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.1)
            if msg is not None and "GCS link lost" in msg.text:
                fired = time.monotonic() - last_signed
        conn.close()
    finally:
        fleet.stop()
    expect = max(loss_s / speedup, loss_s)  # the silence must last COM_DL_LOSS_T in both clocks
    results.add("unsigned-heartbeat: failsafe after the last signed heartbeat, wall s",
                "never" if fired is None else f"{fired:.2f}", f"{expect:.1f}–{expect + 1.5:.1f}",
                fired is not None and expect - 0.2 <= fired <= expect + 1.5)


RUNS = {"commands": commands, "forgery": forgery, "full-disk": full_disk, "corrupt-params": corrupt_params,
        "outage": outage, "unsigned-heartbeat": unsigned_heartbeat}
