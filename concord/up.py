"""``concord up``: bring up a fleet for a mission, run the mission from the ground station, stop.

``concord up [MISSION.toml] [--speedup X] [--headless] [--runs-dir DIR] ...``: what it does,
prints and leaves behind, and its exit statuses, are the operator's guide's
(docs/operator.md); the order of its steps is docs/internals.md's. Without ``--headless``
the terminal app (:mod:`gcs.app`) opens on the same session (:func:`run_app`); not on a
terminal, it says so in one line and runs headless.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from concord.args import add_hosts_option, add_signing_switch, counting_number, host_count, pace_arg, port_choice_arg
from gcs.history_budget import FLEET_HISTORY_ROWS, HISTORY_LEN, MIN_HISTORY_LEN
from gcs.record.live import LiveError
from gcs.session import DEFAULT_RUNS_DIR, Session, handling_signals, verdict_line
from mission.command_line import emit, fail
from mission.files.missionfile import examples_dir
from mission.files.summary import RunSummary
from mission.vocabulary import MissionState
from mission.wire import ports
from mission.wire.vehicle_args import read_signing_key

if TYPE_CHECKING:
    from gcs.live import LiveService
    from gcs.record.live import LiveServer
    from mission.files.missionfile import Mission
    from mission.maths.conditions import Condition
    from mission.maths.ideal import IdealRun

_PROG = "concord up"
#: the embedded default mission: the file in ``mission/examples`` (package data)
DEFAULT_MISSION = "ch6-ismc.toml"
NO_APP_LINE = "concord up: not on a terminal; running headless (as with --headless)"


def default_mission_path() -> Path:
    """The embedded default mission's file (:data:`DEFAULT_MISSION`, shipped with ``mission``)."""
    return examples_dir() / DEFAULT_MISSION


