"""The app's messages, all in one place.

The timer posts :class:`SnapshotReady` with each new snapshot; a newer one replaces one
not yet handled (coalesced), so a slow redraw never builds a queue. Views post
:class:`VehicleSelected` when the operator picks a vehicle and :class:`ParamEditRequested`
when they ask to edit a parameter.
"""

from __future__ import annotations

from textual.message import Message

from gcs.app.snapshot import FleetSnapshot


class SnapshotReady(Message):
    """A new snapshot from the service, for every view to draw."""

    def __init__(self, snapshot: FleetSnapshot) -> None:
        super().__init__()
        self.snapshot = snapshot

    def can_replace(self, message: Message) -> bool:
        """A newer snapshot supersedes an older one still queued."""
        return isinstance(message, SnapshotReady)


class VehicleSelected(Message):
    """The operator picked a vehicle (the fleet table's cursor moved to it)."""

    def __init__(self, sysid: int) -> None:
        super().__init__()
        self.sysid = sysid


class ParamEditRequested(Message):
    """The operator asked to edit one of a vehicle's parameters (Enter on its row)."""

    def __init__(self, sysid: int, name: str, value: float) -> None:
        super().__init__()
        self.sysid, self.name, self.value = sysid, name, value
