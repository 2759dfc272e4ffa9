"""Benchmark: how long a fleet takes to start and to stop, and what memory it holds (prints numbers).

    .venv/bin/python tests/bench/bench_launcher.py [--fake] [--exec] [--sizes 1,10,50] [--speedup 1]

Starts fleets of half quadrotors, half robots with :class:`gcs.launcher.Fleet` (real
``concord sitl`` processes forked from the fleet's fork server; with ``--exec`` one
interpreter each, as before the fork server; with ``--fake`` the stand-in of
tests/fake_vehicle.py that only prints its ready line) and prints, for each size, the
wall time from the first spawn to the last ready line, the median and slowest single
vehicle's spawn-to-ready time, the time :meth:`Fleet.stop` takes and, for real vehicles
1 s after the last ready line, the mean memory of a quadrotor's and of a robot's process
(PSS, which splits the pages the fleet shares among it; RSS, which counts them whole,
from /proc/PID/smaps_rollup) and the fork server's PSS. Each vehicle's first start
after an edit also compiles its ``.pyc`` files: the first size is run once unmeasured to
warm them.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from gcs.launcher import Fleet, FleetSpec

FAKE = [sys.executable, str(Path(__file__).resolve().parents[1] / "fake_vehicle.py")]


def memory_mb(pid: int) -> dict[str, float]:
    """A process's PSS and RSS, MB (Linux; NaN when it cannot be read)."""
    out = {"Pss": float("nan"), "Rss": float("nan")}
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            key = line.split(":")[0]
            if key in out:
                out[key] = int(line.split()[1]) / 1024
    except OSError:
        pass
    return out


def run(n: int, command: list[str] | None, speedup: float, fork: bool) -> dict:
    """Start and stop ``n`` vehicles; their times and, for real vehicles, their memory."""
    spec = FleetSpec.from_counts(n // 2 + n % 2, n // 2, speedup=speedup, gcs_port="free", api_ports="free")
    fleet = Fleet(spec, command=command, fork_server=fork and command is None)
    fleet.start()
    ready = [v.ready_at - v.started_at for v in fleet.vehicles]
    memory: dict[str, float] = {}
    if command is None:
        time.sleep(1.0)
        for kind in ("quad", "rover"):
            readings = [memory_mb(v.pid) for v in fleet.vehicles if v.kind == kind]
            for key in ("Pss", "Rss"):
                memory[f"{kind} {key}"] = statistics.fmean(m[key] for m in readings) if readings else float("nan")
        server = fleet.fork_server
        memory["server Pss"] = memory_mb(server.pid)["Pss"] if server is not None else float("nan")
    t0 = time.monotonic()
    fleet.stop()
    return {"start": fleet.start_s, "median": statistics.median(ready), "worst": max(ready),
            "stop": time.monotonic() - t0, **memory}


def main() -> None:
    """Parse the options and print one line per fleet size."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fake", action="store_true", help="use the fake vehicle")
    parser.add_argument("--exec", action="store_true", help="one interpreter per vehicle, no fork server")
    parser.add_argument("--sizes", default="1,10,50", help="comma-separated fleet sizes")
    parser.add_argument("--speedup", type=float, default=1.0)
    args = parser.parse_args()
    command = FAKE if args.fake else None
    fork = not args.exec
    sizes = [int(s) for s in args.sizes.split(",")]
    run(1, command, args.speedup, fork)  # warm the .pyc files
    how = "fake" if args.fake else ("real, forked" if fork else "real, one interpreter each")
    print(f"{how} vehicles at {args.speedup:g}x; memory in MB")
    print("    n   start s   median ready s   slowest ready s   stop s   quad PSS/RSS   robot PSS/RSS   server PSS")
    for n in sizes:
        r = run(n, command, args.speedup, fork)
        line = f"{n:5d} {r['start']:9.2f} {r['median']:16.2f} {r['worst']:17.2f} {r['stop']:8.2f}"
        if command is None:
            line += (f"   {r['quad Pss']:5.1f}/{r['quad Rss']:5.1f}    {r['rover Pss']:5.1f}/{r['rover Rss']:5.1f}"
                     f"    {r['server Pss']:9.1f}")
        print(line, flush=True)


if __name__ == "__main__":
    main()
