"""When a vehicle's MAVLink face sends its streams: each link's message intervals and when
each message is next due, PX4's onboard rates on the API link once a client is heard on
it, an extra HEARTBEAT after a change and HOME_POSITION at once when home moves.

Link i keeps within ``MAV_<i>_RATE`` bytes a second (of simulated time; 0: no limit; the
GCS link is 0, the API link 1), as PX4's mavlink instance keeps within its ``-r`` rate:
when its streams would need more, every stream but HEARTBEAT is slowed by one factor
(their frames counted at full length, signed if the face signs), so a ground station of
a thousand vehicles hears each at a rate it can take in, and still hears every HEARTBEAT
of the lost-link clock."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from mission.dialect import concord as mavlink
from sitl.face_link import FaceLink
from sitl.face_streams import DEFAULT_RATES_HZ, ONBOARD_RATES_HZ

if TYPE_CHECKING:
    from sitl.face import Face

M = mavlink
EPS_S = 1e-9


FRAME_BYTES = 12  #: a MAVLink 2 frame's header and checksum
SIGNATURE_BYTES = 13


def _payload_bytes(msg_id: int) -> int:
    """A message's payload at full length (extensions included), bytes."""
    cls = M.mavlink_map.get(msg_id)
    return cls.unpacker.size if cls is not None else 0


def _interval(rate_hz: float | None) -> float | None:
    """A stream's interval, s, for a rate (None or ≤ 0: off)."""
    return None if not rate_hz or rate_hz <= 0 else 1.0 / rate_hz


class StreamSchedule:
    """The stream schedule of a :class:`sitl.face.Face` (see the module docstring). Each
    link keeps its own intervals and due times (``link.intervals``, ``link.due``)."""

    def __init__(self, face: Face) -> None:
        self.face = face
        self.next_due = 0.0  #: the soonest due time of any stream on any link, sim s
        self.heartbeat_check = False  #: at the next tick, a HEARTBEAT if what it says changed
        self.last_heartbeat: tuple[int, int, int] | None = None  #: (base_mode, custom_mode, system_status)
        self._last_home: np.ndarray | None = None
        self._budgets: list[float | None] = [None] * len(face.links)  #: each link's MAV_<i>_RATE its slow is for
        self._rate_params = [f"MAV_{link.index}_RATE" for link in face.links]  #: each link's parameter
        for link in face.links:
            for mid in face.builders.ids():
                self.set_rate(link, mid, DEFAULT_RATES_HZ.get(mid, 0.0), 0.0)

    def due(self, t_s: float) -> bool:
        """Whether a stream is due at ``t_s``."""
        return t_s + EPS_S >= self.next_due

    def set_rate(self, link: FaceLink, msg_id: int, rate_hz: float | None, t_s: float) -> None:
        """Stream ``msg_id`` on ``link`` at ``rate_hz`` from ``t_s`` on (None or ≤ 0: off)."""
        interval = _interval(rate_hz)
        link.intervals[msg_id] = interval
        self._budgets[link.index] = None  # (its slow-down is worked out again)
        if interval is None:
            link.due.pop(msg_id, None)
        else:
            link.due[msg_id] = t_s
            self.next_due = min(self.next_due, t_s)

    def onboard_rates(self, link: FaceLink, t_s: float) -> None:
        """PX4's onboard rates on ``link`` (the API link, a client first heard on it) for every
        stream still at its default rate."""
        for sid in self.face.builders.ids():
            if link.intervals.get(sid) == _interval(DEFAULT_RATES_HZ.get(sid, 0.0)):
                self.set_rate(link, sid, ONBOARD_RATES_HZ.get(sid, 0.0), t_s)

    def run(self, t_s: float) -> None:
        """Send every stream due at ``t_s`` on its link (each message built once for all
        links), and HOME_POSITION on every link if home moved."""
        face = self.face
        self._keep_budgets()
        built: dict[int, mavlink.MAVLink_message | None] = {}
        soonest = math.inf
        for link in face.links:
            due, slow = link.due, link.slow
            for mid, when in due.items():
                if when <= t_s + EPS_S:
                    if mid in built:
                        msg = built[mid]
                    else:
                        try:
                            msg = built[mid] = face.build(mid, t_s)
                        except Exception:
                            msg = built[mid] = None
                            face.counters["stream_error"] += 1
                    if msg is not None:
                        face.send(link, msg)
                    interval = link.intervals[mid]
                    if interval is None:  # only enabled streams are due
                        continue
                    if slow != 1.0 and mid != M.MAVLINK_MSG_ID_HEARTBEAT:
                        interval *= slow
                    when += interval
                    if when <= t_s + EPS_S:
                        when = t_s + interval
                    due[mid] = when
                if when < soonest:
                    soonest = when
        self.next_due = soonest
        self._home_changed(t_s)

    def _keep_budgets(self) -> None:
        """Set each link's slow-down for its ``MAV_<i>_RATE`` when it or the link's streams changed."""
        values = self.face.autopilot.params.values
        for link, name in zip(self.face.links, self._rate_params):
            rate = float(values.get(name, 0.0))  # (an autopilot may have none)
            if rate == self._budgets[link.index]:
                continue
            self._budgets[link.index] = rate
            overhead = FRAME_BYTES + (SIGNATURE_BYTES if self.face.signing_key is not None else 0)
            need = sum((overhead + _payload_bytes(mid)) / interval for mid, interval in link.intervals.items()
                       if interval is not None and mid != M.MAVLINK_MSG_ID_HEARTBEAT)
            link.slow = max(1.0, need / rate) if rate > 0 else 1.0

    def _home_changed(self, t_s: float) -> None:
        home = self.face.telemetry(t_s).home_enu_m
        if home is None or (self._last_home is not None and np.array_equal(home, self._last_home)):
            return
        first = self._last_home is None
        self._last_home = np.array(home, float)
        if not first:  # a new home: tell every link now (the first goes out with the stream)
            msg = self.face.build(M.MAVLINK_MSG_ID_HOME_POSITION, t_s)
            if msg is not None:
                self.face.send_all(msg)

    def heartbeat_now(self, t_s: float) -> None:
        """At the next tick, send a HEARTBEAT on every link if the mode, arming or system
        status changed since the last one (after an accepted command)."""
        self.heartbeat_check = True
        self.face.wake()

    def heartbeat_if_changed(self, t_s: float) -> None:
        """The HEARTBEAT :meth:`heartbeat_now` asked for, if what it says changed."""
        self.heartbeat_check = False
        before = self.last_heartbeat
        msg = self.face.built(M.MAVLINK_MSG_ID_HEARTBEAT, t_s)  # (records the state it says)
        if self.last_heartbeat != before:
            self.face.send_all(msg)
