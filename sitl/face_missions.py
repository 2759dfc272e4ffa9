"""The face's side of the mission protocol: :class:`sitl.mission_transfer.MissionTransfer` per link.

Each link has its own transfer (built with that link's codec, so answers go back where the
request came from). Uploads commit through ``autopilot.replace_mission`` (all or nothing:
a refused upload leaves the old mission), downloads read ``autopilot.missions``.
Messages must name our system id (and component 1, 0 or 190, as PX4 checks); the
transfer's retries and time-outs run on simulated time scaled by the speedup, so they are
0.25 s and 5 s of wall time whatever the speedup. The transfer's notices become STATUSTEXTs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mission.dialect import by_id
from mission.dialect import concord as mavlink
from sitl.face_link import FaceLink, Handler
from sitl.mission_transfer import MISSION_MESSAGES, MissionMessage, MissionTransfer
from sitl.missionplan import MissionItem

if TYPE_CHECKING:
    from sitl.face import Face

M = mavlink
MISSION_COMPONENTS = (0, 1, M.MAV_COMP_ID_MISSIONPLANNER)  #: target components PX4 takes missions for
REQUEST_TIMEOUT_WALL_S = 0.25
DOWNLOAD_TIMEOUT_WALL_S = 5.0


class MissionProtocol:
    """Mission upload, download and clear for a :class:`sitl.face.Face` (see the module docstring)."""

    def __init__(self, face: Face, speedup: float = 1.0) -> None:
        self.face = face
        ap = face.autopilot
        self.transfers = [
            MissionTransfer(link.codec, self._commit, lambda mission_type: ap.missions.get(mission_type, ()),
                            timeout_s=REQUEST_TIMEOUT_WALL_S * speedup,
                            download_timeout_s=DOWNLOAD_TIMEOUT_WALL_S * speedup)
            for link in face.links
        ]

    def handlers(self) -> dict[int, Handler]:
        """Message id → handler, for the face's dispatch table."""
        return dict(by_id(message, self.handle) for message in MISSION_MESSAGES)

    def _commit(self, mission_type: int, items: list[MissionItem]) -> str | None:
        return self.face.autopilot.replace_mission(mission_type, items)

    def handle(self, link: FaceLink, msg: MissionMessage, t_s: float) -> None:
        """One mission-protocol message from ``link``."""
        if not self.face.for_us(msg, MISSION_COMPONENTS):
            return
        transfer = self.transfers[link.index]
        for out in transfer.handle(t_s, msg):
            self.face.send(link, out)
        self._notices(t_s, transfer)
        if transfer.upload is not None or transfer.downloads:
            self.face.wake()

    def tick(self, t_s: float) -> bool:
        """Retries and time-outs; True while a transfer still needs ticks."""
        busy = False
        for link, transfer in zip(self.face.links, self.transfers):
            if transfer.upload is None and not transfer.downloads:
                continue
            for out in transfer.poll(t_s):
                self.face.send(link, out)
            self._notices(t_s, transfer)
            busy = busy or transfer.upload is not None or bool(transfer.downloads)
        return busy

    def _notices(self, t_s: float, transfer: MissionTransfer) -> None:
        for severity, text in transfer.drain_notices():
            self.face.complain(t_s, severity, text)
