"""``concord gcs``: the terminal ground station attached to vehicles that are already running.

``concord gcs [--listen ADDR] [--mission FILE.toml] [--world URL] [--world-key FILE] [--keys DIR]
[--speedup X] [--override] [--signing-key FILE] [--runs-dir DIR]`` listens where QGroundControl does (default
``udpin:127.0.0.1:14550``), shows every vehicle that sends to it (started by ``concord
fleet up``, or any MAVLink vehicle) and, with ``--mission``, runs that consensus mission on
them (its agents' ids are the system ids; ``--speedup`` must be the fleet's). It is
``concord up``'s session (:class:`gcs.session.Session`) without a fleet of its own: the same
app, the same run folder (the tlog, the event log, and with a mission its conditions,
summary and figures), and quitting stops nothing but the ground station — the vehicles,
losing its heartbeat, go into their GCS-loss failsafe. With ``--world`` it joins the
fleet's world as ``concord up``'s station does (:mod:`gcs.lockstep`): from the next
boundary on, time waits for it too; when it quits, the world drops it and goes on. A
world takes only participants that sign with its key (``--world-key FILE``); ``--keys
DIR`` takes the key files of the folder ``concord fleet up`` names (its signing key, and
its world's).

It cannot know which processes are the fleet's, as ``concord up`` can: any vehicle that
sends to it is shown, and one system id heard from two addresses is said in the event
log (the first address is kept, the other refused) rather than followed silently.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from concord.args import whole_number_in
from concord.up import add_session_arguments, draw_figures, live_server, on_terminal, run_app, session_inputs
from gcs.record.live import LiveError
from gcs.session import Session
from mission.command_line import fail
from mission.wire.keys import SIGNING_KEY_NAME, WORLD_KEY_NAME, KeyFileError, folder_keys, read_key
from mission.wire.networks import MAX_NETWORKS

_PROG = "concord gcs"


def _world_url(text: str) -> str:
    from mission.wire.ports import parse_link_url

    try:
        mode, _, _ = parse_link_url(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    if mode != "udpout":
        raise argparse.ArgumentTypeError(f"expected udpout:HOST:PORT (where the world listens), got {text!r}")
    return text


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
    gcs.add_argument("--networks", type=whole_number_in(1, MAX_NETWORKS), default=1, metavar="K",
                     help="listen for K MAVLink networks of 250 vehicles, network k on the --listen port + k, as "
                     "concord fleet up splits a fleet of more than 250 (default 1)")
    gcs.add_argument("--mission", metavar="FILE.toml", help="a consensus mission to run on the vehicles")
    gcs.add_argument("--world", type=_world_url, metavar="udpout:HOST:PORT",
                     help="join the vehicles' world (concord fleet up's, 4560 by default): the ground station "
                     "then acts on its simulated clock, as concord up's does")
    gcs.add_argument("--world-key", metavar="FILE", help="the world's key file, which --world needs")
    gcs.add_argument("--keys", metavar="DIR", help="the key folder concord fleet up names: its signing key "
                     "and its world's key (for --signing-key and --world-key)")
    add_session_arguments(gcs)
    gcs.set_defaults(run=gcs_command)
    return gcs



def gcs_command(args: argparse.Namespace) -> int:
    """Run ``concord gcs``; the exit status: 2 for bad arguments, 1 if it could not listen or
    a mission was loaded and did not reach consensus, else 0."""
    from mission.wire.networks import NETWORK_SIZE, network_count
    from mission.wire.ports import LinkError, parse_link_url

    try:
        mode, _, port = parse_link_url(args.listen)
    except LinkError as error:
        return fail(_PROG, f"--listen: {error}")
    if args.networks > 1 and (mode != "udpin" or port == 0 or port + args.networks > 65536):
        return fail(_PROG, f"--networks {args.networks}: needs --listen udpin:HOST:PORT with ports PORT … "
                    f"PORT + {args.networks - 1} below 65536")
    if args.speedup is None and args.world is None:
        return fail(_PROG, "--speedup max: the vehicles' own pace is a number here (their --speedup); "
                    "in a world (--world) the world sets it")
    path = Path(args.mission) if args.mission is not None else None
    if args.keys is not None:
        found = folder_keys(args.keys)
        if not found:
            return fail(_PROG, f"--keys: no {SIGNING_KEY_NAME} or {WORLD_KEY_NAME} in {args.keys}")
        args.signing_key = args.signing_key or found.get(SIGNING_KEY_NAME)
        args.world_key = args.world_key or found.get(WORLD_KEY_NAME)
    world_key = None
    if args.world is not None:
        if args.world_key is None:
            return fail(_PROG, "--world needs --world-key FILE (or --keys DIR): the world takes only participants "
                        "that sign with its key")
        try:
            world_key = read_key(args.world_key)
        except KeyFileError as error:
            return fail(_PROG, f"--world-key: {error}")
    try:
        mission, key, runs_dir = session_inputs(args, path)
    except ValueError as error:
        return fail(_PROG, str(error))
    if mission is not None and len(mission.agents) > NETWORK_SIZE * args.networks:
        return fail(_PROG, f"{path}: {len(mission.agents)} agents are on {network_count(len(mission.agents))} MAVLink "
                    f"networks of {NETWORK_SIZE}: give --networks {network_count(len(mission.agents))}")
    if not on_terminal():
        return fail(_PROG, "the terminal app needs a terminal (stdin and stdout); "
                     "for a headless run use concord up --headless")
    try:
        live = live_server(args, _PROG, mission)
    except LiveError as error:
        return fail(_PROG, str(error))
    session = Session(mission, path, speedup=args.speedup, runs_dir=runs_dir, override=args.override,
                      signing_key=key, app=True, listen=args.listen, networks=args.networks, command=_PROG,
                      world_url=args.world, world_key=world_key, figures=draw_figures, live=live,
                      history_len=args.history_len)
    try:
        return run_app(session)
    finally:
        if live is not None:
            live.close()
