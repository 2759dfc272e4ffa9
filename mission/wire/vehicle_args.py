"""A vehicle process's command line, one definition for both ends: ``concord sitl``
parses it (:func:`add_vehicle_arguments`) and a launcher writes it
(:meth:`VehicleArgs.argv`); :class:`VehicleArgs` is what it says, typed. Also the
values both ends read alike (``--param NAME=VALUE``, the signing-key file, a pace) and
the launcher's pid in the environment (:func:`ask_for_death_signal`)."""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, NoReturn, NotRequired, TypedDict, TypeVar

from mission.files.bounds import MISSION
from mission.vocabulary import AirframeName, ApiAccess, Controller, Kind
from mission.wire import networks, ports
from mission.wire.keys import read_key
from mission.wire.ports import LinkError, parse_link_url

PARAM_NAME_LENGTH = 16  #: MAVLink's param_id
#: A quadrotor's payload: at most this mass (the Qball-X4 lifts about 0.9 kg more at full
#: throttle) and this far from the frame centre along each body axis (a mission file's bounds).
MAX_PAYLOAD_KG = MISSION["agents[].payload_kg"].high
MAX_PAYLOAD_OFFSET_M = MISSION["agents[].payload_offset_m[]"].high
#: The environment variable a launcher sets to its pid for the processes it starts (see
#: :func:`ask_for_death_signal`).
PARENT_PID_ENV = "CONCORD_PARENT_PID"


def parse_number(text: str) -> int | float:
    """An int if ``text`` is one, else a float (ValueError if neither)."""
    try:
        return int(text)
    except ValueError:
        return float(text)


def parse_param(text: str) -> tuple[str, int | float]:
    """``NAME=VALUE`` (a PX4-style parameter name, a finite number) → (NAME, value);
    ValueError (one line) says why not."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ValueError(f"expected NAME=VALUE, got {text!r}")
    if len(name) > PARAM_NAME_LENGTH or not all(c.isalnum() or c == "_" for c in name):
        raise ValueError(f"parameter names are up to {PARAM_NAME_LENGTH} letters, digits or _, got {name!r}")
    try:
        number = parse_number(value.strip())
    except ValueError:
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if isinstance(number, float) and not math.isfinite(number):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    return name, number


def read_signing_key(path: str) -> bytes:
    """The 32-byte secret in key file ``path`` (:func:`mission.wire.keys.read_key`: 64 hex
    digits, readable by its owner alone); ValueError (one line) if it cannot be used."""
    return read_key(path)


MAX_SPEEDUP = 1000.0  #: the highest speedup any command takes
FASTEST = "max"  #: the pace word for "as fast as the slowest participant allows"


def parse_pace(text: str) -> float | None:
    """A world's pace: ``max`` (None: as fast as the slowest participant allows) or a
    speedup above 0 and at most :data:`MAX_SPEEDUP`; ValueError saying so otherwise."""
    if text.strip() == FASTEST:
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value <= MAX_SPEEDUP:
        raise ValueError(f"expected '{FASTEST}' or a speedup above 0 and at most {MAX_SPEEDUP:g}, got {text!r}")
    return value


def ask_for_death_signal() -> None:
    """Have the kernel send this process SIGTERM when its parent dies (Linux's
    ``PR_SET_PDEATHSIG``; elsewhere nothing), so that no vehicle outlives its launcher.

    A process a launcher starts asks for this itself, first thing: the launcher forks with
    no ``preexec_fn``, so the fork runs no Python and no library's fork handlers (gRPC's,
    which MAVSDK loads, abort a forked child that closes their descriptors). A launcher
    that died before the request took effect, while this process was starting, is seen
    here: it left its pid in :data:`PARENT_PID_ENV`, this process's parent is another
    one and that pid has ended. The process then exits (status 1). The variable is taken
    out of the environment, so that it means nothing to this process's own children."""
    launcher = os.environ.pop(PARENT_PID_ENV, "")
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if launcher.isdigit() and os.getppid() != int(launcher) and process_ended(int(launcher)):
        os._exit(1)


def process_ended(pid: int) -> bool:
    """Whether process ``pid`` has ended (gone, or a zombie not yet reaped)."""
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state in ("Z", "X")


