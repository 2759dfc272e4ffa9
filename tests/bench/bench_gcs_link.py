"""Benchmark: how many MAVLink messages a second the ground station's link ingests.

    .venv/bin/python tests/bench/bench_gcs_link.py [--vehicles 50] [--seconds 5]
        [--rates 5000,20000,40000,60000] [--signed] [--real N --speedup X] [--quick]

It prints numbers; it asserts nothing. Issue 5's target: ≥ 20 000 messages/s ingested on
one core with 50 vehicles, with zero loss. Three parts:

1. Parsing alone (no socket): synthetic frames of 50 vehicles, interleaved, fed to
   :meth:`gcs.link.GcsLink.receive`: frames per CPU second for pymavlink's
   ``parse_buffer`` (the baseline), for the link, for the link plus
   :class:`gcs.fleet_model.FleetModel`, and signed.
2. Over UDP on loopback: a sender process plays ``--vehicles`` vehicles, each from its
   own socket, with a vehicle's telemetry mix (HEARTBEAT 1 Hz, ATTITUDE 10 Hz,
   LOCAL_POSITION_NED 10 Hz, ... about 50 messages a second each, pre-packed with
   continuous sequence numbers, or packed live and signed with ``--signed``) at each
   total rate of ``--rates``; this process runs the ground station's loop (poll when the
   socket is readable, or every 10 ms; model update; tick at 50 Hz) and reports what it received, the loss (by count, by
   sequence numbers, kernel drops) and its own CPU (one process, one thread: a share of
   one core), so ingest capacity = messages / CPU second.
3. With ``--real N``: N real ``concord sitl`` vehicles (half quads) at ``--speedup``
   reporting into the link, their real telemetry; the same numbers.
4. Sending: one synchronous sample round (CONCORD_STATE_VECTOR: a ROUND, the OWN state and
   three NEIGHBOUR states to each vehicle), from the first send to the last ``sendto``,
   and to the last datagram's arrival at the last vehicle's socket, as the kernel stamps
   it (issue 5's target: a broadcast reaching all 50 vehicles within 5 ms).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import select
import socket
import statistics
import struct
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from gcs.fleet_model import FleetModel  # noqa: E402
from gcs.launcher import FREE, Fleet, FleetSpec  # noqa: E402
from gcs.link import GcsLink  # noqa: E402
from mission.dialect import concord as M  # noqa: E402
from mission.dialect.consensus import NEIGHBOUR, OWN, ROUND, StateVector  # noqa: E402
from mission.dialect.signing import signing_timestamp  # noqa: E402
from mission.wire import networks  # noqa: E402
from mission.wire.modes import Mode  # noqa: E402

KEY = bytes(range(32))
TICK_S = 0.02
POLL_S = 0.01  #: the periodic loop's poll period


def telemetry_cycle() -> list:
    """One vehicle's messages over 2 simulated seconds at the face's default rates (~100)."""
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GROUND_ROVER, M.MAV_AUTOPILOT_PX4, 1, Mode.HOLD.custom_mode, 3, 3)
    sys_status = M.MAVLink_sys_status_message(1, 1, 1, 30, 12000, 100, 90, 0, 0, 0, 0, 0, 0)
    att = M.MAVLink_attitude_message(1000, 0.01, 0.02, 1.0, 0.1, 0.1, 0.1)
    attq = M.MAVLink_attitude_quaternion_message(1000, 1, 0, 0, 0, 0, 0, 0, (0, 0, 0, 0))
    local = M.MAVLink_local_position_ned_message(1000, 1.0, 2.0, -0.3, 0.1, 0.2, 0.0)
    glob = M.MAVLink_global_position_int_message(1000, 473977420, 85455940, 488300, 300, 1, 2, 0, 9000)
    gps = M.MAVLink_gps_raw_int_message(1000, 3, 473977420, 85455940, 488300, 70, 100, 10, 9000, 12, 488300,
                                        300, 500, 100, 0, 0)
    ext = M.MAVLink_extended_sys_state_message(0, 1)
    batt = M.MAVLink_battery_status_message(0, 0, 0, 2500, [4000] * 3 + [65535] * 7, 100, 10, -1, 90, 0, 1,
                                            [0] * 4, 0, 0)
    vfr = M.MAVLink_vfr_hud_message(0.2, 0.2, 90, 0, 488.3, 0.0)
    home = M.MAVLink_home_position_message(473977420, 85455940, 488000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0)
    mission = M.MAVLink_mission_current_message(0, 0, 0, 2)
    concord = M.MAVLink_concord_status_message(1, 2, 3, 0.5, 0.5, 0, 0)
    per_2s = [(hb, 2), (sys_status, 2), (att, 20), (attq, 10), (local, 20), (glob, 20), (gps, 2), (ext, 2),
              (batt, 1), (vfr, 4), (home, 1), (mission, 2), (concord, 4)]
    cycle = []
    for step in range(20):  # spread each message over the cycle, as a stream schedule does
        for msg, count in per_2s:
            if step * count // 20 != (step + 1) * count // 20:
                cycle.append(msg)
    return cycle


def _codec(sysid: int, signed: bool) -> M.MAVLink:
    codec = M.MAVLink(None, sysid, 1)
    if signed:
        s = codec.signing
        s.secret_key, s.sign_outgoing, s.link_id = KEY, True, 0
        s.timestamp = signing_timestamp(time.time())
    return codec


SPACING_M = 0.6  #: the synthetic fleet's grid
CIRCLE_M = 0.15  #: each synthetic vehicle's circle about its grid point


def _own(msg, i: int, n: int, turn: float):
    """``msg`` as vehicle i of n sends it: odd ids are quadrotors, and LOCAL_POSITION_NED
    places each on its own point of a square grid, a ``turn`` (0–1) round a small circle."""
    if msg.get_type() == "HEARTBEAT" and i % 2 == 0:
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, msg.autopilot, msg.base_mode, msg.custom_mode,
                                           msg.system_status, msg.mavlink_version)
    if msg.get_type() == "LOCAL_POSITION_NED":
        side = math.ceil(math.sqrt(n))
        east = SPACING_M * (i % side - (side - 1) / 2) + CIRCLE_M * math.cos(2 * math.pi * turn)
        north = SPACING_M * (i // side - (side - 1) / 2) + CIRCLE_M * math.sin(2 * math.pi * turn)
        return M.MAVLink_local_position_ned_message(msg.time_boot_ms, north, east, msg.z, msg.vx, msg.vy, msg.vz)
    return msg


def prepacked(n: int) -> list[list[bytes]]:
    """For each of ``n`` vehicles, 256 × k frames of the telemetry cycle (sequence numbers continue
    when the list repeats), each vehicle on its own point of a grid going round a small circle
    once per list (so that the map and the trails cost what a real fleet's do)."""
    cycle = telemetry_cycle()
    length = 256 * math.ceil(len(cycle) / 256)
    out = []
    for i in range(n):
        codec = _codec(networks.address(i)[1], False)
        frames = []
        while len(frames) < length:
            msg = _own(cycle[len(frames) % len(cycle)], i, n, len(frames) / length)
            frames.append(bytes(msg.pack(codec)))
            codec.seq = (codec.seq + 1) & 0xFF
        out.append(frames)
    return out


LIVE_TURN_S = 5.0  #: a live sender's vehicles go round their circles this often


def sender(address, n: int, rate: float, seconds: float, signed: bool, conn, live: bool = False) -> None:
    """The sender process: ``n`` sockets, ``rate`` frames/s in total, round robin, for ``seconds``;
    vehicle i is system :func:`~mission.wire.networks.address` (i) and sends to ``address``'s port
    + its network (a fleet of more than 250 on networks of 250, as ``concord fleet up`` splits it).
    Frames are prepacked unless ``signed``, or ``live``: then each is packed as it is sent,
    its time_boot_ms the sender's clock and its position where its circle has got to."""
    socks = []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        socks.append(s)
    cycle = telemetry_cycle()
    frames = None if signed or live else prepacked(n)
    codecs = [_codec(networks.address(i)[1], signed) for i in range(n)] if signed or live else None
    targets = [(address[0], address[1] + networks.address(i)[0]) for i in range(n)]
    index = [0] * n
    sent = [0] * n
    conn.send("ready")
    conn.recv()
    t0 = time.perf_counter()
    total = 0
    errors = 0
    while True:
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            break
        due = int(elapsed * rate)
        while total < due:
            v = total % n
            k = index[v]
            if frames is None:
                msg = cycle[k % len(cycle)]
                if live:
                    msg = _own(msg, v, n, elapsed / LIVE_TURN_S % 1.0)
                    if hasattr(msg, "time_boot_ms"):
                        msg.time_boot_ms = int(elapsed * 1000)
                buf = msg.pack(codecs[v])
                codecs[v].seq = (codecs[v].seq + 1) & 0xFF
            else:
                buf = frames[v][k % len(frames[v])]
            try:
                socks[v].sendto(buf, targets[v])
                sent[v] += 1
            except OSError:
                errors += 1
            index[v] = k + 1
            total += 1
        time.sleep(0.0005)
    conn.send((sent, errors, time.perf_counter() - t0))
    for s in socks:
        s.close()


class Loop:
    """A bare ground-station loop (no coordinator, unlike gcs.station.Station): poll, model
    update, tick every TICK_S. ``loop="select"``
    wakes whenever the socket is readable (one datagram at a time when the traffic is
    light); ``loop="periodic"`` polls every POLL_S, taking what queued up in a batch."""

    def __init__(self, link: GcsLink, model: bool = True, loop: str = "select") -> None:
        self.link = link
        self.model = FleetModel() if model else None
        self.loop = loop
        self.messages = 0
        self.per_vehicle: dict[int, int] = {}

    def run(self, seconds: float, stop=lambda: False) -> tuple[float, float]:
        """Run for ``seconds`` (or until ``stop()``); (wall s, CPU s) spent."""
        link, model = self.link, self.model
        w0, c0 = time.perf_counter(), time.process_time()
        next_tick = 0.0
        now_prev = time.monotonic()
        while True:
            if time.perf_counter() - w0 >= seconds or stop():
                break
            if self.loop == "select":
                select.select([link], [], [], TICK_S)
            elif not link.more:
                time.sleep(max(0.0, POLL_S - (time.monotonic() - now_prev)))
            now = now_prev = time.monotonic()
            got = link.poll(now)
            self.messages += len(got)
            counts = self.per_vehicle
            for sysid, msg in got:
                counts[sysid] = counts.get(sysid, 0) + 1
                if model is not None:
                    model.update(sysid, msg, now)
            if now >= next_tick:
                next_tick = now + TICK_S
                link.tick(now)
        return time.perf_counter() - w0, time.process_time() - c0


# --- 1. parsing alone ---------------------------------------------------------------------


def bench_parse(n: int, frames_per_vehicle: int) -> None:
    """Frames per CPU second, no socket."""
    cycle = telemetry_cycle()
    streams = []
    for signed in (False, True):
        codecs = [_codec(i + 1, signed) for i in range(n)]
        data = []
        for k in range(frames_per_vehicle):
            for i, c in enumerate(codecs):
                data.append((bytes(cycle[k % len(cycle)].pack(c)), ("127.0.0.1", 30000 + i)))
                c.seq = (c.seq + 1) & 0xFF
        streams.append(data)
    plain, signed = streams
    rows = []

    def timed(label, fn, data):
        t0 = time.process_time()
        fn(data)
        cpu = time.process_time() - t0
        rows.append((label, len(data) / cpu, 1e6 * cpu / len(data)))

    def pymavlink_only(data):
        parsers = {}
        for buf, addr in data:
            p = parsers.get(addr)
            if p is None:
                p = parsers[addr] = M.MAVLink(None, 255, 190)
                p.robust_parsing = True
            p.parse_buffer(buf)

    def link_only(data, key=None):
        link = GcsLink("udpin:127.0.0.1:0", signing_key=key)
        for buf, addr in data:
            link.receive(buf, addr, 0.0)
        assert link.counters["rx_frames"] == len(data), link.counters
        link.close()

    def link_and_model(data):
        link = GcsLink("udpin:127.0.0.1:0")
        model = FleetModel()
        for buf, addr in data:
            for sysid, msg in link.receive(buf, addr, 0.0):
                model.update(sysid, msg, 0.0)
        link.close()

    timed("pymavlink parse_buffer (baseline)", pymavlink_only, plain)
    timed("GcsLink.receive", link_only, plain)
    timed("GcsLink.receive + FleetModel.update", link_and_model, plain)
    timed("GcsLink.receive, signed (key set)", lambda d: link_only(d, KEY), signed)
    print(f"1. parsing alone: {n} vehicles interleaved, {len(plain)} frames of a vehicle's telemetry mix")
    print(f"   {'':40} {'frames/CPU s':>13} {'µs/frame':>9}")
    for label, rate, us in rows:
        print(f"   {label:40} {rate:13,.0f} {us:9.2f}")


# --- 2. over UDP ------------------------------------------------------------------------------


def bench_udp(n: int, rates: list[float], seconds: float, signed: bool, model: bool, loops: list[str]) -> None:
    """Synthetic senders on loopback at each total rate."""
    what = "signed" if signed else "unsigned"
    print(f"2. over UDP: {n} vehicles (one socket each, one sender process), {what}, "
          f"{'link + model' if model else 'link only'}, {seconds:g} s per rate")
    print(f"   {'loop':8} {'offered/s':>10} {'ingested/s':>11} {'lost':>7} {'seq lost':>8} {'kernel':>7} "
          f"{'GCS CPU':>8} {'msgs/CPU s':>11}")
    ctx = mp.get_context("fork")
    for loop, rate in [(loop, rate) for loop in loops for rate in rates]:
        link = GcsLink("udpin:127.0.0.1:0", signing_key=KEY if signed else None, max_datagrams=4096)
        station = Loop(link, model=model, loop=loop)
        ours, theirs = ctx.Pipe()
        proc = ctx.Process(target=sender, args=(link.address, n, rate, seconds, signed, theirs), daemon=True)
        proc.start()
        assert ours.recv() == "ready"
        ours.send("go")
        wall, cpu = station.run(seconds + 30, stop=ours.poll)
        sent, errors, _ = ours.recv()
        wall2, cpu2 = station.run(0.3)  # what is still queued
        proc.join(5)
        wall, cpu = wall + wall2, cpu + cpu2
        total_sent = sum(sent)
        got = station.messages
        seq_lost = sum(s.lost_frames for s in link.stats.values())
        lost = total_sent - got
        print(f"   {loop:8} {rate:10,.0f} {got / seconds:11,.0f} {lost:7d} {seq_lost:8d} "
              f"{link.counters['kernel_dropped']:7d} {100 * cpu / seconds:7.1f}% {got / max(cpu, 1e-9):11,.0f}"
              + (f"  (send errors {errors})" if errors else ""),
              flush=True)
        link.close()


# --- 4. sending ----------------------------------------------------------------------------------


#: SO_TIMESTAMPNS (Linux): the kernel stamps each datagram with its arrival (CLOCK_REALTIME)
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)


