"""``concord``: one command, a subcommand per job.

This is the top floor: it may wire ``mission``, ``sitl`` and ``gcs`` together, and it
owns the terminal and the files a command writes.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mission import protocols
from mission.command_line import OneLineParser, emit, json_ready, json_text
from mission.files.missionfile import Mission, MissionError, load_mission
from mission.vocabulary import Kind

if TYPE_CHECKING:
    from mission.files.summary import RunSummary
    from mission.maths.ideal import IdealRun

# The mission commands import the consensus analysis (scipy) in their handlers, so that
# `concord sitl`, which every vehicle process runs, starts without it.


def _load(path: str) -> Mission | None:
    try:
        return load_mission(path)
    except MissionError as error:
        emit(f"concord: invalid mission: {error}", sys.stderr)
        return None


def _mission_check(args: argparse.Namespace) -> int:
    mission = _load(args.file)
    if mission is None:
        return 2
    from mission.maths.conditions import check_mission

    conditions = check_mission(mission)
    emit(f"{mission.name} ({mission.protocol}, {len(mission.agents)} agents)")
    for condition in conditions:
        emit(condition.line())
    return 0 if all(c.holds for c in conditions) else 1


def protocol_listing(cls: type[protocols.Protocol], origin: str) -> dict[str, Any]:  # Any: JSON's values
    """One protocol as ``concord mission protocols --json`` lists it."""
    import dataclasses

    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    parameters = []
    for name, p in cls.parameters().items():
        default = defaults[name]
        parameters.append({
            "name": name, "symbol": p.symbol, "kind": p.kind, "unit": p.unit, "range": p.bound.text(),
            "required": default is dataclasses.MISSING, "auto": p.auto, "doc": p.doc,
            "default": None if default is dataclasses.MISSING else default})
    doc = (cls.__doc__ or "").strip().splitlines()
    return {"name": cls.name, "title": doc[0] if doc else "", "origin": origin,
            "family": "synchronous" if cls.synchronous else "asynchronous", "table": cls.table,
            "parameters": parameters}


def _mission_protocols(args: argparse.Namespace) -> int:

    listings: list[dict[str, Any]] = []  # Any: JSON's values
    for entry in protocols.catalogue():
        if entry.cls is None:
            listings.append({"name": entry.name, "problem": entry.problem})
        else:
            assert entry.source is not None  # a protocol that loads has one
            listings.append(protocol_listing(entry.cls, entry.source.origin))
    if args.json:
        emit(json_text(listings))
        return 0
    for item in listings:
        if "problem" in item:
            emit(f"{item['name']}: does not load: {item['problem']}")
            continue
        emit(f"{item['name']} ({item['family']}, {item['origin']}): {item['title']}")
        if item["table"]:
            emit(f"  [{item['table']}]")
        for p in item["parameters"]:
            need = "required" if p["required"] else ("auto by default" if p["auto"] else f"default {p['default']!r}")
            kind = {"integers": "integers", "per_agent": "one entry per agent"}.get(p["kind"], p["kind"])
            symbol = f" ({p['symbol']})" if p["symbol"] else ""
            emit(f"    {p['name']}{symbol}: {p['doc']}; {kind} in {p['range']}, {need}")
    emit("A mission file may also name a class: protocol = \"package.module:Name\" or \"./file.py:Name\" "
         "(docs/protocols.md).")
    return 0


def _write_series(run: IdealRun, out: Path, summary: RunSummary) -> None:
    """Time series as CSV, plus the summary, into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    ids = run.mission.ids
    with open(out / "positions.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s"] + [f"{axis}_{i}_m" for i in ids for axis in ("x", "y")])
        for t, p in zip(run.times, run.positions):
            w.writerow([f"{t:.6f}"] + [f"{v:.6f}" for v in p.reshape(-1)])
    if getattr(run, "wheel_speeds", None) is not None:
        _write_vehicle_series(run, out / "vehicles.csv")
    for name, rows in (("samples.csv", [_flat_sample(s) for s in run.samples]), ("events.csv", run.events)):
        if rows:
            keys = list(dict.fromkeys(k for row in rows for k in row))
            with open(out / name, "w", newline="") as f:
                table = csv.DictWriter(f, fieldnames=keys)
                table.writeheader()
                table.writerows(rows)
    (out / "summary.json").write_text(json_text(json_ready(summary), indent=2) + "\n")


