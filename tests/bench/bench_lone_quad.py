"""Benchmark: a lone hovering quadrotor in a world at ``--speedup max`` (prints numbers).

    .venv/bin/python -m tests.bench.bench_lone_quad [--seconds 10] [--rounds 2]

A ``concord world --speedup max`` and one ``concord sitl quad --world ...`` on free
loopback ports. A pymavlink client arms it and takes off, then closes (so that no
client's parsing of 60x telemetry shares the two cores); the world's own progress lines
give the real-time factor over the rest of ``--seconds``. Each round runs the world's
default grants, then ``--max-step-ms 100`` (a grant of 100 ms, one round trip per tenth
of a simulated second, as before grants grew for small fleets): compare the two lines of
one round, not absolute numbers. ``tests.bench.bench_grant --flying`` gives the same
vehicle's code alone, without sockets.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import time

from pymavlink import mavutil

from gcs.launcher import free_udp_ports

RTF = re.compile(r"t = ([0-9.]+) s, real-time factor ([0-9.]+)")


def lone_quad(seconds: float, world_args: list[str]) -> list[float]:
    """The world's real-time factors, one per progress line after the take-off."""
    world_port, gcs_port, api_port = free_udp_ports(3)
    concord = [sys.executable, "-m", "concord"]
    world = subprocess.Popen([*concord, "world", "--speedup", "max", "--listen", f"udpin:127.0.0.1:{world_port}",
                              "--progress", "1", *world_args], stdout=subprocess.PIPE, text=True)
    ready = world.stdout.readline()  # it names the key file it made: the quadrotor joins with it
    key_file = ready.split(", key ")[1].split(", ")[0]
    quad = subprocess.Popen([*concord, "sitl", "quad", "--instance", "7", "--world", f"udpout:127.0.0.1:{world_port}",
                             "--world-key", key_file, "--gcs-url", f"udpout:127.0.0.1:{gcs_port}",
                             "--api-url", f"udpout:127.0.0.1:{api_port}",
                             "--param", "COM_DISARM_PRFLT=0"], stdout=subprocess.DEVNULL)
    try:
        client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}")
        heartbeat = client.wait_heartbeat(timeout=60)
        target = heartbeat.get_srcSystem()
        nan = float("nan")
        client.mav.command_long_send(target, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        client.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
        client.mav.command_long_send(target, 1, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, nan, nan, nan, nan)
        ack = client.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
        client.close()
        if ack is None or ack.result != 0:
            raise SystemExit(f"the take-off was not accepted: {ack}")
        time.sleep(seconds)
    finally:
        quad.terminate()
        world.terminate()
        quad.wait()
        out, _ = world.communicate()
    return [float(m.group(2)) for m in RTF.finditer(out)][2:]  # after the take-off has settled


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="wall seconds measured per run")
    parser.add_argument("--rounds", type=int, default=2, help="runs of each setting, alternating")
    args = parser.parse_args()
    for _ in range(args.rounds):
        for label, world_args in (("default grants", []), ("100 ms grants", ["--max-step-ms", "100"])):
            rtf = lone_quad(args.seconds, world_args)
            print(f"{label:15}  {statistics.median(rtf):6.1f}x real time (median of {len(rtf)} seconds, "
                  f"{min(rtf):.1f} to {max(rtf):.1f})", flush=True)


if __name__ == "__main__":
    main()
