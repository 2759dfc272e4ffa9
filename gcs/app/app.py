"""The app: four views in tabs, a timer that reads the service's snapshots, and the key
bindings (every one also in the command palette) that call the service's actions."""

from __future__ import annotations

from collections.abc import Iterable

from textual.app import App, ComposeResult, SystemCommand
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import Footer, Header, TabbedContent, TabPane

from gcs.app.messages import SnapshotReady, VehicleSelected
from gcs.app.service import FleetService, ServiceError
from gcs.app.snapshot import FleetSnapshot
from gcs.app.widgets import ArenaMap, EventLog, FleetTable, MissionPanel

REFRESH_HZ = 8.0  #: snapshots read per second
#: the views: tab id, title, key
VIEWS = (("fleet", "Fleet", "1"), ("map", "Map", "2"), ("mission", "Mission", "3"), ("events", "Events", "4"))


class ConcordApp(App):
    """The ground station's terminal app over a :class:`~gcs.app.service.FleetService`
    (build it with :func:`make_app`)."""

    TITLE = "Concord"
    CSS = """
    TabbedContent, TabPane { height: 1fr; }
    TabPane { padding: 0; }
    """
    BINDINGS = [
        Binding("s", "start", "Start"),
        Binding("p", "pause_resume", "Pause/resume"),
        Binding("a", "abort", "Abort"),
        Binding("m", "arm", "Arm", show=False),
        Binding("d", "disarm", "Disarm", show=False),
        Binding("l", "land", "Land", show=False),
        *[Binding(key, f"view('{tab}')", title, show=False) for tab, title, key in VIEWS],
        Binding("q", "quit", "Quit"),
    ]

    def __init__(self, service: FleetService, *, refresh_hz: float = REFRESH_HZ) -> None:
        super().__init__()
        self.service = service
        self.refresh_hz = float(refresh_hz)
        self.snapshot = FleetSnapshot()  #: the last snapshot drawn
        self.selected: int | None = None  #: the vehicle the vehicle actions apply to
        self._snapshot_failed = False
        self.fleet_table, self.arena = FleetTable(id="fleet-table"), ArenaMap(id="arena")
        self.mission_panel, self.event_log = MissionPanel(id="mission-panel"), EventLog(id="event-log")

    def compose(self) -> ComposeResult:
        """Header, the four views in tabs, footer."""
        yield Header()
        with TabbedContent(initial="fleet"):
            for (tab, title, key), widget in zip(VIEWS, self.views):
                with TabPane(f"{key} {title}", id=tab):
                    yield widget
        yield Footer()

    @property
    def views(self) -> tuple:
        """The four views, in tab order (held here: another screen, the command palette,
        may be on top when a snapshot comes)."""
        return (self.fleet_table, self.arena, self.mission_panel, self.event_log)

    def on_mount(self) -> None:
        """Draw the first snapshot and start the refresh timer."""
        self.poll()
        self.set_interval(1.0 / self.refresh_hz, self.poll)
        self.fleet_table.focus()

    # --- snapshots ----------------------------------------------------------------------------

    def poll(self) -> None:
        """Read a snapshot and post it (a failing service is reported once, not raised)."""
        try:
            snapshot = self.service.snapshot()
        except Exception as error:  # noqa: BLE001 - the UI must outlive a broken service
            if not self._snapshot_failed:
                self.notify(f"no snapshot: {error}", severity="error")
            self._snapshot_failed = True
            return
        self._snapshot_failed = False
        self.post_message(SnapshotReady(snapshot))

    def on_snapshot_ready(self, message: SnapshotReady) -> None:
        """Hand the snapshot to every view."""
        snap = self.snapshot = message.snapshot
        m = snap.mission
        self.sub_title = f"{m.name or 'no mission'} · {m.state}"
        for widget in self.views:
            widget.show(snap)
        if self.selected is None:
            self.selected = self.fleet_table.selected_sysid

    def on_vehicle_selected(self, message: VehicleSelected) -> None:
        """Remember the vehicle for the vehicle actions."""
        self.selected = message.sysid

    # --- actions ------------------------------------------------------------------------------

    def _call(self, name: str, *args: int) -> None:
        try:
            getattr(self.service, name)(*args)
        except ServiceError as error:
            self.notify(str(error), severity="warning")
            return
        self.poll()

    def action_start(self) -> None:
        """Start the mission."""
        self._call("start")

    def action_pause_resume(self) -> None:
        """Pause a running mission, resume a paused one."""
        self._call("resume" if self.snapshot.mission.state == "paused" else "pause")

    def action_abort(self) -> None:
        """Abort the mission."""
        self._call("abort")

    def _vehicle(self, name: str) -> None:
        if self.selected is None:
            self.notify("no vehicle selected", severity="warning")
            return
        self._call(name, self.selected)

    def action_arm(self) -> None:
        """Arm the selected vehicle."""
        self._vehicle("arm")

    def action_disarm(self) -> None:
        """Disarm the selected vehicle."""
        self._vehicle("disarm")

    def action_land(self) -> None:
        """Land the selected vehicle."""
        self._vehicle("land")

    def action_view(self, tab: str) -> None:
        """Show one view (and focus it, so its keys — the fleet table's arrows — work)."""
        self.screen_stack[0].query_one(TabbedContent).active = tab
        self.views[[v[0] for v in VIEWS].index(tab)].focus()

    def get_system_commands(self, screen: Screen) -> Iterable[SystemCommand]:
        """Textual's own commands, then every action and view of the app."""
        yield from super().get_system_commands(screen)
        yield SystemCommand("Start mission", "Start the mission (key s)", self.action_start)
        yield SystemCommand("Pause or resume mission", "Pause a running mission, resume a paused one (key p)",
                            self.action_pause_resume)
        yield SystemCommand("Abort mission", "Robots hold, quadrotors hover then land (key a)", self.action_abort)
        yield SystemCommand("Arm vehicle", "Arm the selected vehicle (key m)", self.action_arm)
        yield SystemCommand("Disarm vehicle", "Disarm the selected vehicle (key d)", self.action_disarm)
        yield SystemCommand("Land vehicle", "Land the selected vehicle (key l)", self.action_land)
        for tab, title, key in VIEWS:
            yield SystemCommand(f"Show {title.lower()} view", f"Switch to the {title.lower()} view (key {key})",
                                lambda tab=tab: self.action_view(tab))


def make_app(service: FleetService, *, refresh_hz: float = REFRESH_HZ) -> ConcordApp:
    """The app over ``service``, reading a snapshot ``refresh_hz`` times a second."""
    return ConcordApp(service, refresh_hz=refresh_hz)