def _flat_sample(sample: dict) -> dict:
    """A round's record as one CSV row: the sampled states as ``x_ID``, ``y_ID`` (and
    ``vx_ID``, ``vy_ID``), the agents sampled separated by spaces."""
    out = {k: " ".join(f"{c:g}" for c in v) if isinstance(v, list) else v
           for k, v in sample.items() if k not in ("positions", "velocities", "agents")}
    if "agents" in sample:
        out["agents"] = " ".join(str(i) for i in sample["agents"])
    for key, prefix in (("positions", ""), ("velocities", "v")):
        for i, (a, b) in (sample.get(key) or {}).items():
            out[f"{prefix}x_{i}"], out[f"{prefix}y_{i}"] = a, b
    return out


def _write_vehicle_series(run, path: Path) -> None:
    """Each vehicle's own series: robots' wheel speeds and heading, quadrotors' altitude,
    attitude with its references (the batched fleet's, or ATTITUDE_TARGET over MAVLink) and PWM
    duties (percent)."""
    header, columns = ["t_s"], [run.times[:, None]]
    refs = getattr(run, "attitude_refs", None)
    for n, agent in enumerate(run.mission.agents):
        i = agent.id
        if agent.kind == Kind.ROVER:
            header += [f"v_l_{i}_mps", f"v_r_{i}_mps", f"heading_{i}_rad"]
            columns += [run.wheel_speeds[:, n], run.headings[:, n, None]]
        else:
            header += [f"z_{i}_m", f"roll_{i}_rad", f"pitch_{i}_rad", f"yaw_{i}_rad"]
            columns += [run.altitudes[:, n, None], run.attitudes[:, n]]
            if refs is not None:
                header += [f"roll_ref_{i}_rad", f"pitch_ref_{i}_rad"]
                columns.append(refs[:, n])
            header += [f"duty{m}_{i}_pct" for m in range(1, 5)]
            columns.append(run.duties[:, n])
    table = np.hstack(columns)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows([[f"{v:.6g}" for v in row] for row in table])


def _print_summary(run: IdealRun, summary: RunSummary, conditions: list) -> None:
    from mission.maths.agreement import verdict_lines
    from mission.maths.ideal import broadcast_counts

    model = "ideal agents" if summary["model"] == "ideal" else "vehicles in the loop"
    emit(f"{summary['name']} ({summary['protocol']}, {model}, {summary['duration_s']:g} s simulated)")
    first, *parts = verdict_lines(summary, run.mission.protocol.shape(run.mission) is not None)
    emit("\n  ".join([first, *parts]))
    ix, iy = summary["initial_average"]
    fx, fy = summary["final_average"]
    emit(f"average position: initial ({ix:.3f}, {iy:.3f}) m, final ({fx:.3f}, {fy:.3f}) m")
    limits = []
    if "max_wheel_speed_mps" in summary:
        limits.append(f"wheels ≤ {summary['max_wheel_speed_mps']:.3f} m/s")
    if "min_robot_separation_m" in summary:
        limits.append(f"robots ≥ {summary['min_robot_separation_m']:.3f} m apart")
    if "pwm_duty_range" in summary:
        low, high = summary["pwm_duty_range"]
        limits.append(f"PWM duty {low:.1f}–{high:.1f} %, tilt ≤ {summary['max_tilt_deg']:.1f}°")
        heights = ", ".join(f"{z:.3f}" for z in summary["final_altitude_m"].values())
        limits.append(f"quadrotors end at {heights} m")
    if limits:
        emit("limits: " + "; ".join(limits))
    checks = summary.get("event_checks")
    emit("agent   final x   final y  broadcasts" + ("  checks" if checks else ""))
    for agent, xy in summary["final"].items():
        x, y = xy if xy is not None else (math.nan, math.nan)  # (a simulated agent is always heard)
        row = f"{agent:>5} {x:9.3f} {y:9.3f} {summary['broadcasts'][agent]:11d}"
        emit(row + (f" {checks[agent]:7d}" if checks else ""))
    if "broadcast_ratio" in summary:
        made, periodic = broadcast_counts(summary)
        ratio = summary["broadcast_ratio"]
        saved = "the trigger saved none" if ratio >= 1 else f"the trigger saved {100 * (1 - ratio):.0f} %"
        emit(f"broadcasts: {made} against {periodic} sampling at every check would send: ratio {ratio:.2f}, {saved}")
    for condition in conditions:
        emit(condition.line())


