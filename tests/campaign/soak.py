"""The soak campaign: a working fleet for a long while, the memory of every one of its processes sampled.

    python -m tests.campaign soak [--minutes 30] [--quads 10] [--rovers 10] [--speedup 10] [--sample-s 30]

It starts ``concord fleet up`` (a subprocess, on free loopback ports, in lockstep with its
world, the vehicles forked from its fork server) with parameters that keep anything from
failsafing over hours of simulated time, and keeps the fleet busy from a pymavlink ground
station on the GCS port: a heartbeat every wall second; each quadrotor arms, takes off,
flies a metre away, holds, flies back and lands, again and again; each robot arms, drives
a metre away and back and disarms; a parameter is read now and then. A refused or
unanswered command is counted, not fatal (the vehicle's cycle starts again).

Every ``--sample-s`` wall seconds it reads RSS and PSS (``/proc/PID/smaps_rollup``) of
every process of the fleet — the launcher, the fork server, the world and each vehicle,
found as the launcher's descendants — and counts the vehicles alive. A process's growth
is the median of the samples of the last 20 % of the run against the median of the
first 20 % after a warm-up of 10 % (each at least 2 samples); it must be at most 5 %
(``max_growth``) for every process, in RSS and in PSS's anonymous part (``Pss_Anon``: heap
and stacks, split among the processes forked from one another). PSS as a whole is
recorded and reported, not checked: its file part swings with whatever else on the
machine maps the same libraries (see :data:`CHECKED`). At the end the fleet is stopped as
Ctrl-C does (SIGINT to the launcher): it must exit 0 and leave no process.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import resource
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Generator
from dataclasses import dataclass
from pathlib import Path

from pymavlink import mavutil

from mission.frames import EARTH_RADIUS_M
from mission.wire.keys import read_key
from tests.campaign.results import Results
from tests.sitl_process import TEST_PARAMS

ROOT = Path(__file__).resolve().parents[2]
M = mavutil.mavlink
NAN = math.nan

#: ``--param`` applies to every vehicle, so only parameters both kinds have: the GCS-link
#: loss time-out of the test vehicles (at 10x a 1 Hz heartbeat is 10 simulated seconds
#: apart), and a battery that neither warns nor failsafes over hours of simulated flight
#: (a hovering quad reaches its failsafe after 12 simulated minutes on its own pack).
FLEET_PARAMS = {
    **{name: value for name, value in TEST_PARAMS["quad"].items() if name in TEST_PARAMS["rover"]},
    "BAT1_CAPACITY": 100000,
    "BAT_WARN_V": 0,
    "BAT_FS_V": 0,
}
#: Parameters both kinds have, read now and then (PARAM_REQUEST_READ).
READ_PARAMS = ("COM_DL_LOSS_T", "NAV_ACC_RAD", "BAT1_CAPACITY", "GF_MAX_HOR_DIST", "COM_OF_LOSS_T", "BAT_WARN_V")
KINDS = ("launcher", "forkserver", "world", "quad", "rover", "host")
KIND_NAMES = {"launcher": "launcher", "forkserver": "fork server", "world": "world",
              "quad": "quad vehicles", "rover": "rover vehicles", "host": "vehicle hosts", "other": "other"}
ACK_TIMEOUT_S = 3.0  #: wall seconds a command or parameter read waits for its answer
HOP_M = 1.0  #: how far a vehicle goes from its start and back, m
NEAR_M = 0.3  #: close enough to a target, m
STALL_S = 10.0  #: a wait ends when the vehicle's simulated time has not moved for this many wall seconds
MIN_SAMPLES = 6  #: warm-up, early and late windows of at least 2 samples each

_ROW = re.compile(r"^\s*(\d+)\s+(quad|rover)\s.*\s(\d+)\s*$")
_PID = re.compile(r"\(.*pid (\d+)\)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The soak campaign's options."""
    parser.add_argument("--minutes", type=float, default=30.0, help="wall minutes the fleet runs (default 30)")
    parser.add_argument("--quads", type=int, default=10, help="quadrotors (default 10)")
    parser.add_argument("--rovers", type=int, default=10, help="ground robots (default 10)")
    parser.add_argument("--speedup", type=float, default=10.0, help="at most X simulated s per wall s (default 10)")
    parser.add_argument("--sample-s", type=float, default=30.0, help="wall seconds between memory samples (default 30)")
    parser.add_argument("--hosts", default="each",
                        help="concord fleet up --hosts: each (default: one process per vehicle, memory by kind), "
                        "auto or K (memory by host)")
    parser.add_argument("--param-every-s", type=float, default=1.0,
                        help="wall seconds between parameter reads (round-robin over the vehicles; default 1)")


