"""Benchmark: a large fleet in a world's lockstep as one process per vehicle and in hosts
(issue 32's table; prints numbers).

    .venv/bin/python -m tests.bench.bench_hosts [--sizes 50,200] [--hosts auto,each] [--seconds 10] [--listener gcs]

For each size (half quadrotors, half robots, on the ground and disarmed) and each
placement (``each``: one process per vehicle; ``auto``: as ``concord fleet up`` places
them, :data:`concord.args.HOSTS_PER_CORE` hosts per CPU core; or a number of hosts), it starts the fleet with
:class:`gcs.launcher.Fleet` in lockstep at ``--speedup max`` and listens on its GCS port:

- *heard within*: wall seconds from the start of the launch until every vehicle's
  ATTITUDE has been heard there (on every network's port, beyond 250 vehicles);
- *RTF*: the slowest vehicle's ``ATTITUDE.time_boot_ms`` advance per wall second over
  ``--seconds`` once every vehicle was heard (the issue's real-time factor), of the
  vehicles heard twice in the window (*of n*: how many);
- *PSS*: the fleet's proportional set size (vehicles or hosts, the world, the fork
  server), GB, at the end of the window;
- the CPU shares (per cent of one core) of the vehicles' processes, of the world and of the
  listener (this process: the outside ground station's parsing, sharing the cores) over the window;
- with ``--per-host``, each process's quadrotors and robots and its CPU per simulated second
  (its CPU over the window over the simulated time the window ran, RTF × window): what
  :data:`gcs.launcher.placement.HOST_WORK` weighs the kinds by.

The listener shares the fleet's cores, so by default it reads as little as hearing a vehicle
takes: each datagram's MAVLink 2 frames walked for ATTITUDE, its CRC checked and its
``time_boot_ms`` read (:func:`attitude_stamps`); ``--listener gcs`` listens with the ground
station's own link instead (:class:`gcs.link.GcsLink`, every frame decoded and counted: at
50 vehicles at full telemetry a fifth to a third of a core, taken from the fleet).

A fleet of more than 50 shares one telemetry budget (each vehicle's ``MAV_0_RATE``,
:func:`gcs.launcher.plan.telemetry_budget`); ``--full-telemetry`` measures it without.
Compare the lines of one size with each other (same machine, same minute).
"""

from __future__ import annotations

import argparse
import math
import os
import select
import socket
import struct
import time
from collections.abc import Iterator

from concord.args import HOSTS_PER_CORE
from gcs.launcher import Fleet, FleetSpec
from gcs.link import GcsLink
from mission.dialect import concord as M
from tests.bench.bench_launcher import memory_mb
from tests.bench.bench_lockstep import _cpu_s


def _hosts(placement: str, n: int) -> int | None:
    """Fleet's ``hosts`` for a placement word."""
    if placement == "each":
        return None
    k = HOSTS_PER_CORE * (os.cpu_count() or 1) if placement == "auto" else int(placement)
    return k if k < n else None


def attitude_stamps(data: bytes) -> Iterator[tuple[int, int]]:
    """(system id, ``time_boot_ms``) of each intact ATTITUDE frame of a datagram of MAVLink 2 frames."""
    i, n = 0, len(data)
    while i + 12 <= n:
        if data[i] != M.PROTOCOL_MARKER_V2:  # not at a frame: on to the next start marker
            i = data.find(bytes([M.PROTOCOL_MARKER_V2]), i + 1)
            if i < 0:
                return
            continue
        length = data[i + 1]
        end = i + 12 + length + (M.MAVLINK_SIGNATURE_BLOCK_LEN if data[i + 2] & M.MAVLINK_IFLAG_SIGNED else 0)
        if end > n:
            return
        if data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16 == M.MAVLINK_MSG_ID_ATTITUDE:
            crc = M.x25crc(data[i + 1:i + 10 + length])
            crc.accumulate(bytes([M.MAVLink_attitude_message.crc_extra]))
            if crc.crc == data[i + 10 + length] | data[i + 11 + length] << 8:
                yield data[i + 5], struct.unpack_from("<I", data[i + 10:i + 10 + length].ljust(4, b"\0"))[0]
        i = end


class AttitudeListener:
    """A GCS port heard by :func:`attitude_stamps` (the default listener)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)

    def fileno(self) -> int:
        return self.sock.fileno()

    def stamps(self, now: float) -> Iterator[tuple[int, int]]:
        """Every (system id, time_boot_ms) heard since the last call."""
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                return
            yield from attitude_stamps(data)

    def close(self) -> None:
        self.sock.close()


class GcsListener:
    """A GCS port heard by the ground station's link (``--listener gcs``)."""

    def __init__(self, port: int) -> None:
        self.link = GcsLink(f"udpin:127.0.0.1:{port}")

    def fileno(self) -> int:
        return self.link.fileno()

    def stamps(self, now: float) -> Iterator[tuple[int, int]]:
        """Every (system id, time_boot_ms) of the ATTITUDEs the link took since the last call."""
        for sysid, msg in self.link.poll(now):
            if msg.get_type() == "ATTITUDE":
                yield sysid, msg.time_boot_ms

    def close(self) -> None:
        self.link.close()


LISTENERS = {"attitude": AttitudeListener, "gcs": GcsListener}


