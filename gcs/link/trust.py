"""Whom the link believes: MAVLink 2 signing (frames it cannot authenticate are dropped),
the roster of a fleet of our own (datagrams from an address that is no vehicle's are
refused unread), which address a system id speaks from (a second one is refused until the
first falls silent, then followed), and the count of everything refused, by source. A
datagram is a stranger's until proven ours (docs/design.md, "Trust")."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from gcs.link.frames import V1, V2
from gcs.link.vehicles import LinkEvent, Vehicle, where
from mission.command_line import Record
from mission.dialect import concord as mavlink
from mission.dialect.signing import advance

if TYPE_CHECKING:
    from gcs.link.frames import Peer

MAX_REFUSED_SOURCES = 256  #: refusals are counted for this many source addresses, then as "others"
NOT_OURS = "not a vehicle of this fleet"  #: why a datagram from an address not in the roster is refused


@dataclass(slots=True)
class Refusal:
    """What one source address sent that was refused: how many datagrams (or frames),
    the system ids they claimed, why (the first reason), and when first and last (``now``)."""

    datagrams: int
    claimed: set[int]
    reason: str
    first_s: float
    last_s: float

    def line(self, where: str) -> str:
        """``ignored 1 240 datagrams from 127.0.0.1:48211 claiming system 1: not a vehicle of this fleet``."""
        ids = sorted(i for i in self.claimed if i)
        claims = f" claiming system{'s' if len(ids) > 1 else ''} {', '.join(map(str, ids))}" if ids else ""
        plural = "s" if self.datagrams != 1 else ""
        count = f"{self.datagrams:,}".replace(",", " ")
        return f"ignored {count} datagram{plural} from {where}{claims}: {self.reason}"


def claimed(data: bytes | bytearray) -> int:
    """The system id the first frame of a datagram claims (MAVLink 2 or 1), 0 if none."""
    if len(data) > 5 and data[0] == V2:
        return data[5]
    if len(data) > 3 and data[0] == V1:
        return data[3]
    return 0


class Trust:
    """A link's trust (see the module docstring): the signing every peer's codec shares, the
    roster and the refusals.

    ``signing_key`` is the fleet's 32-byte secret or None (nothing signed, signed and
    unsigned frames accepted alike); ``unix_time`` the clock of the signing timestamps;
    ``counters`` the link's (``unsigned``, ``bad_signature``, ``foreign`` are counted
    here); ``roster`` as :class:`gcs.link.GcsLink` takes it (None: anyone who speaks).
    """

    def __init__(self, signing_key: bytes | None, unix_time: Callable[[], float], counters: dict[str, int],
                 roster: dict[int, tuple[str, int] | None] | None = None,
                 named: Callable[[int, int], int | None] | None = None) -> None:
        self.signing_key = signing_key
        self._unix = unix_time
        self.counters = counters
        #: (network, system id) → the station's name for that vehicle (None: no vehicle of ours)
        self.named = named if named is not None else (lambda network, sysid: sysid if network == 0 else None)
        self.signing = mavlink.MAVLinkSigning()  #: shared by every peer's codec
        if signing_key is not None:
            self.signing.secret_key = signing_key
            self.signing.sign_outgoing = True
            self.signing.link_id = 0
            self.refresh()
        self.unverified: dict[int, int] = {}  #: claimed system id → frames rejected by signing
        #: source "HOST:PORT" → what it sent that was refused (not a vehicle of the roster, a
        #: claim of another vehicle's system id, a second address for a known one)
        self.refused: dict[str, Refusal] = {}
        self._refused_new: list[LinkEvent] = []
        self._moves: list[LinkEvent] = []  #: vehicles followed to another address (or conflicts) since the last tick
        self.pinned = roster is not None  #: only the roster's vehicles are admitted
        self._owners: dict[tuple[str, int], int] = {}  #: pinned: address → the system id it is
        self._unplaced: set[int] = set()  #: pinned: system ids admitted from the first address heard
        if roster is not None:
            self.pin(roster)

    # --- signing -----------------------------------------------------------------------------

    def refresh(self) -> None:
        """Bring our signing timestamp up to the Unix clock (with a key; else nothing)."""
        if self.signing_key is not None:
            advance(self.signing, self._unix())

    def unauthenticated(self, frame: bytes | bytearray) -> None:
        """Count a real frame (its CRC good) that signing rejected: unsigned, or a bad
        signature, a replay or a stale timestamp; and the system id it claimed."""
        v2 = frame[0] == V2
        self.counters["bad_signature" if v2 and frame[2] & 0x01 else "unsigned"] += 1
        sysid = frame[5] if v2 else frame[3]
        self.unverified[sysid] = self.unverified.get(sysid, 0) + 1

    # --- the roster ----------------------------------------------------------------------------

    def pin(self, roster: dict[int, tuple[str, int] | None]) -> None:
        """Admit only these vehicles (see "A fleet of our own"): system id → the address
        its process sends from, or None to take the first address it is heard from."""
        self.pinned = True
        self._owners = {(a[0], a[1]): i for i, a in roster.items() if a is not None}  # an address as a list, too
        self._unplaced = {i for i, a in roster.items() if a is None}

    def screen(self, data: bytes | bytearray, address: tuple[str, int], now: float, network: int = 0) -> bool:
        """Whether a datagram from ``address`` (on ``network``'s socket) may be read: always,
        unless the link is pinned and the address is no vehicle's (then it is counted as
        refused, unread)."""
        if not self.pinned or address in self._owners:
            return True
        sysid = claimed(data)
        name = self.named(network, sysid) if sysid else None
        if name is not None and name in self._unplaced:
            self._unplaced.discard(name)
            self._owners[address] = name
            return True
        self.refuse(address, sysid, NOT_OURS, now)
        return False

    def claim(self, peer: Peer, sysid: int, vehicle: Vehicle | None, mid: int, seq: int, now: float,
              lost_after_s: float) -> bool:
        """Whether a good frame from ``peer`` claiming ``sysid`` (``vehicle``: the one
        known by that id, if any) is that vehicle's. Not when the link is pinned and the
        address is another's, nor from a second address while the vehicle's own still
        speaks (a ``"conflict"``, said once per address); a vehicle silent at its address
        for ``lost_after_s`` is followed to the new one on the frames it
        :meth:`~gcs.link.vehicles.Vehicle.may_move` there (a ``"moved"`` event)."""
        if self.pinned and self._owners.get(peer.address) != sysid:
            owner = self._owners.get(peer.address)
            self.counters["foreign"] += 1
            self.refuse(peer.address, sysid, f"claims system {sysid} from vehicle {owner}'s address", now)
            return False
        if vehicle is None or vehicle.peer is peer:
            return True
        if self.pinned or not vehicle.may_move(peer, mid, seq, now, lost_after_s):
            self.counters["foreign"] += 1
            if where(peer.address) not in self.refused:
                self._moves.append(LinkEvent(
                    "conflict", sysid, now, f"speaks from two addresses: {where(vehicle.peer.address)}, which it "
                    f"was first heard from and keeps, and {where(peer.address)}, refused until the first "
                    "is silent"))
            self.refuse(peer.address, sysid, f"system {sysid} already speaks from {where(vehicle.peer.address)}",
                        now, say=False)
            return False
        self._moves.append(vehicle.follow(peer, now))
        return True

    # --- what was refused ----------------------------------------------------------------------

    def refuse(self, address: tuple[str, int], claimed: int, reason: str, now: float, say: bool = True) -> None:
        """Count a datagram (or frame) from ``address`` claiming system ``claimed`` (0: none)
        as refused for ``reason``; a new source gets a ``"refused"`` event (if ``say``)."""
        source = where(address)
        r = self.refused.get(source)
        if r is None:
            if len(self.refused) >= MAX_REFUSED_SOURCES:
                source = "others"
                r = self.refused.get(source)
            if r is None:
                r = self.refused[source] = Refusal(0, set(), reason, now, now)
                claims = f" claiming system {claimed}" if claimed else ""
                if say:
                    self._refused_new.append(LinkEvent("refused", claimed, now,
                                                       f"refusing datagrams from {source}{claims}: {reason}"))
        r.datagrams += 1
        r.last_s = now
        if len(r.claimed) < 16:
            r.claimed.add(claimed)

    def refusals(self) -> Record:
        """What was refused, for a run's summary: ``datagrams`` in all, and ``by_source``
        ("HOST:PORT" → ``datagrams``, ``claimed`` system ids and ``reason``)."""
        return {"datagrams": sum(r.datagrams for r in self.refused.values()),
                "by_source": {where: {"datagrams": r.datagrams, "claimed": sorted(i for i in r.claimed if i),
                                      "reason": r.reason} for where, r in self.refused.items()}}

    def events(self) -> list[LinkEvent]:
        """The events since the last call: new sources refused, then vehicles followed or
        in conflict, each in the order noticed."""
        events = self._refused_new + self._moves
        self._refused_new, self._moves = [], []
        return events