def _arrivals(sink: socket.socket) -> list[float]:
    """Empty ``sink``; the kernel's arrival time of each datagram, Unix s."""
    sink.setblocking(False)
    times = []
    try:
        while True:
            _, ancillary, _, _ = sink.recvmsg(512, 64)
            for level, kind, data in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                    sec, nsec = struct.unpack("qq", data[:16])
                    times.append(sec + nsec * 1e-9)
    except BlockingIOError:
        pass
    return times


def bench_send(n: int, neighbours: int = 3, rounds: int = 50) -> None:
    """One synchronous sample round to ``n`` vehicles: a ROUND, an OWN and ``neighbours``
    NEIGHBOUR state vectors each, from the first send to the last ``sendto``, and to the
    last datagram's arrival in the last vehicle's socket (the kernel's receive timestamp)."""
    print(f"4. sending a sample round to {n} vehicles (2 + {neighbours} messages each), {rounds} rounds")
    print(f"   {'':28} {'sent ms (median)':>17} {'worst ms':>9} {'all received ms':>16} {'worst ms':>9} "
          f"{'µs/message':>11}")
    for label, key, tlog in (("unsigned", None, False), ("unsigned, with a tlog", None, True),
                             ("signed, with a tlog", KEY, True)):
        sinks = []
        link = GcsLink("udpin:127.0.0.1:0", signing_key=key, tlog=os.devnull if tlog else None)
        for i in range(n):
            sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sink.bind(("127.0.0.1", 0))
            sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            sink.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            sinks.append(sink)
            codec = _codec(i + 1, key is not None)
            link.receive(bytes(telemetry_cycle()[0].pack(codec)), sink.getsockname(), 0.0)
        sent, received = [], []
        for k in range(rounds):
            t0_unix, t0 = time.time(), time.perf_counter()
            for i in range(1, n + 1):
                link.send(i, StateVector(i, 1, 7, ROUND, k, 1000 * k, (0.5,), t_next_ms=1000 * k + 500,
                                         count=neighbours).message(), now=0.0)
                link.send(i, StateVector(i, 1, 7, OWN, k, 1000 * k, (1.0, 2.0), about=i).message(), now=0.0)
                for j in range(neighbours):
                    link.send(i, StateVector(i, 1, 7, NEIGHBOUR, k, 1000 * k, (3.0, 4.0), about=(i + j) % n + 1,
                                             weight=1.0).message(), now=0.0)
            sent.append(time.perf_counter() - t0)
            time.sleep(0.002)  # let the last datagrams land
            last = [max(_arrivals(sink), default=math.nan) for sink in sinks]
            received.append(max(last) - t0_unix)
        med = statistics.median(sent)
        print(f"   {label:28} {1000 * med:17.2f} {1000 * max(sent):9.2f} {1000 * statistics.median(received):16.2f} "
              f"{1000 * max(received):9.2f} {1e6 * med / (n * (2 + neighbours)):11.1f}")
        link.close()
        for sink in sinks:
            sink.close()