def run(n: int, placement: str, seconds: float, full_telemetry: bool = False, listener: str = "attitude") -> dict:
    """One fleet: launch, wait until all are heard, measure over ``seconds`` (with every
    vehicle's GCS streams at their full rates if ``full_telemetry``; heard by ``listener``,
    a key of :data:`LISTENERS`)."""
    params = {"MAV_0_RATE": 0.0} if full_telemetry else None
    spec = FleetSpec.from_counts(n - n // 2, n // 2, gcs_port="free", api_ports="free", params=params).in_lockstep(
        speedup=None, port="free")
    t0 = time.monotonic()
    with Fleet(spec, hosts=_hosts(placement, n), ready_timeout_s=max(120.0, 2.0 * n)) as fleet:
        ready_s = fleet.start_s
        # one listener per MAVLink network (a fleet beyond 250 sends network k to GCS port P + k)
        links = [LISTENERS[listener](port) for port in sorted({v.gcs_port for v in fleet.vehicles})]
        first: dict[tuple[int, int], tuple[float, float]] = {}
        last: dict[tuple[int, int], tuple[float, float]] = {}
        heard_s, end = math.nan, time.monotonic() + 60.0
        pids = sorted({v.pid for v in fleet.vehicles if v.pid is not None})
        kinds = {pid: [str(v.kind) for v in fleet.vehicles if v.pid == pid] for pid in pids}
        assert fleet.world is not None and fleet.world.pid is not None  # in lockstep
        world, cpu0, window0, listener0 = fleet.world.pid, {}, time.monotonic(), time.process_time()
        while (now := time.monotonic()) < end:
            select.select([link.fileno() for link in links], [], [], 0.02)
            for network, link in enumerate(links):
                for sysid, time_boot_ms in link.stamps(now):
                    stamp = (now, time_boot_ms / 1000.0)
                    first.setdefault((network, sysid), stamp)
                    last[(network, sysid)] = stamp
            if math.isnan(heard_s) and len(first) == n:
                heard_s = now - t0
                first.clear()  # the window starts now, every vehicle running
                end = now + seconds
                cpu0 = {pid: _cpu_s(pid) for pid in pids + [world]}
                window0, listener0 = now, time.process_time()
        window = time.monotonic() - window0
        cpu = {pid: (_cpu_s(pid) - cpu0[pid]) / window for pid in cpu0}
        listener = (time.process_time() - listener0) / window
        others = [p.pid for p in (fleet.world, fleet.fork_server) if p is not None and p.pid is not None]
        pss = sum(memory_mb(p)["Pss"] for p in pids + others) / 1024
        for link in links:
            link.close()
        rates = [(last[i][1] - first[i][1]) / (last[i][0] - first[i][0]) for i in first if last[i][0] > first[i][0]]
    return {"rtf": min(rates) if rates else math.nan, "measured": len(rates), "heard_s": heard_s, "ready_s": ready_s,
            "pss_gb": pss, "processes": len(pids), "world_cpu": 100 * cpu.pop(world, math.nan),
            "vehicles_cpu": 100 * sum(cpu.values()), "listener_cpu": 100 * listener,
            "hosts": [(kinds[pid].count("quad"), kinds[pid].count("rover"), cpu[pid]) for pid in pids]}


def main() -> None:
    """Parse the options and print one line per fleet and placement."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="50,200", help="comma-separated fleet sizes (half quads)")
    parser.add_argument("--hosts", default="auto,each", help="placements: each, auto, or a number of hosts")
    parser.add_argument("--seconds", type=float, default=10.0, help="wall seconds measured per fleet")
    parser.add_argument("--full-telemetry", action="store_true",
                        help="every vehicle's GCS streams at full rate (MAV_0_RATE=0), not the fleet's budget")
    parser.add_argument("--per-host", action="store_true",
                        help="each process's vehicles and CPU per simulated second, after its fleet's line")
    parser.add_argument("--listener", choices=sorted(LISTENERS), default="attitude",
                        help="how the GCS ports are heard: ATTITUDE frames alone (default), or the GCS link")
    args = parser.parse_args()
    print(f"{os.cpu_count()} cores; lockstep --speedup max; RTF of the slowest vehicle over {args.seconds:g} s; "
          f"listener: {args.listener}")
    print("    n  placement      processes  ready s  heard within s     RTF  (of n)  fleet PSS GB  "
          "CPU % vehicles, world, listener")
    for n in (int(s) for s in args.sizes.split(",")):
        for placement in args.hosts.split(","):
            r = run(n, placement, args.seconds, args.full_telemetry, args.listener)
            print(f"{n:5d}  {placement:12}  {r['processes']:9d}  {r['ready_s']:7.1f}  {r['heard_s']:14.1f}  "
                  f"{r['rtf']:6.2f}x  {r['measured']:6d}  "
                  f"{r['pss_gb']:12.2f}  {r['vehicles_cpu']:6.0f} {r['world_cpu']:6.0f} {r['listener_cpu']:6.0f}",
                  flush=True)
            for quads, robots, share in r["hosts"] if args.per_host else ():
                print(f"       {quads:4d} quadrotors {robots:4d} robots: {1000 * share / r['rtf']:6.0f} ms CPU "
                      "a simulated second", flush=True)


if __name__ == "__main__":
    main()
