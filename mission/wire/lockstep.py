"""The world's clock: one simulated time for every participant of a fleet, granted in steps.

Conservative time management (HLA's time advance, FMI's master algorithm): nobody runs
past the time the world grants, and the world grants more only once every participant
has reached the last grant. Pure: the caller passes the wall time into every call and
carries the messages (:mod:`mission.dialect.world`) to and from the participants.

How a boundary goes (the vehicles, then the ground station), the grant, the pacing, the
step's length and the barrier's time-out are in docs/internals.md, "The world's clock, step
by step".
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from mission.dialect.world import EVERY_DATAGRAM, GROUND_STATION, QUAD, ROLES, ROVER, Grant, Join, Reached, WorldState
from mission.maths.linear_agents import QballX4, Qbot

DEFAULT_STEP_US = 20_000  #: the grant while robots may touch, us of simulated time: their control tick
DEFAULT_MAX_STEP_US = 1_000_000  #: the longest grant, us, when no two robots can meet within it
SHORT_LONG_STEP_US = 100_000  #: a long grant's length whatever the pace and the fleet's size, us
#: a longer grant: vehicles × its length at most this, us: the work the 100 ms grant already
#: gives a fleet of 1000, so no smaller fleet's grant is more work than that one's
GRANT_BUDGET_US = 100_000_000
GRANT_WALL_S = 0.1  #: a longer grant at a pace: at most this long in wall time
DEFAULT_TIMEOUT_S = 2.0  #: wall seconds a participant may take to report before it is dropped
RTF_WINDOW_S = 2.0  #: wall seconds over which the real-time factor is measured

FLOOR_CONTACT_M = 0.1  #: a quadrotor lower than this is on the floor: its cage meets the robots
Resolve = Callable[[np.ndarray, np.ndarray], np.ndarray]


def closest_gap(xy: np.ndarray, sizes: np.ndarray) -> float:
    """The least edge-to-edge gap between any two of the discs centred at ``xy`` (N, 2) with
    diameters ``sizes``, m (negative where two overlap): O(N log N) with a k-d tree, exact.
    Each disc's nearest centre bounds the least gap from above (g); the pair that has it is
    no farther apart than g plus the largest diameter, so those pairs alone are measured."""
    tree = cKDTree(xy)
    dist, nearest = tree.query(xy, k=2)
    # (a disc's nearest other one: with two centres at one point, the tree may list itself second)
    other = np.where(nearest[:, 1] == np.arange(len(xy)), nearest[:, 0], nearest[:, 1])
    bound = float((dist[:, 1] - 0.5 * (sizes + sizes[other])).min())
    pairs = tree.query_pairs(max(0.0, bound + float(sizes.max())), output_type="ndarray")
    if not len(pairs):
        return bound
    i, j = pairs[:, 0], pairs[:, 1]
    gaps = np.linalg.norm(xy[i] - xy[j], axis=1) - 0.5 * (sizes[i] + sizes[j])
    return min(bound, float(gaps.min()))


@dataclass(frozen=True)
class LockstepEvent:
    """Something the world's log should say: ``kind`` is "joined", "started", "dropped" or "rejoined"."""

    kind: str
    participant: tuple[int, int] | None  #: (network, system id)
    time_us: int
    wall_s: float
    detail: str = ""


@dataclass
class Participant:
    """What the world knows of one participant."""

    sysid: int
    role: int
    network: int = 0  #: of ``sysid`` (:mod:`mission.wire.networks`); a ground station's is 0
    time_us: int = 0  #: the last time it reported reaching
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    heading: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    sent: int = 0  #: datagrams it has sent to the ground station (vehicles)
    expect: int = 0  #: datagrams the ground station has sent it, in the station's present session (vehicles)
    base: int = 0  #: of those, the ones sent before the vehicle's count last started again
    recount: bool = False  #: its next grant restarts its count: take everything (EVERY_DATAGRAM)
    next_us: int = 0  #: the earliest later boundary it asked for (0: none)
    active: bool = False  #: in the barrier now
    reported: bool = False  #: has reported the boundary the world waits for
    waiting: bool = False  #: asked to rejoin at the next boundary
    drops: int = 0
    correction: tuple[float, float] | None = field(default=None, repr=False)

    @property
    def vehicle(self) -> bool:
        return self.role != GROUND_STATION

    @property
    def key(self) -> tuple[int, int]:
        """(network, system id)."""
        return (self.network, self.sysid)

    @property
    def name(self) -> str:
        """``"rover 3"``, beyond network 0 ``"rover 3 of network 1"``."""
        return f"{ROLES[self.role]} {self.sysid}" + (f" of network {self.network}" if self.network else "")


