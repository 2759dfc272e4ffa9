"""``concord fleet up``: start a fleet of vehicle processes and keep it up until told to stop.

Plans the fleet with :class:`gcs.launcher.FleetSpec` (``--quads N --rovers M`` on a grid,
or ``--mission FILE``), starts it with :class:`gcs.launcher.Fleet`, prints the endpoint
table, and waits for Ctrl-C, SIGTERM or SIGHUP, then stops every vehicle and exits 0.
The fleet signs with a fresh MAVLink 2 key unless ``--signing-key FILE`` names one (or
``--no-signing``); its key files are in a private folder the table names, for ``concord
gcs --keys DIR``, removed when the fleet stops. The API links stay open to unsigned
clients (MAVSDK, MAVProxy), as PX4's are.
A vehicle that dies while the fleet is up is reported (which one, its exit status and
the end of its stderr) and the others keep running, as a ground station expects of a
fleet that loses one member; when none is left it exits 1.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time

from concord.args import add_hosts_option, add_signing_switch, host_count, pace_arg, port_choice_arg, whole_number_in
from gcs.launcher import Fleet, FleetError, FleetSpec, FleetStartError, VehicleProcess, WorldProcess, endpoint_table
from gcs.launcher.plan import PortTaken
from mission.command_line import OneLineParser, emit, fail
from mission.vocabulary import ApiAccess, Kind
from mission.wire import ports
from mission.wire.keys import KeyFileError, fresh_key, read_key
from mission.wire.networks import MAX_FLEET, NETWORK_SIZE, network_count
from mission.wire.vehicle_args import parse_param

_PROG = "concord fleet up"
_WATCH_S = 0.1  # how often the launcher looks for a stop signal or an empty fleet, s


def _param(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` for --param."""
    try:
        return parse_param(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def add_fleet_parser(commands: argparse._SubParsersAction) -> None:
    """Add ``concord fleet`` (with its action ``up``) to the ``concord`` subcommands."""
    fleet = commands.add_parser(
        "fleet", help="start a fleet of SITL vehicle processes", description="SITL vehicle fleets."
    )
    actions = fleet.add_subparsers(
        dest="fleet_command", metavar="ACTION", required=True, parser_class=OneLineParser
    )
    up = actions.add_parser(
        "up",
        help="start vehicles, print their endpoints, stop them all on Ctrl-C",
        description="Start a fleet of `concord sitl` vehicle processes with distinct system ids "
        "and ports, print the endpoint table, and run until Ctrl-C, SIGTERM or SIGHUP, which stop "
        "every vehicle. A vehicle that dies meanwhile is reported and the others keep running.",
    )
    count = whole_number_in(0, MAX_FLEET)
    up.add_argument("--quads", type=count, default=0, metavar="N", help="number of quadrotors")
    up.add_argument("--rovers", type=count, default=0, metavar="M", help="number of ground robots")
    up.add_argument(
        "--mission", metavar="FILE", help="one vehicle per [[agents]] entry (system id = agent id), instead of counts"
    )
    up.add_argument("--speedup", type=pace_arg, default=1.0, metavar="X|max",
                    help="at most X simulated seconds per wall second, or max: as fast as the slowest vehicle "
                    "allows (default 1)")
    up.add_argument("--world-port", type=port_choice_arg, default=ports.WORLD_PORT, metavar="PORT|free",
                    help=f"UDP port the fleet's world listens on (default {ports.WORLD_PORT}); free: pick a free one")
    up.add_argument("--free-run", action="store_true",
                    help="no world: each vehicle keeps its own clock at --speedup and robots do not collide "
                    "(the default is one world in lockstep)")
    up.add_argument("--state-dir", metavar="DIR", help="keep each vehicle's parameters in DIR/vehicle-<sysid>")
    up.add_argument(
        "--param",
        type=_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a parameter on every vehicle (repeatable)",
    )
    for kind, whose in ((Kind.QUAD, "quadrotor"), (Kind.ROVER, "robot")):
        up.add_argument(
            f"--{kind}-param",
            type=_param,
            action="append",
            default=[],
            metavar="NAME=VALUE",
            help=f"set a parameter on every {whose}, over --param (repeatable)",
        )
    up.add_argument("--signing-key", metavar="FILE",
                    help="MAVLink 2 signing key file (64 hex digits, readable by its owner alone) for all "
                    "(default: a fresh key for this fleet)")
    add_signing_switch(up)
    up.add_argument(
        "--gcs-port",
        type=port_choice_arg,
        default=ports.GCS_PORT,
        metavar="PORT|free",
        help=f"UDP port every vehicle's GCS link sends to (default {ports.GCS_PORT}; beyond 250 vehicles network k's "
        "sends to PORT + k); free: pick a free one (a free run of them)",
    )
    up.add_argument(
        "--api-ports",
        type=port_choice_arg,
        default=None,
        metavar="BASE|free",
        help=f"API link of instance N to BASE + N, skipping the GCS port (default {ports.API_BASE_PORT}); "
        "free: pick free ones",
    )
    add_hosts_option(up)
    up.set_defaults(run=fleet_up)



def _plan(args: argparse.Namespace) -> FleetSpec | int:
    """The fleet plan of ``args``, or exit status 2 after saying what is wrong."""
    if args.free_run and args.speedup is None:
        return fail(_PROG, "--speedup max needs the world: leave out --free-run")
    common = {
        "speedup": args.speedup if args.speedup is not None else 1.0,
        "params": dict(args.param),
        "params_by_kind": {kind: dict(getattr(args, f"{kind}_param")) for kind in Kind},
        "state_dir": args.state_dir,
        "signing_key": args.signing_key,
        "gcs_port": args.gcs_port,
        "api_ports": args.api_ports,
        "api_access": ApiAccess.OPEN,
    }
    if args.signing_key is not None:
        if args.no_signing:
            return fail(_PROG, "--signing-key and --no-signing exclude each other")
        try:
            read_key(args.signing_key)
        except KeyFileError as error:
            return fail(_PROG, f"--signing-key: {error}")
    try:
        if args.mission is not None:
            if args.quads or args.rovers:
                return fail(_PROG, "give either --mission FILE or --quads/--rovers, not both")
            from mission.files.missionfile import MissionError, load_mission

            try:
                mission = load_mission(args.mission)
            except MissionError as error:
                return fail(_PROG, f"invalid mission: {error}")
            spec = FleetSpec.from_mission(mission, **common)
        elif args.quads + args.rovers == 0:
            return fail(_PROG, "no vehicles: give --quads N and/or --rovers M, or --mission FILE")
        else:
            spec = FleetSpec.from_counts(args.quads, args.rovers, **common)
        return spec if args.free_run else spec.in_lockstep(speedup=args.speedup, port=args.world_port)
    except FleetError as error:
        return fail(_PROG, str(error))


def _keys_line(args: argparse.Namespace, fleet: Fleet) -> str:
    """The endpoint table's line on signing and the world's key: where they are and how to use them."""
    if fleet.keys.path is not None:
        what = "signing.key, world.key" if fleet.keys.signing is not None else "world.key"
        signing = ("every frame signed with a fresh key; " if fleet.keys.signing is not None else
                   "signed with " + args.signing_key + "; " if args.signing_key else "nothing signed; ")
        return (f"Keys:      {signing}{what} in {fleet.keys.path} (owner only, removed at the end): "
                f"concord gcs --keys {fleet.keys.path}" + (f" --world {fleet.world.url}" if fleet.world else ""))
    if args.signing_key:
        return f"Keys:      every frame signed with {args.signing_key}"
    return "Keys:      nothing signed (--no-signing)"


def fleet_up(args: argparse.Namespace) -> int:
    """Run ``concord fleet up``; returns the exit status (0 after a clean stop)."""
    spec = _plan(args)
    if isinstance(spec, int):
        return spec
    stop_signals: list[int] = []
    starting = True

    def on_signal(signum: int, frame) -> None:
        # Only a list append here: a handler that takes a lock (Event.set) can run while
        # the main thread holds that same lock, and then never returns.
        stop_signals.append(signum)
        if starting:
            raise KeyboardInterrupt

    def on_exit(v: VehicleProcess | WorldProcess) -> None:
        if v is fleet.world:
            emit(f"{_PROG}: {v.describe()} exited with status {v.returncode}: the vehicles wait for it "
                 "and stand still; stopping them", sys.stderr)
            stop_signals.append(0)
            return
        left = len(fleet.running)
        tail = v.stderr_tail(1)
        emit(f"{_PROG}: vehicle {v.describe()} exited with status {v.returncode}; "
             f"{left} of {len(fleet)} still running" + (f" (its stderr ends: {tail})" if tail else ""), sys.stderr)

    handled = [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    previous = {s: signal.signal(s, on_signal) for s in handled}
    signs = args.signing_key is None and not args.no_signing
    if args.no_signing:
        emit(f"{_PROG}: --no-signing: nothing is signed; anyone who can reach a vehicle's ports can command it",
             sys.stderr)
    try:
        fleet = Fleet(spec, on_exit=on_exit, signing_key=fresh_key() if signs else None,
                      hosts=host_count(args.hosts, len(spec), args.scheduler), scheduler=args.scheduler)
    except FleetError as error:
        for s, handler in previous.items():
            signal.signal(s, handler)
        return fail(_PROG, str(error))
    try:
        emit(f"starting {len(spec)} vehicle{'s' if len(spec) != 1 else ''} ...")
        try:
            fleet.start()
        except FleetStartError as error:
            emit(f"{_PROG}: {error}", sys.stderr)
            return 2 if isinstance(error, PortTaken) else 1
        except KeyboardInterrupt:
            fleet.stop()
            emit("interrupted while starting; every vehicle stopped")
            return 0
        starting = False
        for line in endpoint_table(fleet.vehicles):
            emit(line)
        first = fleet.vehicles[0]
        emit(f"MAVSDK:    await mavsdk.add_any_connection(\"{first.api_url}\")")
        emit(f"pymavlink: mavutil.mavlink_connection(\"{first.mavutil_url}\", source_system=255)")
        emit(f"GCS:       every vehicle sends to UDP {fleet.station_host}:{first.gcs_port}; listen there "
             f"(mavproxy.py --master={first.gcs_url})" if len(fleet.vehicles) <= NETWORK_SIZE else
             f"GCS:       the vehicles of MAVLink network k (250 each) send to UDP {fleet.station_host}:"
             f"{first.gcs_port} + k, k = 0..{network_count(len(fleet.vehicles)) - 1}; listen there "
             f"(mavproxy.py --master={first.gcs_url} for network 0)")
        if spec.world is not None:
            assert fleet.world is not None  # a plan with a world makes a fleet with one
            pace = "as fast as possible" if spec.world.speedup is None else f"at most {spec.world.speedup:g}x"
            emit(f"World:     {fleet.world.url} (one clock, lockstep {pace}; robots collide; pid {fleet.world.pid})")
            pace = "in lockstep, " + pace
        else:
            pace = f"free-running at {spec.vehicles[0].speedup:g}x"
        if fleet.fork_server is not None:
            emit(f"Forked:    from one fork server that loaded the vehicle code once (pid {fleet.fork_server.pid})")
        if fleet.hosts:
            pids = ", ".join(str(h.pid) for h in fleet.hosts)
            where = f" on the workers of {args.scheduler}" if args.scheduler else ""
            emit(f"Hosts:     {len(fleet.hosts)} processes{where} serve the vehicles, each its own MAVLink system "
                 f"with its own ports (pids {pids}; --hosts)")
        emit(_keys_line(args, fleet))
        emit(f"{len(fleet)} vehicle{'s' if len(fleet) != 1 else ''} ready in {fleet.start_s:.1f} s, {pace}; "
             "Ctrl-C stops them all")
        while not stop_signals:
            if not fleet.running or (fleet.world is not None and not fleet.world.running):
                emit(f"{_PROG}: every vehicle has exited", sys.stderr)
                return 1
            time.sleep(_WATCH_S)
        emit(f"stopping {len(fleet.running)} vehicles ...")
        fleet.stop()
        emit("stopped")
        return 1 if fleet.world is not None and fleet.world.returncode not in (0, None) and 0 in stop_signals else 0
    finally:
        starting = False
        fleet.stop()
        for s, handler in previous.items():
            signal.signal(s, handler)
