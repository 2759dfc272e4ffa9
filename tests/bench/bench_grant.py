"""Benchmark: one vehicle's own compute, grant by grant with no sockets (prints numbers).

    .venv/bin/python -m tests.bench.bench_grant [--seconds 10] [--flying] [--profile]

A quadrotor and a robot, each a :class:`sitl.process.SitlInstance` on in-memory links
(:class:`sitl.link.MemoryLink`, both MAVLink links streaming), on the ground and
disarmed (``--flying``: the quadrotor armed and hovering at its take-off altitude), run
through :meth:`SitlInstance.run_grant` in 100 ms grants: the simulated seconds per wall second
of the vehicle code alone. Set beside ``bench_lockstep``'s lone quad
(the same vehicle as a process in a world) it splits the vehicle's cost from the
transport's. ``--profile`` prints the quadrotor's top functions by own time.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

from pymavlink.dialects.v20 import common as mav

from mission.dialect.world import EVERY_DATAGRAM, Grant
from mission.wire.vehicle_args import VehicleArgs
from sitl.autopilot_types import Command
from sitl.link import MemoryLink
from sitl.process import SitlInstance

GRANT_US = 100_000


def vehicle(kind: str) -> SitlInstance:
    args = VehicleArgs.from_argv([kind, "--world", "udpout:127.0.0.1:4560"])
    links = [MemoryLink("GCS", lambda data: None), MemoryLink("API", lambda data: None)]
    v = SitlInstance(args, links=(links, MemoryLink("world", lambda data: None)), world_key=bytes(32))
    v.face.warm_up()
    v.start_lockstep()
    return v


def run(v: SitlInstance, seconds: float) -> None:
    t = v.clock.now_us
    for _ in range(round(seconds * 1e6 / GRANT_US)):
        v.run_grant(Grant(v.sysid, t, t + GRANT_US, expect=EVERY_DATAGRAM), [])
        t += GRANT_US


def take_off(v: SitlInstance) -> None:
    """Arm, take off and hover (3 s of simulated time)."""
    t = v.clock.now_s
    v.autopilot.arm(t)
    nan = float("nan")
    v.autopilot.command(t, Command(mav.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, nan, nan, nan, nan)))
    run(v, 3.0)
    assert v.autopilot.flying, "the quadrotor did not take off"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per vehicle")
    parser.add_argument("--flying", action="store_true", help="the quadrotor armed and hovering")
    parser.add_argument("--profile", action="store_true", help="profile the quadrotor too")
    args = parser.parse_args()
    for kind in ("quad", "rover"):
        v = vehicle(kind)
        if kind == "quad" and args.flying:
            take_off(v)
        run(v, 1.0)  # warm
        start = time.perf_counter()
        run(v, args.seconds)
        wall = time.perf_counter() - start
        print(f"{kind:5}  {args.seconds / wall:7.1f}x real time  ({wall / args.seconds * 1000:.1f} ms of wall "
              "time per simulated second)")
        if kind == "quad" and args.profile:
            profile = cProfile.Profile()
            profile.runcall(run, v, min(args.seconds, 5.0))
            pstats.Stats(profile).sort_stats("tottime").print_stats(20)


if __name__ == "__main__":
    main()
