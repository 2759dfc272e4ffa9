"""Every example mission end to end, N times: ``concord up EXAMPLE --headless --speedup max``.

A flake is any run that exits non-zero, does not reach consensus, prints a traceback, or
whose summary.json differs from the first run's in anything but how it ran (in lockstep a
run is a function of its mission, so all N must agree to the last bit), or from
``concord mission simulate`` on the same file (which runs the same code in one process).

``python -m tests.campaign repeat [--times 20] [--examples ch3-first-order,...] [--speedup max]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from tests.campaign.results import Results
from tests.test_up import EXAMPLES, FREE, HOW_IT_RAN, concord, simulated

EXAMPLE_NAMES = sorted(p.stem for p in EXAMPLES.glob("*.toml"))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--times", type=int, default=20, help="runs of each example (default 20)")
    parser.add_argument("--examples", default=",".join(EXAMPLE_NAMES),
                        help=f"comma-separated, of: {', '.join(EXAMPLE_NAMES)} (default: all)")
    parser.add_argument("--speedup", default="max", help="concord up's --speedup (default max)")


def run(args: argparse.Namespace) -> Results:
    results = Results(f"repeat: every example {args.times} times, concord up --speedup {args.speedup}")
    with tempfile.TemporaryDirectory(prefix="concord-repeat-") as tmp:
        for name in [n.strip() for n in args.examples.split(",") if n.strip()]:
            mission = EXAMPLES / f"{name}.toml"
            if not mission.exists():
                results.add(f"{name}: example", "missing", "one of mission/examples", False)
                continue
            repeat(results, mission, args.times, args.speedup, Path(tmp) / name)
    return results


def what_happened(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in HOW_IT_RAN}


def repeat(results: Results, mission: Path, times: int, speedup: str, runs_dir: Path) -> None:
    name = mission.stem
    reference = what_happened(simulated(mission))
    walls, failures, summaries = [], [], []
    for i in range(times):
        t0 = time.monotonic()
        done = subprocess.run(concord("up", str(mission), "--headless", "--speedup", speedup,
                                      "--runs-dir", str(runs_dir), *FREE),
                              capture_output=True, text=True, timeout=600)
        walls.append(time.monotonic() - t0)
        try:
            folder = Path(done.stdout.strip().splitlines()[-1])
            summary = json.loads((folder / "summary.json").read_text())
        except (IndexError, OSError, ValueError) as error:
            failures.append(f"run {i + 1}: no summary ({error}; exit {done.returncode})")
            continue
        if done.returncode != 0 or not summary.get("reached") or "Traceback" in done.stderr:
            failures.append(f"run {i + 1}: exit {done.returncode}, reached {summary.get('reached')}")
        summaries.append(what_happened(summary))
    distinct = {json.dumps(s, sort_keys=True) for s in summaries}
    unlike = sorted(k for k in set(summaries[0]) | set(reference) if summaries[0].get(k) != reference.get(k)) \
        if summaries else ["no run"]
    results.add(f"{name}: runs that failed", len(failures), "0", not failures)
    for failure in failures[:3]:
        results.add(f"{name}:   {failure}", "", "", False)
    results.add(f"{name}: distinct summaries", len(distinct), "1", len(distinct) == 1)
    results.add(f"{name}: fields unlike the simulator's", ", ".join(unlike) or "none", "none", not unlike)
    results.add(f"{name}: wall s per run, median (max)",
                f"{statistics.median(walls):.1f} ({max(walls):.1f})" if walls else "-")
