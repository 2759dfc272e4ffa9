"""The vehicle side of the MAVLink mission protocol: uploads, downloads and clears of the
mission items of :mod:`sitl.missionplan`.

Pure: :class:`MissionTransfer` is fed decoded messages and the time and returns the messages
to send (built with the caller's pymavlink ``MAVLink`` object); it never touches a socket.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from mission.dialect import concord as mavlink
from sitl.missionplan import ALL, MAX_ITEMS, MISSION, TYPES, MissionItem

M = mavlink
#: the messages of the mission protocol, as the dialect types them
MissionMessage = (
    M.MAVLink_mission_count_message | M.MAVLink_mission_item_message | M.MAVLink_mission_item_int_message
    | M.MAVLink_mission_request_list_message | M.MAVLink_mission_request_message
    | M.MAVLink_mission_request_int_message | M.MAVLink_mission_ack_message | M.MAVLink_mission_clear_all_message
)
MISSION_MESSAGES: tuple[type[MissionMessage], ...] = (
    M.MAVLink_mission_count_message, M.MAVLink_mission_item_message, M.MAVLink_mission_item_int_message,
    M.MAVLink_mission_request_list_message, M.MAVLink_mission_request_message, M.MAVLink_mission_request_int_message,
    M.MAVLink_mission_ack_message, M.MAVLink_mission_clear_all_message,
)
ItemMessage = M.MAVLink_mission_item_message | M.MAVLink_mission_item_int_message  #: an item, legacy or not
RequestMessage = M.MAVLink_mission_request_message | M.MAVLink_mission_request_int_message  #: a request for one


@dataclass
class _Upload:
    peer: tuple[int, int]
    mission_type: int
    count: int
    sent_s: float  #: when the present request went out
    legacy: bool = False  #: ask with MISSION_REQUEST (the peer answered a legacy MISSION_ITEM)
    last_legacy: bool = False  #: the form of the request last sent
    tries: int = 0  #: resends of the present request
    items: list[MissionItem] = field(default_factory=list)


@dataclass
class _Download:
    items: tuple[MissionItem, ...]  #: snapshot taken at MISSION_REQUEST_LIST
    seen_s: float


class MissionTransfer:
    """The vehicle side of the MAVLink mission protocol, for missions, fences and rally points.

    Feed it every mission-protocol message for this vehicle (:data:`MISSION_MESSAGES`) with
    :meth:`handle` and call :meth:`poll` every tick; both return the messages to send.

    Upload: MISSION_COUNT → MISSION_REQUEST_INT seq 0; each next request only once the
    expected item has arrived (a duplicate or out-of-order item is ignored and counted in
    :attr:`ignored`: answering duplicates makes MAVSDK uploads time out); a repeated
    MISSION_COUNT from the uploader restarts the upload. With no item for ``timeout_s`` the
    request is sent again, up to ``retries`` times, alternately as MISSION_REQUEST so that
    clients that only know the legacy protocol find it; then the upload is abandoned with
    MISSION_ACK OPERATION_CANCELLED. A peer that answers with MISSION_ITEM is asked with
    MISSION_REQUEST from then on; a MISSION_ACK UNSUPPORTED from it switches the form (as
    PX4 does). When every item has arrived ``commit(mission_type, items)`` decides: None
    accepts (MISSION_ACK ACCEPTED), a reason refuses (MISSION_ACK with the reason's
    ``result`` if it is a :class:`Rejection`, else INVALID) and nothing is stored, so a failed
    upload leaves the old mission in place. Count 0 commits an empty list (a clear). One
    upload at a time per vehicle: another peer's MISSION_COUNT meanwhile is answered DENIED.

    Download: MISSION_REQUEST_LIST → MISSION_COUNT of a snapshot of ``stored(mission_type)``;
    MISSION_REQUEST_INT (MISSION_REQUEST) for a seq → that item as MISSION_ITEM_INT
    (MISSION_ITEM); the client's MISSION_ACK ends it. A request without a REQUEST_LIST is
    served from the present list. Sessions are kept per (peer system, component, mission
    type), at most ``max_downloads``, and dropped after ``download_timeout_s`` of silence.

    MISSION_CLEAR_ALL commits empty lists (all three types for MAV_MISSION_TYPE_ALL).
    Out-of-range fields get their MISSION_ACK error: a count above ``max_items`` NO_SPACE, a
    seq outside the list INVALID_SEQUENCE, an unknown mission type UNSUPPORTED. Messages for
    another system or component are ignored. Refusals and time-outs also leave a
    (MAV_SEVERITY, text) notice for STATUSTEXT (:meth:`drain_notices`).

    ``t_s`` may be any clock in seconds, ``timeout_s`` in the same unit: with simulated time
    at a speedup X, 0.25 s of wall time is ``timeout_s = 0.25 * X``.
    """

    def __init__(
        self,
        mav: mavlink.MAVLink,
        commit: Callable[[int, list[MissionItem]], str | None],
        stored: Callable[[int], Sequence[MissionItem]],
        timeout_s: float = 0.25,
        retries: int = 10,
        max_items: int = MAX_ITEMS,
        download_timeout_s: float = 5.0,
        max_downloads: int = 16,
    ) -> None:
        self.mav, self.commit, self.stored = mav, commit, stored
        self.timeout_s, self.retries, self.max_items = timeout_s, retries, max_items
        self.download_timeout_s, self.max_downloads = download_timeout_s, max_downloads
        self.upload: _Upload | None = None
        self.downloads: dict[tuple[int, int, int], _Download] = {}
        self.ignored = 0  #: messages that got no answer: duplicates, strays, other targets
        self._legacy_peers: set[tuple[int, int]] = set()
        #: (peer, mission_type, last seq, result) of the last upload
        self._done: tuple[tuple[int, int], int, int, int] | None = None
        self._notices: list[tuple[int, str]] = []

    def drain_notices(self) -> list[tuple[int, str]]:
        """(MAV_SEVERITY, text) of refusals and time-outs since the last call."""
        notices, self._notices = self._notices, []
        return notices

    def handle(self, t_s: float, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
        """The messages to send in answer to ``msg`` (any decoded message; others give [])."""
        if not isinstance(msg, MISSION_MESSAGES):
            return []
        if msg.target_system not in (0, self.mav.srcSystem) or msg.target_component not in (
                0, self.mav.srcComponent, mavlink.MAV_COMP_ID_MISSIONPLANNER):
            self.ignored += 1
            return []
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if isinstance(msg, (M.MAVLink_mission_item_message, M.MAVLink_mission_item_int_message)):
            return self._on_item(t_s, msg, peer, isinstance(msg, M.MAVLink_mission_item_message))
        if isinstance(msg, (M.MAVLink_mission_request_message, M.MAVLink_mission_request_int_message)):
            return self._on_request(t_s, msg, peer, isinstance(msg, M.MAVLink_mission_request_message))
        if isinstance(msg, M.MAVLink_mission_count_message):
            return self._on_count(t_s, msg, peer)
        if isinstance(msg, M.MAVLink_mission_request_list_message):
            return self._on_request_list(t_s, msg, peer)
        if isinstance(msg, M.MAVLink_mission_ack_message):
            return self._on_ack(t_s, msg, peer)
        return self._on_clear_all(t_s, msg, peer)

    def poll(self, t_s: float) -> list[mavlink.MAVLink_message]:
        """Resend a request that got no answer, give up after ``retries``; expire downloads."""
        out: list[mavlink.MAVLink_message] = []
        up = self.upload
        if up is not None and t_s - up.sent_s >= self.timeout_s:
            if up.tries >= self.retries:
                self.upload = None
                self._notice(mavlink.MAV_SEVERITY_WARNING, f"mission upload timed out at item {len(up.items)} "
                                                           f"of {up.count}; the old one is kept")
                out.append(self._ack(up.peer, up.mission_type, mavlink.MAV_MISSION_OPERATION_CANCELLED))
            else:
                up.tries += 1
                out.append(self._request(up, t_s, up.legacy != (up.tries % 2 == 1)))
        for key in [k for k, d in self.downloads.items() if t_s - d.seen_s >= self.download_timeout_s]:
            del self.downloads[key]
        return out

    # --- upload ---

    def _on_count(self, t_s: float, msg: M.MAVLink_mission_count_message,
                  peer: tuple[int, int]) -> list[mavlink.MAVLink_message]:
        mt, up = msg.mission_type, self.upload
        if up is not None and up.peer != peer:
            self._notice(mavlink.MAV_SEVERITY_WARNING, "mission upload refused: another is in progress")
            return [self._ack(peer, mt, mavlink.MAV_MISSION_DENIED)]
        self.upload = None
        if mt not in TYPES:
            return [self._ack(peer, mt, mavlink.MAV_MISSION_UNSUPPORTED)]
        if msg.count > self.max_items:
            self._notice(mavlink.MAV_SEVERITY_WARNING, f"mission of {msg.count} items refused: at most "
                                                       f"{self.max_items} fit")
            return [self._ack(peer, mt, mavlink.MAV_MISSION_NO_SPACE)]
        if msg.count == 0:
            return [self._commit(peer, mt, [])]
        self.upload = _Upload(peer, mt, msg.count, t_s, legacy=peer in self._legacy_peers)
        return [self._request(self.upload, t_s, self.upload.legacy)]

    def _on_item(self, t_s: float, msg: ItemMessage, peer: tuple[int, int],
                 legacy: bool) -> list[mavlink.MAVLink_message]:
        up, mt = self.upload, getattr(msg, "mission_type", MISSION)
        if up is None or up.peer != peer or up.mission_type != mt or msg.seq != len(up.items):
            if up is None and self._done is not None and self._done[:3] == (peer, mt, msg.seq):
                return [self._ack(peer, mt, self._done[3])]  # our final ACK was lost: say it again
            self.ignored += 1
            return []
        up.items.append(MissionItem.from_msg(msg))
        up.legacy = legacy
        (self._legacy_peers.add if legacy else self._legacy_peers.discard)(peer)
        if len(up.items) < up.count:
            up.tries = 0
            return [self._request(up, t_s, legacy)]
        self.upload = None
        return [self._commit(peer, mt, up.items)]

    def _on_ack(self, t_s: float, msg: M.MAVLink_mission_ack_message,
                peer: tuple[int, int]) -> list[mavlink.MAVLink_message]:
        up = self.upload
        if up is not None and up.peer == peer and up.mission_type == msg.mission_type:
            if msg.type == mavlink.MAV_MISSION_UNSUPPORTED and up.tries < self.retries:
                up.tries += 1  # the peer wants the other request form
                up.legacy = not up.last_legacy
                return [self._request(up, t_s, up.legacy)]
            if msg.type != mavlink.MAV_MISSION_ACCEPTED:  # the uploader gave up or cancelled
                self.upload = None
            return []
        self.downloads.pop((*peer, msg.mission_type), None)
        return []

    def _on_clear_all(self, t_s: float, msg: M.MAVLink_mission_clear_all_message,
                      peer: tuple[int, int]) -> list[mavlink.MAVLink_message]:
        mt = msg.mission_type
        if mt != ALL and mt not in TYPES:
            return [self._ack(peer, mt, mavlink.MAV_MISSION_UNSUPPORTED)]
        if self.upload is not None and self.upload.peer == peer and mt in (ALL, self.upload.mission_type):
            self.upload = None
        results = [self._store(t, []) for t in (TYPES if mt == ALL else (mt,))]
        return [self._ack(peer, mt, next((r for r in results if r), mavlink.MAV_MISSION_ACCEPTED))]

    def _store(self, mission_type: int, items: list[MissionItem]) -> int:
        """Commit ``items``; the MAV_MISSION_RESULT (a refusal noticed)."""
        reason = self.commit(mission_type, list(items))
        result: int = mavlink.MAV_MISSION_ACCEPTED
        if reason is not None:
            result = getattr(reason, "result", mavlink.MAV_MISSION_INVALID)
            self._notice(mavlink.MAV_SEVERITY_WARNING, f"mission refused: {reason}")
        return result

    def _commit(self, peer: tuple[int, int], mission_type: int,
                items: list[MissionItem]) -> mavlink.MAVLink_mission_ack_message:
        """Commit an upload's ``items`` and the MISSION_ACK that says how it went."""
        result = self._store(mission_type, items)
        self._done = (peer, mission_type, len(items) - 1, result)
        return self._ack(peer, mission_type, result)

    # --- download ---

    def _on_request_list(self, t_s: float, msg: M.MAVLink_mission_request_list_message,
                         peer: tuple[int, int]) -> list[mavlink.MAVLink_message]:
        mt = msg.mission_type
        if mt not in TYPES:
            return [self._ack(peer, mt, mavlink.MAV_MISSION_UNSUPPORTED)]
        self.downloads.pop((*peer, mt), None)
        while len(self.downloads) >= self.max_downloads:
            del self.downloads[next(iter(self.downloads))]  # the oldest session
        items = tuple(self.stored(mt))
        self.downloads[(*peer, mt)] = _Download(items, t_s)
        return [self.mav.mission_count_encode(*peer, len(items), mt)]

    def _on_request(self, t_s: float, msg: RequestMessage, peer: tuple[int, int],
                    legacy: bool) -> list[mavlink.MAVLink_message]:
        mt = getattr(msg, "mission_type", MISSION)
        if mt not in TYPES:
            return [self._ack(peer, mt, mavlink.MAV_MISSION_UNSUPPORTED)]
        session = self.downloads.get((*peer, mt))
        if session is not None:
            session.seen_s = t_s
        items = session.items if session is not None else tuple(self.stored(mt))
        if not 0 <= msg.seq < len(items):
            return [self._ack(peer, mt, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
        item = items[msg.seq]
        return [(item.to_legacy_msg if legacy else item.to_msg)(self.mav, *peer)]

    # --- helpers ---

    def _request(self, up: _Upload, t_s: float, legacy: bool) -> RequestMessage:
        up.sent_s, up.last_legacy = t_s, legacy
        encode = self.mav.mission_request_encode if legacy else self.mav.mission_request_int_encode
        return encode(*up.peer, len(up.items), up.mission_type)

    def _ack(self, peer: tuple[int, int], mission_type: int, result: int) -> M.MAVLink_mission_ack_message:
        return self.mav.mission_ack_encode(*peer, result, mission_type)

    def _notice(self, severity: int, text: str) -> None:
        self._notices.append((severity, text))
