"""The app's views, one module per area: the fleet table, the arena map, the mission panel,
the event log, the plots and the vehicle view; and its dialogs. Each view has
``show(snapshot)``, which redraws it from a snapshot (the plots: ``show_series(series)``)."""

from gcs.app.widgets.arena import ArenaMap
from gcs.app.widgets.dialogs import FindVehicle, ModePicker, ParamEditor
from gcs.app.widgets.events import EventLog
from gcs.app.widgets.fleet import FleetTable
from gcs.app.widgets.mission import MissionPanel
from gcs.app.widgets.plots import PlotsView
from gcs.app.widgets.vehicle import VehicleView

__all__ = ["ArenaMap", "EventLog", "FindVehicle", "FleetTable", "MissionPanel", "ModePicker", "ParamEditor",
           "PlotsView", "VehicleView"]
