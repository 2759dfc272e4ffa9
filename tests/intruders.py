"""Intruders for the trust tests: local processes that have read Concord's source but not the
run's secrets, forging what a fleet's processes say to each other (issue 27).

Each intruder is a thread with one UDP socket on loopback that sends its forgeries at a
steady rate and counts every datagram that comes back to it (:attr:`Intruder.received`):
a fleet that knows its own never answers a stranger. :func:`capture` records the
datagrams a run's world exchanges (an AF_PACKET socket on ``lo``; root only), for replay.
"""

from __future__ import annotations

import os
import random
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from mission.dialect import concord as M
from mission.dialect.world import (
    GROUND_STATION,
    ROVER,
    WORLD_COMPONENT_ID,
    WORLD_SYSTEM_ID,
    Flow,
    Grant,
    Join,
    Reached,
)

WRONG_KEY = bytes(range(32))  #: a key an intruder might guess: not the run's


def codec(sysid: int, component: int, key: bytes | None = WRONG_KEY) -> M.MAVLink:
    """A pymavlink codec that packs as ``sysid``/``component``, signing with ``key`` (None: unsigned)."""
    mav = M.MAVLink(None, sysid, component)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id = key, True, 0
        mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    return mav


def frames(*messages, sysid: int, component: int, signed: bool = True) -> list[bytes]:
    """Each message packed as ``sysid``/``component``: signed with a wrong key, and unsigned."""
    out = []
    for key in ((WRONG_KEY, None) if signed else (None,)):
        mav = codec(sysid, component, key)
        out += [m.pack(mav) for m in messages]
    return out


class Intruder(threading.Thread):
    """Sends ``datagrams()`` to ``targets()`` every ``period_s`` until stopped, and counts what comes back.

    ``targets`` is called each round (a socket a run opens later, such as a vehicle's, is
    found once it exists); ``bind`` is the port to send from (0: any)."""

    def __init__(self, targets: Callable[[], Iterable[tuple[str, int]]], datagrams: Callable[[], Iterable[bytes]],
                 period_s: float = 0.05, bind: int = 0) -> None:
        super().__init__(daemon=True)
        self.targets, self.datagrams, self.period_s = targets, datagrams, period_s
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", bind))
        self.sock.settimeout(0.0)
        self.address: tuple[str, int] = self.sock.getsockname()
        self.sent = 0
        self.received: list[bytes] = []
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            for target in list(self.targets()):
                for data in self.datagrams():
                    try:
                        self.sock.sendto(data, target)
                        self.sent += 1
                    except OSError:
                        pass
            deadline = time.monotonic() + self.period_s
            while time.monotonic() < deadline:
                try:
                    self.received.append(self.sock.recv(65536))
                except (BlockingIOError, InterruptedError):
                    time.sleep(0.005)
                except OSError:
                    break

    def stop(self) -> Intruder:
        """Stop sending, take in what came back until now, close."""
        self._halt.set()
        self.join(5.0)
        self.sock.close()
        return self


# --- where a run's sockets are -----------------------------------------------------------------


def udp_ports_of(pid: int) -> list[int]:
    """The loopback UDP ports process ``pid`` has bound (from /proc, as anyone on the machine can read)."""
    inodes = set()
    try:
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:["):
                inodes.add(link[8:-1])
    except OSError:
        return []
    found = []
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        parts = line.split()
        if parts[9] in inodes:
            found.append(int(parts[1].split(":")[1], 16))
    return found


def pids_with(*words: str) -> list[int]:
    """Pids of the processes whose command line holds every one of ``words``."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if all(w in cmdline for w in words):
                out.append(int(entry.name))
    return out


# --- the forgeries ------------------------------------------------------------------------------


def forged_heartbeats(sysid: int) -> list[bytes]:
    """A vehicle's HEARTBEAT and position, claiming ``sysid``: unsigned, and signed with a wrong key."""
    return frames(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0x81, 0,
                                              M.MAV_STATE_ACTIVE, 3),
                  M.MAVLink_local_position_ned_message(1000, 5.0, 5.0, -1.0, 0, 0, 0), sysid=sysid, component=1)


