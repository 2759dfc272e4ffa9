"""``concord world``: one fleet's simulated clock and arena, as a process.

::

    concord world [--listen udpin:HOST:PORT] [--world-key FILE] [--speedup X|max]
                  [--participants N] [--step-ms MS] [--max-step-ms MS] [--timeout S] [--progress S]

It listens on one UDP socket (default ``udpin:127.0.0.1:4560``, PX4 SITL's simulator
port) for the Concord dialect's world messages (:mod:`mission.dialect.world`); vehicles
join it with ``concord sitl ... --world udpout:HOST:PORT`` and the ground station with
``concord up``/``concord gcs``. The barrier, the pace and the drop-outs are
:class:`mission.wire.lockstep.Lockstep`'s; the contacts of the robots (and of quadrotors on
the floor) are resolved with :func:`sitl.robot.separate`, the bumpers of the in-process
fleet. Nothing but the pace reads the wall clock. Participants are told apart by system id; what the world sends
goes to the address each one joined from, so a world and its vehicles may be on
different hosts.

Only participants take part: every datagram must be signed with the world's key
(``--world-key FILE``, which the launcher makes for each run and gives the processes it
starts; without it the world makes one and names its file in the ready line), fresh, and
from the address its sender joined from (:class:`mission.dialect.world.WorldCodec`).
Anything else is counted by reason and by source and changes nothing.

It prints one line ending in ``ready`` once listening, one line per participant joined,
dropped or rejoined and, every ``--progress`` wall seconds while running, the simulated
time and the real-time factor; it runs until SIGINT, SIGTERM or SIGHUP (exit 0 after a
summary line and a ``counts`` line: what it refused, as JSON) or until its parent process
goes. A bad flag or key file: one line, exit 2.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import time

from mission.command_line import OneLineParser
from mission.dialect.world import WORLD_COMPONENT_ID, WORLD_SYSTEM_ID, Flow, Join, Reached, WorldCodec, to_s
from mission.wire import ports
from mission.wire.keys import WORLD_KEY_NAME, KeyFileError, KeyFolder, fresh_key, read_key
from mission.wire.lockstep import DEFAULT_MAX_STEP_US, DEFAULT_STEP_US, DEFAULT_TIMEOUT_S, Lockstep
from mission.wire.networks import MAX_FLEET, MAX_NETWORKS
from mission.wire.ports import LinkError, parse_link_url
from mission.wire.udp import DatagramSocket
from mission.wire.vehicle_args import Refused, counts_line, parse_pace
from sitl.lifecycle import say, serve

PROG = "concord world"
MAX_WAIT_S = 0.1  #: the longest select wait (how soon a signal's flag is seen)
MAX_DATAGRAMS = 4096  #: datagrams read per pass at most
MAX_DATAGRAM_BYTES = 8192  #: frames for one participant are sent together, up to this much a datagram
PROGRESS_S = 5.0


def _listen(text: str) -> tuple[str, int]:
    try:
        mode, host, port = parse_link_url(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    if mode != "udpin":
        raise argparse.ArgumentTypeError(f"the world listens: expected udpin:HOST:PORT, got {text!r}")
    return host, port


def pace_arg(text: str) -> float | None:
    """:func:`mission.wire.vehicle_args.parse_pace` for ``--speedup``."""
    try:
        return parse_pace(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _bounded(low: float, high: float, kind=float):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            value = math.nan
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected a number from {low:g} to {high:g}, got {text!r}")
        return value

    return parse


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``concord world``'s arguments to ``parser``."""
    parser.add_argument("--listen", type=_listen, default=(ports.LOOPBACK, ports.WORLD_PORT),
                        metavar="udpin:HOST:PORT", help=f"where to listen (default udpin:127.0.0.1:{ports.WORLD_PORT})")
    parser.add_argument("--world-key", metavar="FILE",
                        help="the world's secret, 64 hex digits readable by the owner alone: every participant "
                        "signs with it (default: a fresh one, in a file the ready line names)")
    parser.add_argument("--speedup", type=pace_arg, default=1.0, metavar="X|max",
                        help="at most X simulated seconds per wall second, or max (default 1)")
    # a fleet and its ground stations (one a network at most)
    parser.add_argument("--participants", type=_bounded(0, MAX_FLEET + MAX_NETWORKS, int), default=0, metavar="N",
                        help="hold the clock at 0 until N participants have joined (default 0: the first)")
    parser.add_argument("--step-ms", type=_bounded(1, 1000), default=DEFAULT_STEP_US / 1000, metavar="MS",
                        help="the grant of simulated time while robots may touch: how often contacts are "
                        f"resolved (default {DEFAULT_STEP_US / 1000:g} ms)")
    parser.add_argument("--max-step-ms", type=_bounded(1, 10000), default=DEFAULT_MAX_STEP_US / 1000, metavar="MS",
                        help="the longest grant, while no two robots can meet within it, the vehicles times "
                        "it stay within 100 vehicle-seconds and, at a pace, it lasts at most 0.1 s of wall time "
                        f"(default {DEFAULT_MAX_STEP_US / 1000:g} ms)")
    parser.add_argument("--timeout", type=_bounded(0.05, 600), default=DEFAULT_TIMEOUT_S, metavar="S",
                        help=f"wall seconds before a silent participant is dropped (default {DEFAULT_TIMEOUT_S:g})")
    parser.add_argument("--progress", type=_bounded(0, 3600), default=PROGRESS_S, metavar="S",
                        help=f"wall seconds between progress lines, 0 for none (default {PROGRESS_S:g})")
    return parser


