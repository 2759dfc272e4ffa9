"""Fuzz a flying quad with ≥ 100 000 random and mutated MAVLink frames (issue 4's acceptance).

A real ``concord sitl quad`` is armed and taken off to ``MIS_TAKEOFF_ALT`` = 1 m over its GCS
link (pymavlink), where it then hovers in Hold. Its API link gets the fuzz, a few seconds
of datagrams of one to sixteen frames each, built with the Concord dialect
(``mission.dialect.concord``, common.xml plus ours):

- about 70 % valid frames (right CRC, so they reach the handlers), of every message class,
  with random field values: NaN, ±inf, huge and tiny floats, integer extremes,
  out-of-range enums, huge counts, random strings, random and wrong target ids, random
  source ids, MAVLink 1 and 2 framing, some with a (meaningless) signature block;
- the rest mutated or garbage: valid frames with bit flips, truncated frames, frames with
  unknown message ids, random bytes, runs of start markers.

What is *not* sent to our system id (so no frame can be a valid order to land, disarm or
move, which the vehicle would rightly obey): COMMAND_LONG / COMMAND_INT with any command
the autopilot acts on (``sitl.autopilot_commands.COMMANDS``, arming, modes, takeoff, land, RTL,
reposition, set home, parameter storage, ...) except DO_CHANGE_SPEED and
DO_SET_MISSION_CURRENT (harmless while holding); SET_MESSAGE_INTERVAL for HEARTBEAT or
LOCAL_POSITION_NED; SET_MODE; PARAM_SET of a parameter that matters in the air (link-loss
and battery failsafes, controller gains, ...). Those go to other system ids (never 0,
the broadcast) instead, which exercises the vehicle's ignoring of them. Bit flips can in
principle make a frame for another system one for ours only with a CRC collision *and*
a target hit, about 1 in 16 million per flipped frame of those few types.

During and after the fuzz the vehicle must keep hovering (LOCAL_POSITION_NED altitude
within 0.35 m of 1 m), keep sending HEARTBEATs (still armed, still in Hold), and then
answer a PARAM_REQUEST_READ and a command with COMMAND_ACK; its exit summary must show
that the frames were received, counted, and that no handler raised.
"""

from __future__ import annotations

import math
import random
import re
import socket
import struct
import time

import pytest
from pymavlink import mavutil

from mission.dialect import concord as M
from sitl.autopilot_commands import COMMANDS
from tests.sitl_process import connect, read_param, sitl_vehicle, wait_for  # noqa: F401  (sitl_vehicle: fixture)

SEED = 20240404
N_FRAMES = 110_000
SEND_SECONDS = 8.0  #: the fuzz is spread over about this long (wall)
SYSID = 1
ALT_M, ALT_TOL_M = 1.0, 0.35
#: commands our system id may get with random parameters (the rest go to other ids)
SAFE_COMMANDS = [
    M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAV_CMD_SET_MESSAGE_INTERVAL,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_REQUEST_PROTOCOL_VERSION,
    M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_DO_SET_MISSION_CURRENT,
]
UNSAFE_COMMANDS = set(COMMANDS) - set(SAFE_COMMANDS)
KEEP_STREAMS = {M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED}
#: parameters harmless to change while hovering in Hold (others go to other system ids)
SAFE_PARAMS = [b"NAV_ACC_RAD", b"MPC_XY_CRUISE", b"RTL_RETURN_ALT", b"MIS_TAKEOFF_ALT", b"COM_OF_LOSS_T"]
COMMAND_IDS = {M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT}

INT_RANGES = {
    "uint8_t": (0, 2**8 - 1), "int8_t": (-(2**7), 2**7 - 1), "uint16_t": (0, 2**16 - 1),
    "int16_t": (-(2**15), 2**15 - 1), "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1), "int64_t": (-(2**63), 2**63 - 1),
}
SPECIAL_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 3.4e38, -3.4e38, 1e-45, 65535.0, 1e9]


