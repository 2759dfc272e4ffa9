"""A synthetic fleet to look at the ground station with: N vehicles' telemetry sent to a GCS.

    .venv/bin/python tests/bench/synthetic_fleet.py [--vehicles 200] [--to 127.0.0.1:14550]
        [--rate-per-vehicle 50] [--seconds 600]

Each vehicle is its own UDP socket sending the telemetry mix of
``bench_gcs_link.telemetry_cycle`` (odd ids quadrotors, even ids rovers), on its own point
of a 0.6 m grid going round a 0.15 m circle every 5 s, its clock (time_boot_ms) running. Beyond 250
vehicles they are on MAVLink networks of 250, network k sending to PORT + k, as ``concord fleet up``
splits a fleet. Start the ground station first, e.g. ``concord gcs`` (``--networks 4`` for 1000
vehicles) in a tmux window of the size to look at, then this; it stops
after ``--seconds`` (or Ctrl-C). The senders do not answer commands: they are for looking
at the app at fleet scale, not for flying.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_gcs_link import sender  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    """Run the senders until they are done; print what they sent."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=200)
    parser.add_argument("--to", default="127.0.0.1:14550", metavar="HOST:PORT", help="the ground station's UDP port")
    parser.add_argument("--rate-per-vehicle", type=float, default=50.0, metavar="FRAMES_PER_S")
    parser.add_argument("--seconds", type=float, default=600.0)
    args = parser.parse_args(argv)
    host, _, port = args.to.rpartition(":")
    if not host.startswith("127.") or not port.isdigit() or args.vehicles < 1:
        parser.error("--to is a loopback HOST:PORT and --vehicles at least 1")
    ours, theirs = mp.Pipe()
    proc = mp.Process(target=sender, args=((host, int(port)), args.vehicles, args.rate_per_vehicle * args.vehicles,
                                           args.seconds, False, theirs, True), daemon=True)
    proc.start()
    ours.recv()
    ours.send("go")
    print(f"{args.vehicles} synthetic vehicles sending to {host}:{port} for {args.seconds:g} s", flush=True)
    try:
        sent, errors, wall = ours.recv()
    except KeyboardInterrupt:
        proc.terminate()
        return 130
    print(f"sent {sum(sent)} frames in {wall:.1f} s, {errors} send errors")
    proc.join()
    return 0


if __name__ == "__main__":
    sys.exit(main())