# --- the fleet's processes and their memory ------------------------------------------------


def _children(pid: int) -> list[int]:
    """The direct children of ``pid`` (from /proc/PID/task/*/children, else by every ppid)."""
    found: list[int] = []
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return found
    try:
        for task in tasks:
            found += [int(c) for c in Path(f"/proc/{pid}/task/{task}/children").read_text().split()]
        return found
    except FileNotFoundError:  # a kernel without CONFIG_PROC_CHILDREN
        pass
    except OSError:
        return found
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry))
    return found


def descendants(root: int) -> list[int]:
    """Every process below ``root``, breadth first."""
    out, queue = [], [root]
    while queue:
        for child in _children(queue.pop(0)):
            if child not in out:
                out.append(child)
                queue.append(child)
    return out


def cmdline(pid: int) -> str:
    """A process's command line (its title, under setproctitle), "" if it is gone."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode("utf-8", "replace").strip()
    except OSError:
        return ""


def alive(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


def classify(pid: int, launcher: int) -> tuple[str, str]:
    """(kind, label) of a fleet process: kind one of :data:`KINDS` or ``other``."""
    if pid == launcher:
        return "launcher", "launcher"
    line = cmdline(pid)
    if "sitl.forkserver" in line:
        return "forkserver", "fork server"
    if re.search(r"\bconcord world\b", line):
        return "world", "world"
    if "sitl.host" in line:
        sysids = re.findall(r"--sysid[= ](\d+)", line)
        return "host", f"host of sysids {','.join(sysids)}"
    match = re.search(r"\bsitl (quad|rover)\b", line)
    if match:
        sysid = re.search(r"--sysid[= ](\d+)", line)
        return match.group(1), f"{match.group(1)} sysid {sysid.group(1) if sysid else '?'}"
    return "other", f"pid {pid} {line[:40]}"


#: What is sampled of each process, from /proc/PID/smaps_rollup (as tests/bench/bench_launcher.py's
#: ``memory_mb``), in MB: RSS (every page mapped, shared ones whole), PSS (shared pages split among
#: the processes that map them) and PSS's anonymous part (heap and stacks: where a leak grows).
METRICS = ("RSS", "PSS", "anon PSS")
_ROLLUP_KEYS = {"Rss": 0, "Pss": 1, "Pss_Anon": 2}
#: The metrics the growth check holds to. PSS as a whole is reported, not checked: its file
#: part (a process's share of libllvmlite.so, numpy's and scipy's libraries) goes down and up
#: as other processes on the machine — another fleet, a test run — map the same files, by
#: tens of MB for the fork server, with no change in the fleet.
CHECKED = ("anon PSS", "RSS")
_SHORT = {"anon PSS": "anon", "RSS": "RSS", "PSS": "PSS"}


def rollup_mb(pid: int) -> tuple[float, float, float] | None:
    """(RSS, PSS, anonymous PSS) of a process in MB, None if it cannot be read (gone)."""
    out = [math.nan, math.nan, math.nan]
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        key = line.split(":")[0]
        if key in _ROLLUP_KEYS:
            out[_ROLLUP_KEYS[key]] = int(line.split()[1]) / 1024
    return None if math.isnan(out[1]) else (out[0], out[1], out[2])


@dataclass
class Sample:
    """One look at the fleet: wall seconds since it was ready, and per pid its
    :data:`METRICS` in MB."""

    t_s: float
    memory: dict[int, tuple[float, float, float]]
    alive: int  #: vehicles of the endpoint table still running
    sim_s: float | None  #: the vehicles' latest simulated time

    def total(self, metric: str) -> float:
        """The sum over the fleet's processes (meaningful for PSS, which splits shared pages)."""
        return sum(m[METRICS.index(metric)] for m in self.memory.values())


def growth_windows(n: int) -> tuple[slice, slice] | None:
    """The early and late sample windows of a run of ``n`` samples, or None if too short.

    Warm-up: the first 10 % (at least 2); early: the next 20 % of the run; late: its last
    20 % (each at least 2 samples)."""
    warm = max(2, math.ceil(0.1 * n))
    width = max(2, round(0.2 * n))
    if warm + 2 * width > n:
        return None
    return slice(warm, warm + width), slice(n - width, n)


