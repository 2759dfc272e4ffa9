"""The ground station's terminal app (Textual): a fleet table, the arena map, the mission
panel, the event log, the plots and the vehicle view, drawn from snapshots (and series) that a
small service interface hands out.

The app never does I/O itself: :func:`make_app` takes a :class:`~gcs.app.service.FleetService`
(the live one wraps ``concord up``'s session in a worker thread; :class:`~gcs.app.service.FakeService`
and :class:`~gcs.app.service.RecordedService` serve tests and replays) and reads
``service.snapshot()`` on a timer. Modules: :mod:`.service` (the interface and the snapshot
types), :mod:`.messages` (the app's messages), :mod:`.canvas` (the arena and the charts drawn
as characters), :mod:`.widgets` (one module per area, and the dialogs) and :mod:`.app` (the
app and its key bindings).
"""

from gcs.app.app import ConcordApp, make_app
from gcs.app.service import FakeService, FleetService, FleetSnapshot, RecordedService

__all__ = ["ConcordApp", "FakeService", "FleetService", "FleetSnapshot", "RecordedService", "make_app"]
