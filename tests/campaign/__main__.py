"""``python -m tests.campaign NAME [options]``: run one campaign, print its table, exit 1 on a failure."""

from __future__ import annotations

import argparse
import importlib
import sys

CAMPAIGNS = {
    "fuzz": "≥ 1,000,000 fuzzed frames at a hovering quad, a rover and the ground station in a mission",
    "examples": "MAVSDK-Python's examples (a copy given as EXAMPLES_DIR), unmodified, "
                "with mavsdk 3.x and mavsdk-grpc 4.0.x",
    "faults": "the six fault injections of issue 11, each with its detection measured",
    "gcs": "the ground station's app at 50, 100 and 200 vehicles: key→redraw, CPU and loss against issue 16's targets",
    "networks": "missions of 260 and 1000 robots end to end, beyond one MAVLink network: every agent in, "
                "nothing refused, a traffic log a network",
    "px4": "PX4's own mavsdk_tests (a copy given as SUITE_DIR) against a fresh concord sitl quad per test",
    "repeat": "every example mission end to end, N times, without a flake",
    "soak": "20 vehicles at 10x for 30 minutes, the memory of every process sampled",
    "station": "the ground station's memory over a long run of a 1000-robot ring (concord up, --speedup max)",
    "sweep": "every example sweep end to end: from the cache the second time, the same on 1 worker as on 2",
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog="python -m tests.campaign", description=__doc__)
    sub = parser.add_subparsers(dest="name", required=True)
    for name, what in CAMPAIGNS.items():
        p = sub.add_parser(name, help=what, description=what)
        if argv[:1] == [name]:  # only the campaign asked for is imported
            importlib.import_module(f"tests.campaign.{name}").add_arguments(p)
    args = parser.parse_args(argv)
    results = importlib.import_module(f"tests.campaign.{args.name}").run(args)
    results.print()
    return 1 if results.failed else 0


if __name__ == "__main__":
    sys.exit(main())