def _run_mission(args: argparse.Namespace) -> tuple[IdealRun, RunSummary, list] | int:
    """Load, check and run the mission of ``args``; an exit status if that cannot be done."""
    mission = _load(args.file)
    if mission is None:
        return 2
    from mission.maths.conditions import check_mission
    from mission.maths.ideal import Diverged, simulate_ideal

    conditions = check_mission(mission)
    if args.ideal:
        try:
            run = simulate_ideal(mission)
        except Diverged as error:
            failing = "; ".join(f"{c.source}: {c.detail}" for c in conditions if not c.holds)
            emit(f"concord: {error}" + (f" (failing: {failing})" if failing else ""), sys.stderr)
            return 1
        summary = run.summary()
    elif args.batched:
        from sitl.batched import simulate_fleet

        run = simulate_fleet(mission)
        summary = run.summary()
    else:
        from concord.simulate import simulate_vehicles
        from gcs.launcher import FleetError

        try:
            fleet = simulate_vehicles(mission)
        except FleetError as error:  # a fleet the processes could not be: say so, as concord up does
            emit(f"concord: {error} (--batched or --ideal simulate it all the same)", sys.stderr)
            return 2
        run, summary = fleet.coordinator.outcome.run(), fleet.summary()
    summary["conditions"] = [c.as_dict() for c in conditions]
    return run, summary, conditions


def _mission_simulate(args: argparse.Namespace) -> int:
    result = _run_mission(args)
    if isinstance(result, int):
        return result
    run, summary, conditions = result
    if args.out:
        try:
            _write_series(run, Path(args.out), summary)
        except OSError as error:
            emit(f"concord: cannot write {args.out}: {error}", sys.stderr)
            return 2
    if args.json:
        emit(json_text(json_ready(summary)))
    else:
        _print_summary(run, summary, conditions)
    if summary.get("state") == "failed":  # the vehicles' run ended without a verdict: say why
        emit(f"concord: the run failed: {summary.get('error')}", sys.stderr)
        return 1
    return 0


