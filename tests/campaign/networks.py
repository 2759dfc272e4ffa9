"""Missions beyond one MAVLink network, end to end: ``concord up`` on a ring of N robots
(``tests/missions.py``), headless, in lockstep at ``--speedup max``.

Checked, for each size: the run ends with a summary and no traceback; every agent took
part (broadcast at every sample); nothing any vehicle, the world or the ground station
sent was refused (no stranger, no replay: each network signs on its own link ids); one
traffic log per network; and, reported, the wall time, the mission's real-time factor and
the largest resident set of the run (the ground station's, with its end-of-run criteria).

``python -m tests.campaign networks [--agents 260,1000] [--seconds 6]``.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import tempfile
import time
from pathlib import Path

from mission.wire.networks import network_count
from tests.campaign.results import Results
from tests.missions import ring_mission
from tests.test_up import FREE, concord


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The networks campaign's options."""
    parser.add_argument("--agents", default="260,1000", help="ring sizes, comma-separated (default 260,1000)")
    parser.add_argument("--seconds", type=float, default=6.0, help="each mission's duration, s (default 6)")


def run(args: argparse.Namespace) -> Results:
    """Run the networks campaign; its results table."""
    results = Results(f"networks: rings of {args.agents} robots for {args.seconds:g} s, concord up --speedup max")
    with tempfile.TemporaryDirectory(prefix="concord-networks-") as tmp:
        for n in (int(a) for a in args.agents.split(",")):
            ring(results, n, args.seconds, Path(tmp) / f"ring-{n}")
    return results


def ring(results: Results, n: int, seconds: float, where: Path) -> None:
    """One ring of ``n`` robots, its rows."""
    where.mkdir(parents=True)
    mission = where / "ring.toml"
    mission.write_text(ring_mission(n, first_id=1001, duration_s=seconds))
    t0 = time.monotonic()
    done = subprocess.run(concord("up", str(mission), "--headless", "--speedup", "max", "--runs-dir", str(where),
                                  *FREE), capture_output=True, text=True, timeout=1800)
    wall = time.monotonic() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    try:
        folder = Path(done.stdout.strip().splitlines()[-1])
        summary = json.loads((folder / "summary.json").read_text())
    except (IndexError, OSError, ValueError) as error:
        results.add(f"{n}: a summary", f"none ({error}; exit {done.returncode})", "summary.json", False)
        return
    results.add(f"{n}: no traceback", "Traceback" not in done.stderr, "True", "Traceback" not in done.stderr)
    broadcasts = summary.get("broadcasts", {})
    every = len(broadcasts) == n and set(broadcasts.values()) == {summary.get("samples")}
    results.add(f"{n}: agents that broadcast at every sample", f"{sum(1 for _ in broadcasts)} of {n}", f"{n}", every)
    refused = {"station": summary["refused"]["datagrams"], "world": summary["world"]["datagrams"],
               "vehicles": summary["vehicles"]["datagrams"],
               "bad signatures": summary["link"].get("bad_signature", 0)}
    results.add(f"{n}: refused (station, world, vehicles, bad signatures)", refused, "all 0",
                not any(refused.values()))
    logs = sorted(p.name for p in folder.glob("traffic*.tlog"))
    results.add(f"{n}: traffic logs", len(logs), f"{network_count(n)} (one a network)", len(logs) == network_count(n))
    results.add(f"{n}: wall s, mission real-time factor", f"{wall:.0f}, {summary.get('real_time_factor')}x")
    results.add(f"{n}: largest resident set of a process, MB", f"{peak_mb:.0f}")