# --- 3. real vehicles -------------------------------------------------------------------------


def bench_real(n: int, speedup: float, seconds: float, loop: str) -> None:
    """Real vehicle processes reporting into one link."""
    quads = n // 2
    spec = FleetSpec.from_counts(quads, n - quads, speedup=speedup, gcs_port=FREE, api_ports=FREE)
    port = spec.vehicles[0].gcs_port
    link = GcsLink(f"udpin:127.0.0.1:{port}", max_datagrams=4096)
    station = Loop(link, loop=loop)
    with Fleet(spec, ready_timeout_s=120):
        station.run(60, stop=lambda: len(link.stats) == n and all(s.frames > 100 for s in link.stats.values()))
        before = station.messages, {k: (s.frames, s.lost_frames) for k, s in link.stats.items()}
        wall, cpu = station.run(seconds)
    got = station.messages - before[0]
    lost = sum(s.lost_frames - before[1].get(k, (0, 0))[1] for k, s in link.stats.items())
    rates = [s.rate_hz for s in link.stats.values()]
    print(f"3. real vehicles: {n} ({quads} quads) at {speedup:g}×, {seconds:g} s, {loop} loop")
    print(f"   ingested {got / wall:,.0f} msgs/s ({statistics.mean(rates):.0f} Hz a vehicle), lost by seq {lost}, "
          f"kernel drops {link.counters['kernel_dropped']}, GCS CPU {100 * cpu / wall:.1f}% "
          f"({got / max(cpu, 1e-9):,.0f} msgs/CPU s), "
          f"links flagged lost {sum(s.lost_count for s in link.stats.values())}")
    link.close()


