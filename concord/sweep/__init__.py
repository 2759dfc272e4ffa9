"""``concord sweep``: a mission over a grid of values, random draws and seeds, run on Dask,
mapping where the thesis's protocols converge against where its theorems guarantee it.

The sweep file is :mod:`mission.files.sweepfile`'s. ``concord sweep SWEEP.toml [--out DIR]
[--workers N | --scheduler ADDRESS] [--json]`` runs it (:mod:`concord.sweep.run`) and
writes results.csv, summary.json, sweep.png and summary.md into DIR. Exit status: 0 when
every run ran (invalid runs included, whatever converged), 1 if any run errored, 2 for a
bad sweep file, bad flags or no cluster to run on, 130 when interrupted (Ctrl-C), after
writing the outputs for what is done.

This module only parses the command line; what runs a sweep is imported when one runs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mission.command_line import emit, json_text

DEFAULT_DIR = "sweeps"  #: --out defaults to ``sweeps/<the sweep file's name>``
EXIT_INTERRUPTED = 130  #: 128 + SIGINT, as a shell reports a command stopped by Ctrl-C
VEHICLE_SECOND_S = 0.04  #: wall seconds one core takes per vehicle-second simulated with the vehicles in the loop
MADE_PROGRESS = 10_000  #: a sweep of this many runs or more shows its progress making them
TIMED_S = 60.0  #: the simulated seconds of a sweep's mission timed on ideal agents for its plan line


def _workers(text: str) -> int:
    """A positive number of workers, for --workers."""
    from concord.args import counting_number  # (concord.args brings the launcher: only when parsing)

    value = counting_number(text)
    if value is None:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def add_sweep_parser(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``concord sweep`` to the ``concord`` subcommands."""
    sweep = commands.add_parser(
        "sweep",
        help="run a mission over a grid of values or random draws on Dask, against the theorems' bounds",
        description="Run every point of SWEEP.toml (a mission and the values to run it with) on Dask "
        "and write results.csv, summary.json, sweep.png and summary.md into DIR. Each run's outcome is "
        "cached in DIR/cache, so a sweep run again runs only what is missing. Exit 0 when every run ran, "
        "1 if any errored, 2 for a bad sweep file or flags, 130 on Ctrl-C (after writing what is done).",
    )
    sweep.add_argument("file", metavar="SWEEP.toml", help="sweep file (TOML)")
    sweep.add_argument("--out", metavar="DIR", help=f"folder for the results and the cache "
                       f"(default {DEFAULT_DIR}/<name of SWEEP.toml>)")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_workers, metavar="N",
                       help="worker processes of the embedded Dask cluster (default: one per core)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on the Dask cluster whose scheduler is at ADDRESS (tcp://HOST:PORT) instead")
    sweep.add_argument("--json", action="store_true", help="print summary.json")
    sweep.add_argument("--dashboard", action="store_true",
                       help="serve the embedded cluster's Dask dashboard on 127.0.0.1:8787 (needs bokeh); "
                       "by default there is none")
    sweep.set_defaults(run=sweep_command)
    return sweep


def _fail(message: str) -> int:
    emit(f"concord: {message}", sys.stderr)
    return 2


def plan_line(sweep, workers: int | None, scheduler: str | None) -> str:
    """What a sweep will do, said before it does any of it: how many runs, of what, and
    about how long (from the first :data:`TIMED_S` of its mission on ideal agents, timed
    now and scaled to its duration, or for the vehicles a rule of thumb:
    :data:`VEHICLE_SECOND_S` of wall time per vehicle-second simulated on one core)."""
    import os
    import time
    from dataclasses import replace

    from mission.maths.ideal import Diverged, simulate_ideal

    base = sweep.base
    if sweep.model == "ideal":
        start = time.perf_counter()
        try:
            simulate_ideal(replace(base, duration_s=min(base.duration_s, TIMED_S)))
        except Diverged:
            pass
        each = (time.perf_counter() - start) * base.duration_s / min(base.duration_s, TIMED_S)
    else:
        each = VEHICLE_SECOND_S * base.duration_s * len(base.agents)
    cores = workers or (None if scheduler else os.cpu_count() or 1)
    sizes = [len(a.values) for a in sweep.axes] + [n for n in (sweep.count, sweep.repeat) if n > 1]
    shape = " × ".join(str(n) for n in sizes)
    where = f"on {cores} worker{'s' if cores != 1 else ''}" if cores else f"on the cluster at {scheduler}"
    total = each * sweep.size / (cores or 1)
    return (f"concord sweep: {sweep.size:,} runs ({shape}) of {base.name} on the {sweep.model} model {where}, "
            f"about {_duration(total)} if none is cached (a run about {each:.3g} s); making and checking them first")


def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def sweep_command(args: argparse.Namespace) -> int:
    """Run ``concord sweep``; the exit status (Ctrl-C at any moment: 130, after writing the
    outputs of what is done)."""
    from mission.files.missionfile import MissionError
    from mission.files.sweepfile import load_sweep

    try:
        sweep = load_sweep(args.file)
    except MissionError as error:
        return _fail(f"invalid sweep: {error}")
    out = Path(args.out) if args.out else Path(DEFAULT_DIR) / Path(args.file).stem
    emit(plan_line(sweep, args.workers, args.scheduler), sys.stderr)

    from concord.sweep.progress import Progress

    made = Progress(sweep.size, what="made") if sweep.size >= MADE_PROGRESS else None
    done = [0]

    def count(n: int) -> None:
        done[0] = n
        if made is not None:
            made.advance(n - made.done)

    try:
        runs = sweep.runs(count)
    except KeyboardInterrupt:
        runs = None
    if made is not None:
        made.close()
    if runs is None:
        emit(f"concord: interrupted while making the runs ({done[0]} of {sweep.size} made): nothing ran", sys.stderr)
        return EXIT_INTERRUPTED

    from concord.sweep.results import boundary_lines
    from concord.sweep.run import CSV_NAME, FIGURE_NAME, MARKDOWN_NAME, SUMMARY_NAME, run_sweep, write_outputs
    from gcs.launcher.remote import ClusterError

    try:
        out.mkdir(parents=True, exist_ok=True)
        result = run_sweep(sweep, runs, out, workers=args.workers, scheduler=args.scheduler, dashboard=args.dashboard)
        summary = write_outputs(sweep, runs, result, out)
    except ClusterError as error:
        return _fail(str(error))
    except OSError as error:
        return _fail(f"cannot write {out}: {error}")
    counts = summary["counts"]
    if args.json:
        emit(json_text(summary))
    else:
        share = summary["share_converged"]
        percent = {k: "–" if v is None else f"{100 * v:.0f} %" for k, v in share.items()}
        emit(f"{sweep.base.name} ({sweep.base.protocol}), {sweep.model} model: {counts['runs']} runs "
             f"({counts['ran']} run now, {counts['cached']} cached, {counts['invalid']} invalid, "
             f"{counts['errors']} errors, {counts['not_run']} not run)")
        emit(f"converged: {counts['converged']}; where the conditions hold {percent['conditions_hold']} "
             f"of {counts['conditions_hold']} runs, where they do not {percent['conditions_fail']}")
        for line in boundary_lines(summary):
            emit(line)
        for name in (CSV_NAME, SUMMARY_NAME, FIGURE_NAME, MARKDOWN_NAME):
            if (out / name).exists():
                emit(out / name)
    if result.interrupted:
        done = counts["runs"] - counts["not_run"]
        emit(f"concord: interrupted: {done} of {counts['runs']} runs done, written to {out}", sys.stderr)
        return EXIT_INTERRUPTED
    return 1 if counts["errors"] else 0