class Fuzzer:
    """Random frames of the Concord dialect (see the module docstring); ``sources``: the
    system ids the valid frames claim to come from (each as likely as a random one, so a
    repeated id is likelier), by default mostly a GCS's 255 and a few others."""

    def __init__(self, seed: int, sources: tuple[int, ...] = (255, 255, 255, 0, 1, 2, 245)) -> None:
        self.rng = random.Random(seed)
        self.sources = tuple(sources)
        self.codec = M.MAVLink(None, 255, 190)
        self.classes = [cls for _mid, cls in sorted(M.mavlink_map.items())]
        self.kinds: dict[str, int] = {}
        self.used: set[int] = set()  #: message ids built (for valid frames and the mutated ones)

    # --- values ---------------------------------------------------------------------------

    def number(self, ftype: str):
        r = self.rng
        if ftype in ("float", "double"):
            roll = r.random()
            if roll < 0.3:
                return r.choice(SPECIAL_FLOATS)
            if roll < 0.6:
                return r.uniform(-10, 10)
            return r.uniform(-1e7, 1e7) if ftype == "float" else r.uniform(-1e300, 1e300)
        lo, hi = INT_RANGES[ftype]
        roll = r.random()
        if roll < 0.25:
            return r.choice((lo, hi, 0, 1))
        if roll < 0.6:
            return r.randint(max(lo, 0), min(hi, 300))  # small values: enums, in range and out
        return r.randint(lo, hi)

    def text(self, length: int) -> bytes:
        r = self.rng
        n = r.randint(0, max(1, length))
        if r.random() < 0.5:
            return bytes(r.choice(b"ABCDEFGHIJKLMNOPQRSTUVWXYZ_0123456789") for _ in range(n))[:length or 1]
        return bytes(r.randrange(256) for _ in range(n))[:length or 1]

    def target(self) -> int:
        """Another system id than ours, and not the broadcast 0."""
        return self.rng.choice([v for v in (2, 3, 42, 200, 245, 254, 255) if v != SYSID])

    def fields(self, cls) -> dict:
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
        values = {}
        for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
            n = lengths.get(name, 0)
            if ftype == "char":
                values[name] = self.text(n)
            elif n:
                values[name] = [self.number(ftype) for _ in range(n)]
            else:
                values[name] = self.number(ftype)
        return values

    def message(self):
        """One message object with random fields, safe by the rules of the module docstring."""
        r = self.rng
        cls = r.choice(self.classes)
        values = self.fields(cls)
        if "target_system" in values:
            values["target_system"] = SYSID if r.random() < 0.8 else r.choice((0, self.target(), r.randrange(256)))
            if "target_component" in values and r.random() < 0.7:
                values["target_component"] = r.choice((0, 1, 190))
        mid = cls.id  # (a class attribute; some messages have a field called id)
        ours = values.get("target_system") == SYSID
        if mid in COMMAND_IDS:
            if ours and r.random() < 0.5:
                values["command"] = r.choice(SAFE_COMMANDS)
            if values["command"] in UNSAFE_COMMANDS:
                values["target_system"] = self.target()
            if values["command"] == M.MAV_CMD_SET_MESSAGE_INTERVAL and values["target_system"] == SYSID:
                p1 = values["param1"]
                if not math.isfinite(p1) or p1 < 0 or p1 != int(p1) or int(p1) in KEEP_STREAMS:
                    values["param1"] = float(r.choice((30, 33, 74, 242, 147, 1, 65535, 2**24)))
        elif mid == M.MAVLINK_MSG_ID_SET_MODE:
            values["target_system"] = self.target()
        elif mid == M.MAVLINK_MSG_ID_PARAM_SET:
            if r.random() < 0.5:
                values["param_id"] = r.choice(SAFE_PARAMS)
            name = values["param_id"].split(b"\0", 1)[0]
            if name not in SAFE_PARAMS and re.fullmatch(rb"[A-Z0-9_]+", name or b"-"):
                values["target_system"] = self.target()  # it might be a real parameter
        elif mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_READ and r.random() < 0.5:
            values["param_index"] = r.choice((-1, 0, 5, 23, 24, 1000, 32767, -32768))
        self.used.add(mid)
        return cls(**values)

    # --- frames ---------------------------------------------------------------------------

    def valid(self) -> bytes:
        r = self.rng
        codec = self.codec
        codec.srcSystem = r.choice((*self.sources, r.randrange(256)))
        codec.srcComponent = r.choice((190, 0, 1, r.randrange(256)))
        codec.seq = r.randrange(256)
        msg = self.message()
        v1 = msg.get_msgId() < 256 and r.random() < 0.15
        frame = bytearray(msg.pack(codec, force_mavlink1=v1))
        if not v1 and r.random() < 0.05:  # a signature block nobody can check (unsigned vehicle)
            frame[2] |= M.MAVLINK_IFLAG_SIGNED
            frame += bytes(r.randrange(256) for _ in range(13))
        return bytes(frame)

    def frame(self) -> bytes:
        """One frame (or frame-sized junk), the kind counted in :attr:`kinds`."""
        r = self.rng
        roll = r.random()
        if roll < 0.70:
            kind, data = "valid", self.valid()
        elif roll < 0.82:
            data = bytearray(self.valid())
            for _ in range(r.randint(1, 3)):
                i = r.randrange(len(data))
                data[i] ^= 1 << r.randrange(8)
            kind, data = "bit-flipped", bytes(data)
        elif roll < 0.90:
            data = self.valid()
            kind, data = "truncated", data[: r.randrange(1, len(data))]
        elif roll < 0.95:
            mid = r.choice((300, 9999, 43999, 44100, 60000, 2**24 - 1))
            payload = bytes(r.randrange(256) for _ in range(r.randint(0, 40)))
            header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, r.randrange(256), 255, 190,
                                 mid & 0xFFFF, mid >> 16)
            kind, data = "unknown id", header + payload + bytes(r.randrange(256) for _ in range(2))
        else:
            n = r.randint(1, 280)
            if r.random() < 0.3:
                junk = bytes(r.choice((0xFD, 0xFE, 0x00, 0xFF)) for _ in range(n))
            else:
                junk = bytes(r.randrange(256) for _ in range(n))
            kind, data = "garbage", junk
        self.kinds[kind] = self.kinds.get(kind, 0) + 1
        return data

    def datagrams(self, n_frames: int) -> list[tuple[bytes, int]]:
        """(datagram, frames in it) until ``n_frames`` frames: 1 to 16 frames a datagram."""
        out, total = [], 0
        while total < n_frames:
            k = self.rng.choice((1, 1, 2, 4, 8, 16))
            out.append((b"".join(self.frame() for _ in range(k)), k))
            total += k
        return out