class Lockstep:
    """The barrier and the pace of one world (see the module docstring).

    Parameters
    ----------
    expected
        Participants to wait for before time starts (0: start with the first).
    speedup
        At most this many simulated seconds per wall second; None: as fast as possible.
    step_us
        The grant while robots may touch, us.
    max_step_us
        The longest grant, us, when no two robots can meet within it and the grant stays
        cheap and brief (:meth:`longest_us`; None: ``step_us``).
    timeout_s
        Wall seconds after which a participant that has not reported is dropped.
    resolve
        Contacts: (N, 2) disc centres and their (N,) diameters → (N, 2) centres that do
        not overlap; None: no contacts.
    robot
        The robots' size and wheel limit (:class:`mission.maths.linear_agents.Qbot`).
    quad
        The quadrotors' cage (:class:`mission.maths.linear_agents.QballX4`), a disc while on the floor.
    """

    def __init__(self, expected: int = 0, speedup: float | None = 1.0, step_us: int = DEFAULT_STEP_US,
                 timeout_s: float = DEFAULT_TIMEOUT_S, resolve: Resolve | None = None,
                 max_step_us: int | None = DEFAULT_MAX_STEP_US, robot: Qbot = Qbot(),
                 quad: QballX4 = QballX4()) -> None:
        if speedup is not None and not (math.isfinite(speedup) and speedup > 0):
            raise ValueError("speedup must be a positive number or None")
        if step_us < 1 or timeout_s <= 0 or expected < 0:
            raise ValueError("step_us ≥ 1, timeout_s > 0 and expected ≥ 0")
        self.expected, self.speedup, self.step_us = int(expected), speedup, int(step_us)
        #: the longest grant, a whole number of steps
        self.max_step_us = self.step_us * max(1, int(max_step_us) // self.step_us if max_step_us else 1)
        self.robot, self.quad = robot, quad
        self.timeout_s, self.resolve = float(timeout_s), resolve
        self.participants: dict[tuple[int, int], Participant] = {}  #: by (network, system id)
        self.time_us = 0  #: the boundary the world is at
        self.next_us = 0  #: the end of the grant in progress
        self.phase = "joining"  #: joining → vehicles → station → pacing → vehicles ...
        self.events: list[LockstepEvent] = []
        self.boundaries = 0  #: boundaries completed
        self.refused: dict[str, int] = {}  #: reports that made no sense, by reason
        self._since = 0.0  #: wall time the current phase began
        self._origin: float | None = None  #: wall time of simulated time 0 at the pace (moved on a stall)
        self._rtf: deque[tuple[float, int]] = deque()
        self.real_time_factor = math.nan

    # --- input --------------------------------------------------------------------------------

    def join(self, join: Join, wall_s: float) -> None:
        """A participant asks to take part (its first JOIN, a repeat, or a rejoin)."""
        if join.role == GROUND_STATION and join.network != 0:
            self._refuse("ground station off network 0")
            return
        p = self.participants.get(join.sender)
        if p is None:
            p = self.participants[join.sender] = Participant(join.sysid, join.role, join.network, join.time_us,
                                                             join.x, join.y, heading=join.heading)
            self._event("joined", p.key, wall_s, p.name)
            if self.phase == "joining":
                p.active = p.reported = True
            else:
                p.waiting = True
                if not p.vehicle:
                    self._new_station_session()
            return
        if p.role != join.role:
            self._refuse("role changed")
            return
        if not p.active and not p.waiting:  # a JOIN after a drop: a process started again
            p.waiting = True
            p.time_us = join.time_us
            if p.vehicle:
                p.x, p.y, p.heading = join.x, join.y, join.heading
                p.recount = True  # its count of the station's datagrams starts from nothing
            else:
                self._new_station_session()

    def _new_station_session(self) -> None:
        """A ground station's process joins: its counts of what it sent start from 0."""
        for p in self._vehicles():
            p.expect = p.base = 0

    def _vehicles(self) -> list[Participant]:
        """Every vehicle that has joined, in the barrier or not."""
        return [p for p in self.participants.values() if p.vehicle]

    def reached(self, report: Reached, wall_s: float) -> None:
        """A participant reports the end of its grant."""
        p = self.participants.get(report.sender)
        if p is None:
            self._refuse("not joined")
            return
        if not p.active:
            if not p.waiting:  # dropped, and speaking again: it rejoins at the next boundary
                p.waiting = True
            self._take(p, report)
            return
        phase = "vehicles" if p.vehicle else "station"
        if self.phase != phase or report.time_us != self.time_us:
            self._refuse("not the boundary")
            return
        self._take(p, report)
        p.reported = True

    def flow(self, receiver: tuple[int, int], sent: int, sender: tuple[int, int] | None = None) -> None:
        """The ground station (``sender``, when the caller has not checked it) has sent
        ``sent`` datagrams to vehicle ``receiver`` (network, system id) so far."""
        if sender is not None:
            station = self.participants.get(sender)
            if station is None or station.vehicle:
                self._refuse("flow not from a ground station")
                return
        p = self.participants.get(receiver)
        if p is None or not p.vehicle:
            self._refuse("flow to no vehicle")
            return
        p.expect = max(p.expect, sent)

    def _take(self, p: Participant, r: Reached) -> None:
        p.time_us, p.next_us = r.time_us, r.next_us
        if p.vehicle:
            p.x, p.y, p.z, p.heading, p.vx, p.vy, p.sent = r.x, r.y, r.z, r.heading, r.vx, r.vy, r.sent

    # --- output -------------------------------------------------------------------------------

    def poll(self, wall_s: float) -> list[Grant | WorldState]:
        """What to send now (each item carries its receiver), after moving through every
        phase that can complete at ``wall_s``."""
        out: list[Grant | WorldState] = []
        while True:
            before = self.phase
            if self.phase == "joining":
                self._poll_joining(wall_s)
            elif self.phase == "vehicles":
                self._poll_vehicles(wall_s, out)
            elif self.phase == "station":
                self._poll_station(wall_s)
            elif self.phase == "pacing":
                self._poll_pacing(wall_s, out)
            if self.phase == before:
                return out

    def wake_s(self, wall_s: float) -> float:
        """Wall seconds until :meth:`poll` may have something new without new input."""
        if self.phase in ("vehicles", "station"):
            return max(0.0, self._since + self.timeout_s - wall_s)
        if self.phase == "pacing":
            return max(0.0, self._release_s() - wall_s)
        return self.timeout_s

    def _active(self, vehicles: bool) -> list[Participant]:
        return [p for p in self.participants.values() if p.active and p.vehicle == vehicles]

    def _poll_joining(self, wall_s: float) -> None:
        joined = [p for p in self.participants.values() if p.active]
        if not joined or len(joined) < self.expected:
            return
        self._origin = wall_s
        self._event("started", None, wall_s, f"{len(joined)} participants")
        self.time_us = 0
        for p in joined:
            p.time_us = 0
        self._enter("vehicles", wall_s)

    def _poll_vehicles(self, wall_s: float, out: list[Grant | WorldState]) -> None:
        vehicles = self._active(True)
        late = [p for p in vehicles if not p.reported]
        if late:
            if wall_s - self._since <= self.timeout_s:
                return
            for p in late:
                self._drop(p, wall_s)
            vehicles = self._active(True)
        self._contacts(vehicles)
        stations = [p for p in self._active(False) if p.next_us <= self.time_us]  # those that asked to act here
        for station in stations:
            for p in vehicles:
                out.append(WorldState(station.sysid, p.sysid, p.role, self.time_us, p.x, p.y, p.z, p.heading,
                                      p.vx, p.vy, p.sent, p.network))
            out.append(Grant(station.sysid, self.time_us, self.time_us, real_time_factor=self.real_time_factor,
                             states=len(vehicles)))
            station.reported = False
        self._enter("station", wall_s)

    def _poll_station(self, wall_s: float) -> None:
        late = [p for p in self._active(False) if not p.reported]
        if late:
            if wall_s - self._since <= self.timeout_s:
                return
            for p in late:
                self._drop(p, wall_s)
        asked = [p.next_us for p in self._active(False) + self._active(True) if p.next_us > self.time_us]
        self.next_us = min([self.time_us + self._step(), *asked])
        self._enter("pacing", wall_s)

    def _discs(self, vehicles: Iterable[Participant]) -> tuple[list[Participant], np.ndarray]:
        """The vehicles that are discs on the floor — robots, and quadrotors below
        :data:`FLOOR_CONTACT_M` (above it they pass over) — and their diameters."""
        discs = [p for p in vehicles if p.role == ROVER or (p.role == QUAD and p.z < FLOOR_CONTACT_M)]
        sizes = [self.robot.diameter_m if p.role == ROVER else self.quad.cage_diameter_m for p in discs]
        return discs, np.array(sizes)

    def longest_us(self) -> int:
        """The longest grant now, a whole number of ``step_us`` (see the module docstring):
        :data:`SHORT_LONG_STEP_US`, or up to ``max_step_us`` while the vehicles in the
        barrier times it stay within :data:`GRANT_BUDGET_US` and, at a pace, it lasts at
        most :data:`GRANT_WALL_S` of wall time."""
        vehicles = max(1, len(self._active(True)))
        pace_us = math.inf if self.speedup is None else GRANT_WALL_S * self.speedup * 1e6
        longest = max(SHORT_LONG_STEP_US, min(GRANT_BUDGET_US / vehicles, pace_us))
        whole = int(min(longest, self.max_step_us) // self.step_us) * self.step_us
        return max(self.step_us, whole)

    def _step(self) -> int:
        """The next grant's length: ``step_us`` while two discs on the floor could meet
        within a longer one, else the longest whole number of ``step_us`` up to
        :meth:`longest_us` in which the closest two cannot close their gap (both at the
        robots' wheel limit, head on)."""
        longest = self.longest_us()
        if longest == self.step_us:
            return self.step_us
        discs, sizes = self._discs(p for p in self.participants.values() if p.active)
        if len(discs) < 2:
            return longest
        gap = closest_gap(np.array([[p.x, p.y] for p in discs]), sizes)
        closing_us = gap / (2.0 * self.robot.max_wheel_speed_mps) * 1e6
        whole = int(closing_us // self.step_us) * self.step_us
        return max(self.step_us, min(longest, whole))

    def _release_s(self) -> float:
        if self.speedup is None or self._origin is None:
            return -math.inf
        return self._origin + self.time_us / 1e6 / self.speedup

    def _poll_pacing(self, wall_s: float, out: list[Grant | WorldState]) -> None:
        if not any(p.active or p.waiting for p in self.participants.values()):
            return  # everyone dropped: time holds until one speaks again (rather than run on alone)
        release = self._release_s()
        if wall_s < release:
            return
        if self.speedup is not None and wall_s - release > self.timeout_s:  # a stall: do not race to catch up
            self._origin = wall_s - self.time_us / 1e6 / self.speedup
        self._measure(wall_s)
        for p in self.participants.values():
            if p.waiting:
                p.waiting, p.active = False, True
                p.time_us = min(p.time_us, self.time_us)
                self._event("rejoined" if p.drops else "joined", p.key, wall_s, p.name)
                if not p.vehicle:  # the vehicles' counts start again with the station's
                    for v in self._vehicles():
                        v.recount = True
        station = bool(self._active(False))
        for p in self._active(True):
            x, y = p.correction if p.correction is not None else (math.nan, math.nan)
            p.correction = None
            if station and not p.recount:
                expect = p.expect - p.base
            else:  # no station to count (a client outside the lockstep), or a count starting again
                expect, p.base, p.recount = EVERY_DATAGRAM, p.expect, False
            out.append(Grant(p.sysid, self.time_us, self.next_us, x, y, self.real_time_factor, expect,
                             target_network=p.network))
            p.reported = False
        self.boundaries += 1
        self.time_us = self.next_us
        self._enter("vehicles", wall_s)

    def _contacts(self, vehicles: list[Participant]) -> None:
        """Robots, and quadrotors on the floor, are discs that cannot overlap: resolve
        them at the boundary; the corrections go out with the next grants. Quadrotors in
        the air pass over them."""
        if self.resolve is None:
            return
        discs, sizes = self._discs(vehicles)
        if len(discs) < 2:
            return
        xy = np.array([[p.x, p.y] for p in discs])
        moved = self.resolve(xy, sizes)
        for p, (x, y), (x0, y0) in zip(discs, moved, xy):
            if x != x0 or y != y0:
                p.x, p.y = float(x), float(y)
                p.correction = (p.x, p.y)

    def _measure(self, wall_s: float) -> None:
        rtf = self._rtf
        rtf.append((wall_s, self.time_us))
        while len(rtf) > 2 and wall_s - rtf[1][0] >= RTF_WINDOW_S:
            rtf.popleft()
        if len(rtf) >= 2 and wall_s > rtf[0][0]:
            self.real_time_factor = (self.time_us - rtf[0][1]) / 1e6 / (wall_s - rtf[0][0])

    def _drop(self, p: Participant, wall_s: float) -> None:
        p.active, p.drops = False, p.drops + 1
        self._event("dropped", p.key, wall_s, f"{p.name}: no report for {self.timeout_s:g} s of wall time")

    def _enter(self, phase: str, wall_s: float) -> None:
        self.phase, self._since = phase, wall_s

    def _event(self, kind: str, participant: tuple[int, int] | None, wall_s: float, detail: str = "") -> None:
        self.events.append(LockstepEvent(kind, participant, self.time_us, wall_s, detail))

    def _refuse(self, why: str) -> None:
        self.refused[why] = self.refused.get(why, 0) + 1