def main() -> None:
    """Parse the options and run the parts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--rates", default="5000,20000,40000,60000", help="total offered frames/s, comma-separated")
    parser.add_argument("--signed", action="store_true", help="sign the senders' frames and set the key")
    parser.add_argument("--link-only", action="store_true", help="without the fleet model")
    parser.add_argument("--loops", default="select,periodic", help="ground-station loops to run: select, periodic")
    parser.add_argument("--real", type=int, default=0, metavar="N", help="also run N real vehicle processes")
    parser.add_argument("--speedup", type=float, default=1.0)
    parser.add_argument("--parts", default="1,2,3,4", help="which parts to run (3 needs --real)")
    parser.add_argument("--quick", action="store_true", help="short runs")
    args = parser.parse_args()
    seconds = 2.0 if args.quick else args.seconds
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs")
    parts = set(args.parts.split(","))
    if "1" in parts:
        bench_parse(args.vehicles, 40 if args.quick else 200)
    if "2" in parts:
        rates = [float(r) for r in args.rates.split(",")]
        bench_udp(args.vehicles, rates, seconds, args.signed, not args.link_only, args.loops.split(","))
    if "4" in parts:
        bench_send(args.vehicles)
    if args.real and "3" in parts:
        for loop in args.loops.split(","):
            bench_real(args.real, args.speedup, seconds, loop)


if __name__ == "__main__":
    main()
