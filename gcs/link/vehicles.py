"""What the link knows of each vehicle it hears: its statistics (:class:`LinkStats`), the
sequence numbers that count its lost, late and repeated frames, the address it is
followed at when it moves, and its lost-link clock; and the events these raise
(:class:`LinkEvent`)."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mission.clock import lost

if TYPE_CHECKING:
    from gcs.link.frames import Peer

MOVE_HEARTBEATS = 2  #: HEARTBEATs in a row from a new address before a silent vehicle is followed there
RATE_WINDOW_S = 5.0  #: message rate and loss are measured over this much recent time
SNAPSHOT_S = 0.5  #: how often the tick records a vehicle's counts for the window
LATE_WINDOW = 32  #: a seq this far behind the expected one is late (reordered), not a jump


@dataclass(frozen=True)
class LinkEvent:
    """Something that happened to a vehicle's link, from :meth:`gcs.link.GcsLink.tick`.

    ``kind`` is ``"new"`` (first frame from this system id), ``"lost"`` (no HEARTBEAT
    for ``lost_after_s``), ``"recovered"`` (a HEARTBEAT after being lost), ``"moved"``
    (followed to another address: a restarted vehicle), ``"conflict"`` (its system id
    from a second address while the first still speaks) or ``"refused"`` (a new source
    whose datagrams are refused; ``sysid`` the one it claimed, 0 if none); ``time`` the
    ``now`` of the tick that noticed it (of the frame, for a move and a refusal);
    ``detail`` a phrase for the event log (for a refusal, the whole line).
    """

    kind: str
    sysid: int
    time: float
    detail: str = ""


@dataclass(slots=True)
class LinkStats:
    """One vehicle's link as the ground station sees it (updated by poll and tick).

    Times are the monotonic ``now`` passed to :meth:`gcs.link.GcsLink.poll`/:meth:`gcs.link.GcsLink.tick`.
    ``rate_hz``, ``loss_pct``, ``last_heartbeat_age_s`` and ``lost`` are brought up to
    date by :meth:`gcs.link.GcsLink.tick`; the counters by every frame.
    """

    sysid: int
    address: tuple[str, int]  #: where it last sent from; replies go there
    first_seen: float
    last_heard: float  #: its last accepted frame
    last_heartbeat: float | None = None  #: its last HEARTBEAT (None: none yet)
    frames: int = 0  #: frames accepted in total
    heartbeats: int = 0
    lost_frames: int = 0  #: frames missed by sequence numbers, in total
    late_frames: int = 0  #: frames that came after a later one (reordered)
    duplicates: int = 0  #: frames repeating the last sequence number
    tx_frames: int = 0  #: frames sent to it
    address_changes: int = 0  #: times it began sending from another address (a restart, or two with one id)
    rate_hz: float = 0.0  #: frames per second over the last RATE_WINDOW_S
    loss_pct: float = 0.0  #: lost / (lost + received) over the last RATE_WINDOW_S, %
    last_heartbeat_age_s: float = math.inf  #: since its last HEARTBEAT (inf: none yet)
    lost: bool = False  #: flagged lost (no HEARTBEAT for lost_after_s)
    lost_count: int = 0  #: times it was flagged lost
    mav_type: int | None = None  #: HEARTBEAT.type of its autopilot
    base_mode: int = 0  #: its last HEARTBEAT's base_mode (set_mode keeps the armed bit)
    network: int = 0  #: the MAVLink network it is on (:mod:`mission.wire.networks`)
    system_id: int = 0  #: its MAVLink system id there (``sysid``: the station's name for it, the same on network 0)

    @property
    def total_loss_pct(self) -> float:
        """Lost / (lost + received) since it was first heard, %."""
        total = self.frames + self.lost_frames
        return 100.0 * self.lost_frames / total if total else 0.0


class Vehicle:
    """A known system id (a vehicle heard): its stats, the peer it is heard from, and its
    sequence, window and lost-link bookkeeping."""

    __slots__ = ("stats", "peer", "seqs", "snaps", "announced", "candidate", "beat")

    def __init__(self, stats: LinkStats, peer: Peer) -> None:
        self.stats = stats
        self.peer = peer
        self.seqs: dict[int, int] = {}  #: component id → last sequence number
        self.snaps: deque[tuple[float, int, int]] = deque(maxlen=int(RATE_WINDOW_S / SNAPSHOT_S) + 2)
        self.announced = False  #: its "new" event has been returned
        #: another address it may be moving to: (peer, its last HEARTBEAT's seq, HEARTBEATs in a row)
        self.candidate: tuple[Peer, int, int] | None = None
        #: its last HEARTBEAT's ``now`` (its first frame's before one) and the wall time a
        #: tick first saw it: the two stamps of the lost-link bound
        self.beat: tuple[float, float | None] | None = None

    @classmethod
    def heard(cls, name: int, peer: Peer, now: float, system_id: int | None = None) -> Vehicle:
        """A vehicle the station names ``name`` first heard at ``now``, from ``peer``, with
        MAVLink system id ``system_id`` on ``peer``'s network (default: ``name``)."""
        v = cls(LinkStats(sysid=name, address=peer.address, first_seen=now, last_heard=now, network=peer.network,
                          system_id=name if system_id is None else system_id), peer)
        v.snaps.append((now, 0, 0))
        return v

    def count(self, compid: int, seq: int) -> None:
        """Account for a frame's sequence number: in order, lost frames before it, late
        (reordered: a lost one found), or a duplicate."""
        st, seqs = self.stats, self.seqs
        last = seqs.get(compid)
        if last is None:
            seqs[compid] = seq
            return
        gap = (seq - last - 1) & 0xFF
        if gap == 0:
            seqs[compid] = seq
        elif gap == 0xFF:
            st.duplicates += 1
        elif gap >= 0x100 - LATE_WINDOW:
            st.late_frames += 1
            if st.lost_frames > 0:
                st.lost_frames -= 1
        else:
            st.lost_frames += gap
            seqs[compid] = seq

    def may_move(self, peer: Peer, mid: int, seq: int, now: float, lost_after_s: float) -> bool:
        """Whether a frame from another address may move it there: only once its address
        has been silent for ``lost_after_s`` (a restarted vehicle), and only on the
        :data:`MOVE_HEARTBEATS`-th HEARTBEAT in a row from the new one with a plausible
        sequence. Until then its frames are not the vehicle's: one forged frame must not
        take the vehicle's commands and samples elsewhere."""
        if now - self.stats.last_heard < lost_after_s or mid != 0:
            return False
        row = 1
        if self.candidate is not None and self.candidate[0] is peer:
            _, last, count = self.candidate
            row = count + 1 if 0 < (seq - last) & 0xFF < 0x80 else 1
        self.candidate = (peer, seq, row)
        return row >= MOVE_HEARTBEATS

    def follow(self, peer: Peer, now: float) -> LinkEvent:
        """It now sends from ``peer``: go there, restart the sequence tracking; the event to report."""
        old = self.stats.address
        self.peer, self.candidate = peer, None
        self.stats.address = peer.address
        self.stats.address_changes += 1
        self.seqs.clear()
        return LinkEvent("moved", self.stats.sysid, now, f"from {where(old)} to {where(peer.address)}")

    def window(self, now: float) -> None:
        """Rate and loss over the last RATE_WINDOW_S from the snapshots, then a new one when due."""
        st, snaps = self.stats, self.snaps
        while len(snaps) > 1 and now - snaps[1][0] >= RATE_WINDOW_S:
            snaps.popleft()
        t0, frames0, lost0 = snaps[0]
        span = now - t0
        frames, lost = st.frames - frames0, st.lost_frames - lost0
        st.rate_hz = frames / span if span >= SNAPSHOT_S else 0.0
        st.loss_pct = 100.0 * max(0, lost) / (frames + lost) if frames + lost > 0 and lost > 0 else 0.0
        if now - snaps[-1][0] >= SNAPSHOT_S:
            snaps.append((now, st.frames, st.lost_frames))

    def watch(self, now: float, wall: float | None, lost_after_s: float) -> LinkEvent | None:
        """The lost-link clock at ``now`` (wall time ``wall``; None: simulated time alone
        decides): bring its heartbeat age up to date and flag it lost when no HEARTBEAT has
        come for ``lost_after_s`` of both clocks (:func:`mission.clock.lost`; counted from its
        first frame if it never sent one), recovered at the first HEARTBEAT after that; the event, if any."""
        st = self.stats
        if st.last_heartbeat is None:
            st.last_heartbeat_age_s = math.inf
            heard = st.first_seen
        else:
            heard = st.last_heartbeat
            st.last_heartbeat_age_s = max(0.0, now - heard)
        if self.beat is None or self.beat[0] != heard:
            self.beat = (heard, wall)
        silent = now - heard
        gone = lost(lost_after_s, heard, self.beat[1], now, wall)
        if not st.lost and gone:
            st.lost = True
            st.lost_count += 1
            self.seqs.clear()
            what = "no HEARTBEAT yet" if st.last_heartbeat is None else "no HEARTBEAT"
            return LinkEvent("lost", st.sysid, now, f"{what} for {silent:.1f} s")
        if st.lost and st.last_heartbeat is not None and not gone:
            st.lost = False
            return LinkEvent("recovered", st.sysid, now, f"HEARTBEAT from {where(st.address)}")
        return None


class FleetRate:
    """Accepted frames per second over all vehicles, over the last :data:`RATE_WINDOW_S`."""

    def __init__(self) -> None:
        self.snaps: deque[tuple[float, int]] = deque(maxlen=int(RATE_WINDOW_S / SNAPSHOT_S) + 2)

    def update(self, now: float, frames: int) -> float:
        """The rate at ``now``, with ``frames`` accepted in all so far (a new snapshot when due)."""
        snaps = self.snaps
        if not snaps:
            snaps.append((now, frames))
        while len(snaps) > 1 and now - snaps[1][0] >= RATE_WINDOW_S:
            snaps.popleft()
        span = now - snaps[0][0]
        rate = (frames - snaps[0][1]) / span if span >= SNAPSHOT_S else 0.0
        if now - snaps[-1][0] >= SNAPSHOT_S:
            snaps.append((now, frames))
        return rate


def where(address: tuple[str, int]) -> str:
    """An address as ``HOST:PORT``."""
    return f"{address[0]}:{address[1]}"