def add_parser(commands) -> argparse.ArgumentParser:
    """Add the ``world`` sub-command to an ``add_subparsers()`` object; it runs :func:`run`."""
    parser = commands.add_parser(
        "world", help="run a fleet's world: one simulated clock (lockstep) and one arena (contacts)",
        description="Run the world vehicles join with `concord sitl --world URL`: it grants simulated time "
        "in lockstep and resolves the robots' contacts. Prints one line ending in 'ready'.")
    add_arguments(parser)
    parser.set_defaults(run=run)
    return parser


def _separate(xy, diameters):
    """:func:`sitl.robot.separate`, imported at the first contact check (scipy's k-d tree
    costs a second of start-up that the ready line need not wait for)."""
    from sitl.robot import separate

    return separate(xy, diameters)


def batched(frames: list[bytes], limit: int = MAX_DATAGRAM_BYTES) -> list[bytes]:
    """``frames`` joined, in order, into datagrams of at most ``limit`` bytes (a frame
    longer than that alone)."""
    out: list[bytes] = []
    for frame in frames:
        if out and len(out[-1]) + len(frame) <= limit:
            out[-1] += frame
        else:
            out.append(frame)
    return out


def hand(lockstep: Lockstep, item, wall_s: float) -> bool:
    """Give ``lockstep`` a message a participant sent the world; False if it is not one for the world."""
    if isinstance(item, Join):
        lockstep.join(item, wall_s)
    elif isinstance(item, Reached):
        lockstep.reached(item, wall_s)
    elif isinstance(item, Flow):
        lockstep.flow(item.vehicle, item.sent, item.sender)
    else:
        return False
    return True


