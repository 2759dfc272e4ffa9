"""The event log: the coordinator's events as they come, newest last."""

from __future__ import annotations

from rich.table import Table
from rich.text import Text
from textual.widgets import RichLog

from gcs.app.snapshot import EventRow, FleetSnapshot

LEVEL_STYLES = {"info": "", "warning": "yellow", "error": "bold red"}


#: lines the log keeps, the newest: a line is a few dozen objects the garbage collector
#: scans at every full collection (at 1000 vehicles, thousands of lines stalled the app
#: for 50-130 ms each time), and a long run's events are in the run folder's events.log
EVENT_LINES = 500


class EventLog(RichLog):
    """The events since the app started, newest last, the last :data:`EVENT_LINES` lines of
    them: it appends the snapshot's events it has not shown yet (by their ``seq``). It is
    handed every snapshot, shown or hidden; a burst of more events between two snapshots
    than a snapshot carries leaves a line that says how many are not shown (the run
    folder's events.log has every one)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(wrap=True, markup=False, max_lines=EVENT_LINES, **kwargs)
        self.last_seq = -1  #: the newest event written

    def show(self, snapshot: FleetSnapshot) -> None:
        """Write the new events."""
        for event in snapshot.events:
            if event.seq > self.last_seq:
                if event.seq > self.last_seq + 1:
                    missed = event.seq - self.last_seq - 1
                    self.write(Text(f"… {missed} event{'s' * (missed != 1)} not shown here (the run folder's "
                                    "events.log has them)", style="dim"))
                self.write(self.format(event))
                self.last_seq = event.seq

    @staticmethod
    def format(event: EventRow) -> Table:
        """One event, styled: its mission time, then what happened, wrapped under itself
        (the times stay a column of their own at 80 columns)."""
        style = LEVEL_STYLES.get(event.level, "")
        row = Table.grid(padding=(0, 0, 0, 2))
        row.add_column(no_wrap=True)
        row.add_column(overflow="fold")
        row.add_row(Text(event.when(), style=style), Text(event.what(), style=style))
        return row