def _mission_report(args: argparse.Namespace) -> int:
    result = _run_mission(args)
    if isinstance(result, int):
        return result
    run, summary, conditions = result
    from concord.report import write_report  # matplotlib is slow to import: only when needed

    try:
        written = write_report(run, Path(args.out), summary, conditions)
    except OSError as error:
        emit(f"concord: cannot write {args.out}: {error}", sys.stderr)
        return 2
    for path in written:
        emit(path)
    emit(Path(args.out) / "summary.md")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``concord`` argument parser with every subcommand, in the order :func:`overview` lists them."""
    parser = OneLineParser(prog="concord", description="Cooperative multi-vehicle missions on a MAVLink SITL fleet.")
    parser.add_argument("--version", action="version", version=f"concord {version()}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)

    from concord.up import add_up_parser  # `concord up`: a fleet and the ground station

    add_up_parser(commands)

    from concord.attach import add_gcs_parser  # `concord gcs`: the ground station on running vehicles

    add_gcs_parser(commands)

    from concord.replay import add_replay_parser  # `concord replay`: a run folder played back in the app

    add_replay_parser(commands)

    from concord.export import add_export_parser  # `concord export`: a run folder's tables as parquet or csv

    add_export_parser(commands)

    mission = commands.add_parser(
        "mission", help="check and simulate consensus mission files", description="Consensus mission files."
    )
    mission_commands = mission.add_subparsers(dest="mission_command", metavar="ACTION", required=True)

    check = mission_commands.add_parser(
        "check",
        help="print the thesis's convergence conditions for a mission",
        description="Print each convergence condition with its numbers and ✓/✗. "
        "Exit 0 if all hold, 1 if any fails, 2 if the file is invalid.",
    )
    check.add_argument("file", metavar="FILE", help="mission file (TOML)")
    check.set_defaults(run=_mission_check)

    listing = mission_commands.add_parser(
        "protocols",
        help="list the built-in and installed consensus protocols and their parameters",
        description="List every protocol a mission file can name by its name: the thesis's five and "
        "those installed packages register (entry points concord.protocols), with where each came "
        "from, its TOML table and its parameters (unit, range, default).",
    )
    listing.add_argument("--json", action="store_true", help="print one JSON array")
    listing.set_defaults(run=_mission_protocols)

    def running(name: str, help: str, description: str) -> argparse.ArgumentParser:
        """A mission subcommand that runs the mission: FILE, and --ideal or --batched."""
        sub = mission_commands.add_parser(name, help=help, description=description)
        sub.add_argument("file", metavar="FILE", help="mission file (TOML)")
        how = sub.add_mutually_exclusive_group()
        how.add_argument(
            "--ideal", action="store_true", help="use each chapter's ideal linear agents, no vehicle dynamics"
        )
        how.add_argument(
            "--batched", action="store_true",
            help="the vehicles as one batch of numpy kernels for the whole mission duration (sitl.batched), "
            "instead of the vehicle processes' and the ground station's own code in one process")
        return sub

    simulate = running(
        "simulate",
        "run a mission in simulated time",
        "Run a mission in simulated time, with the vehicles in the loop unless --ideal, "
        "and report whether consensus was reached. The vehicles and the ground station run "
        "the code of `concord up` in one process and give its numbers.",
    )
    simulate.add_argument("--json", action="store_true", help="print one JSON object")
    simulate.add_argument("--out", metavar="DIR", help="write the time series as CSV into DIR")
    simulate.set_defaults(run=_mission_simulate)

    report = running(
        "report",
        "run a mission and write the thesis's figures as PNG with a summary.md",
        "Run a mission and write PNG figures (trajectories, positions, broadcasts, "
        "wheel speeds, attitude, PWM duty) and summary.md into DIR.",
    )
    report.add_argument("--out", metavar="DIR", required=True, help="folder for the figures")
    report.set_defaults(run=_mission_report)

    from concord.sweep import add_sweep_parser  # `concord sweep`: a mission over a grid of values, on Dask

    add_sweep_parser(commands)

    from concord.flight_test import add_flight_test_parser  # `concord flight-test`: Table 6.1

    add_flight_test_parser(commands)

    from concord.fleet import add_fleet_parser  # `concord fleet up`

    add_fleet_parser(commands)

    from sitl.process import add_parser as add_sitl_parser  # `concord sitl`: one vehicle process

    add_sitl_parser(commands)

    from sitl.world import add_parser as add_world_parser  # `concord world`: a fleet's clock and arena

    add_world_parser(commands)
    return parser


def version() -> str:
    """The installed distribution's version."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed

    try:
        return installed("concord-fleet")
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "(not installed)"


def overview(parser: argparse.ArgumentParser) -> str:
    """What bare ``concord`` prints: what it is and each command in one line."""
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    width = max(len(a.dest) for a in commands._choices_actions)
    lines = [f"concord {version()}: {parser.description}", "", "Commands:"]
    lines += [f"  {a.dest:<{width}}  {a.help}" for a in commands._choices_actions]
    lines += ["", "Start with `concord up` (a fleet, its world and the ground station on the default mission).",
              "`concord COMMAND --help` says more; `concord --version` prints the version."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``concord`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command is None:
            emit(overview(parser))
            return 0
        return args.run(args)
    except BrokenPipeError:  # the reader went away (``| head``): the rest is not wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except Exception as error:  # a plug-in protocol's bug is its author's to fix: one line, not our traceback
        line = protocols.fault(error)
        if line is None:
            raise
        emit(f"concord: {line}", sys.stderr)
        return 1
