"""The MAVLink face of one vehicle: what PX4 clients (MAVSDK, MAVProxy, pymavlink, QGC) see.

A :class:`Face` sits between an autopilot (any object with the API of
:class:`sitl.autopilot.Autopilot`) and its links (any objects with ``write(bytes)``,
:class:`sitl.link.Transport`; the process gives it :class:`sitl.link.UdpLink` s). It is driven by simulated time: the
process hands it each datagram with :meth:`Face.receive` and calls :meth:`Face.tick`
after every control tick. It owns, per link, a pymavlink codec of the Concord dialect
(its own sequence numbers and signing state; system id ours, component 1) and the
stream schedule (:class:`sitl.face_link.FaceLink`); the parameter and mission protocols
keep their per-link state in :mod:`sitl.face_params` and :mod:`sitl.face_missions`.

What it does with streams, commands, setpoints, parameters and missions, signing, bad
input and its reports, in PX4's manner, is in docs/internals.md, "A vehicle's MAVLink face,
in detail".
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from mission.dialect import by_id
from mission.dialect import concord as mavlink
from mission.dialect.signing import advance
from mission.vocabulary import ApiAccess
from mission.wire.networks import signing_link_id
from sitl.autopilot_types import Event, ItemReached, MissionChanged, StatusText, Telemetry
from sitl.face_access import AccessGate
from sitl.face_commands import CommandProtocol
from sitl.face_link import COMPONENT, FaceLink, Handler, Targeted
from sitl.face_missions import MISSION_COMPONENTS, MissionProtocol
from sitl.face_params import ParamProtocol
from sitl.face_reports import Reports
from sitl.face_schedule import StreamSchedule
from sitl.face_setpoints import SetpointProtocol
from sitl.face_streams import FULL, Builders
from sitl.link import Transport

if TYPE_CHECKING:
    from sitl.autopilot import Autopilot

M = mavlink
MAX_FRAMES_PER_DATAGRAM = 64  #: frames parsed from one datagram; the rest are dropped (counted)
STATUSTEXT_LEN = 50
COMPLAINTS_PER_S, COMPLAINT_BURST = 1.0, 5  #: face STATUSTEXT rate limit (sim s)
UNSIGNED_OK = {M.MAVLINK_MSG_ID_HEARTBEAT}
CONCORD_IDS = range(44000, 44100)
#: Messages clients send that a vehicle here does not act on, and why (said once each)
NOT_TAKEN = {
    M.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE: "no RC in simulation",
    M.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET: "the motors (wheels) are the autopilot's",
    M.MAVLINK_MSG_ID_GIMBAL_MANAGER_SET_ATTITUDE: "there is no gimbal",
    M.MAVLINK_MSG_ID_GIMBAL_MANAGER_SET_PITCHYAW: "there is no gimbal",
    M.MAVLINK_MSG_ID_GPS_RTCM_DATA: "no GNSS receiver to correct: the fix is the arena's",
}
#: counters every face has (see :attr:`Face.counters`)
COUNTERS = (
    "rx_datagrams", "rx_frames", "garbage", "bad_crc", "bad_frame", "unknown_id", "bad_signature", "truncated",
    "oversize", "dropped", "not_for_us", "unhandled", "handler_error", "stream_error", "telemetry_error",
    "tx_frames", "silenced",
)


def _allow_unsigned(codec: mavlink.MAVLink, msg_id: int) -> bool:
    return msg_id in UNSIGNED_OK


def _allow_any(codec: mavlink.MAVLink, msg_id: int) -> bool:
    return True


def _chunks(text: str) -> list[bytes]:
    """STATUSTEXT chunks of exactly 50 bytes but the last (a receiver takes a shorter one
    for the end, so a multi-byte character may straddle two chunks: receivers join the
    bytes); a text that fills its last chunk exactly gets an empty terminating chunk."""
    data = text.encode("utf-8")
    chunks = [data[i:i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)] or [b""]
    if len(chunks) > 1 and len(chunks[-1]) == STATUSTEXT_LEN:
        chunks.append(b"")
    return chunks


class Face:
    """The MAVLink endpoint of one vehicle (see the module docstring).

    Parameters
    ----------
    autopilot
        Anything with :class:`sitl.autopilot.Autopilot`'s API (``kind``, ``params``,
        ``origin``, ``command``, ``set_mode``, ``telemetry``, ...).
    sysid
        Our system id.
    links
        Objects with ``write(bytes)`` (:class:`sitl.link.Transport`); link 0 is the GCS link
        unless ``gcs_link`` says otherwise.
    names
        What each link is called in reports (default "GCS", "API", ...).
    signing_key
        The 32-byte MAVLink 2 signing secret, or None for no signing.
    wall_time
        Unix time in seconds (signing timestamps, SYSTEM_TIME); tests pass a fake one.
    gcs_link
        Index of the link that carries the Concord dialect's outbox.
    speedup
        Simulated seconds per wall second: the mission protocol's time-outs are wall time.
    """

    def __init__(self, autopilot: Autopilot, sysid: int, links: Sequence[Transport], *,
                 names: Sequence[str] | None = None, signing_key: bytes | None = None,
                 wall_time: Callable[[], float] = time.time, gcs_link: int = 0, speedup: float = 1.0,
                 api_access: ApiAccess | None = None, network: int = 0) -> None:
        self.autopilot, self.sysid, self.wall_time = autopilot, sysid, wall_time
        names = list(names) if names else ["GCS", "API"][: len(links)]
        names += [f"link{i}" for i in range(len(names), len(links))]
        self.links = [FaceLink(i, tr, sysid, names[i]) for i, tr in enumerate(links)]
        self.gcs = self.links[gcs_link]
        self.builders = Builders(autopilot.kind, sysid, autopilot.origin)
        self.builders.wall_time = wall_time
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)  #: everything counted
        self.signing_key = signing_key
        self.t_s = 0.0
        self._busy = False  #: param queues, mission transfers or a heartbeat check need ticks
        self._tel: Telemetry | None = None  #: this tick's telemetry snapshot
        self._good_tel: Telemetry | None = None  #: the last snapshot the autopilot gave
        self._statustext_id = 0
        self._notices: list[tuple[int, str]] = []  #: what :meth:`notice` was given
        self._noticed: set[int] = set()  #: the links something has been heard on
        self._not_taken_said: set[int] = set()  #: the NOT_TAKEN messages said so far
        self._tokens, self._tokens_t = float(COMPLAINT_BURST), 0.0
        self.reports = Reports(self)
        self.schedule = StreamSchedule(self)
        if api_access is None:
            api_access = ApiAccess.SIGNED if signing_key is not None else ApiAccess.OPEN
        self.access = AccessGate(self, api_access)
        for link in self.links:
            if signing_key is not None:
                s = link.codec.signing
                s.secret_key, s.sign_outgoing = bytes(signing_key), True
                s.link_id = signing_link_id(network, link.index)  # (a stream apart from its namesakes')
                guarded = link is self.gcs or api_access is ApiAccess.SIGNED
                s.allow_unsigned_callback = _allow_unsigned if guarded else _allow_any
        self._refresh_signing()
        self._handlers: dict[int, Handler] = dict((
            by_id(M.MAVLink_heartbeat_message, self._on_heartbeat),
            by_id(M.MAVLink_timesync_message, self._on_timesync),
            by_id(M.MAVLink_ping_message, self._on_ping),
            by_id(M.MAVLink_log_request_list_message, self._on_log_request_list),
            by_id(M.MAVLink_mission_set_current_message, self._on_mission_set_current),
        ))
        self.commands = CommandProtocol(self)
        self.setpoints = SetpointProtocol(self)
        self.params = ParamProtocol(self)
        self.missions = MissionProtocol(self, speedup)
        for part in (self.commands, self.setpoints, self.params, self.missions):
            self._handlers.update(part.handlers())

    # --- the two entry points -----------------------------------------------------------

    def receive(self, link_index: int, data: bytes, t_s: float) -> None:
        """Handle one datagram that arrived on link ``link_index`` (sim time ``t_s``)."""
        link = self.links[link_index]
        codec = link.codec
        c = self.counters
        c["rx_datagrams"] += 1
        if self.signing_key is not None:
            self._refresh_signing()
        frames = 0
        try:
            msg = codec.parse_char(data)
            while msg is not None:
                self._accept(link, msg, t_s)
                frames += 1
                if frames >= MAX_FRAMES_PER_DATAGRAM:
                    c["oversize"] += 1
                    break
                msg = codec.parse_char(b"")
        except Exception:  # pymavlink should not raise with robust_parsing; never let it escape
            c["bad_frame"] += 1
        if codec.buf_len() > 0:  # never join datagrams: the rest of this one is dropped
            if frames < MAX_FRAMES_PER_DATAGRAM:
                c["truncated"] += 1  # a frame cut short at the datagram's end
            codec.buf, codec.buf_index = bytearray(), 0
            codec.expected_length = mavlink.HEADER_LEN_V1 + 2
        self.flush()

    def tick(self, t_s: float) -> None:
        """After the autopilot's tick at ``t_s``: due streams, events, the Concord outbox,
        parameter-list and mission-protocol work, and the periodic reports."""
        self.t_s = t_s
        self._tel = None
        try:
            if self.schedule.due(t_s):
                self.schedule.run(t_s)
                self.reports.link_errors(t_s)
            events = self.autopilot.drain_events()
            if events:
                self._events(events, t_s)
            outbox = self.autopilot.concord_outbox()
            for msg in outbox:
                self.send(self.gcs, msg)
            if self._busy:
                self._work(t_s)
            self.access.tick(t_s)
        except Exception as error:
            self.counters["stream_error"] += 1
            self.complain(t_s, M.MAV_SEVERITY_ERROR, f"face: {type(error).__name__}: {error}")
        self.flush()

    def flush(self) -> None:
        """Send what the links have queued (:class:`sitl.face_link.Outbox`): the end of
        each entry point, so that an answer goes out with the datagram it answers."""
        for link in self.links:
            link.outbox.flush()

    # --- reports --------------------------------------------------------------------------

    def api_refused(self) -> dict[str, int]:
        """What the API link refused because it acts and came unsigned, by message name."""
        return dict(self.access.refused)

    # --- sending ------------------------------------------------------------------------

    def send(self, link: FaceLink, msg: M.MAVLink_message, always: bool = False) -> None:
        """Send ``msg`` on ``link`` (a message that cannot be packed is counted, not raised);
        nothing goes out while an injected link failure silences the vehicle, unless
        ``always`` (the answer to the command that silenced it)."""
        if self.autopilot.failures.link_off and not always:
            self.counters["silenced"] += 1
            return
        try:
            link.codec.send(msg)
            self.counters["tx_frames"] += 1
        except Exception:
            self.counters["stream_error"] += 1

    def send_all(self, msg: M.MAVLink_message) -> None:
        """Send ``msg`` on every link."""
        for link in self.links:
            self.send(link, msg)

    def _refresh_signing(self) -> None:
        if self.signing_key is None:
            return
        now = self.wall_time()
        for link in self.links:
            advance(link.codec.signing, now)

    def statustext(self, severity: int, text: str, link: FaceLink | None = None) -> None:
        """A STATUSTEXT on every link (or on ``link``), in 50-byte chunks when longer."""
        chunks = _chunks(text)
        ident = 0
        if len(chunks) > 1:
            self._statustext_id = self._statustext_id % 65535 + 1
            ident = self._statustext_id
        for seq, chunk in enumerate(chunks):
            msg = M.MAVLink_statustext_message(severity, chunk, ident, seq)
            if link is None:
                self.send_all(msg)
            else:
                self.send(link, msg)

    def notice(self, severity: int, text: str) -> None:
        """A STATUSTEXT that a ground station must get even if none listens yet (a problem
        found at start-up): sent on each link when a frame is first heard on it, and at
        once on the links already heard."""
        self._notices.append((severity, text))
        for link in self.links:
            if link.index in self._noticed:
                self.statustext(severity, text, link)

    def complain(self, t_s: float, severity: int, text: str) -> None:
        """A STATUSTEXT from the face itself, rate limited (a flood of bad input must not
        become a flood of text)."""
        self._tokens = min(COMPLAINT_BURST, self._tokens + (t_s - self._tokens_t) * COMPLAINTS_PER_S)
        self._tokens_t = t_s
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            self.statustext(severity, text)

    # --- streams ------------------------------------------------------------------------

    def telemetry(self, t_s: float, full: bool = False) -> Telemetry:
        """The autopilot's telemetry, fetched at most once per tick (and per message handled;
        again if a ``full`` one is wanted and the first was not: :data:`sitl.face_streams.FULL`).
        If the autopilot fails to give one, the last good snapshot stands in (counted as
        ``telemetry_error`` and reported), so HEARTBEAT and the streams keep going."""
        if self._tel is None or (full and not self._tel.full):
            try:
                self._tel = self._good_tel = self.autopilot.telemetry(full)
            except Exception as error:
                self.counters["telemetry_error"] += 1
                if self._good_tel is None:
                    raise
                self.complain(t_s, M.MAV_SEVERITY_CRITICAL, f"telemetry: {type(error).__name__}: {error}")
                self._tel = self._good_tel
        return self._tel

    def build(self, msg_id: int, t_s: float) -> M.MAVLink_message | None:
        """Message ``msg_id`` now (None when there is nothing to say, e.g. no home yet)."""
        if msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
            self.reports.update_health()
        msg = self.builders.build(msg_id, self.telemetry(t_s, msg_id in FULL), t_s)
        if isinstance(msg, M.MAVLink_heartbeat_message):  # (what HEARTBEAT's builder gives, and no other)
            self.schedule.last_heartbeat = (msg.base_mode, msg.custom_mode, msg.system_status)
        return msg

    def built(self, msg_id: int, t_s: float) -> M.MAVLink_message:
        """:meth:`build` of a message that always has something to say (HEARTBEAT,
        MISSION_CURRENT, AUTOPILOT_VERSION)."""
        msg = self.build(msg_id, t_s)
        assert msg is not None, f"message {msg_id} is always built"
        return msg

    def warm_up(self) -> None:
        """Build every message once without sending it, so first-call costs (imports,
        caches) are paid before the clock starts, not by the first control steps."""
        for mid in self.builders.ids():
            try:
                self.build(mid, 0.0)
            except Exception:
                self.counters["stream_error"] += 1
        self._tel = None

    def _events(self, events: list[Event], t_s: float) -> None:
        mission_changed = False
        for event in events:
            if isinstance(event, StatusText):
                self.statustext(event.severity, event.text)
            elif isinstance(event, ItemReached):
                self.send_all(M.MAVLink_mission_item_reached_message(max(0, min(65535, int(event.seq)))))
            elif isinstance(event, MissionChanged):
                mission_changed = True
        if mission_changed:
            self.send_all(self.built(M.MAVLINK_MSG_ID_MISSION_CURRENT, t_s))

    def _work(self, t_s: float) -> None:
        busy = False
        if self.schedule.heartbeat_check:
            self.schedule.heartbeat_if_changed(t_s)
        busy = self.params.tick(t_s)
        busy = self.missions.tick(t_s) or busy
        self._busy = busy

    def wake(self) -> None:
        """Make the next ticks do queued work (parameter lists, mission transfers)."""
        self._busy = True

    # --- incoming -----------------------------------------------------------------------

    def _accept(self, link: FaceLink, msg: M.MAVLink_message, t_s: float) -> None:
        c = self.counters
        mid = msg.get_msgId()
        if mid < 0:
            if mid == M.MAVLINK_MSG_ID_BAD_DATA:
                reason = str(getattr(msg, "reason", ""))
                if reason.startswith("Bad prefix"):
                    c["garbage"] += 1
                elif "CRC" in reason:
                    c["bad_crc"] += 1
                elif "signature" in reason:
                    c["bad_signature"] += 1
                else:
                    c["bad_frame"] += 1
            else:
                c["unknown_id"] += 1
            return
        c["rx_frames"] += 1
        if self.autopilot.failures.link_off and not (
                isinstance(msg, (M.MAVLink_command_long_message, M.MAVLink_command_int_message))
                and msg.command == M.MAV_CMD_INJECT_FAILURE):
            c["silenced"] += 1  # an injected link failure: deaf but to the command that ends it
            return
        if not self.access.allows(link, msg, t_s):
            return
        self._tel = None  # the state may have changed since the last snapshot
        if link.index not in self._noticed:
            self._noticed.add(link.index)
            for severity, text in self._notices:
                self.statustext(severity, text, link)
            if link is not self.gcs:  # the API link: PX4's onboard rates from the first client on
                self.schedule.onboard_rates(link, t_s)
        handler = self._handlers.get(mid)
        if handler is None:
            if mid in CONCORD_IDS:
                handler = self._on_concord
            else:
                c["unhandled"] += 1
                if mid in NOT_TAKEN and mid not in self._not_taken_said:
                    self._not_taken_said.add(mid)  # said once: these come at stick rates
                    self.complain(t_s, M.MAV_SEVERITY_INFO, f"{msg.get_type()} ignored: {NOT_TAKEN[mid]}")
                return
        try:
            handler(link, msg, t_s)
        except Exception as error:
            c["handler_error"] += 1
            self.complain(t_s, M.MAV_SEVERITY_ERROR, f"{msg.get_type()}: {type(error).__name__}: {error}")

    def for_us(self, msg: Targeted, components: tuple[int, ...] = (0, COMPONENT)) -> bool:
        """Whether a targeted message is addressed to this vehicle (others are counted)."""
        if msg.target_system == self.sysid and msg.target_component in components:
            return True
        self.counters["not_for_us"] += 1
        return False

    def _on_heartbeat(self, link: FaceLink, msg: M.MAVLink_heartbeat_message, t_s: float) -> None:
        if msg.type == M.MAV_TYPE_GCS and (self.signing_key is None or msg.get_signed()):
            self.autopilot.gcs_heartbeat(t_s, self.wall_time())

    def _on_timesync(self, link: FaceLink, msg: M.MAVLink_timesync_message, t_s: float) -> None:
        if msg.tc1 == 0:
            self.send(link, M.MAVLink_timesync_message(int(t_s * 1e9), msg.ts1))

    def _on_ping(self, link: FaceLink, msg: M.MAVLink_ping_message, t_s: float) -> None:
        if msg.target_system == 0 and msg.target_component == 0:
            self.send(link, M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                    msg.get_srcComponent()))

    def _on_log_request_list(self, link: FaceLink, msg: M.MAVLink_log_request_list_message, t_s: float) -> None:
        """LOG_REQUEST_LIST: a vehicle here keeps no onboard logs (the ground station writes
        the .tlog), which the log protocol says with one LOG_ENTRY of num_logs 0."""
        if self.for_us(msg):
            self.send(link, M.MAVLink_log_entry_message(0, 0, 0, 0, 0))

    def _on_concord(self, link: FaceLink, msg: M.MAVLink_message, t_s: float) -> None:
        if getattr(msg, "target_system", 0) in (0, self.sysid):
            self.autopilot.on_concord(t_s, msg)
        else:
            self.counters["not_for_us"] += 1

    # --- missions (the protocol itself is in sitl.face_missions) -------------------------

    def _on_mission_set_current(self, link: FaceLink, msg: M.MAVLink_mission_set_current_message, t_s: float) -> None:
        if not self.for_us(msg, MISSION_COMPONENTS):
            return
        result = self.autopilot.set_current(t_s, msg.seq)
        if not result.accepted and result.reason:
            self.complain(t_s, M.MAV_SEVERITY_WARNING, result.reason)
        self.send(link, self.built(M.MAVLINK_MSG_ID_MISSION_CURRENT, t_s))
