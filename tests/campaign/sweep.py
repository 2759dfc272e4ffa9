"""Every example sweep end to end, as a user runs it: ``concord sweep EXAMPLE``, then again.

First a two-run sweep with the vehicles in the loop, its rows checked against the
vehicles run in one process. Per example: the sweep exits 0 with every run run and none errored, writes its figure,
runs nothing the second time (all from the cache), and gives the same results.csv on
one worker as on two; its boundary lines are reported. Beside them, issue 15's findings
from hand-written sweeps, checked: Ch. 4 at h = 4 s converges up to σ ≈ 20 and
diverges by σ ≈ 25, far past (4.11)'s σ < 2.48; Ch. 3's first order converges up to
2.5× and past Lemma 3.1's bound but not to 3.5×.

``python -m tests.campaign sweep [--examples ch4-sigma-h,...] [--workers 2] [--no-vehicles]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mission.files.missionfile import examples_dir
from tests.campaign.results import Results

SWEEPS = examples_dir() / "sweeps"
EXAMPLE_NAMES = sorted(p.stem for p in SWEEPS.glob("*.toml"))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--examples", default=",".join(EXAMPLE_NAMES),
                        help=f"comma-separated, of: {', '.join(EXAMPLE_NAMES)} (default: all)")
    parser.add_argument("--workers", type=int, default=2, help="workers of the first run (default 2)")
    parser.add_argument("--vehicles", action=argparse.BooleanOptionalAction, default=True,
                        help="also a two-run sweep with the vehicles in the loop (default: yes)")


def sweep(path: Path, out: Path, *flags: str) -> tuple[subprocess.CompletedProcess, dict | None, float]:
    """``concord sweep path --out out --json flags``: the process, its summary and its wall time."""
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "concord", "sweep", str(path), "--out", str(out), "--json", *flags],
                          capture_output=True, text=True, timeout=1800)
    try:
        summary = json.loads(done.stdout)
    except ValueError:
        summary = None
    return done, summary, time.monotonic() - start


def short(value: float | None) -> str:
    return "–" if value is None else f"{value:.4g}"


def findings(results: Results, name: str, boundary: dict) -> None:
    """Issue 15's findings for the examples that repeat its sweeps."""
    lines = boundary["lines"]
    if name == "ch4-sigma-h":
        at_4 = next(line for line in lines if line["event.h_s"] == 4.0)
        results.add("ch4-sigma-h: (4.11) bound at h = 4 s", f"σ < {at_4['theorem_bound']:.3f}", "2.47–2.48",
                    2.47 <= at_4["theorem_bound"] <= 2.48)
        results.add("ch4-sigma-h: converged through at h = 4 s", f"σ = {at_4['converged_through']:.3g}", "≥ 15",
                    (at_4["converged_through"] or 0) >= 15)
        results.add("ch4-sigma-h: first failure at h = 4 s", f"σ = {short(at_4['diverged_from'])}", "≤ 32",
                    at_4["diverged_from"] is not None and at_4["diverged_from"] <= 32)
    if name == "ch3-beta-scale":
        ratio = lines[0]["ratio"]
        results.add("ch3-beta-scale: converged through, × Lemma 3.1's bound", f"{ratio:.2f}", "2.5 to 3.5",
                    ratio is not None and 2.5 <= ratio < 3.5)


def vehicles(results: Results, folder: Path, workers: int) -> None:
    """A two-run sweep of Ch. 3's first order with the vehicles in the loop: each row is what
    ``concord mission simulate`` (the vehicles in one process) gives on its mission."""
    from concord.simulate import simulate_vehicles
    from concord.sweep.compute import outcome
    from mission.files.sweepfile import load_sweep
    from mission.maths.conditions import check_mission

    path = folder / "vehicles.toml"
    path.write_text('mission = "ch3-first-order"\nmodel = "vehicles"\n[axes]\n"sampling.beta" = [0.1, 0.6]\n')
    done, summary, wall = sweep(path, folder / "vehicles", "--workers", str(workers))
    results.add("vehicles: exit status", done.returncode, "0", done.returncode == 0 and summary is not None)
    if summary is None:
        return
    rows = (folder / "vehicles" / "results.csv").read_text().splitlines()[1:]
    same = True
    for run, row in zip(load_sweep(path).runs(), rows):
        expected = outcome(simulate_vehicles(run.mission).summary(), check_mission(run.mission))
        same &= row.split(",")[2:5] == [str(expected["reached"]).lower(), str(expected["time_to_consensus_s"]),
                                        str(expected["max_pairwise_distance_m"])]
    results.add("vehicles: rows the same as simulate_vehicles in one process", same, "True", same and len(rows) == 2)
    results.add(f"vehicles: wall s, {workers} workers", f"{wall:.1f}")


def run(args: argparse.Namespace) -> Results:
    results = Results(f"sweep: the example sweeps end to end, {args.workers} workers then 1")
    with tempfile.TemporaryDirectory(prefix="concord-sweep-") as tmp:
        if args.vehicles:
            vehicles(results, Path(tmp), args.workers)
        for name in [n.strip() for n in args.examples.split(",") if n.strip()]:
            path = SWEEPS / f"{name}.toml"
            if not path.exists():
                results.add(f"{name}: example", "missing", "one of mission/examples/sweeps", False)
                continue
            out = Path(tmp) / name
            done, summary, wall = sweep(path, out, "--workers", str(args.workers))
            ok = done.returncode == 0 and summary is not None and "Traceback" not in done.stderr
            results.add(f"{name}: exit status", done.returncode, "0", ok)
            if not ok:
                results.add(f"{name}:   stderr", done.stderr.strip().splitlines()[-1:] or "", "", False)
                continue
            counts = summary["counts"]
            results.add(f"{name}: runs run, of all", f"{counts['ran']} of {counts['runs']}", "all",
                        counts["ran"] == counts["runs"] - counts["invalid"])
            results.add(f"{name}: errors", counts["errors"], "0", counts["errors"] == 0)
            figure = out / "sweep.png"
            results.add(f"{name}: sweep.png bytes", figure.stat().st_size if figure.exists() else 0, "> 20000",
                        figure.exists() and figure.stat().st_size > 20000)
            results.add(f"{name}: wall s, {args.workers} workers", f"{wall:.1f}")
            share = summary["share_converged"]
            results.add(f"{name}: share converged where the conditions hold / not",
                        " / ".join("–" if v is None else f"{v:.2f}" for v in share.values()))
            for line in summary["boundary"]["lines"] if summary["boundary"] else []:
                along = summary["boundary"]["along"]
                at = f" at {along} = {line[along]:g}" if along else ""
                results.add(f"{name}:   conditions to / converged through{at}",
                            " / ".join(short(line[k]) for k in ("theorem_max", "converged_through"))
                            + f" (ratio {short(line['ratio'])})")
            if summary["boundary"]:
                findings(results, name, summary["boundary"])
            again, summary_again, wall = sweep(path, out)
            results.add(f"{name}: runs run again from the cache", summary_again["counts"]["ran"] if summary_again
                        else again.returncode, "0", summary_again is not None and summary_again["counts"]["ran"] == 0)
            one, _, wall = sweep(path, Path(tmp) / f"{name}-1", "--workers", "1")
            same = one.returncode == 0 and (Path(tmp) / f"{name}-1" / "results.csv").read_text() == (
                out / "results.csv").read_text()
            results.add(f"{name}: results.csv on 1 worker the same as on {args.workers}", same, "True", same)
            results.add(f"{name}: wall s, 1 worker", f"{wall:.1f}")
    return results