class Watch:
    """What the GCS link shows during the fuzz: heartbeats and altitude (which must stay
    within ALT_TOL_M of ``alt_m``: 0 for a rover standing in Hold)."""

    def __init__(self, conn, alt_m: float = ALT_M) -> None:
        self.conn = conn
        self.alt_m = alt_m
        self.heartbeats: list[float] = []
        self.altitudes: list[float] = []
        self.problems: list[str] = []

    def drain(self) -> None:
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            kind = msg.get_type()
            if msg.get_srcSystem() != SYSID:
                continue
            if kind == "HEARTBEAT":
                self.heartbeats.append(time.monotonic())
                if not msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                    self.problems.append("disarmed")
                if mavutil.mode_string_v10(msg) != "LOITER":
                    self.problems.append(f"mode {mavutil.mode_string_v10(msg)}")
            elif kind == "LOCAL_POSITION_NED":
                self.altitudes.append(-msg.z)
                if abs(-msg.z - self.alt_m) > ALT_TOL_M:
                    self.problems.append(f"altitude {-msg.z:.2f} m")

    def longest_heartbeat_gap_s(self) -> float:
        t = self.heartbeats
        return max((b - a for a, b in zip(t, t[1:])), default=math.inf)


def take_off(conn) -> None:
    """Arm and take off to MIS_TAKEOFF_ALT; return hovering in Hold."""
    conn.mav.command_long_send(SYSID, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = wait_for(conn, "COMMAND_ACK", lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM, 5.0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, ack
    conn.mav.command_long_send(SYSID, 1, M.MAV_CMD_NAV_TAKEOFF, 0, *[math.nan] * 7)
    ack = wait_for(conn, "COMMAND_ACK", lambda m: m.command == M.MAV_CMD_NAV_TAKEOFF, 5.0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, ack
    assert wait_for(conn, "HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "LOITER"
                    and m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 30.0), "takeoff did not end in Hold"
    assert wait_for(conn, "LOCAL_POSITION_NED", lambda m: abs(-m.z - ALT_M) < 0.1 and abs(m.vz) < 0.1, 15.0)


def request_autopilot_version(conn) -> dict[str, object]:
    """REQUEST_MESSAGE(AUTOPILOT_VERSION) on ``conn``: what came back within 5 s, by type
    (AUTOPILOT_VERSION, and the COMMAND_ACK that follows it)."""
    conn.mav.command_long_send(SYSID, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                               0, 0, 0, 0, 0, 0)
    seen: dict[str, object] = {}
    deadline = time.monotonic() + 5.0
    while len(seen) < 2 and time.monotonic() < deadline:  # the message comes before its ACK
        msg = wait_for(conn, ["COMMAND_ACK", "AUTOPILOT_VERSION"], lambda m: m.get_type() == "AUTOPILOT_VERSION"
                       or m.command == M.MAV_CMD_REQUEST_MESSAGE, 1.0)
        if msg is not None:
            seen[msg.get_type()] = msg
    return seen


def summary_counts(line: str) -> dict[str, int]:
    """The counters of a vehicle's exit summary line."""
    counts = {}
    for key, pattern in (("received", r"received (\d+) frames"), ("rejected", r"rejected (\d+)"),
                         ("handler_errors", r"handler errors (\d+)"), ("autopilot_errors", r"autopilot errors (\d+)"),
                         ("dropped", r"dropped (\d+)"), ("bad_signature", r"bad signature (\d+)")):
        found = re.search(pattern, line)
        counts[key] = int(found.group(1)) if found else -1
    return counts


@pytest.mark.timeout(120)
def test_fuzz_a_flying_quad(sitl_vehicle):
    fuzzer = Fuzzer(SEED)
    datagrams = fuzzer.datagrams(N_FRAMES)  # built before the flight: the sending is then cheap
    n_frames = sum(k for _, k in datagrams)
    assert n_frames >= 100_000
    assert fuzzer.kinds["valid"] > 0.6 * n_frames
    assert fuzzer.used == set(M.mavlink_map), "every message class of the dialect"

    vehicle = sitl_vehicle("quad", speedup=2.0, params={"MIS_TAKEOFF_ALT": ALT_M})
    fuzz = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fuzz.bind(("127.0.0.1", vehicle.api_port))  # where the vehicle's API link sends
    fuzz.settimeout(10)
    _, peer = fuzz.recvfrom(65535)  # the vehicle's API socket
    fuzz.setblocking(False)
    conn = connect(vehicle.gcs_client_url)
    take_off(conn)

    watch = Watch(conn)
    start = time.monotonic()
    chunk = max(1, len(datagrams) // int(SEND_SECONDS / 0.01))
    sent = 0
    for i in range(0, len(datagrams), chunk):
        for data, k in datagrams[i:i + chunk]:
            try:
                fuzz.sendto(data, peer)
                sent += k
            except BlockingIOError:
                pass
        while True:  # what the vehicle answers on the fuzzed link is not looked at
            try:
                fuzz.recv(65535)
            except (BlockingIOError, InterruptedError):
                break
        watch.drain()
        time.sleep(max(0.0, start + (i + chunk) / len(datagrams) * SEND_SECONDS - time.monotonic()))
    fuzz_s = time.monotonic() - start
    settle = time.monotonic() + 3.0
    while time.monotonic() < settle:
        watch.drain()
        time.sleep(0.05)
    fuzz.close()

    assert sent >= 100_000
    assert not watch.problems, watch.problems[:10]
    assert len(watch.heartbeats) >= 3 and watch.longest_heartbeat_gap_s() < 3.0, watch.heartbeats
    assert len(watch.altitudes) >= 20

    # still answering, on the GCS link: a parameter, a command, and still hovering in Hold
    # (one the fuzz never sets: its PARAM_SETs of SAFE_PARAMS may land, as they should)
    msg = read_param(conn, "COM_DISARM_LAND")
    assert msg is not None and msg.param_value == pytest.approx(2.0)
    seen = request_autopilot_version(conn)
    assert "AUTOPILOT_VERSION" in seen, seen
    ack = seen.get("COMMAND_ACK")
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, ack
    # commands the fuzz keeps away from us, malformed so that none is a valid order: each refused
    nan, inf = math.nan, math.inf
    for cmd, params in ((M.MAV_CMD_DO_SET_MODE, (nan, 4, 6)), (M.MAV_CMD_DO_SET_MODE, (inf, 4, 6)),
                        (M.MAV_CMD_DO_SET_MODE, (1, nan, nan)), (M.MAV_CMD_DO_SET_MODE, (1, 4e9, -1)),
                        (M.MAV_CMD_DO_SET_MODE, (-1e30, 4, 6)),
                        (M.MAV_CMD_COMPONENT_ARM_DISARM, (nan,)), (M.MAV_CMD_COMPONENT_ARM_DISARM, (0.5,)),
                        (M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, inf)),
                        (M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, -1e30)),
                        (M.MAV_CMD_DO_REPOSITION, (-1, 0, 0, nan, inf, inf, 1.0)),
                        (M.MAV_CMD_DO_SET_HOME, (0, 0, 0, 0, inf, nan, nan))):
        p = list(params) + [0.0] * (7 - len(params))
        conn.mav.command_long_send(SYSID, 1, cmd, 0, *p)
        ack = wait_for(conn, "COMMAND_ACK", lambda m, c=cmd: m.command == c, 5.0)
        assert ack is not None and ack.result != M.MAV_RESULT_ACCEPTED, (cmd, params, ack)
    for custom_mode in (0xFFFFFFFF, 0, (99 << 16), (4 << 16) | (77 << 24)):
        conn.mav.set_mode_send(SYSID, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)
        ack = wait_for(conn, "COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_SET_MODE, 5.0)
        assert ack is not None and ack.result != M.MAV_RESULT_ACCEPTED, (hex(custom_mode), ack)
    hb = wait_for(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == SYSID, 5.0)
    assert hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED and mavutil.mode_string_v10(hb) == "LOITER"
    pos = wait_for(conn, "LOCAL_POSITION_NED", timeout_s=5.0)
    assert abs(-pos.z - ALT_M) < ALT_TOL_M, pos
    conn.close()

    assert vehicle.stop() == 0, vehicle.tail()
    counts = summary_counts(vehicle.summary())
    print(f"fuzz: {sent} frames in {len(datagrams)} datagrams over {fuzz_s:.1f} s ({fuzzer.kinds}); "
          f"vehicle: {vehicle.summary()}")
    assert counts["handler_errors"] == 0 and counts["autopilot_errors"] == 0, vehicle.summary()
    # most of what was sent reached the parser (the rest the kernel dropped, counted)
    assert counts["received"] + counts["rejected"] >= 0.5 * sent, vehicle.summary()