def growth(values: list[float | None], early: slice, late: slice) -> tuple[float, float, float] | None:
    """(early median, late median, (late − early) / early) of one process's samples, None
    where a window has no value."""
    a = [v for v in values[early] if v is not None and math.isfinite(v)]
    b = [v for v in values[late] if v is not None and math.isfinite(v)]
    if not a or not b:
        return None
    e, lt = statistics.median(a), statistics.median(b)
    return e, lt, (lt - e) / e if e > 0 else math.inf


# --- the ground station ---------------------------------------------------------------------


@dataclass
class Cmd:
    """A command a vehicle's script waits on: COMMAND_LONG, or COMMAND_INT when ``frame`` is set."""

    command: int
    params: tuple = ()
    frame: int | None = None
    deadline: float = 0.0
    result: int | None = None


@dataclass
class Wait:
    """Wait ``sim_s`` simulated seconds (then True); with ``until``, until ``until()`` holds (True)
    or ``sim_s`` passes (False)."""

    sim_s: float
    until: Callable[[], bool] | None = None
    start_sim: float = 0.0


Script = Generator["Cmd | Wait", "bool | None", None]


@dataclass
class Vehicle:
    """What the ground station knows of one vehicle."""

    sysid: int
    kind: str
    pid: int
    armed: bool = False
    t_sim: float | None = None  #: its simulated time, s (GLOBAL_POSITION_INT's time_boot_ms)
    ticked_at: float = 0.0  #: wall time its simulated time last went on
    lat: int | None = None  #: degE7
    lon: int | None = None
    rel_alt_m: float = 0.0
    origin: tuple[int, int] | None = None  #: first position heard, degE7
    cycles: int = 0  #: flights (quad) or drives (rover) completed
    aborted: int = 0  #: cycles cut short by a refused or unanswered command or a time-out
    script: Script | None = None
    waiting: Cmd | Wait | None = None

    def offset_m(self) -> tuple[float, float]:
        """(north, east) from the first position heard, m."""
        lat0, lon0 = self.origin
        k = math.radians(1e-7) * EARTH_RADIUS_M
        return (self.lat - lat0) * k, (self.lon - lon0) * k * math.cos(math.radians(lat0 * 1e-7))

    def point(self, north_m: float, east_m: float) -> tuple[int, int]:
        """The degE7 latitude and longitude ``north_m``, ``east_m`` from the first position heard."""
        lat0, lon0 = self.origin
        k = math.radians(1e-7) * EARTH_RADIUS_M
        return (round(lat0 + north_m / k), round(lon0 + east_m / (k * math.cos(math.radians(lat0 * 1e-7)))))

    def near(self, north_m: float, east_m: float) -> bool:
        n, e = self.offset_m()
        return math.hypot(n - north_m, e - east_m) < NEAR_M


def _reposition(v: Vehicle, north_m: float, east_m: float) -> Cmd:
    """DO_REPOSITION (COMMAND_INT) to a point near the start, at the cruise speed, same
    heading and altitude."""
    lat, lon = v.point(north_m, east_m)
    return Cmd(M.MAV_CMD_DO_REPOSITION, (-1.0, 0.0, 0.0, NAN, lat, lon, NAN), M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


def quad_script(v: Vehicle, north_m: float) -> Script:
    """Arm, take off, fly ``north_m`` away, hold, fly back, land; again and again."""
    while True:
        ok = yield Cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
        ok = ok and (yield Cmd(M.MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, NAN, NAN, NAN, NAN)))
        ok = ok and (yield Wait(30.0, lambda: v.rel_alt_m > 0.7))
        ok = ok and (yield _reposition(v, north_m, 0.0))
        ok = ok and (yield Wait(30.0, lambda: v.near(north_m, 0.0)))
        ok = ok and (yield Cmd(M.MAV_CMD_NAV_LOITER_UNLIM))
        ok = ok and (yield Wait(3.0))
        ok = ok and (yield _reposition(v, 0.0, 0.0))
        ok = ok and (yield Wait(30.0, lambda: v.near(0.0, 0.0)))
        landed = False
        if ok or v.armed:
            landed = (yield Cmd(M.MAV_CMD_NAV_LAND)) and (yield Wait(40.0, lambda: not v.armed))
        if ok and landed:
            v.cycles += 1
        else:
            v.aborted += 1
        yield Wait(3.0)


