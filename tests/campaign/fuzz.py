"""The million-frame fuzz (issue 11): ``python -m tests.campaign fuzz [--frames N] [--targets
quad,rover,gcs] [--signing both|on|off] [--seed S] [--rate R]``.

For every target and signing mode, ``N`` fuzzed frames (default 1,000,000) of
:class:`tests.test_fuzz.Fuzzer` (random and mutated frames of the Concord dialect, valid
ones of every message class; see that module's docstring for what is kept away from our
system id), made a tick's worth at a time (so memory stays bounded) and sent at ``R``
frames a wall second (default :data:`RATE`, see below), one to sixteen frames a datagram:

``quad``, ``rover``
    one ``concord sitl`` vehicle (a one-vehicle :class:`gcs.launcher.Fleet` on free
    loopback ports at :data:`VEHICLE_SPEEDUP`, with ``tests.sitl_process.TEST_PARAMS``),
    armed over its GCS link by a pymavlink client: the quad taken off to 1 m and hovering
    in Hold (:func:`tests.test_fuzz.take_off`), the rover standing in Hold. The fuzz goes
    to its API link, from the address the vehicle sends that link to (as in
    ``tests/test_fuzz.py``). During the fuzz and :data:`SETTLE_S` after it, the GCS link
    (:class:`tests.test_fuzz.Watch`) must show heartbeats at most 3 s apart (no hang),
    still armed, still in Hold, the altitude within 0.35 m of 1 m (quad) or 0 m (rover);
    then the vehicle must be alive, answer a PARAM_REQUEST_READ and a REQUEST_MESSAGE
    (AUTOPILOT_VERSION and an accepted COMMAND_ACK), exit 0 on SIGTERM, and its exit
    summary (:func:`tests.test_fuzz.summary_counts`) must show no handler error, no
    autopilot error, most frames counted and fewer than half the datagrams dropped by
    the kernel. With signing (``--signing-key``), the client signs its frames and the
    fuzz's (unsigned, or with a signature block of random bytes) must be rejected as bad
    signatures (HEARTBEAT excepted: an unsigned one is only a client heard).

``gcs``
    ``concord up MISSION --headless`` in lockstep with its world (``concord up``'s
    default: one simulated clock, so the mission is the same whatever the machine's
    load), on a GCS port picked here (:func:`gcs.launcher.free_udp_ports`). Once every
    vehicle has been heard on the GCS link (its ``heard on the GCS link`` lines: their
    addresses are pinned first, as a real fleet's would be), the fuzz goes to that port
    from a socket of ours, its valid frames claiming mostly the mission's system ids (so
    the link must count them ``foreign`` and drop them), and some 255, 0 and random ids.
    The mission must outlast the fuzz (N / R wall seconds): it is the shortest of
    :data:`GCS_MISSIONS` that does so at 1x or faster (Chapter 3's first-order mission,
    four rovers, consensus at 13 s of mission time, for a short fuzz; Chapter 4's
    event-triggered rendezvous, four rovers, consensus at 70 s, for a long one), at the
    pace ``T / (N / R + MARGIN_S)`` (T its time to consensus, clamped to 0.25 .. 10x):
    1,000,000 frames at 10,000/s run Chapter 4 at 0.67x, about 105 s. In lockstep every
    time-out is simulated time, so a slow pace is safe, and a machine that cannot keep
    the pace only makes the mission last longer. It must exit 0 with ``"reached"`` true
    in summary.json and no Traceback on stderr; no frame of a mission vehicle's system
    id from another component than 1 may be in the tlog (that would be one of the
    fuzz's frames, 3 in 4 of which come from other components, recorded as a
    vehicle's), no vehicle may be lost or moved to another address, and with signing no
    system outside the mission may be heard at all (unsigned, the link takes any new
    system id it hears, by design: their counts are reported). summary.json's ``link``
    counters are reported as they are.

The pace: measured on the 2-core machine of issue 11 (with other tests running), a quad
at 2x took 20,000 frames/s without a kernel drop and parsed about 30,000/s at most (at
40,000/s the kernel dropped a quarter of the datagrams), a rover about 25,000/s. But
the fuzzer here is Python too and makes only about 15,000 frames a CPU second, so
:data:`RATE` = 10,000 frames/s keeps one core for the fuzzer and one for the target
(1,000,000 frames: 100 s a run, 10 to 12 minutes for all six); a faster ``--rate`` is
capped by the fuzzer's speed (and a busy machine slows it: the table gives the rate
each run reached).

Every row of the table is one run's measurement (``target, signing: check``); the
campaign exits 1 if any row failed.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
from collections import Counter
from pathlib import Path

from pymavlink import mavutil

from gcs.launcher import Fleet, free_udp_ports
from mission.dialect import concord as M
from mission.wire.keys import write_key
from tests.campaign.results import Results
from tests.sitl_process import connect, one_vehicle_spec, read_param, wait_for
from tests.test_fuzz import (
    ALT_M,
    ALT_TOL_M,
    SEED,
    SYSID,
    Fuzzer,
    Watch,
    request_autopilot_version,
    summary_counts,
    take_off,
)

ROOT = Path(__file__).resolve().parents[2]
TARGETS = ("quad", "rover", "gcs")
DEFAULT_FRAMES = 1_000_000
RATE = 10_000  #: default fuzz rate, frames a wall second (see the module docstring)
TICK_S = 0.01  #: the fuzz is made and sent a tick at a time
BURST_TICKS = 2  #: at most this many ticks' frames at once when the fuzzer falls behind
SETTLE_S = 3.0  #: wall seconds watched after the fuzz
VEHICLE_SPEEDUP = 2.0
MAX_HEARTBEAT_GAP_S = 3.0
CHECK_PARAM, CHECK_VALUE = "COM_DL_LOSS_T", 3600.0  #: a TEST_PARAMS value the fuzz never sets (not a SAFE_PARAM)
EXAMPLES = ROOT / "mission" / "examples"
#: the ground station's missions, shortest first, with the mission seconds from the start
#: to the declared consensus (``concord mission simulate``'s reached_at_s: 13.3 s, 70.3 s)
GCS_MISSIONS = ((EXAMPLES / "ch3-first-order.toml", 13.0), (EXAMPLES / "ch4-event-triggered.toml", 70.0))
MARGIN_S = 5.0  #: wall seconds the mission should go on after the fuzz at the chosen pace
MIN_SPEEDUP, MAX_SPEEDUP = 0.25, 10.0
VEHICLE_COMPONENT = 1  #: every frame a vehicle sends comes from its autopilot component
GCS_SYSTEM = 255


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=int, default=DEFAULT_FRAMES, metavar="N",
                        help=f"fuzzed frames per target and signing mode (default {DEFAULT_FRAMES:,})")
    parser.add_argument("--targets", type=_targets, default=TARGETS, metavar="LIST",
                        help="comma-separated, of quad, rover, gcs (default all three)")
    parser.add_argument("--signing", choices=("both", "on", "off"), default="both",
                        help="run each target unsigned, signed, or both (default both)")
    parser.add_argument("--seed", type=int, default=SEED, help=f"the fuzzer's seed (default {SEED})")
    parser.add_argument("--rate", type=float, default=RATE, metavar="R",
                        help=f"frames a wall second (default {RATE:,}; capped by the fuzzer's own speed)")


def _targets(text: str) -> tuple[str, ...]:
    names = tuple(t.strip() for t in text.split(",") if t.strip())
    bad = [t for t in names if t not in TARGETS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"targets are {', '.join(TARGETS)}; got {text!r}")
    return names


def run(args: argparse.Namespace) -> Results:
    """Every target × signing mode asked for, one after the other, into one table."""
    targets = args.targets if isinstance(args.targets, tuple) else _targets(args.targets)
    modes = {"both": (False, True), "on": (True,), "off": (False,)}[args.signing]
    results = Results(f"fuzz: {args.frames:,} frames a run at {args.rate:,.0f} frames/s, seed {args.seed}")
    for i, target in enumerate(targets):
        for signed in modes:
            label = f"{target}, {'signed' if signed else 'unsigned'}"
            seed = args.seed + 1000 * i + signed  # its own frames for each run, reproducible
            with tempfile.TemporaryDirectory(prefix="concord-fuzz-") as tmp:
                key = random.Random(seed).randbytes(32) if signed else None
                key_file = None
                if key is not None:
                    key_file = Path(tmp) / "signing.key"
                    write_key(key_file, key)
                try:
                    if target == "gcs":
                        fuzz_gcs(results, label, args.frames, seed, args.rate, key_file, Path(tmp))
                    else:
                        fuzz_vehicle(results, label, target, args.frames, seed, args.rate, key, key_file)
                except Exception as error:  # one run's failure is a row, the others still run
                    results.add(f"{label}: run", f"{type(error).__name__}: {error}"[:200], "no error", False)
            print(f"fuzz: {label} done", file=sys.stderr, flush=True)
    return results


# --- sending -------------------------------------------------------------------------------


class Sent:
    """What one fuzz sent: frames, datagrams, sends refused, wall seconds."""

    def __init__(self) -> None:
        self.frames = self.datagrams = self.refused = 0
        self.seconds = 0.0

    @property
    def rate(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


def send_fuzz(sock: socket.socket, peer, fuzzer: Fuzzer, n_frames: int, rate: float, each_tick) -> Sent:
    """Send ``n_frames`` of ``fuzzer``'s frames to ``peer`` at ``rate`` frames a wall second,
    made a tick's worth at a time; ``each_tick()`` (reading what comes back, watching)
    after every tick, and the fuzz stops early when it returns False."""
    out = Sent()
    per_tick = max(1, int(rate * TICK_S))
    start = time.monotonic()
    tick = 0
    while out.frames < n_frames:
        due = min(n_frames, int((time.monotonic() - start) * rate) + per_tick)
        for data, k in fuzzer.datagrams(min(due - out.frames, BURST_TICKS * per_tick)):
            try:
                sock.sendto(data, peer)
            except (BlockingIOError, InterruptedError):
                out.refused += 1
                continue
            except OSError:  # ECONNREFUSED: nobody there (a crashed target); counted
                out.refused += 1
                continue
            out.frames += k
            out.datagrams += 1
        drain(sock)
        if each_tick() is False:
            break
        tick += 1
        time.sleep(max(0.0, start + tick * TICK_S - time.monotonic()))
    out.seconds = time.monotonic() - start
    return out


def drain(sock: socket.socket) -> None:
    """Read and forget whatever the target sent back to the fuzzing socket."""
    while True:
        try:
            sock.recv(65535)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # an ICMP error of an earlier send
            continue


def _pct(part: int, whole: int) -> str:
    return f"{100 * part / whole:.1f} %" if whole else "-"


# --- a vehicle -----------------------------------------------------------------------------


def arm_in_hold(conn) -> None:
    """Arm a rover (it stands in Hold, its default mode)."""
    conn.mav.command_long_send(SYSID, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = wait_for(conn, "COMMAND_ACK", lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM, 5.0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, f"arming: {ack}"
    assert wait_for(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == SYSID and mavutil.mode_string_v10(m) == "LOITER"
                    and m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 10.0), "not armed in Hold"


def autopilot_version_answer(conn) -> str:
    """REQUEST_MESSAGE(AUTOPILOT_VERSION) on ``conn``: what came back, in words."""
    seen = request_autopilot_version(conn)
    ack = seen.get("COMMAND_ACK")
    if "AUTOPILOT_VERSION" in seen and ack is not None and ack.result == M.MAV_RESULT_ACCEPTED:
        return "answered"
    return f"got {sorted(seen)}" + (f", ack result {ack.result}" if ack is not None else "")


def fuzz_vehicle(results: Results, label: str, kind: str, n: int, seed: int, rate: float,
                 key: bytes | None, key_file: Path | None) -> None:
    """One vehicle run (see the module docstring); its rows into ``results``."""
    add = lambda check, value, must="", ok=True: results.add(f"{label}: {check}", value, must, ok)  # noqa: E731
    alt_m = ALT_M if kind == "quad" else 0.0
    spec = one_vehicle_spec(kind, speedup=VEHICLE_SPEEDUP, params={"MIS_TAKEOFF_ALT": ALT_M} if kind == "quad" else {},
                            signing_key=key_file)
    fuzzer = Fuzzer(seed)
    with Fleet(spec, ready_timeout_s=60.0) as fleet:
        vehicle = fleet.vehicles[0]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(("127.0.0.1", vehicle.api_port))  # where the vehicle's API link sends
            sock.settimeout(10)
            _, peer = sock.recvfrom(65535)  # the vehicle's API socket
            sock.setblocking(False)
            conn = connect(vehicle.gcs_url)
            if key is not None:
                conn.setup_signing(key, sign_outgoing=True)
            try:
                (take_off if kind == "quad" else arm_in_hold)(conn)
                watch = Watch(conn, alt_m=alt_m)
                sent = send_fuzz(sock, peer, fuzzer, n, rate, watch.drain)
                settle = time.monotonic() + SETTLE_S
                while time.monotonic() < settle:
                    watch.drain()
                    drain(sock)
                    time.sleep(0.05)
                alive = vehicle.running
                param = read_param(conn, CHECK_PARAM) if alive else None
                version = autopilot_version_answer(conn) if alive else "not running"
                final = wait_for(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == SYSID, 3.0) if alive else None
            finally:
                conn.close()
        finally:
            sock.close()
        process = vehicle.process
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(5.0)
            except subprocess.TimeoutExpired:
                pass
        fleet.stop()
        code = vehicle.returncode
        line = next((s for s in reversed(vehicle.stdout) if " stopped (" in s), "")

    counts = summary_counts(line)
    add("frames sent", f"{sent.frames:,} in {sent.datagrams:,} datagrams", f"≥ {n:,}", sent.frames >= n)
    add("fuzz wall time", f"{sent.seconds:.1f} s, {sent.rate:,.0f} frames/s"
        + (f", {sent.refused} sends refused" if sent.refused else ""))
    add("frames received by the vehicle", f"{counts['received']:,}")
    rejected = f"{counts['rejected']:,}" + (f" (bad signature {counts['bad_signature']:,})" if key else "")
    add("frames rejected by the vehicle", rejected)
    counted = counts["received"] + counts["rejected"]
    add("received + rejected", f"{_pct(counted, sent.frames)} of sent", "≥ 50 %", counted >= 0.5 * sent.frames)
    add("datagrams dropped by the kernel", f"{counts['dropped']:,} ({_pct(counts['dropped'], sent.datagrams)})",
        "< 50 % of datagrams", 0 <= counts["dropped"] < 0.5 * max(1, sent.datagrams))
    if key is not None:
        valid = fuzzer.kinds.get("valid", 0)
        add("valid fuzz frames refused (bad signature)", _pct(counts["bad_signature"], valid), "≥ 50 %",
            counts["bad_signature"] >= 0.5 * valid)
    add("handler errors", counts["handler_errors"], "0", counts["handler_errors"] == 0)
    add("autopilot errors", counts["autopilot_errors"], "0", counts["autopilot_errors"] == 0)
    gap = watch.longest_heartbeat_gap_s() if len(watch.heartbeats) >= 3 else math.inf
    add("longest heartbeat gap", f"{gap:.2f} s ({len(watch.heartbeats)} heartbeats)",
        f"< {MAX_HEARTBEAT_GAP_S:g} s", gap < MAX_HEARTBEAT_GAP_S)
    alts = watch.altitudes
    span = f"{min(alts):.2f} .. {max(alts):.2f} m ({len(alts)} samples)" if alts else "no samples"
    add("altitude range", span, f"{alt_m:g} ± {ALT_TOL_M:g} m",
        len(alts) >= 20 and all(abs(a - alt_m) <= ALT_TOL_M for a in alts))
    problems = sorted(set(p for p in watch.problems if not p.startswith("altitude")))
    held = final is not None and final.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED \
        and mavutil.mode_string_v10(final) == "LOITER"
    add("armed and in Hold throughout", "yes" if not problems and held else ", ".join(problems[:3]) or "not at the end",
        "yes", not problems and held)
    add("alive after the fuzz", "yes" if alive else "no", "yes", alive)
    value = f"{CHECK_PARAM} = {param.param_value:g}" if param is not None else "no answer"
    add("PARAM_REQUEST_READ", value, f"{CHECK_PARAM} = {CHECK_VALUE:g}",
        param is not None and param.param_value == CHECK_VALUE)
    add("REQUEST_MESSAGE (AUTOPILOT_VERSION)", version, "answered", version == "answered")
    add("exit status on SIGTERM", code, "0", code == 0)


# --- the ground station --------------------------------------------------------------------


def tlog_sources(path: Path) -> Counter:
    """Frames in a .tlog by (system id, component id): an 8-byte stamp, then a frame."""
    data = path.read_bytes()
    counts: Counter = Counter()
    i, n = 0, len(data)
    while i + 8 + 8 <= n:
        i += 8
        magic = data[i]
        if magic == 0xFD:
            size, source = data[i + 1] + 12 + (13 if data[i + 2] & 0x01 else 0), (data[i + 5], data[i + 6])
        elif magic == 0xFE:
            size, source = data[i + 1] + 8, (data[i + 3], data[i + 4])
        else:
            counts["unreadable"] += 1
            break
        counts[source] += 1
        i += size
    return counts


def gcs_plan(n: int, rate: float) -> tuple[Path, float, float]:
    """(mission, its consensus time, lockstep pace) for a fuzz of ``n`` frames at ``rate``:
    the shortest of :data:`GCS_MISSIONS` that outlasts the fuzz at 1x or faster (else the
    longest, slower), at the pace that makes it last the fuzz and :data:`MARGIN_S` more."""
    wanted_s = n / rate + MARGIN_S
    path, consensus_s = next(((p, t) for p, t in GCS_MISSIONS if t >= wanted_s), GCS_MISSIONS[-1])
    return path, consensus_s, round(min(MAX_SPEEDUP, max(MIN_SPEEDUP, consensus_s / wanted_s)), 2)


def fuzz_gcs(results: Results, label: str, n: int, seed: int, rate: float, key_file: Path | None, tmp: Path) -> None:
    """One ground-station run (see the module docstring); its rows into ``results``."""
    add = lambda check, value, must="", ok=True: results.add(f"{label}: {check}", value, must, ok)  # noqa: E731
    mission, consensus_s, speedup = gcs_plan(n, rate)
    agents = [int(a["id"]) for a in tomllib.loads(mission.read_text())["agents"]]
    (port,) = free_udp_ports(1)
    runs = tmp / "runs"
    argv = [sys.executable, "-m", "concord", "up", str(mission), "--headless", "--speedup", f"{speedup:g}",
            "--runs-dir", str(runs), "--gcs-port", str(port), "--api-ports", "free"]
    if key_file is not None:
        argv += ["--signing-key", str(key_file)]
    fuzzer = Fuzzer(seed, sources=(*agents, *agents, *agents, GCS_SYSTEM, 0))
    stdout: list[str] = []
    stderr: list[str] = []
    heard = threading.Event()
    marks = [f"vehicle {a} (" for a in agents]

    def read_out(stream) -> None:
        waiting = set(marks)
        for line in stream:
            stdout.append(line.rstrip("\n"))
            if waiting and "heard on the GCS link" in line:
                waiting.discard(next((m for m in waiting if m in line), ""))
                if not waiting:
                    heard.set()

    def read_err(stream) -> None:
        for line in stream:
            stderr.append(line.rstrip("\n"))

    t0 = time.monotonic()
    process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, cwd=tmp)
    readers = [threading.Thread(target=read_out, args=(process.stdout,), daemon=True),
               threading.Thread(target=read_err, args=(process.stderr,), daemon=True)]
    for r in readers:
        r.start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("127.0.0.1", 0))
        sock.setblocking(False)
        deadline = time.monotonic() + 60.0
        while not heard.wait(0.1) and process.poll() is None and time.monotonic() < deadline:
            pass
        all_heard = heard.is_set()
        began = time.monotonic() - t0
        sent = send_fuzz(sock, ("127.0.0.1", port), fuzzer, n, rate, lambda: process.poll() is None) \
            if all_heard else Sent()
        still_running = process.poll() is None
        limit = 120.0 + 3 * consensus_s / speedup
        try:
            code = process.wait(limit)
        except subprocess.TimeoutExpired:
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(15.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(5.0)
            code = f"killed after {limit:.0f} s"
    finally:
        sock.close()
        if process.poll() is None:
            process.kill()
            process.wait(5.0)
        for r in readers:
            r.join(5.0)
    wall = time.monotonic() - t0

    folder = Path(stdout[-1]) if stdout and Path(stdout[-1]).is_dir() else None
    summary = {}
    if folder is not None and (folder / "summary.json").is_file():
        summary = json.loads((folder / "summary.json").read_text())
    events = (folder / "events.log").read_text() if folder is not None and (folder / "events.log").is_file() else ""
    sources = tlog_sources(folder / "traffic.tlog") if folder is not None and (folder / "traffic.tlog").is_file() \
        else None

    add("frames sent", f"{sent.frames:,} in {sent.datagrams:,} datagrams", f"≥ {n:,}, during the mission",
        sent.frames >= n and still_running)
    add("fuzz wall time", f"{sent.seconds:.1f} s, {sent.rate:,.0f} frames/s, from {began:.1f} s"
        + (f", {sent.refused} sends refused" if sent.refused else ""))
    add("vehicles heard before the fuzz", ", ".join(map(str, agents)) if all_heard else "not all in 60 s",
        "all", all_heard)
    add("mission", f"{mission.stem} at {speedup:g}x in lockstep, {wall:.1f} s wall")
    reached = summary.get("reached") is True
    add("mission reached", "yes" if reached else f"no ({summary.get('state', 'no summary.json')})", "yes", reached)
    add("exit status", code, "0", code == 0)
    tracebacks = sum("Traceback" in line for line in stderr)
    add("Traceback on stderr", tracebacks or "none", "none", tracebacks == 0)
    link = summary.get("link") or {}
    for name, value in link.items():
        add(f"summary.json link {name}", f"{value:,}" if isinstance(value, int) else value)
    if isinstance(link.get("kernel_dropped"), int):
        add("kernel drops at the GCS", _pct(link["kernel_dropped"], sent.datagrams) + " of the fuzz's datagrams",
            "< 50 %", link["kernel_dropped"] < 0.5 * max(1, sent.datagrams))
    if sources is None:
        add("tlog", "missing", "present", False)
    else:
        strays = sum(c for (s, comp), c in sources.items() if s in agents and comp != VEHICLE_COMPONENT) \
            if "unreadable" not in sources else -1
        add("tlog frames of a mission id not from component 1", strays, "0 (no fuzz frame as a vehicle's)",
            strays == 0)
        others = sum(c for src, c in sources.items() if src != "unreadable" and src[0] not in agents
                     and src[0] != GCS_SYSTEM)
        add("tlog frames of systems not in the mission", f"{others:,}",
            "0 (signed)" if key_file else "", others == 0 or key_file is None)
    lines = events.splitlines()
    outsiders = sum("(not in the mission): heard on the GCS link" in s for s in lines)
    add("events: systems not in the mission heard", outsiders, "0 (signed)" if key_file else "",
        outsiders == 0 or key_file is None)
    lost = sum(any(m in s for m in marks) and ": link lost" in s for s in lines)
    add("events: mission vehicles' links lost", lost, "0", lost == 0)
    moved = sum("now sends from another address" in s for s in lines)
    add("events: a vehicle moved to another address", moved, "0", moved == 0)


__all__ = ["add_arguments", "run", "send_fuzz", "tlog_sources"]