def gcs_source(address: tuple[str, int]) -> str:
    """How a vehicle's ready line gives where its GCS link sends from: ``HOST:PORT``."""
    return f"{address[0]}:{address[1]}"


def read_gcs_source(ready_line: str) -> tuple[str, int] | None:
    """Where a vehicle's GCS link sends from, as its ready line says (``GCS URL from
    HOST:PORT``); None if it does not say."""
    import re

    found = re.search(r"\bGCS \S+ from (\d{1,3}(?:\.\d{1,3}){3}):(\d{1,5})\b", ready_line)
    return (found.group(1), int(found.group(2))) if found else None


COUNTS_WORD = "counts"  #: a process's last line, ``PROG: counts {json}``: what it refused


class Refused(TypedDict):
    """What one link of a process refused, as its counts line says: a vehicle's by link
    (``{"gcs": Refused, "api": ..., "world": ...}``), the world's for its one socket."""

    refused: dict[str, int]  #: reason (or, on the API link, message name) → datagrams, frames or messages
    refused_from: NotRequired[dict[str, int]]  #: "HOST:PORT" (or "others") → datagrams or frames


def counts_line(prog: str, counts: Mapping[str, object]) -> str:
    """The line a process prints last: what it refused, as JSON (a launcher reads it back)."""
    import json

    return f"{prog}: {COUNTS_WORD} {json.dumps(counts, sort_keys=True)}"


def read_counts_line(line: str) -> dict[str, Any] | None:  # Any: a JSON object's values
    """The counts of a :func:`counts_line`, or None if ``line`` is not one."""
    import json

    _, sep, text = line.partition(f": {COUNTS_WORD} ")
    if not sep:
        return None
    try:
        counts = json.loads(text)
    except ValueError:
        return None
    return counts if isinstance(counts, dict) else None


# --- the command line ------------------------------------------------------------------


def format_number(value: float) -> str:
    """A number as a command line carries it: ints without a point, floats exactly
    (:func:`parse_number` reads it back)."""
    if isinstance(value, bool):
        raise TypeError(f"expected a number, got {value!r}")
    if isinstance(value, int) or (isinstance(value, float) and value.is_integer() and abs(value) < 1e15):
        return str(int(value))
    return repr(float(value))


_T = TypeVar("_T")
_E = TypeVar("_E", bound=Enum)


def argument_type(parse: Callable[[str], _T]) -> Callable[[str], _T]:
    """An argparse type from a function that raises ValueError with one readable line."""

    def convert(text: str) -> _T:
        try:
            return parse(text)
        except ValueError as error:
            raise argparse.ArgumentTypeError(str(error)) from None

    convert.__name__ = parse.__name__.strip("_")  # argparse names it in its "invalid ..." message
    return convert


def _member(enum: type[_E]) -> Callable[[str], _E | str]:
    """An argparse type that reads a word as ``enum``'s member, leaving any other word as
    it is for ``choices`` to refuse (with the words listed as they are typed)."""

    def convert(text: str) -> _E | str:
        try:
            return enum(text)
        except ValueError:
            return text

    convert.__name__ = enum.__name__
    return convert


def _numbers(text: str, sizes: tuple[int, ...], what: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) not in sizes or not all(math.isfinite(v) for v in values):
        raise ValueError(f"expected {what}, got {text!r}")
    return values


