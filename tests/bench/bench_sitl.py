"""Vehicle processes: start time, CPU and memory at 1×, the speedup a lone quad holds, and
how many processes one machine holds at 1× (issue 4's performance targets).

Run ``.venv/bin/python tests/bench/bench_sitl.py`` (``--quick`` for a short pass). It
prints numbers; it asserts nothing. Targets: robot ≤ 3 % and quad ≤ 8 % of a core at 1×;
a lone quad ≥ 50×; ≥ 50 processes at 1× with p99 tick lateness < 2 ms; first heartbeat
< 1.5 s after the start; RSS ≤ 80 MB. Noisy machine: compare numbers of one run.
"""

from __future__ import annotations

import argparse
import os
import re
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

from pymavlink import mavutil

from gcs.launcher import Fleet, FleetSpec, child_environment
from mission.wire.ports import GCS_PORT

TICK_S = os.sysconf("SC_CLK_TCK")
SUMMARY = re.compile(
    r"after (?P<sim>[\d.]+) s simulated in (?P<wall>[\d.]+) s; (?P<steps>\d+) steps, (?P<late>\d+) late "
    r"\(worst (?P<worst>[\d.]+) ms(?:, p99 (?P<p99>[\d.]+) ms)?\)"
)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK_S


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def sitl_command(kind: str, api: int, gcs: int, *extra: str) -> list[str]:
    return [sys.executable, "-m", "concord", "sitl", kind, f"--api-url=udpout:127.0.0.1:{api}",
            f"--gcs-url=udpout:127.0.0.1:{gcs}", *extra]


class _Sink:
    def write(self, data: bytes) -> None:
        pass


def wake_cost(kind: str = "quad") -> None:
    """CPU per control tick of one in-process autopilot + face (no sockets), stepped back to
    back and woken every 10 ms for two steps: the cold-start cost that made sitl.process
    batch its steps."""
    import math
    import select

    from sitl.autopilot import Autopilot
    from sitl.autopilot_types import Command
    from sitl.consensus import install
    from sitl.face import Face

    ap = Autopilot(kind, overrides={"COM_DL_LOSS_T": 3600})
    install(ap, 1)
    face = Face(ap, 1, [_Sink(), _Sink()], names=["GCS", "API"])
    face.warm_up()
    ap.command(0.0, Command(400, (1, 0, 0, 0, 0, 0, 0)))
    if kind == "quad":
        ap.command(0.0, Command(22, (math.nan,) * 7))
    t = 0.0

    def run(wakes: int, sleep_s: float, steps: int) -> float:
        nonlocal t
        c0 = time.process_time()
        for _ in range(wakes):
            if sleep_s:
                select.select([], [], [], sleep_s)
            for _ in range(steps):
                ap.tick(t)
                face.tick(t)
                t += ap.dt_s
        return 1e6 * (time.process_time() - c0) / (wakes * steps)

    run(200, 0.0, 2)
    hot, paced = run(2000, 0.0, 2), run(200, 0.01, 2)
    print(f"{kind} tick (autopilot + face, in process): {hot:.0f} µs of CPU back to back, "
          f"{paced:.0f} µs woken every 10 ms ({paced / hot:.1f}×)")


def first_heartbeat_s(kind: str, trials: int) -> list[float]:
    """Wall seconds from spawning a vehicle to its first HEARTBEAT on the API port."""
    times = []
    for _ in range(trials):
        api, gcs = free_port(), free_port()
        link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api}", source_system=255)
        start = time.monotonic()
        proc = subprocess.Popen(sitl_command(kind, api, gcs), env=child_environment(), stdout=subprocess.DEVNULL)
        try:
            if link.wait_heartbeat(timeout=10) is not None:
                times.append(time.monotonic() - start)
        finally:
            proc.terminate()
            proc.wait(5)
            link.close()
    return times


def fly(link, quad: bool) -> None:
    """Arm and (for a quad) take off, over a pymavlink link whose heartbeat has been seen."""
    m = link.mav
    m.command_long_send(link.target_system, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    time.sleep(0.2)
    if quad:
        nan = float("nan")
        m.command_long_send(link.target_system, 1, 22, 0, nan, nan, nan, nan, nan, nan, nan)


def run_alone(kind: str, speedup: float, wall_s: float, flying: bool = True) -> dict:
    """One vehicle at ``speedup`` for ``wall_s``: CPU share, RSS, and its exit summary."""
    api, gcs = free_port(), free_port()
    link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api}", source_system=255)
    params = ["--param=COM_DL_LOSS_T=3600"] + (["--param=COM_DISARM_PRFLT=0"] if kind == "quad" else [])
    proc = subprocess.Popen(sitl_command(kind, api, gcs, f"--speedup={speedup}", *params), env=child_environment(),
                            stdout=subprocess.PIPE, text=True)
    try:
        link.wait_heartbeat(timeout=10)
        if flying:
            fly(link, kind == "quad")
        time.sleep(0.5)
        link.close()  # no reader parsing its telemetry on the other core while it is measured
        c0, t0 = cpu_s(proc.pid), time.monotonic()
        time.sleep(wall_s)
        c1, t1 = cpu_s(proc.pid), time.monotonic()
        rss = rss_mb(proc.pid)
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=10)
    found = SUMMARY.search(out or "")
    result = {"cpu_pct": 100 * (c1 - c0) / (t1 - t0), "rss_mb": rss}
    if found:
        g = found.groupdict()
        result.update(ratio=float(g["sim"]) / max(float(g["wall"]), 1e-9), steps=int(g["steps"]),
                      late=int(g["late"]), worst_ms=float(g["worst"]), p99_ms=float(g["p99"] or "nan"))
    return result


