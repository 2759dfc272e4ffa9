"""``concord export RUN_DIR [--to parquet|csv] [--foxglove-layout] [--out DIR]``: a run
folder's tables as files pandas, R, DuckDB or a spreadsheet open: positions, states,
broadcasts, events and rounds (:mod:`concord.runs`), one file each, into ``DIR`` (default:
``RUN_DIR/export``); with ``--foxglove-layout``, ``DIR/foxglove-layout.json``, the layout
Foxglove opens the run's run.mcap with (:mod:`gcs.record.layout`). Exit 0; 2 with one line on
stderr for a folder that is not a run, or a file that cannot be written.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from mission.command_line import emit, fail

if TYPE_CHECKING:
    from concord.runs import Run

_PROG = "concord export"


def add_export_parser(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``concord export`` to the ``concord`` subcommands."""
    export = commands.add_parser(
        "export",
        help="write a run folder's positions, states, broadcasts, events and rounds as parquet or csv",
        description="Read a run folder (its run.mcap, or an older run's traffic.tlog) and write its tables "
        "(positions, states, broadcasts, events, rounds) as parquet or csv files.",
    )
    export.add_argument("run_dir", metavar="RUN_DIR", help="the run folder")
    export.add_argument("--to", choices=("parquet", "csv"), help="the tables' file format")
    export.add_argument("--foxglove-layout", action="store_true",
                        help="also write foxglove-layout.json: the 3-D arena, each vehicle's plots and the log")
    export.add_argument("--out", metavar="DIR", help="where the files go (default: RUN_DIR/export)")
    export.set_defaults(run=export_command)
    return export


def export_command(args: argparse.Namespace) -> int:
    """Run ``concord export``; the exit status."""
    from concord.runs import RunError, export, open_run

    if args.to is None and not args.foxglove_layout:
        return fail(_PROG, "nothing to write: give --to parquet|csv, --foxglove-layout, or both")
    try:
        run = open_run(args.run_dir)
    except RunError as error:
        return fail(_PROG, str(error))
    out = Path(args.out) if args.out else run.path / "export"
    for line in run.partial:
        emit(f"{_PROG}: partial: {line}")
    try:
        for path in export(run, out, args.to) if args.to else []:
            emit(f"{path}  ({len(run.table(path.stem))} rows)")
        if args.foxglove_layout:
            emit(write_layout(run, out))
    except OSError as error:
        return fail(_PROG, f"cannot write into {out}: {error.strerror or error}")
    return 0


def write_layout(run: Run, out: Path) -> Path:
    """``out/foxglove-layout.json`` for ``run``'s vehicles (the mission's, else those it recorded)."""
    from gcs.record.layout import foxglove_layout
    from mission.command_line import json_text

    if run.mission is not None:
        agents = [(a.id, str(a.kind)) for a in run.mission.agents]
    else:
        kinds = run.states.groupby("id")["kind"].first().to_dict() if len(run.states) else {}
        agents = [(int(i), str(kinds.get(i, "rover"))) for i in sorted(run.positions["id"].unique())]
    out.mkdir(parents=True, exist_ok=True)
    path = out / "foxglove-layout.json"
    path.write_text(json_text(foxglove_layout(agents), indent=2) + "\n", encoding="utf-8")
    return path


__all__ = ["add_export_parser", "export_command"]
