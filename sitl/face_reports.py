"""What a vehicle's MAVLink face reports of its links and its process: the communication
and error counts SYS_STATUS carries, a STATUSTEXT summing up new link errors, and one
when the process falls behind (docs/internals.md, "A vehicle's MAVLink face, in detail")."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from mission.dialect import concord as mavlink

if TYPE_CHECKING:
    from sitl.face import Face

M = mavlink
REPORT_PERIOD_S = 10.0  #: link-error STATUSTEXT at most this often (sim s)
LATE_WARN_PERIOD_S = 5.0  #: falling-behind STATUSTEXT at most this often (sim s)
LATE_WARN_SHARE = 0.01  #: ...and only when more than this share of the period's steps were late
#: what counts as rejected input: frames that failed to parse or verify, datagrams cut short
#: or with more than MAX_FRAMES_PER_DATAGRAM frames, datagrams the kernel dropped (a flood)
REJECTED = ("garbage", "bad_crc", "bad_frame", "unknown_id", "bad_signature", "truncated", "oversize", "dropped")


class Reports:
    """The reports of a :class:`sitl.face.Face` (see the module docstring), from its
    ``counters`` and the process's count of late steps."""

    def __init__(self, face: Face) -> None:
        self.face = face
        self._reported = dict.fromkeys(REJECTED + ("handler_error",), 0)
        self._report_t = -math.inf
        self._late_steps, self._late_reported, self._late_t = 0, 0, 0.0
        self._rate_base = (0, 0)  #: (frames, rejected) at the last SYS_STATUS

    def note_lateness(self, t_s: float, late_steps: int, worst_lateness_s: float) -> None:
        """The process's count of late control steps (SYS_STATUS errors_count1, always), and a
        STATUSTEXT warning at most every LATE_WARN_PERIOD_S when more than LATE_WARN_SHARE of
        the steps since the last one were late: a sustained shortfall, not the odd hiccup of
        a busy machine (which the counter still shows)."""
        self._late_steps = late_steps
        elapsed = t_s - self._late_t
        steps = elapsed / self.face.autopilot.dt_s
        new = late_steps - self._late_reported
        if elapsed < LATE_WARN_PERIOD_S:
            return
        self._late_t, self._late_reported = t_s, late_steps
        if new > LATE_WARN_SHARE * steps:
            self.face.statustext(M.MAV_SEVERITY_WARNING,
                                 f"Falling behind: {late_steps} late steps, worst {worst_lateness_s * 1000:.1f} ms")

    def rejected(self) -> int:
        """Frames and datagrams rejected so far (everything in REJECTED)."""
        c = self.face.counters
        c["dropped"] = sum(getattr(link.transport, "dropped", 0) for link in self.face.links)
        return sum(c[k] for k in REJECTED)

    def link_errors(self, t_s: float) -> None:
        """A STATUSTEXT of the link errors new since the last one, at most every REPORT_PERIOD_S."""
        if t_s - self._report_t < REPORT_PERIOD_S:
            return
        c = self.face.counters
        new = {k: c[k] - v for k, v in self._reported.items() if c[k] > v}
        if not new:
            return
        self._report_t = t_s
        self._reported = {k: c[k] for k in self._reported}
        self.face.statustext(M.MAV_SEVERITY_INFO, "Link errors: " + ", ".join(f"{k} +{v}" for k, v in new.items()))

    def update_health(self) -> None:
        """SYS_STATUS's counts, before one is built: errors_comm, drop_rate_comm over the last
        period, the signature rejections, handler errors, late steps and kernel drops."""
        face = self.face
        h, c = face.builders.health, face.counters
        rejected = self.rejected()
        frames = c["rx_frames"] + rejected
        base_frames, base_rejected = self._rate_base
        h.drop_rate_comm = int(10000 * (rejected - base_rejected) / max(1, frames - base_frames))
        self._rate_base = (frames, rejected)
        h.errors_comm, h.bad_signature, h.handler_errors = rejected, c["bad_signature"], c["handler_error"]
        h.late_steps, h.dropped = self._late_steps, c["dropped"]