def rover_script(v: Vehicle, north_m: float) -> Script:
    """Arm, drive ``north_m`` away and back, disarm; again and again."""
    while True:
        ok = yield Cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
        ok = ok and (yield _reposition(v, north_m, 0.0))
        ok = ok and (yield Wait(40.0, lambda: v.near(north_m, 0.0)))
        ok = ok and (yield Wait(2.0))
        ok = ok and (yield _reposition(v, 0.0, 0.0))
        ok = ok and (yield Wait(40.0, lambda: v.near(0.0, 0.0)))
        disarmed = yield Cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, (0.0,))
        if ok and disarmed:
            v.cycles += 1
        else:
            v.aborted += 1
        yield Wait(3.0)


class GroundStation:
    """A pymavlink ground station on the fleet's GCS port that keeps every vehicle working."""

    def __init__(self, conn, vehicles: list[Vehicle], param_every_s: float) -> None:
        self.conn = conn
        self.vehicles = {v.sysid: v for v in vehicles}
        self.param_every_s = param_every_s
        self.acks: Counter = Counter()  #: "accepted", "refused", "unanswered"
        self.refusals: Counter = Counter()  #: (command name, result name) of refused commands
        self.params: Counter = Counter()  #: "answered", "unanswered", "wrong" (COM_DL_LOSS_T not as set)
        self.messages = 0
        self.texts: Counter = Counter()  #: warnings and errors the vehicles said (STATUSTEXT)
        self._param_pending: dict[tuple[int, str], float] = {}
        self._param_turn = 0
        self._next_heartbeat = 0.0
        self._next_param = 0.0
        self._started = time.monotonic()

    # messages in

    def pump(self, until: float) -> None:
        """Read and handle messages until wall time ``until``, running the scripts meanwhile."""
        next_tick = 0.0
        while True:
            now = time.monotonic()
            if now >= until:
                break
            msg = self.conn.recv_match(blocking=True, timeout=min(0.05, until - now))
            if msg is not None:
                self._handle(msg)
            now = time.monotonic()
            if now >= next_tick:
                self._tick(now)
                next_tick = now + 0.02

    def _handle(self, msg) -> None:
        self.messages += 1
        v = self.vehicles.get(msg.get_srcSystem())
        if v is None:
            return
        kind = msg.get_type()
        if kind == "GLOBAL_POSITION_INT":
            t_sim = msg.time_boot_ms / 1000.0
            if v.t_sim is None or t_sim > v.t_sim:
                v.ticked_at = time.monotonic()
            v.t_sim, v.lat, v.lon, v.rel_alt_m = t_sim, msg.lat, msg.lon, msg.relative_alt / 1000.0
            if v.origin is None:
                v.origin = (msg.lat, msg.lon)
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            v.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "COMMAND_ACK":
            w = v.waiting
            if isinstance(w, Cmd) and w.result is None and msg.command == w.command:
                w.result = msg.result
        elif kind == "PARAM_VALUE":
            key = (v.sysid, msg.param_id)
            if self._param_pending.pop(key, None) is not None:
                self.params["answered"] += 1
                if msg.param_id == "COM_DL_LOSS_T" and msg.param_value != FLEET_PARAMS["COM_DL_LOSS_T"]:
                    self.params["wrong"] += 1
        elif kind == "STATUSTEXT" and msg.severity <= M.MAV_SEVERITY_WARNING:
            if len(self.texts) < 100 or msg.text in self.texts:
                self.texts[msg.text] += 1

    # work out

    def _tick(self, now: float) -> None:
        if now >= self._next_heartbeat:
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
            self._next_heartbeat = now + 1.0
        if now >= self._next_param:
            self._read_param(now)
            self._next_param = now + self.param_every_s
        for key, deadline in list(self._param_pending.items()):
            if now > deadline:
                del self._param_pending[key]
                self.params["unanswered"] += 1
        for i, v in enumerate(self.vehicles.values()):
            if v.script is None:
                if v.origin is None or now < self._started + 0.2 * i:  # staggered starts
                    continue
                # every vehicle the same way: neighbours on the grid (1.5 m) never come closer than 0.5 m
                v.script = (quad_script if v.kind == "quad" else rover_script)(v, HOP_M)
                self._advance(v, None, now)
                continue
            self._poll(v, now)

    def _poll(self, v: Vehicle, now: float) -> None:
        w = v.waiting
        if isinstance(w, Cmd):
            if w.result is None and now < w.deadline:
                return
            if w.result == M.MAV_RESULT_ACCEPTED:
                self.acks["accepted"] += 1
            elif w.result is None:
                self.acks["unanswered"] += 1
            else:
                self.acks["refused"] += 1
                self.refusals[(_enum_name("MAV_CMD", w.command), _enum_name("MAV_RESULT", w.result))] += 1
            self._advance(v, w.result == M.MAV_RESULT_ACCEPTED, now)
        elif isinstance(w, Wait):
            sim = v.t_sim if v.t_sim is not None else 0.0
            if w.until is not None and w.until():
                self._advance(v, True, now)
            elif sim - w.start_sim >= w.sim_s or now - v.ticked_at > STALL_S:  # its clock stopped: give up
                self._advance(v, w.until is None, now)

    def _advance(self, v: Vehicle, value: bool | None, now: float) -> None:
        step = v.script.send(value)
        v.waiting = step
        if isinstance(step, Cmd):
            step.deadline = now + ACK_TIMEOUT_S
            p = list(step.params) + [0.0] * (7 - len(step.params))
            if step.frame is None:
                self.conn.mav.command_long_send(v.sysid, 1, step.command, 0, *p)
            else:
                self.conn.mav.command_int_send(v.sysid, 1, step.frame, step.command, 0, 0, *p[:4],
                                               int(p[4]), int(p[5]), p[6])
        else:
            step.start_sim = v.t_sim if v.t_sim is not None else 0.0

    def _read_param(self, now: float) -> None:
        vehicles = [v for v in self.vehicles.values() if v.origin is not None]  # heard: it hears us
        if not vehicles:
            return
        v = vehicles[self._param_turn % len(vehicles)]
        name = READ_PARAMS[(self._param_turn // len(vehicles)) % len(READ_PARAMS)]
        self._param_turn += 1
        self._param_pending[(v.sysid, name)] = now + ACK_TIMEOUT_S
        self.conn.mav.param_request_read_send(v.sysid, 1, name.encode(), -1)


def _enum_name(enum: str, value: int) -> str:
    entry = M.enums.get(enum, {}).get(value)
    return entry.name.removeprefix(enum + "_") if entry is not None else str(value)


# --- the launcher -----------------------------------------------------------------------------


class Launcher:
    """``concord fleet up`` as a subprocess, its output drained by two threads."""

    def __init__(self, argv: list[str]) -> None:
        self.argv = argv
        self.process = subprocess.Popen(argv, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, text=True, bufsize=1, start_new_session=True)
        self.stdout: list[str] = []
        self.stderr: deque[str] = deque(maxlen=200)
        self.ready = threading.Event()
        self._threads = [threading.Thread(target=self._drain, args=(s, out), daemon=True)
                         for s, out in ((self.process.stdout, self.stdout), (self.process.stderr, self.stderr))]
        for t in self._threads:
            t.start()

    def _drain(self, stream, out) -> None:
        for line in stream:
            line = line.rstrip("\n")
            out.append(line)
            if out is self.stdout and " ready in " in line:
                self.ready.set()
        self.ready.set()  # its end: wake a waiter

    def wait_ready(self, timeout_s: float) -> bool:
        self.ready.wait(timeout_s)
        return any(" ready in " in line for line in self.stdout)

    def vehicles(self) -> list[Vehicle]:
        """The vehicles of its endpoint table."""
        return [Vehicle(int(m.group(1)), m.group(2), int(m.group(3)))
                for m in map(_ROW.match, self.stdout) if m]

    def pid_of(self, prefix: str) -> int | None:
        """The pid its ``World:`` or ``Forked:`` line names."""
        for line in self.stdout:
            if line.startswith(prefix):
                m = _PID.search(line)
                if m:
                    return int(m.group(1))
        return None

    def signing_key(self) -> bytes | None:
        """The fleet's fresh signing key, from the folder its ``Keys:`` line names."""
        for line in self.stdout:
            if line.startswith("Keys:") and "--keys " in line:
                return read_key(Path(line.split("--keys ")[1].split()[0]) / "signing.key")
        return None

    def join(self) -> None:
        for t in self._threads:
            t.join(2.0)


def _mb(x: float) -> str:
    return f"{x:.1f}"


def _pct(x: float) -> str:
    return f"{x * 100:+.1f} %"


# --- the campaign -------------------------------------------------------------------------------


def run(args: argparse.Namespace, *, max_growth: float = 0.05) -> Results:
    """Run the soak campaign; its results table. ``max_growth``: the largest memory growth
    (early to late median, as a fraction) any process may show."""
    q, r = args.quads, args.rovers
    n = q + r
    results = Results(f"soak: {q} quads + {r} rovers at {args.speedup:g}x for {args.minutes:.3g} min, "
                      f"memory sampled every {args.sample_s:g} s")
    # The ground station's port: bound to port 0 (the kernel picks a free one) and held by its socket from here on.
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
    gcs_port = conn.port.getsockname()[1]
    try:
        conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    except OSError:
        pass
    argv = [sys.executable, "-m", "concord", "fleet", "up", "--quads", str(q), "--rovers", str(r),
            "--speedup", f"{args.speedup:g}", "--gcs-port", str(gcs_port), "--api-ports", "free",
            "--world-port", "free", "--hosts", str(args.hosts)]
    for name, value in FLEET_PARAMS.items():
        argv += ["--param", f"{name}={value}"]
    launcher: Launcher | None = None
    known: dict[int, tuple[str, str]] = {}  # pid → (kind, label) of every fleet process seen
    samples: list[Sample] = []
    try:
        t_launch = time.monotonic()
        launcher = Launcher(argv)
        if not launcher.wait_ready(60.0 + 2.0 * n):
            tail = "; ".join(list(launcher.stderr)[-3:])
            results.add("fleet up", f"not ready ({tail or 'no output'})", "ready", False)
            return results
        vehicles = launcher.vehicles()
        key = launcher.signing_key()  # the fleet signs by default: the ground station signs with its key
        if key is not None:  # (after a first frame: pymavlink's switch to MAVLink 2 makes a new codec)
            conn.wait_heartbeat(timeout=10)
            conn.setup_signing(key, sign_outgoing=True, link_id=0)
        root = launcher.process.pid
        results.add("fleet up (launcher, fork server, world)", f"{len(vehicles)} vehicles ready in "
                    f"{time.monotonic() - t_launch:.1f} s", f"{n} vehicles", len(vehicles) == n)
        gcs = GroundStation(conn, vehicles, args.param_every_s)
        cpu0 = resource.getrusage(resource.RUSAGE_SELF)
        t0 = time.monotonic()
        duration = args.minutes * 60.0
        end = t0 + duration
        next_sample, k = t0, 0
        while True:
            now = time.monotonic()
            if now >= next_sample:
                samples.append(_sample(root, now - t0, vehicles, known))
                s = samples[-1]
                print(f"soak: {s.t_s / 60:5.1f} min  {s.alive}/{n} alive  fleet PSS {s.total('PSS'):6.1f} MB "
                      f"(anon {s.total('anon PSS'):6.1f})  "
                      f"sim {s.sim_s or 0:7.0f} s  acks {gcs.acks['accepted']} accepted, {gcs.acks['refused']} "
                      f"refused, {gcs.acks['unanswered']} unanswered", flush=True)
                if next_sample >= end:
                    break
                k += 1  # on a grid from t0, the last one at the end (none just before it)
                next_sample = t0 + k * args.sample_s
                if next_sample > end - 0.5 * args.sample_s:
                    next_sample = end
            if launcher.process.poll() is not None:
                break
            gcs.pump(next_sample)
        wall = time.monotonic() - t0
        cpu1 = resource.getrusage(resource.RUSAGE_SELF)
        sim = [v.t_sim for v in vehicles if v.t_sim is not None]

        # what ran
        first_sim = samples[0].sim_s or 0.0
        pace = (max(sim) - first_sim) / wall if sim and wall > 0 else 0.0
        results.add("minutes run (wall)", f"{wall / 60:.2f} (simulated {(max(sim) if sim else 0) / 60:.1f} min, "
                    f"{pace:.1f}x)", f"≥ {args.minutes:.3g}", wall >= duration - 1.0)
        results.add("samples taken", len(samples), f"≥ {MIN_SAMPLES}", len(samples) >= MIN_SAMPLES)
        results.add("vehicles alive at every sample", f"min {min(s.alive for s in samples)}, at end "
                    f"{samples[-1].alive}", f"{n}", all(s.alive == n for s in samples))
        died = [line for line in launcher.stderr if "exited with status" in line]
        if died:
            results.add("launcher reported a vehicle exit", died[0][:100], "none", False)

        # memory
        _memory_rows(results, samples, known, max_growth)

        # work done
        acks = gcs.acks
        results.add("commands accepted", acks["accepted"], "> 0", acks["accepted"] > 0)
        refusals = ", ".join(f"{c}/{res} ×{k}" for (c, res), k in gcs.refusals.most_common(3))
        results.add("commands refused", acks["refused"] if not refusals else f"{acks['refused']} ({refusals})")
        results.add("commands unanswered (no ACK in 3 s)", acks["unanswered"])
        if gcs.texts:
            text, times = gcs.texts.most_common(1)[0]
            results.add("vehicles' warnings (STATUSTEXT)", f"{sum(gcs.texts.values())}; most often ×{times}: "
                        f"{text[:60]!r}")
        p = gcs.params
        results.add("parameter reads answered / unanswered", f"{p['answered']} / {p['unanswered']}",
                    "answered > 0, COM_DL_LOSS_T as set", p["answered"] > 0 and not p["wrong"])
        for kind in ("quad", "rover"):
            vs = [v for v in vehicles if v.kind == kind]
            if vs:
                what = "flights" if kind == "quad" else "drives"
                results.add(f"{kind} {what} completed", f"{sum(v.cycles for v in vs)} (each ≥ "
                            f"{min(v.cycles for v in vs)}; {sum(v.aborted for v in vs)} cut short)",
                            "≥ 1 per vehicle", all(v.cycles >= 1 for v in vs))
        cpu = (cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime) / wall if wall > 0 else 0.0
        results.add("ground station: messages in, CPU", f"{gcs.messages / wall:.0f}/s, {cpu * 100:.0f} % of a core")

        # the stop, as Ctrl-C
        t_stop = time.monotonic()
        os.kill(root, signal.SIGINT)
        try:
            status = launcher.process.wait(60.0)
        except subprocess.TimeoutExpired:
            status = None
        stop_s = time.monotonic() - t_stop
        results.add("launcher exit status after SIGINT", f"{status} (in {stop_s:.1f} s)", "0", status == 0)
        for pid, kind in [(v.pid, v.kind) for v in vehicles] + [(launcher.pid_of("World:"), "world"),
                                                                (launcher.pid_of("Forked:"), "forkserver")]:
            if pid is not None:
                known.setdefault(pid, (kind, f"{kind} pid {pid}"))
        fleet = [pid for pid in known if pid != root]
        deadline = time.monotonic() + 5.0
        while any(_ours(pid) for pid in fleet) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = [known[pid][1] for pid in fleet if _ours(pid)]
        results.add("fleet processes left after the stop", len(left) if not left else f"{len(left)}: "
                    + ", ".join(left[:5]), "0", not left)
        _print_series(samples, known)
        return results
    finally:
        conn.close()
        if launcher is not None:
            _cleanup(launcher, known)


def _ours(pid: int) -> bool:
    """Whether ``pid`` is still a fleet process (alive, and its command line still Concord's:
    not a pid the kernel has handed out again)."""
    line = cmdline(pid)
    return alive(pid) and ("concord" in line or "sitl" in line)


def _sample(root: int, t_s: float, vehicles: list[Vehicle], known: dict[int, tuple[str, str]]) -> Sample:
    """The memory of the launcher and of every process below it; the vehicles alive."""
    memory = {}
    for pid in [root, *descendants(root)]:
        if pid not in known:
            known[pid] = classify(pid, root)
        m = rollup_mb(pid)
        if m is not None:
            memory[pid] = m
    up = sum(1 for v in vehicles if alive(v.pid) and v.pid in memory)
    sims = [v.t_sim for v in vehicles if v.t_sim is not None]
    return Sample(t_s, memory, up, max(sims) if sims else None)


def _kinds(known: dict[int, tuple[str, str]]) -> list[str]:
    return sorted({k for k, _ in known.values()}, key=lambda k: KINDS.index(k) if k in KINDS else 99)


def _memory_rows(results: Results, samples: list[Sample], known: dict[int, tuple[str, str]],
                 max_growth: float) -> None:
    """One row per kind of process (its processes' early and late medians, the worst growth
    of a :data:`CHECKED` metric) and two for the fleet's totals."""
    windows = growth_windows(len(samples))
    must = f"≤ {_pct(max_growth)}"
    if windows is None:
        results.add("memory growth", f"{len(samples)} samples: too few to judge", must, False)
        return
    early, late = windows

    def when(w: slice) -> str:
        return f"{w.start + 1}–{w.stop} ({samples[w.start].t_s / 60:.1f}–{samples[w.stop - 1].t_s / 60:.1f} min)"

    results.add("memory growth: late vs early median", f"samples {when(late)} vs {when(early)}; checked: "
                f"{' and '.join(CHECKED)} (anon: PSS's anonymous part)")
    for kind in _kinds(known):
        pids = [pid for pid, (k, _) in known.items() if k == kind]
        worst: tuple[float, str, str] | None = None
        medians: dict[str, tuple[list[float], list[float]]] = {m: ([], []) for m in METRICS}
        for pid in pids:
            for index, metric in enumerate(METRICS):
                g = growth([s.memory[pid][index] if pid in s.memory else None for s in samples], early, late)
                if g is None:
                    if metric in CHECKED:
                        worst = (math.inf, known[pid][1], metric)
                    continue
                medians[metric][0].append(g[0])
                medians[metric][1].append(g[1])
                if metric in CHECKED and (worst is None or g[2] > worst[0]):
                    worst = (g[2], known[pid][1], metric)
        cells = [f"{_SHORT[m]} {_mb(statistics.fmean(medians[m][0]))} → {_mb(statistics.fmean(medians[m][1]))}"
                 for m in (*CHECKED, "PSS") if medians[m][0]]
        grow, who, metric = worst if worst is not None else (math.inf, "?", "?")
        worst_text = f"worst {_pct(grow)}" if math.isfinite(grow) else "worst: samples missing"
        worst_text += f" ({who.removeprefix(kind + ' ')}, {_SHORT.get(metric, metric)})" if len(pids) > 1 \
            else f" ({_SHORT.get(metric, metric)})"
        count, mean = (f"{len(pids)} × ", " MB (mean)") if len(pids) > 1 else ("", " MB")
        results.add(f"memory of {KIND_NAMES.get(kind, kind)}",
                    f"{count}{', '.join(cells)}{mean}; {worst_text}", must, math.isfinite(grow) and grow <= max_growth)
    for metric, checked in (("anon PSS", True), ("PSS", False)):
        g = growth([s.total(metric) for s in samples], early, late)
        results.add(f"memory of the whole fleet, {metric} total" + ("" if checked else " (reported)"),
                    f"{_mb(g[0])} → {_mb(g[1])} MB; {_pct(g[2])}", must if checked else "",
                    g[2] <= max_growth or not checked)


def _print_series(samples: list[Sample], known: dict[int, tuple[str, str]]) -> None:
    """The memory over time: the fleet's totals and each kind's anonymous PSS (vehicles: mean)."""
    kinds = _kinds(known)
    head = "  ".join(f"{KIND_NAMES.get(k, k).split()[0]:>10}" for k in kinds)
    print("\nmemory over time, MB (per kind: anon PSS, vehicles' mean per process)")
    print(f"{'t min':>6}  {'fleet PSS':>9}  {'anon PSS':>8}  {head}  alive")
    for s in samples:
        cells = []
        for k in kinds:
            values = [m[2] for pid, m in s.memory.items() if known.get(pid, ("",))[0] == k]
            cells.append(f"{statistics.fmean(values):10.1f}" if values else f"{'-':>10}")
        print(f"{s.t_s / 60:6.2f}  {s.total('PSS'):9.1f}  {s.total('anon PSS'):8.1f}  {'  '.join(cells)}  "
              f"{s.alive:5d}")
    for metric in ("PSS", "anon PSS"):
        print(f"fleet {metric} total at each sample, MB: " + ", ".join(f"{s.total(metric):.0f}" for s in samples))
    sys.stdout.flush()


def _cleanup(launcher: Launcher, known: dict[int, tuple[str, str]]) -> None:
    """Stop whatever of the fleet is still there: SIGINT to the launcher, then SIGKILL to its
    process group and to every fleet process seen (checked by its command line first)."""
    process = launcher.process
    if process.poll() is None:
        try:
            os.kill(process.pid, signal.SIGINT)
            process.wait(30.0)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass
    if process.poll() is None:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            process.wait(5.0)
        except subprocess.TimeoutExpired:
            pass
    for pid in known:
        if pid != process.pid and _ours(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
    launcher.join()
    for stream in (process.stdout, process.stderr):
        try:
            stream.close()
        except OSError:
            pass


def main(argv: list[str] | None = None) -> int:
    """``python -m tests.campaign.soak``: the same as ``python -m tests.campaign soak``."""
    parser = argparse.ArgumentParser(prog="python -m tests.campaign soak", description=__doc__.splitlines()[0])
    add_arguments(parser)
    results = run(parser.parse_args(argv))
    results.print()
    return 1 if results.failed else 0


if __name__ == "__main__":
    sys.exit(main())
