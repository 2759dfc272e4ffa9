"""``concord gcs``: the terminal ground station attached to vehicles that are already running.

``concord gcs [--listen ADDR] [--mission FILE.toml] [--speedup X] [--override]
[--signing-key FILE] [--runs-dir DIR]`` listens where QGroundControl does (default
``udpin:127.0.0.1:14550``), shows every vehicle that sends to it (started by ``concord
fleet up``, or any MAVLink vehicle) and, with ``--mission``, runs that consensus mission on
them (its agents' ids are the system ids; ``--speedup`` must be the fleet's). It is
``concord up``'s session (:class:`concord.up.Session`) without a fleet of its own: the same
app, the same run folder (the tlog, the event log, and with a mission its conditions,
summary and figures), and quitting stops nothing but the ground station — the vehicles,
losing its heartbeat, go into their GCS-loss failsafe.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from concord.args import speedup_arg
from concord.up import DEFAULT_RUNS_DIR, Session, on_terminal, run_app, session_inputs

_PROG = "concord gcs"


def add_gcs_parser(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``concord gcs`` to the ``concord`` subcommands; its errors are one line, exit 2."""
    from gcs.link import DEFAULT_LISTEN

    gcs = commands.add_parser(
        "gcs",
        help="the terminal ground station, attached to vehicles already running",
        description="Open the ground station's terminal app on a UDP endpoint, show every vehicle that "
        "sends to it and, with --mission, run that consensus mission on them. Writes a run folder; "
        "prints its path when the app quits.",
    )
    gcs.add_argument("--listen", default=DEFAULT_LISTEN, metavar="ADDR",
                     help=f"where to listen, udpin:HOST:PORT (default {DEFAULT_LISTEN})")
    gcs.add_argument("--mission", metavar="FILE.toml", help="a consensus mission to run on the vehicles")
    gcs.add_argument("--speedup", type=speedup_arg, default=1.0, metavar="X",
                     help="the fleet's simulated seconds per wall second (default 1)")
    gcs.add_argument("--override", action="store_true",
                     help="allow the mission to start even if its conditions fail (recorded)")
    gcs.add_argument("--signing-key", metavar="FILE", help="the fleet's MAVLink 2 signing key file (64 hex digits)")
    gcs.add_argument("--runs-dir", default=DEFAULT_RUNS_DIR, metavar="DIR",
                     help=f"where the run folder DIR/<UTC timestamp>/ is made (default ./{DEFAULT_RUNS_DIR})")
    gcs.set_defaults(run=gcs_command)
    return gcs


def _fail(message: str) -> int:
    print(f"{_PROG}: error: {message}", file=sys.stderr)
    return 2


def gcs_command(args: argparse.Namespace) -> int:
    """Run ``concord gcs``; the exit status: 2 for bad arguments, 1 if it could not listen or
    a mission was loaded and did not reach consensus, else 0."""
    from gcs.link import LinkError, parse_listen

    try:
        parse_listen(args.listen)
    except LinkError as error:
        return _fail(f"--listen: {error}")
    path = Path(args.mission) if args.mission is not None else None
    try:
        mission, key, runs_dir = session_inputs(args, path)
    except ValueError as error:
        return _fail(str(error))
    if not on_terminal():
        return _fail("the terminal app needs a terminal (stdin and stdout); "
                     "for a headless run use concord up --headless")
    session = Session(mission, path, speedup=args.speedup, runs_dir=runs_dir, override=args.override,
                      signing_key=key, app=True, listen=args.listen, command=_PROG)
    return run_app(session)
