"""Benchmark: the real-time factor of a fleet in a world's lockstep (prints numbers).

    .venv/bin/python tests/bench/bench_lockstep.py [--sizes 4,20,50,100,200] [--seconds 10]

For each size, half quadrotors (the odd one too; on the ground, disarmed) and half robots,
it starts the fleet twice with :class:`gcs.launcher.Fleet` and listens on its GCS port:

- in lockstep with a world at ``--speedup max``: the simulated seconds the vehicles'
  ATTITUDE stamps (time_boot_ms) advance per wall second over ``--seconds`` (the
  real-time factor), the world's CPU share and the vehicles' CPU shares;
- free-running at the speedup the lockstep reached (at least 1): the share of its
  vehicles' steps that started late (SYS_STATUS errors_count1 over the window) and the
  rate at which their stamps advanced.

Compare the two lines of one size with each other (the same machine, the same minute);
absolute numbers move with what else the machine does.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import time

from gcs.launcher import Fleet, FleetSpec
from gcs.link import GcsLink


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far (Linux /proc)."""
    try:
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure(fleet: Fleet, seconds: float) -> dict:
    """Listen on the fleet's GCS port for ``seconds``: the simulated rate, late steps, CPU."""
    port = fleet.vehicles[0].gcs_port
    link = GcsLink(f"udpin:127.0.0.1:{port}")
    pids = [v.pid for v in fleet.vehicles] + ([fleet.world.pid] if fleet.world else [])
    first: dict[int, tuple[float, float]] = {}
    last: dict[int, tuple[float, float]] = {}
    late: dict[int, list[int]] = {}
    steps_per_s = {v.sysid: (200 if v.kind == "quad" else 50) for v in fleet.vehicles}
    cpu0 = {pid: _cpu_s(pid) for pid in pids}
    start = time.monotonic()
    end = start + seconds
    while (now := time.monotonic()) < end:
        select.select([link.fileno()], [], [], 0.02)
        for sysid, msg in link.poll(now):
            kind = msg.get_type()
            if kind == "ATTITUDE":
                stamp = (now, msg.time_boot_ms / 1000.0)
                first.setdefault(sysid, stamp)
                last[sysid] = stamp
            elif kind == "SYS_STATUS":
                late.setdefault(sysid, []).append(msg.errors_count1)
    wall = time.monotonic() - start
    cpu = {pid: (_cpu_s(pid) - cpu0[pid]) / wall for pid in pids}
    link.close()
    rates = [(last[i][1] - first[i][1]) / (last[i][0] - first[i][0]) for i in first if last[i][0] > first[i][0]]
    sim_s = sum(last[i][1] - first[i][1] for i in first)
    late_steps = sum(max(c) - min(c) for c in late.values() if c)
    steps = sum(steps_per_s[i] * (last[i][1] - first[i][1]) for i in first)
    world_cpu = cpu.pop(fleet.world.pid) if fleet.world else math.nan
    return {"rtf": min(rates) if rates else math.nan, "heard": len(first), "late_pct": 100 * late_steps / max(1, steps),
            "world_cpu_pct": 100 * world_cpu, "vehicles_cpu_pct": 100 * sum(cpu.values()), "sim_s": sim_s}


def run(n: int, seconds: float) -> None:
    """One size: lockstep at max, then free-running at the pace lockstep reached."""
    spec = FleetSpec.from_counts(n - n // 2, n // 2, gcs_port="free", api_ports="free")
    with Fleet(spec.in_lockstep(speedup=None, port="free"), ready_timeout_s=max(120.0, 2.0 * n)) as fleet:
        ready_s = fleet.start_s
        lock = measure(fleet, seconds)
    pace = max(1.0, math.floor(lock["rtf"] * 10) / 10) if math.isfinite(lock["rtf"]) else 1.0
    free_spec = FleetSpec.from_counts(n - n // 2, n // 2, speedup=pace, gcs_port="free",
                                      api_ports="free")
    with Fleet(free_spec, ready_timeout_s=max(120.0, 2.0 * n)) as fleet:
        free = measure(fleet, seconds)
    print(f"{n:5d}  lockstep max: {lock['rtf']:6.2f}x ({lock['heard']} heard, ready in {ready_s:5.1f} s), "
          f"world {lock['world_cpu_pct']:5.1f} %, vehicles {lock['vehicles_cpu_pct']:6.1f} % | "
          f"free-running at {pace:g}x: {free['rtf']:6.2f}x slowest, {free['late_pct']:5.1f} % of steps late, "
          f"vehicles {free['vehicles_cpu_pct']:6.1f} %", flush=True)


def main() -> None:
    """Parse the options and print one line per fleet size."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="4,20,50,100,200", help="comma-separated fleet sizes (half quads)")
    parser.add_argument("--seconds", type=float, default=10.0, help="wall seconds measured per fleet")
    args = parser.parse_args()
    print("    n  (real-time factor: simulated s per wall s of the slowest vehicle heard)")
    for n in (int(s) for s in args.sizes.split(",")):
        run(n, args.seconds)


if __name__ == "__main__":
    main()
