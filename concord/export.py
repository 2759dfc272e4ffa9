"""``concord export RUN_DIR --to parquet|csv [--out DIR]``: a run folder's tables as files
pandas, R, DuckDB or a spreadsheet open: positions, states, broadcasts and events
(:mod:`concord.runs`), one file each, into ``DIR`` (default: ``RUN_DIR/export``). Exit 0;
2 with one line on stderr for a folder that is not a run, or a file that cannot be written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mission.command_line import emit, fail

_PROG = "concord export"


def add_export_parser(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``concord export`` to the ``concord`` subcommands."""
    export = commands.add_parser(
        "export",
        help="write a run folder's positions, states, broadcasts and events as parquet or csv",
        description="Read a run folder (its run.mcap, or an older run's traffic.tlog) and write its tables "
        "(positions, states, broadcasts, events) as parquet or csv files.",
    )
    export.add_argument("run_dir", metavar="RUN_DIR", help="the run folder")
    export.add_argument("--to", choices=("parquet", "csv"), required=True, help="the file format")
    export.add_argument("--out", metavar="DIR", help="where the files go (default: RUN_DIR/export)")
    export.set_defaults(run=export_command)
    return export


def export_command(args: argparse.Namespace) -> int:
    """Run ``concord export``; the exit status."""
    from concord.runs import RunError, export, open_run

    try:
        run = open_run(args.run_dir)
    except RunError as error:
        return fail(_PROG, str(error))
    out = Path(args.out) if args.out else run.path / "export"
    for line in run.partial:
        emit(f"{_PROG}: partial: {line}")
    try:
        written = export(run, out, args.to)
    except OSError as error:
        return fail(_PROG, f"cannot write into {out}: {error.strerror or error}")
    for path in written:
        emit(f"{path}  ({len(run.table(path.stem))} rows)")
    return 0


__all__ = ["add_export_parser", "export_command"]