def add_up_parser(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``concord up`` to the ``concord`` subcommands; its errors are one line, exit 2."""
    up = commands.add_parser(
        "up",
        help="bring up a fleet and run a consensus mission from the ground station (the terminal app, or --headless)",
        description="Start one vehicle process per agent of MISSION (default: the embedded "
        f"Chapter 6 mission, mission/examples/{DEFAULT_MISSION}), prepare them, run the mission "
        "from the ground station until consensus or its duration, stop every process, and write "
        "a run folder (tlog, mission, conditions, summary.json, events, figures). Prints progress "
        "and, last, the run folder's path. Exit 0 only if consensus was reached. Without --headless "
        "the terminal app opens with the mission loaded and checked: s starts it, q quits.",
    )
    up.add_argument("mission", nargs="?", metavar="MISSION.toml",
                    help=f"mission file (default: the embedded {DEFAULT_MISSION})")
    up.add_argument("--headless", action="store_true",
                    help="no terminal app: run the mission to its end with progress lines, the run "
                    "folder's path last")
    add_session_arguments(up)
    up.add_argument("--gcs-port", type=port_choice_arg, default=ports.GCS_PORT, metavar="PORT|free",
                    help=f"UDP port the ground station listens on and every vehicle sends to "
                    f"(default {ports.GCS_PORT}); free: pick a free one")
    up.add_argument("--api-ports", type=port_choice_arg, default=None, metavar="BASE|free",
                    help=f"API link of instance N to BASE + N (default {ports.API_BASE_PORT}); free: pick free ones")
    up.add_argument("--free-run", action="store_true",
                    help="no world: each vehicle keeps its own clock at --speedup, the ground station samples "
                    "the latest telemetry and robots do not collide (the default is one world in lockstep)")
    add_signing_switch(up)
    add_hosts_option(up)
    up.add_argument("--open-api", action="store_true",
                    help="let the vehicles' API links take unsigned commands during the mission (each one a "
                    "vehicle takes is reported); by default they only read for a sender without the key")
    up.set_defaults(run=up_command)
    return up



def add_session_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags every ground-station session takes (``concord up``, ``concord gcs``):
    --speedup, --runs-dir, --override, --signing-key, --foxglove, --history-len;
    :func:`session_inputs` reads them."""
    parser.add_argument("--speedup", type=pace_arg, default=1.0, metavar="X|max",
                        help="at most X simulated seconds per wall second, or max: as fast as the slowest "
                        "participant allows (default 1)")
    parser.add_argument("--runs-dir", default=DEFAULT_RUNS_DIR, metavar="DIR",
                        help=f"where the run folder DIR/<UTC timestamp>/ is made (default ./{DEFAULT_RUNS_DIR})")
    parser.add_argument("--override", action="store_true",
                        help="run the mission even if its convergence conditions fail (recorded)")
    parser.add_argument("--signing-key", metavar="FILE",
                        help="MAVLink 2 signing key file (64 hex digits, readable by its owner alone) of the "
                        "vehicles and the ground station")
    parser.add_argument("--foxglove", nargs="?", const="127.0.0.1:8765", type=foxglove_arg, metavar="[HOST:]PORT",
                        help="also serve the run live over the Foxglove WebSocket protocol (default 127.0.0.1:8765, "
                        "loopback: another HOST is reachable from other machines)")
    parser.add_argument("--history-len", type=history_len_arg, default=HISTORY_LEN, metavar="ROWS",
                        help=f"rows of history each vehicle keeps for the plots and trails (default {HISTORY_LEN}, "
                        f"10 min at 10 Hz); a fleet past {FLEET_HISTORY_ROWS // HISTORY_LEN} keeps less, its share of "
                        f"{FLEET_HISTORY_ROWS:,} rows, but no fewer than {MIN_HISTORY_LEN} or ROWS")


def history_len_arg(text: str) -> int:
    """``--history-len``: a number of rows from 1."""
    value = counting_number(text)
    if value is None:
        raise argparse.ArgumentTypeError(f"expected a number of rows from 1, got {text!r}")
    return value


def foxglove_arg(text: str) -> tuple[str, int]:
    """``--foxglove``'s address, checked (the server starts with the session)."""
    from gcs.record.live import parse_address

    try:
        return parse_address(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def live_server(args: argparse.Namespace, prog: str, mission: Mission | None) -> LiveServer | None:
    """The Foxglove server ``--foxglove`` asks for (None without it), advertising ``mission``'s
    topics, its address said in one line; LiveError (one line) if it cannot start."""
    if args.foxglove is None:
        return None
    from gcs.record.follow import run_topics
    from gcs.record.live import LiveServer

    host, port = args.foxglove
    server = LiveServer(host, port, topics=run_topics(mission.ids if mission is not None else ()))
    emit(f"{prog}: serving the run live to Foxglove at {server.url} (Open connection → Foxglove WebSocket)")
    return server


def session_inputs(args: argparse.Namespace, path: Path | None) -> tuple[Mission | None, bytes | None, Path]:
    """What a session needs from the command line, checked: the mission at ``path`` (None:
    none), the signing key of ``--signing-key`` and the ``--runs-dir`` folder. ValueError
    with the message for the operator when one is bad."""
    from mission.files.missionfile import MissionError, load_mission

    mission = None
    if path is not None:
        try:
            mission = load_mission(path)
        except MissionError as error:
            raise ValueError(f"invalid mission: {error}") from None
    key = None
    if args.signing_key is not None and getattr(args, "no_signing", False):
        raise ValueError("--signing-key and --no-signing exclude each other")
    if args.signing_key is not None:
        try:
            key = read_signing_key(args.signing_key)
        except ValueError as error:
            raise ValueError(f"--signing-key: {error}") from None
    runs_dir = Path(args.runs_dir)
    if runs_dir.exists() and not runs_dir.is_dir():
        raise ValueError(f"--runs-dir: {runs_dir} is not a folder")
    return mission, key, runs_dir


def on_terminal() -> bool:
    """Whether stdin and stdout are a terminal (where the app can run)."""
    return sys.stdin.isatty() and sys.stdout.isatty()


def up_command(args: argparse.Namespace) -> int:
    """Run ``concord up``; returns the exit status (0 only if consensus was reached; see
    the module docstring for 1–4)."""
    path = Path(args.mission) if args.mission is not None else default_mission_path()
    try:
        mission, key, runs_dir = session_inputs(args, path)
    except ValueError as error:
        return fail(_PROG, str(error))
    headless = args.headless
    if not headless and not on_terminal():
        emit(NO_APP_LINE)
        headless = True
    if args.speedup is None and args.free_run:
        return fail("concord up", "--speedup max needs the world: leave out --free-run")
    try:
        live = live_server(args, _PROG, mission)
    except LiveError as error:
        return fail(_PROG, str(error))
    session = Session(mission, path, speedup=args.speedup, runs_dir=runs_dir, override=args.override,
                      gcs_port=args.gcs_port, api_ports=args.api_ports, signing_key_file=args.signing_key,
                      signing_key=key, sign=not args.no_signing, open_api=args.open_api, default=args.mission is None,
                      app=not headless, lockstep=not args.free_run, figures=draw_figures,
                      hosts=host_count(args.hosts, len(mission.agents) if mission is not None else 0, args.scheduler),
                      scheduler=args.scheduler, live=live, history_len=args.history_len)
    try:
        return session.run() if headless else run_app(session)
    finally:
        if live is not None:
            live.close()


def draw_figures(run: IdealRun, folder: Path, summary: RunSummary, conditions: list[Condition]) -> list[Path]:
    """The figures and ``summary.md`` of ``concord mission report``, for a session's run
    folder (:mod:`concord.report`, imported here: matplotlib is slow to load)."""
    from concord.report import write_report

    return write_report(run, folder, summary, conditions)


def run_app(session: Session) -> int:
    """Run ``session`` under the terminal app: the mission loaded and checked, the fleet
    brought up on the app's worker thread, the mission started by the operator; quitting
    the app stops every process and writes the run folder, whose path is printed last
    (after the verdict). SIGTERM and SIGHUP quit the app as q does."""
    from gcs.app import make_app
    from gcs.app.app import FREEZE_AFTER_S, freeze_survivors
    from gcs.live import LiveService

    code = session.open()
    if code is not None:
        session._finish()
        if session.output.folder is not None:
            emit(session.output.folder.path)
        return code
    service = LiveService(session, clock=session.station_now)
    quit_signals = [s for s in (signal.SIGTERM, signal.SIGHUP) if signal.getsignal(s) is not signal.SIG_IGN]
    app = make_app(service, quit_signals=quit_signals,  # SIGHUP under nohup stays ignored
                   freeze_after_s=FREEZE_AFTER_S)
    freeze_survivors()  # the libraries' and the session's objects; the app's own once it has mounted
    try:
        app.run()
    finally:
        c = session.coordinator
        session.interrupted = c is not None and not c.state.final and c.state != MissionState.IDLE
    seen: list[int] = []  # SIGINT, SIGTERM, SIGHUP from here on: counted, never raised
    with handling_signals(lambda signum, frame: seen.append(signum)):
        if not _close(session, service, seen):
            os._exit(1)  # the worker still writes: a normal exit would finalize the interpreter under it
        if session.coordinator is not None:
            emit(verdict_line(session.coordinator, session.interrupted))
        assert session.output.folder is not None  # open() made it; a run under the app keeps it
        emit(session.output.folder.path)
    return session.code if session.code is not None else 1


_CLOSE_POLL_S = 0.1  #: how often the app's closing looks for a signal, s


def _close(session: Session, service: LiveService, signals: list[int]) -> bool:
    """Wait while the app's worker stops every process and writes the run folder. A first
    Ctrl-C (or SIGTERM, SIGHUP; ``signals`` counts them) says it is still at it; a second
    gives up waiting (False).

    The signals are counted, not raised: an interrupted ``Thread.join`` (Python 3.11) can
    mark the worker as ended while it still runs, and the interpreter would then be torn
    down under it (a segmentation fault while it drew the figures)."""
    what = "the fleet" if session.listen is None else "the ground station"
    emit(f"{session.command}: stopping {what} and writing the run folder")
    said = len(signals)
    while not service.close(timeout=_CLOSE_POLL_S):
        if len(signals) > said:
            said = len(signals)
            if said > 1:
                assert session.output.folder is not None  # open() made it; a run under the app keeps it
                emit(f"{session.command}: left before the run folder was complete: {session.output.folder.path}")
                return False
            emit(f"{session.command}: still stopping {what} and writing the run folder "
                 "(interrupt again to leave it unfinished)")
    return True


__all__ = ["DEFAULT_MISSION", "add_up_parser", "default_mission_path", "draw_figures", "run_app", "up_command"]