class World:
    """The world's socket around a :class:`~mission.wire.lockstep.Lockstep`; :meth:`run` is its loop."""

    def __init__(self, args: argparse.Namespace) -> None:
        host, port = args.listen
        url = f"udpin:{host}:{port}"
        self.keys: KeyFolder | None = None
        if args.world_key is not None:
            try:
                key = read_key(args.world_key)
            except KeyFileError as error:
                raise OSError(f"--world-key: {error}") from None
            self.key_file = args.world_key
        else:
            key = fresh_key()
            self.keys = KeyFolder(world=key, prefix="concord-world-")
            self.key_file = self.keys.file(WORLD_KEY_NAME)
        try:
            self.sock = DatagramSocket(url, name=f"cannot listen on {url}", receive_bytes=1 << 21, send_bytes=1 << 21)
        except LinkError as error:
            self.close()
            raise OSError(str(error)) from None
        self.url = f"udpin:{host}:{self.sock.address[1]}"
        self.speedup = args.speedup
        self.lockstep = Lockstep(args.participants, args.speedup, round(args.step_ms * 1000), args.timeout,
                                 resolve=_separate, max_step_us=round(args.max_step_ms * 1000))
        self.codec = WorldCodec(WORLD_SYSTEM_ID, WORLD_COMPONENT_ID, key=key)
        self.addresses: dict[tuple[int, int], tuple[str, int]] = {}  #: by (network, system id)
        self.progress_s = args.progress
        self.stop_reason: str | None = None
        self.wall_s = 0.0
        self.send_errors = 0

    def ready_line(self) -> str:
        """What it prints once listening (ends in ``ready``)."""
        pace = "as fast as possible" if self.speedup is None else f"at most {self.speedup:g}x"
        wait = self.lockstep.expected
        key = f"key {self.key_file}, " if self.keys is not None else ""
        return (f"{PROG}: {self.url}, {pace}, " + (f"waiting for {wait} participants, " if wait else "") + key
                + "ready")

    def stop(self, reason: str) -> None:
        """Ask the loop to end (from a signal handler)."""
        if self.stop_reason is None:
            self.stop_reason = reason

    def run(self) -> None:
        """The loop: read, hand to the barrier, send what it says, until stopped."""
        lockstep, sock, codec = self.lockstep, self.sock, self.codec
        wall = time.monotonic
        start = wall()
        parent, next_check = os.getppid(), start + 1.0
        next_progress = start + self.progress_s if self.progress_s else math.inf
        said = 0
        while self.stop_reason is None:
            now = wall()
            wait = min(MAX_WAIT_S, lockstep.wake_s(now))
            ready, _, _ = select.select([sock], [], [], wait)
            now = wall()
            if ready:
                for _ in range(MAX_DATAGRAMS):
                    try:
                        received = sock.receive()
                    except OSError:
                        continue
                    if received is None:
                        break
                    data, address = received
                    for item in codec.parse(data, address):
                        self._take(item, address, now)
            outgoing: dict[tuple[str, int], list[bytes]] = {}
            for item in lockstep.poll(wall()):
                to = self.addresses.get(item.receiver)
                if to is not None:
                    outgoing.setdefault(to, []).append(codec.pack(item))
            for address, frames in outgoing.items():  # the station's states and grant: a few datagrams, not one each
                for datagram in batched(frames):
                    try:
                        sock.send(datagram, address)
                    except OSError:
                        self.send_errors += 1
            for event in lockstep.events[said:]:
                say(f"{PROG}: t = {to_s(event.time_us):.2f} s: {event.kind}"
                    + (f": {event.detail}" if event.detail else ""))
            said = len(lockstep.events)
            if now >= next_progress:
                next_progress = now + self.progress_s
                if lockstep.phase != "joining":
                    say(f"{PROG}: t = {to_s(lockstep.time_us):.2f} s, real-time factor "
                        f"{lockstep.real_time_factor:.2f}, {len(self.addresses)} participants")
            if now >= next_check:
                next_check = now + 1.0
                if os.getppid() != parent:
                    self.stop("parent exited")
        self.wall_s = wall() - start

    def _take(self, item, address, now: float) -> None:
        """A participant's message: a JOIN says where it is; anything else must come from there."""
        if isinstance(item, Join):
            self.addresses[item.sender] = address
        elif (sender := getattr(item, "sender", None)) is None or self.addresses.get(sender) != address:
            self.codec.refuse("not from its sender's address", address)
            return
        if not hand(self.lockstep, item, now):
            self.codec.refuse("not for the world", address)

    def summary(self) -> str:
        """The line printed at exit."""
        ls = self.lockstep
        drops = sum(p.drops for p in ls.participants.values())
        refused = sum(ls.refused.values()) + sum(self.codec.refused.values())
        rate = to_s(ls.time_us) / self.wall_s if self.wall_s > 0 else math.nan
        return (f"{PROG}: stopped ({self.stop_reason}) at t = {to_s(ls.time_us):.2f} s after {self.wall_s:.1f} s "
                f"({rate:.2f}x overall); {ls.boundaries} boundaries, {len(ls.participants)} participants, "
                f"{drops} drop-outs, {refused} messages refused")

    def counts(self) -> Refused:
        """What it refused from outside the fleet, by reason and by source address (a
        participant's late or repeated report, which the barrier passes over, is not)."""
        return {"refused": dict(self.codec.refused), "refused_from": dict(self.codec.refused_from)}

    def counts_lines(self, prog: str) -> list[str]:
        """Its counts line (:meth:`counts`), for :func:`sitl.lifecycle.serve`."""
        return [counts_line(prog, self.counts())]

    def close(self) -> None:
        """Close the socket, and remove a key it made."""
        if getattr(self, "sock", None) is not None:
            self.sock.close()
        if self.keys is not None:
            self.keys.remove()


def run(args: argparse.Namespace) -> int:
    """Run ``concord world`` with parsed ``args``; its exit status (2: it cannot listen)."""
    return serve(lambda: World(args), PROG, (OSError,))


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl.world ...``: the same as ``concord world ...``."""
    return run(add_arguments(OneLineParser(prog=PROG)).parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