def _instance(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = -1
    most = 65535 - ports.api_port(0) - 1  # its default API port must be a UDP port
    if not 0 <= n <= most:
        raise ValueError(f"expected an instance number from 0 to {most}, got {text!r}")
    return n


def _sysid(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise ValueError(f"expected a system id, got {text!r}") from None
    problem = ports.sysid_problem(n)
    if problem is not None:
        raise ValueError(problem)
    return n


def _network(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n < networks.MAX_NETWORKS:
        raise ValueError(f"expected a network from 0 to {networks.MAX_NETWORKS - 1}, got {text!r}")
    return n


def _url(text: str) -> str:
    parse_link_url(text)
    return text


def _world_url(text: str) -> str:
    mode, _, _ = parse_link_url(text)
    if mode != "udpout":
        raise LinkError(f"the vehicle sends to its world: expected udpout:HOST:PORT, got {text!r}")
    return text


def _speedup(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not 0 < x <= MAX_SPEEDUP:
        raise ValueError(f"expected a speedup in (0, {MAX_SPEEDUP:g}], got {text!r}")
    return x


def _home(text: str) -> tuple[float, float, float]:
    lat, lon, alt = _numbers(text, (3,), "LAT,LON,ALT (degrees, degrees, metres AMSL)")
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and -500 <= alt <= 10000):
        raise ValueError(f"latitude, longitude or altitude out of range in {text!r}")
    return lat, lon, alt


def payload_mass(text: str) -> float:
    """``--payload-kg``: a mass in kg, 0 to :data:`MAX_PAYLOAD_KG`."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.0 <= value <= MAX_PAYLOAD_KG:
        raise ValueError(f"expected a mass between 0 and {MAX_PAYLOAD_KG:g} kg, got {text!r}")
    return value


def payload_offset(text: str) -> tuple[float, float, float]:
    """``--payload-offset``: X,Y,Z in metres (body FLU, from the frame centre), each within
    ±:data:`MAX_PAYLOAD_OFFSET_M`."""
    values = _numbers(text, (3,), f"X,Y,Z in metres within ±{MAX_PAYLOAD_OFFSET_M:g}")
    if not all(abs(v) <= MAX_PAYLOAD_OFFSET_M for v in values):
        raise ValueError(f"expected X,Y,Z in metres within ±{MAX_PAYLOAD_OFFSET_M:g}, got {text!r}")
    x, y, z = values
    return x, y, z


def _start(text: str) -> tuple[float, float, float]:
    values = _numbers(text, (2, 3), "X,Y[,HEADING_DEG] (metres, metres, degrees)")
    if not all(abs(v) <= 100000 for v in values[:2]):
        raise ValueError(f"start position out of range in {text!r}")
    return values[0], values[1], math.radians(values[2]) if len(values) == 3 else 0.0


def add_vehicle_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``concord sitl``'s arguments to ``parser``; every value is checked as it is read
    (a bad one: argparse's error, one line with :class:`mission.command_line.OneLineParser`)."""
    parser.add_argument("kind", type=_member(Kind), choices=[k.value for k in Kind],
                        help="quadrotor (Qball-X4) or ground robot (Qbot)")
    parser.add_argument("--instance", type=argument_type(_instance), default=0, metavar="N",
                        help="instance number: default system id N + 1, API port 14540 + N (default 0)")
    parser.add_argument("--sysid", type=argument_type(_sysid), metavar="S", help="MAVLink system id (default N + 1)")
    parser.add_argument("--network", type=argument_type(_network), default=0, metavar="K",
                        help="the MAVLink network it is on, in a fleet of more than 250 vehicles (default 0)")
    parser.add_argument("--gcs-url", type=argument_type(_url), metavar="URL",
                        help=f"GCS link, udpout:HOST:PORT or udpin:HOST:PORT (default {ports.gcs_url()})")
    parser.add_argument("--api-url", type=argument_type(_url), metavar="URL",
                        help="API link for MAVSDK/pymavlink (default udpout:127.0.0.1:14540+N, skipping 14550)")
    parser.add_argument("--speedup", type=argument_type(_speedup), default=1.0, metavar="X",
                        help="simulated seconds per wall second (default 1)")
    parser.add_argument("--home", type=argument_type(_home), metavar="LAT,LON,ALT",
                        help="where the arena origin is on Earth (default PX4 SITL's, Zürich, 488 m)")
    parser.add_argument("--start", type=argument_type(_start), default=(0.0, 0.0, 0.0), metavar="X,Y[,HEADING_DEG]",
                        help="start position in the arena (m, ENU) and heading (deg from +x, anticlockwise)")
    parser.add_argument("--airframe", type=_member(AirframeName), choices=[a.value for a in AirframeName],
                        help="the vehicle's model and limits: a quad is qball-x4 (the default, the thesis's) or x500 "
                        "(PX4's default vehicle, at its speeds); a rover is qbot")
    parser.add_argument("--controller", type=_member(Controller), choices=[c.value for c in Controller],
                        help="quadrotor attitude law at boot (default ismc)")
    parser.add_argument("--state-dir", metavar="DIR", help="where parameters persist (default: nowhere)")
    parser.add_argument("--signing-key", metavar="FILE",
                        help="MAVLink 2 signing secret: a file with 64 hex digits (32 bytes), readable by its "
                        "owner alone")
    parser.add_argument("--api-access", type=_member(ApiAccess), choices=[a.value for a in ApiAccess],
                        help="what the API link takes unsigned: signed (nothing that acts; the default with a "
                        "key), open (everything, reported to the ground station; the default without one) or "
                        "read-only (nothing that acts)")
    parser.add_argument("--param", type=argument_type(parse_param), action="append", default=[], metavar="NAME=VALUE",
                        help="set a parameter at start, as a PARAM_SET would (repeatable)")
    parser.add_argument("--world", type=argument_type(_world_url), metavar="URL",
                        help="run in lockstep with this world (udpout:HOST:PORT): its clock and arena; "
                        "without it the vehicle free-runs at --speedup")
    parser.add_argument("--world-key", metavar="FILE",
                        help="the world's secret (64 hex digits, readable by the owner alone), which --world needs: "
                        "the world names its file")
    parser.add_argument("--protocol", action="append", default=[], metavar="SPEC", dest="protocols",
                        help="a consensus protocol to run besides the built-in and installed ones: "
                        "package.module:Name or /path/file.py:Name (repeatable; its code runs in the vehicle)")
    parser.add_argument("--payload-kg", type=argument_type(payload_mass), default=0.0, metavar="M",
                        help="a quadrotor's payload, kg: a point mass its controller does not know of (Section 6.4)")
    parser.add_argument("--payload-offset", type=argument_type(payload_offset), default=(0.0, 0.0, 0.0),
                        metavar="X,Y,Z",
                        help="where the payload sits, m from the frame centre (body: forward, left, up)")
    return parser


class _Refusing(argparse.ArgumentParser):
    """A parser for :meth:`VehicleArgs.from_argv`: its errors are ValueErrors, not exits."""

    def error(self, message: str) -> NoReturn:
        raise ValueError(message)


@dataclass(frozen=True)
class VehicleArgs:
    """One vehicle process: everything its command line says, typed.

    ``x_m``, ``y_m`` and ``heading_rad`` are the start pose in the arena frame (ENU,
    heading anticlockwise from +x); ``gcs_url`` and ``api_url`` are the vehicle's side of
    its two links (``udpout:HOST:PORT``: the vehicle sends there, a client listens);
    ``api_url`` defaults to :func:`mission.wire.ports.api_url` of the instance. ``params`` are
    parameter overrides (``--param NAME=VALUE``); ``controller`` ``None`` leaves the
    vehicle's default (ISMC); ``home`` is the arena origin as (lat°, lon°, alt m AMSL) or
    ``None`` for the vehicle's default; ``world_url`` the world it runs in lockstep with
    (None: free-running) and ``world_key`` the file of its key; ``signing_key`` the file
    of the MAVLink 2 signing key and ``api_access`` what the API link takes unsigned
    (:class:`~mission.vocabulary.ApiAccess`); ``payload_kg`` and ``payload_offset_m`` a
    quadrotor's payload; ``protocols`` the consensus protocols it loads beside the built-in
    and installed ones (:func:`mission.protocols.load` specs); ``airframe`` its model and
    limits (None: the Qball-X4 or the Qbot); ``network`` its MAVLink network.
    """

    kind: Kind
    instance: int
    sysid: int
    x_m: float = 0.0
    y_m: float = 0.0
    heading_rad: float = 0.0
    controller: Controller | None = None
    gcs_url: str = ports.gcs_url()
    api_url: str = ""
    speedup: float = 1.0
    home: tuple[float, float, float] | None = None
    params: Mapping[str, float] = field(default_factory=dict)
    state_dir: str | None = None
    signing_key: str | None = None  #: the key file's path
    api_access: ApiAccess | None = None  #: None: the vehicle's default (signed with a key, else open)
    world_url: str | None = None
    world_key: str | None = None  #: the world's key file's path
    payload_kg: float = 0.0
    payload_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: body FLU, m
    protocols: tuple[str, ...] = ()
    airframe: AirframeName | None = None  #: None: the kind's default
    network: int = 0  #: its MAVLink network (:mod:`mission.wire.networks`)

    def __post_init__(self) -> None:
        if self.airframe is not None and self.airframe.kind != self.kind:
            known = ", ".join(a for a in AirframeName if a.kind == self.kind)
            raise ValueError(f"--airframe: {self.airframe} is not a {self.kind}'s (a {self.kind} is {known})")
        if not self.api_url:
            object.__setattr__(self, "api_url", ports.api_url(self.instance))
        object.__setattr__(self, "params", dict(self.params))

    @property
    def api_port(self) -> int:
        """UDP port of the API link."""
        return parse_link_url(self.api_url)[2]

    @property
    def gcs_port(self) -> int:
        """UDP port of the GCS link."""
        return parse_link_url(self.gcs_url)[2]

    def argv(self) -> list[str]:
        """The arguments after ``concord sitl``: kind first, then every option as
        ``--name=value`` (so a negative start or latitude is not read as an option)."""
        heading_deg = math.degrees(self.heading_rad)
        args = [
            str(self.kind),
            f"--instance={self.instance}",
            f"--sysid={self.sysid}",
            *([f"--network={self.network}"] if self.network else []),
            f"--gcs-url={self.gcs_url}",
            f"--api-url={self.api_url}",
            f"--speedup={format_number(self.speedup)}",
            f"--start={format_number(self.x_m)},{format_number(self.y_m)},{format_number(heading_deg)}",
        ]
        if self.home is not None:
            args.append("--home=" + ",".join(format_number(v) for v in self.home))
        if self.airframe is not None:
            args.append(f"--airframe={self.airframe}")
        if self.controller is not None:
            args.append(f"--controller={self.controller}")
        if self.state_dir is not None:
            args.append(f"--state-dir={self.state_dir}")
        if self.signing_key is not None:
            args.append(f"--signing-key={self.signing_key}")
        if self.api_access is not None:
            args.append(f"--api-access={self.api_access}")
        for name, value in self.params.items():
            args.append(f"--param={name}={format_number(value)}")
        if self.world_url is not None:
            args.append(f"--world={self.world_url}")
        if self.world_key is not None:
            args.append(f"--world-key={self.world_key}")
        if self.payload_kg:
            args.append(f"--payload-kg={format_number(self.payload_kg)}")
            args.append("--payload-offset=" + ",".join(format_number(v) for v in self.payload_offset_m))
        args.extend(f"--protocol={spec}" for spec in self.protocols)
        return args

    @classmethod
    def from_namespace(cls, ns: argparse.Namespace) -> VehicleArgs:
        """What :func:`add_vehicle_arguments` parsed, with ``concord sitl``'s defaults filled in."""
        x, y, heading = ns.start
        return cls(
            kind=Kind(ns.kind), instance=ns.instance,
            sysid=ns.sysid if ns.sysid is not None else ports.default_sysid(ns.instance),
            x_m=x, y_m=y, heading_rad=heading, controller=ns.controller,
            gcs_url=ns.gcs_url or ports.gcs_url(), api_url=ns.api_url or ports.api_url(ns.instance),
            speedup=ns.speedup, home=ns.home, params=dict(ns.param), state_dir=ns.state_dir,
            signing_key=ns.signing_key, api_access=ns.api_access, world_url=ns.world, world_key=ns.world_key,
            payload_kg=ns.payload_kg,
            payload_offset_m=tuple(ns.payload_offset), protocols=tuple(ns.protocols), airframe=ns.airframe,
            network=ns.network)

    @classmethod
    def from_argv(cls, argv: Sequence[str]) -> VehicleArgs:
        """Read a ``concord sitl`` argument list (what :meth:`argv` writes); ValueError
        (one line) if it is not one."""
        try:
            return cls.from_namespace(_ARGV.parse_args(list(argv)))
        except argparse.ArgumentError as error:
            raise ValueError(str(error)) from None


_ARGV = add_vehicle_arguments(_Refusing(prog="concord sitl", add_help=False, exit_on_error=False))

