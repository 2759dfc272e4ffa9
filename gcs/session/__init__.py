"""A ground-station session: one run of a mission from the ground station, headless or
under the app, with its run folder, link, fleet, loop, signals and results.

:class:`Session` is what ``concord up`` runs (with a fleet and a world of its own) and
``concord gcs`` runs (attached to vehicles already running): it makes the run folder
(:class:`gcs.runlog.RunFolder`) and opens the link (:class:`gcs.link.GcsLink`) on the
fleet's GCS port with the .tlog of all traffic before any vehicle starts, starts the
fleet (:class:`gcs.launcher.Fleet`), drives the :class:`gcs.station.Station` (the fleet
model and the coordinator) until the mission ends, stops every process it started
(also on a signal or an exception) and writes the run folder. The command lines, the
app and the terminal stay in :mod:`concord.up`.

The package: :mod:`~gcs.session.session` (the session: building its parts, its end),
:mod:`~gcs.session.loop` (the loop that drives the station), :mod:`~gcs.session.lines`
(what it says as it runs), :mod:`~gcs.session.output` (where its lines and its run
folder's files go) and :mod:`~gcs.session.signals` (what stops it, and what does not
interrupt its stopping).
"""

from gcs.session.lines import progress_line, status_line, verdict_line
from gcs.session.output import Figures, trust_counts
from gcs.session.session import DEFAULT_RUNS_DIR, Session
from gcs.session.signals import handling_signals

__all__ = ["DEFAULT_RUNS_DIR", "Figures", "Session", "handling_signals", "progress_line", "status_line",
           "trust_counts", "verdict_line"]