def max_speedup(candidates: list[float], wall_s: float) -> None:
    print("lone quad, flying: speedup → achieved ratio, late steps, p99 (holds: ratio ≥ 0.99 × speedup, p99 < 2 ms)")
    best = None
    for s in candidates:
        r = run_alone("quad", s, wall_s)
        holds = r.get("ratio", 0) >= 0.99 * s and r.get("p99_ms", 99) < 2.0
        best = s if holds else best
        print(f"  {s:6.0f}×: {r.get('ratio', float('nan')):7.1f}×, late {r.get('late')}/{r.get('steps')}, "
              f"p99 {r.get('p99_ms', float('nan')):.2f} ms, CPU {r['cpu_pct']:.0f} %  {'holds' if holds else 'behind'}")
    print(f"  highest speedup held: {best}×")


class LateSteps:
    """Every vehicle's late-step count (SYS_STATUS.errors_count1), heard on the GCS port."""

    def __init__(self, port: int) -> None:
        self.link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
        self.latest: dict[int, int] = {}
        self.running = True
        self.thread = threading.Thread(target=self._listen, daemon=True)
        self.thread.start()

    def _listen(self) -> None:
        while self.running:
            msg = self.link.recv_match(type="SYS_STATUS", blocking=True, timeout=0.2)
            if msg is not None:
                self.latest[msg.get_srcSystem()] = msg.errors_count1

    def close(self) -> None:
        self.running = False
        self.thread.join()
        self.link.close()


def many(quads: int, rovers: int, wall_s: float) -> None:
    """``quads`` + ``rovers`` processes at 1× for ``wall_s``: CPU, RSS, and how many steps
    started late within that window (the starts of the others, CPU-bound, come before it)."""
    spec = FleetSpec.from_counts(quads, rovers, params={"COM_DL_LOSS_T": 3600})
    counts = LateSteps(GCS_PORT)
    try:
        with Fleet(spec) as fleet:
            time.sleep(3.0)  # let the starts' CPU burst pass
            pids = [v.pid for v in fleet.vehicles]
            late0, c0, t0 = dict(counts.latest), [cpu_s(p) for p in pids], time.monotonic()
            time.sleep(wall_s)
            late1, c1, t1 = dict(counts.latest), [cpu_s(p) for p in pids], time.monotonic()
            rss = [rss_mb(p) for p in pids]
            start_s = fleet.start_s
            fleet.stop()
            summaries = [SUMMARY.search("\n".join(v.stdout)) for v in fleet.vehicles]
    finally:
        counts.close()
    cpu = [100 * (b - a) / (t1 - t0) for a, b in zip(c0, c1)]
    p99 = [float(s["p99"] or "nan") for s in summaries if s]
    late = [late1.get(v.sysid, 0) - late0.get(v.sysid, 0) for v in fleet.vehicles]
    steps = [round(wall_s / (0.005 if v.kind == "quad" else 0.02)) for v in fleet.vehicles]
    kinds = ["quad"] * quads + ["rover"] * rovers
    for kind in ("quad", "rover"):
        mine = [c for c, k in zip(cpu, kinds) if k == kind]
        if mine:
            print(f"    {kind}: CPU mean {statistics.mean(mine):.1f} % of a core, max {max(mine):.1f} %")
    print(f"  {quads} quads + {rovers} rovers at 1×: started in {start_s:.1f} s, total CPU {sum(cpu):.0f} % "
          f"(of 200 %), RSS mean {statistics.mean(rss):.0f} MB; in the {wall_s:.0f} s window {sum(late)} of "
          f"≈ {sum(steps)} steps late, on {sum(1 for x in late if x)} vehicles, at most "
          f"{100 * max(a / b for a, b in zip(late, steps)):.2f} % of one vehicle's steps (under 1 %: its p99 < 2 ms); "
          f"worst p99 over each whole run, "
          f"starts included: {max(p99, default=float('nan')):.2f} ms)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs, fewer sizes")
    args = parser.parse_args()
    wall = 5.0 if args.quick else 20.0
    wake_cost("quad")
    wake_cost("rover")
    for kind in ("rover", "quad"):
        times = first_heartbeat_s(kind, 3 if args.quick else 5)
        print(f"{kind}: first heartbeat after {statistics.median(times):.2f} s (median of {len(times)}, "
              f"max {max(times):.2f} s)")
    for kind in ("rover", "quad"):
        r = run_alone(kind, 1.0, wall)
        print(f"{kind} alone at 1×, {'flying' if kind == 'quad' else 'armed'}: CPU {r['cpu_pct']:.1f} % of a core, "
              f"RSS {r['rss_mb']:.0f} MB, p99 lateness {r.get('p99_ms', float('nan')):.2f} ms")
    max_speedup([25, 50, 75, 100] if args.quick else [25, 50, 75, 100, 150, 200], 3.0 if args.quick else 5.0)
    sizes = [(5, 5), (25, 25)] if args.quick else [(5, 5), (25, 25), (0, 50), (50, 0), (40, 40)]
    print("fleets at 1×:")
    for quads, rovers in sizes:
        many(quads, rovers, wall)


if __name__ == "__main__":
    main()
