"""The ground station's memory over a long run of a large fleet: ``concord up`` on a ring of N
robots (``tests/missions.py``), headless, in lockstep at ``--speedup max``, for ``--minutes``
wall minutes, then stopped as Ctrl-C stops it.

    python -m tests.campaign station [--agents 1000] [--minutes 12] [--sample-s 20] [--history-len ROWS]

Every ``--sample-s`` wall seconds it reads the resident set of the ``concord up`` process (the
ground station: coordinator, fleet model, recorder, run.mcap; the vehicles and the world are
its children and not counted) and the size of the run folder. Checked: the resident set of
the last quarter of the samples against that of the third quarter grows by at most 5 %,
the run ends with a summary when interrupted, and nothing was refused. The vehicles'
histories, which grow until they hold their rows (``--history-len``), are kept short by
default, so that they are full long before the third quarter.
Reported: the resident set at each quarter, the mission time reached, and run.mcap's size.
"""

from __future__ import annotations

import argparse
import json
import signal
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from tests.campaign.results import Results
from tests.missions import ring_mission
from tests.test_up import FREE, concord

MAX_GROWTH = 0.05  #: the last quarter's median resident set against the third quarter's
HISTORY_ROWS = 60  #: rows of history a vehicle keeps in the campaign, unless told


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The station campaign's options."""
    parser.add_argument("--agents", type=int, default=1000, help="robots in the ring (default 1000)")
    parser.add_argument("--minutes", type=float, default=12.0, help="wall minutes before Ctrl-C (default 12)")
    parser.add_argument("--sample-s", type=float, default=20.0, help="wall seconds between samples (default 20)")
    parser.add_argument("--history-len", type=int, default=HISTORY_ROWS,
                        help=f"concord up's --history-len: rows each vehicle's history keeps (default {HISTORY_ROWS}: "
                        "full within a simulated minute, so that what grows besides the histories shows in a short "
                        "run; 0: concord up's own, which at 1000 vehicles fills in about ten simulated minutes)")


def _interruptible() -> None:
    """In the child before it runs: Ctrl-C stops it even if this campaign was started in the
    background of a shell, which ignores SIGINT for it (and a ground station keeps a signal
    ignored that it was given ignored, as under nohup)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def rss_mb(pid: int) -> float | None:
    """VmRSS of a process, MB (None once it has gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def run(args: argparse.Namespace, max_growth: float = MAX_GROWTH) -> Results:
    """Run the station campaign (the growth allowed: ``max_growth``); its results table."""
    n = args.agents
    results = Results(f"station: a ring of {n} robots, concord up --speedup max, {args.minutes:g} wall minutes")
    with tempfile.TemporaryDirectory(prefix="concord-station-") as tmp:
        where = Path(tmp)
        mission = where / "ring.toml"
        mission.write_text(ring_mission(n, first_id=1001 if n > 250 else 1, duration_s=3600.0))
        history = ("--history-len", str(args.history_len)) if args.history_len else ()
        # to files, not pipes: a pipe nobody reads fills, and the station would stop on a write
        out_path, err_path = where / "stdout.txt", where / "stderr.txt"
        with out_path.open("w") as out_file, err_path.open("w") as err_file:
            up = subprocess.Popen(concord("up", str(mission), "--headless", "--speedup", "max", "--runs-dir",
                                          str(where), *FREE, *history), stdout=out_file, stderr=err_file, text=True,
                                  preexec_fn=_interruptible)
        samples: list[float] = []
        end = time.monotonic() + 60.0 * args.minutes
        while time.monotonic() < end and up.poll() is None:
            time.sleep(args.sample_s)
            mb = rss_mb(up.pid)
            if mb is not None:
                samples.append(mb)
        up.send_signal(signal.SIGINT)
        up.wait(timeout=600)
        out, err = out_path.read_text(), err_path.read_text()
        quarters = [samples[k * len(samples) // 4:(k + 1) * len(samples) // 4] for k in range(4)]
        if len(samples) < 8:
            last = (err.strip().splitlines() or ["(nothing on stderr)"])[-1]
            results.add("samples", f"{len(samples)} (exit {up.returncode}: {last})", "≥ 8", False)
            return results
        medians = [statistics.median(q) for q in quarters]
        results.add("resident set by quarter of the run, MB", ", ".join(f"{m:.0f}" for m in medians))
        growth = medians[3] / medians[2] - 1.0
        results.add("growth, last quarter against the third", f"{100 * growth:+.1f} %", f"≤ {100 * max_growth:g} %",
                    growth <= max_growth)
        results.add("no traceback", "Traceback" not in err, "True", "Traceback" not in err)
        try:
            folder = Path(out.strip().splitlines()[-1])
            summary = json.loads((folder / "summary.json").read_text())
        except (IndexError, OSError, ValueError) as error:
            results.add("a summary", f"none ({error}; exit {up.returncode})", "summary.json", False)
            return results
        t_end = summary.get("t_end") or 0.0
        results.add("mission time reached, s; real-time factor", f"{t_end:.1f}, {summary.get('real_time_factor')}x",
                    "> 0 s (the mission ran)", t_end > 0.0)
        refused = summary["refused"]["datagrams"] + summary["world"]["datagrams"] + summary["vehicles"]["datagrams"]
        results.add("datagrams refused (station, world, vehicles)", refused, "0", refused == 0)
        mcap = folder / "run.mcap"
        results.add("run.mcap, MB", f"{mcap.stat().st_size / 1e6:.1f}" if mcap.exists() else "none")
    return results