def forged_world_traffic() -> list[bytes]:
    """What a world's participants say, forged: a FLOW that would hold vehicle 1's grants
    for 10⁹ datagrams, a REACHED for vehicle 2 far away, a phantom robot's JOIN; as the
    station and the vehicles they claim to be, unsigned and with a wrong key."""
    flow = Flow(255, 1, 10**9).message()
    reached = Reached(2, 10**9, 0, 3.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0).message()
    join = Join(200, ROVER, 0, 0.0, 0.0, 0.0).message()
    station_join = Join(255, GROUND_STATION).message()
    return (frames(flow, station_join, sysid=255, component=190) + frames(reached, sysid=2, component=1)
            + frames(join, sysid=200, component=1))


def forged_phantom_reports(time_us: int) -> list[bytes]:
    """The phantom robot 200 answering its grants: REACHED at ``time_us`` beside the meeting point."""
    return frames(Reached(200, time_us, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0).message(), sysid=200, component=1)


def forged_grants(sysid: int) -> list[bytes]:
    """A grant to vehicle ``sysid`` to run for 10⁴ s from a teleport at (9, 9), as the world."""
    grant = Grant(sysid, 0, 10**10, 9.0, 9.0, 1.0, 0xFFFFFFFF).message()
    return frames(grant, sysid=WORLD_SYSTEM_ID, component=WORLD_COMPONENT_ID)


def junk(rng: random.Random) -> list[bytes]:
    """Garbage of every size up to 64 KB, and frames cut short."""
    sizes = (1, 7, 60, 300, 1500, 9000, 65000)
    out = [bytes(rng.getrandbits(8) for _ in range(min(n, 512))) * max(1, n // 512) for n in sizes]
    out.append(b"\xfd" + bytes(rng.getrandbits(8) for _ in range(40)))
    return out


def forged_disarm(sysid: int) -> list[bytes]:
    """COMPONENT_ARM_DISARM(0, 21196): a forced disarm, as a MAVSDK script sends it, unsigned and wrongly signed."""
    disarm = M.MAVLink_command_long_message(sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
    return frames(disarm, sysid=245, component=190)


def command_acks(datagrams: Iterable[bytes]) -> list:
    """The COMMAND_ACKs among ``datagrams``."""
    mav = M.MAVLink(None, 0, 0)
    mav.robust_parsing = True
    acks = []
    for data in datagrams:
        for msg in mav.parse_buffer(data) or []:
            if msg.get_type() == "COMMAND_ACK":
                acks.append(msg)
    return acks


# --- replays --------------------------------------------------------------------------------------


class Capture(threading.Thread):
    """Every UDP datagram on loopback to or from ``port``, as (source port, destination port, payload)."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.port = port
        # PermissionError unless root
        self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_DGRAM, socket.ntohs(0x0800))
        self.sock.bind(("lo", 0))
        self.sock.settimeout(0.1)
        self.datagrams: list[tuple[int, int, bytes]] = []
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            try:
                packet = self.sock.recv(70000)
            except (TimeoutError, OSError):
                continue
            if len(packet) < 28 or packet[9] != 17:  # IPv4, UDP
                continue
            ihl = (packet[0] & 0x0F) * 4
            sport, dport = struct.unpack("!HH", packet[ihl:ihl + 4])
            if self.port in (sport, dport):
                self.datagrams.append((sport, dport, bytes(packet[ihl + 8:])))

    def stop(self) -> Capture:
        self._halt.set()
        self.join(2.0)
        self.sock.close()
        return self


def capture(port: int) -> Capture | None:
    """A running :class:`Capture` of ``port``, or None where raw sockets are not permitted."""
    try:
        c = Capture(port)
    except (PermissionError, OSError):
        return None
    c.start()
    return c


__all__ = ["Capture", "Intruder", "capture", "command_acks", "forged_disarm", "forged_grants", "forged_heartbeats",
           "forged_phantom_reports", "forged_world_traffic", "junk", "pids_with", "udp_ports_of"]
