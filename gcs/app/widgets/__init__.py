"""The app's views, one module per area: the fleet table, the arena map, the mission panel
and the event log. Each has ``show(snapshot)``, which redraws it from a snapshot."""

from gcs.app.widgets.arena import ArenaMap
from gcs.app.widgets.events import EventLog
from gcs.app.widgets.fleet import FleetTable
from gcs.app.widgets.mission import MissionPanel

__all__ = ["ArenaMap", "EventLog", "FleetTable", "MissionPanel"]
