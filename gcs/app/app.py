"""The app: six views in tabs, a timer that reads the service's snapshots (and, while the
plots are shown, its series), and the key bindings (every one also in the command palette)
that call the service's actions."""

from __future__ import annotations

import asyncio
import gc
import os
import time
from collections import Counter
from collections.abc import Iterable
from typing import cast

from textual.app import App, ComposeResult, SystemCommand
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import Header, TabbedContent, TabPane

from gcs.app.messages import ParamEditRequested, SnapshotReady, VehicleSelected
from gcs.app.service import FleetService, RecordedService, ServiceError
from gcs.app.snapshot import FleetSnapshot
from gcs.app.widgets import (
    ArenaMap,
    EventLog,
    FindVehicle,
    FleetTable,
    MissionPanel,
    ModePicker,
    ParamEditor,
    PlotsView,
    VehicleView,
)
from gcs.app.widgets.keybar import KeyBar
from mission.vocabulary import MissionState

REFRESH_HZ = 8.0  #: snapshots read per second
HIDDEN_REFRESH_S = 1.0  #: the views not shown get a new snapshot this often (the shown one every refresh)
SERIES_HZ = 2.0  #: series read per second at most (only while the plots are shown)
SERIES_POINTS = 200  #: rows asked for per vehicle
FREEZE_AFTER_S = 1.0  #: ``concord up``'s app freezes its own objects this long after mounting
#: the views: tab id, title, key
VIEWS = (("fleet", "Fleet", "1"), ("map", "Map", "2"), ("mission", "Mission", "3"), ("events", "Events", "4"),
         ("plots", "Plots", "5"), ("vehicle", "Vehicle", "6"))
TABS = tuple(tab for tab, _, _ in VIEWS)  #: the tab ids, in order


def freeze_survivors() -> None:
    """Collect, then move every object alive now out of the garbage collector's sight: a
    full collection under the app then scans only what came later. ``concord up`` does it
    before the app runs (the libraries', the session's objects) and the app again once it
    has mounted (its widgets, styles and caches). At 50 vehicles a full collection stalled
    the app for 80–111 ms (median) without, 35–39 ms with the first; the second took the
    median from 43–60 ms to 28–47 (``tests/bench/bench_gcs_app.py``, with and without
    ``--no-freeze``)."""
    gc.collect()
    gc.freeze()


def fleet_counts(snap: FleetSnapshot) -> str:
    """How many vehicles, how many are lost, and of each kind: "4 vehicles, 1 lost (1 quad,
    3 rovers)" (the lost before the kinds: a narrow header cuts the end off)."""
    vehicles = snap.vehicles
    kinds = Counter(v.kind for v in vehicles if v.kind is not None)
    parts = [f"{n} {kind}{'s' if n != 1 else ''}" for kind, n in sorted(kinds.items())]
    if unheard := sum(v.kind is None for v in vehicles):
        parts.append(f"{unheard} not heard")
    text = f"{len(vehicles)} vehicle{'s' if len(vehicles) != 1 else ''}"
    lost = sum(v.lost for v in vehicles)
    text += f", {lost} lost" if lost else ""
    return text + (f" ({', '.join(parts)})" if parts else "")


def speed_text(speed: float) -> str:
    """A replay speed for people: ×4, ×1, ×1/8."""
    return f"×{speed:g}" if speed >= 1 else f"×1/{1 / speed:g}"


class ConcordApp(App):
    """The ground station's terminal app over a :class:`~gcs.app.service.FleetService`
    (build it with :func:`make_app`). It animates nothing (a fleet's updates keep the frames
    busy enough) unless ``TEXTUAL_ANIMATIONS`` asks for it."""

    TITLE = "Concord"
    CSS = """
    TabbedContent, TabPane { height: 1fr; }
    TabPane { padding: 0; }
    """
    BINDINGS = [
        Binding("s", "start", "Start"),
        # "S" from most terminals; "shift+s" from one that reports every key as an escape code
        Binding("S,shift+s", "start_override", "Start anyway", show=False),
        Binding("p", "pause_resume", "Pause/resume"),
        Binding("a", "abort", "Abort"),
        Binding("m", "arm", "Arm", show=False),
        Binding("d", "disarm", "Disarm", show=False),
        Binding("t", "takeoff", "Takeoff", show=False),
        Binding("l", "land", "Land", show=False),
        Binding("h", "rtl", "Return to launch", show=False),
        Binding("o", "pick_mode", "Mode", show=False),
        Binding("slash", "find_vehicle", "Find", show=False),
        Binding("plus", "replay('faster')", "Faster", show=False),
        Binding("minus", "replay('slower')", "Slower", show=False),
        *[Binding(key, f"view('{tab}')", title, show=False) for tab, title, key in VIEWS],
        Binding("q", "quit", "Quit"),
    ]

    def __init__(self, service: FleetService, *, refresh_hz: float = REFRESH_HZ,
                 quit_signals: Iterable[int] = (), freeze_after_s: float | None = None) -> None:
        super().__init__()
        if "TEXTUAL_ANIMATIONS" not in os.environ:
            # the tabs' sliding underline drew a frame every 1/60 s for 0.3 s after every key
            self.animation_level = "none"
        self.service = service
        self.freeze_after_s = freeze_after_s  #: when to :func:`freeze_survivors` after mounting (None: never)
        self.refresh_hz = float(refresh_hz)
        self.quit_signals = tuple(quit_signals)  #: signals that quit the app as q does
        self.snapshot = FleetSnapshot()  #: the last snapshot drawn
        self.selected: int | None = None  #: the vehicle the vehicle actions apply to
        self._failing: set[str] = set()  #: service reads that failed (reported once)
        self._series_at = -float("inf")  #: monotonic time of the last series read
        self._hidden_at = -float("inf")  #: monotonic time the hidden views were last given a snapshot
        self._shown: dict[int, FleetSnapshot] = {}  #: id(view) → the snapshot it shows
        self._collections_held = False  #: whether this app turned the garbage collector off
        self.tabs = TabbedContent(initial="fleet")
        self.fleet_table, self.arena = FleetTable(id="fleet-table"), ArenaMap(id="arena")
        self.mission_panel, self.event_log = MissionPanel(id="mission-panel"), EventLog(id="event-log")
        self.plots, self.vehicle_view = PlotsView(id="plots-view"), VehicleView(id="vehicle-view")

    def compose(self) -> ComposeResult:
        """Header, the views in tabs, footer."""
        yield Header()
        with self.tabs:
            for (tab, title, key), widget in zip(VIEWS, self.views):
                with TabPane(f"{key} {title}", id=tab):
                    yield widget
        yield KeyBar()

    @property
    def views(self) -> tuple:
        """The views, in tab order (held here: another screen, a dialog or the command
        palette, may be on top when a snapshot comes)."""
        return (self.fleet_table, self.arena, self.mission_panel, self.event_log, self.plots, self.vehicle_view)

    def on_mount(self) -> None:
        """Draw the first snapshot, start the refresh timer, and quit on :attr:`quit_signals`
        (through the event loop, so the handler runs between its callbacks)."""
        loop = asyncio.get_running_loop()
        for signum in self.quit_signals:
            loop.add_signal_handler(signum, self.exit)
        self.poll()
        self.set_interval(1.0 / self.refresh_hz, self.poll)
        if self.freeze_after_s is not None:
            self.set_timer(self.freeze_after_s, freeze_survivors)
        self.fleet_table.focus()

    # --- snapshots and series -----------------------------------------------------------------

    def _read(self, name: str, *args: object):
        """``service.<name>(*args)``, or None when it raises (reported once, until it works)."""
        try:
            value = getattr(self.service, name)(*args)
        except Exception as error:  # noqa: BLE001 - the UI must outlive a broken service
            if name not in self._failing:
                self.notify(f"no {name}: {error}", severity="error")
            self._failing.add(name)
            return None
        self._failing.discard(name)
        return value

    def poll(self) -> None:
        """Read a snapshot and post it; read the series too when they are due."""
        snapshot = self._read("snapshot")
        if snapshot is not None:
            self.post_message(SnapshotReady(snapshot))
        self.poll_series()

    def poll_series(self) -> None:
        """Read the series for the plots view, only while it is shown and at most
        :data:`SERIES_HZ` times a second."""
        now = time.monotonic()
        if self.tabs.active != "plots" or now - self._series_at < 1.0 / SERIES_HZ:
            return
        self._series_at = now
        series = self._read("series", SERIES_POINTS)
        if series is not None:
            self.plots.show_series(series)

    def on_snapshot_ready(self, message: SnapshotReady) -> None:
        """Hand the snapshot to the view shown and to the event log, and to the other hidden
        views once every :data:`HIDDEN_REFRESH_S` (a view shows the latest when its tab is
        picked)."""
        snap = message.snapshot
        speed = getattr(self.service, "speed", None)
        replay = f" · replay {speed_text(speed)}" if speed is not None else ""
        pace = f" · {snap.real_time_factor:.2f}x real time" if snap.real_time_factor is not None else ""
        self.sub_title = (f"{snap.mission.name or 'no mission'} · {snap.mission.state}{pace}{replay}"
                          f" · {fleet_counts(snap)}")
        if snap is self.snapshot:
            return
        self.snapshot = snap
        now = time.monotonic()
        everyone = now - self._hidden_at >= HIDDEN_REFRESH_S
        if everyone:
            self._hidden_at = now
        active = self.tabs.active
        for tab, widget in zip(TABS, self.views):  # the event log sees every snapshot, so it misses no event
            if widget is not self.plots and (everyone or tab == active or widget is self.event_log):
                self._show(widget, snap)
        if self.selected is None and self.fleet_table.selected_sysid is not None:
            self._select(self.fleet_table.selected_sysid)

    def _show(self, widget, snap: FleetSnapshot) -> None:
        if self._shown.get(id(widget)) is not snap:
            self._shown[id(widget)] = snap
            widget.show(snap)

    def _select(self, sysid: int) -> None:
        """Make ``sysid`` the vehicle the actions and the vehicle's views apply to."""
        self.selected = sysid
        self.plots.select(sysid)
        self.vehicle_view.select(sysid)

    def on_vehicle_selected(self, message: VehicleSelected) -> None:
        """Remember the vehicle for the vehicle actions and views."""
        self._select(message.sysid)

    # --- actions ------------------------------------------------------------------------------

    def _call(self, name: str, *args: object, **kwargs: object) -> None:
        try:
            getattr(self.service, name)(*args, **kwargs)
        except ServiceError as error:
            self.notify(str(error), severity="warning")
            return
        self.poll()

    def action_start(self) -> None:
        """Start the mission."""
        self._call("start")

    def action_start_override(self) -> None:
        """Start the mission although a condition fails (the override is recorded)."""
        self._call("start", override=True)

    def action_pause_resume(self) -> None:
        """Pause a running mission, resume a paused one."""
        self._call("resume" if self.snapshot.mission.state == MissionState.PAUSED else "pause")

    def action_abort(self) -> None:
        """Abort the mission."""
        self._call("abort")

    def _target(self) -> int | None:
        """The selected vehicle, or None (and a notice) when there is none."""
        if self.selected is None:
            self.notify("no vehicle selected", severity="warning")
        return self.selected

    def _vehicle(self, name: str) -> None:
        if (sysid := self._target()) is not None:
            self._call(name, sysid)

    def _dialog(self, dialog: Screen, name: str, *args: object) -> None:
        """Open ``dialog``; its result, unless None (cancelled), is the last argument of
        the service's action ``name``."""
        def done(result: object) -> None:
            if result is not None:
                self._call(name, *args, result)
        self.push_screen(dialog, done)

    def action_arm(self) -> None:
        """Arm the selected vehicle."""
        self._vehicle("arm")

    def action_disarm(self) -> None:
        """Disarm the selected vehicle."""
        self._vehicle("disarm")

    def action_takeoff(self) -> None:
        """Take the selected quadrotor off."""
        self._vehicle("takeoff")

    def action_land(self) -> None:
        """Land the selected vehicle."""
        self._vehicle("land")

    def action_rtl(self) -> None:
        """Return the selected vehicle to its launch point."""
        self._vehicle("rtl")

    def action_fetch_params(self) -> None:
        """Ask the selected vehicle for all its parameters."""
        self._vehicle("fetch_params")

    def action_pick_mode(self) -> None:
        """Open the mode picker for the selected vehicle; the mode picked is set."""
        if (sysid := self._target()) is not None:
            row = self.snapshot.vehicle(sysid)
            self._dialog(ModePicker(sysid, row.mode if row is not None else None), "set_mode", sysid)

    def action_find_vehicle(self) -> None:
        """Ask for a vehicle's id and select it (the fleet table's cursor goes to its row)."""
        def found(sysid: int | None) -> None:
            if sysid is None:
                return
            if self.fleet_table.select(sysid):
                self._select(sysid)
            else:
                self.notify(f"no vehicle {sysid} in the fleet", severity="warning")
        self.push_screen(FindVehicle(), found)

    def edit_param(self, sysid: int, name: str, value: float) -> None:
        """Open the editor of one parameter; the value entered is set."""
        self._dialog(ParamEditor(sysid, name, value), "set_param", sysid, name)

    def on_param_edit_requested(self, message: ParamEditRequested) -> None:
        """Enter on a parameter's row: edit it."""
        self.edit_param(message.sysid, message.name, message.value)

    def action_edit_param(self) -> None:
        """Edit the parameter under the vehicle view's cursor."""
        param = self.vehicle_view.highlighted_param
        if param is None or self.selected is None:
            self.notify("no parameter to edit (the vehicle view lists them; r requests them)",
                        severity="warning")
        else:
            self.edit_param(self.selected, *param)

    def action_step_vehicle(self, delta: int) -> None:
        """Select the next (``delta`` 1) or previous (−1) vehicle of the fleet table."""
        self.fleet_table.step(delta)

    def action_replay(self, name: str) -> None:
        """``faster`` or ``slower``: change a replay's speed (other services have none)."""
        change = getattr(self.service, name, None)
        if change is None:
            self.notify("not a recording: no replay speed", severity="warning")
            return
        change()
        replay = cast(RecordedService, self.service)  # a service with faster() and slower() is a replay
        self.notify(f"replay speed {speed_text(replay.speed)}")
        self.poll()

    def action_view(self, tab: str) -> None:
        """Show one view (and focus it, so its keys — the tables' arrows — work), with
        the garbage collector held until it is drawn (:meth:`_hold_collections`)."""
        self._hold_collections()
        self.tabs.active = tab
        self._view_shown(tab)
        self.views[TABS.index(tab)].focus()

    def _hold_collections(self) -> None:
        """Turn the garbage collector off until the next frame is drawn (unless it is off
        already). Drawing a view allocates ~100k short-lived objects: the young
        collections they set off, and a full one (10–40 ms) when it falls there, delayed
        the frame. At 50 vehicles (tests/bench/bench_gcs_app.py, six pairs of runs) the
        median key->redraw went from 41 to 36 ms and the worst from 86 to 73."""
        if gc.isenabled():
            gc.disable()
            self._collections_held = True
            self.call_after_refresh(self._release_collections)

    def _release_collections(self) -> None:
        if self._collections_held:
            self._collections_held = False
            gc.enable()

    def on_unmount(self) -> None:
        """The app ends: the collector is never left held."""
        self._release_collections()

    def on_tabbed_content_tab_activated(self, event: TabbedContent.TabActivated) -> None:
        """A tab picked by key or mouse: its view draws the latest snapshot at once."""
        self._view_shown(event.pane.id)

    def _view_shown(self, tab: str | None) -> None:
        if tab == "plots":
            self.poll_series()
        elif tab in TABS:
            self._show(self.views[TABS.index(tab)], self.snapshot)

    def get_system_commands(self, screen: Screen) -> Iterable[SystemCommand]:
        """Textual's own commands, then every action and view of the app."""
        yield from super().get_system_commands(screen)
        for title, help_text, callback in (
            ("Start mission", "Start the mission (key s)", self.action_start),
            ("Override: start mission anyway", "Start although a condition fails, recorded (key S)",
             self.action_start_override),
            ("Pause or resume mission", "Pause a running mission, resume a paused one (key p)",
             self.action_pause_resume),
            ("Abort mission", "Robots hold, quadrotors hover then land (key a)", self.action_abort),
            ("Arm vehicle", "Arm the selected vehicle (key m)", self.action_arm),
            ("Disarm vehicle", "Disarm the selected vehicle (key d)", self.action_disarm),
            ("Take off", "Take the selected quadrotor off (key t)", self.action_takeoff),
            ("Land vehicle", "Land the selected vehicle (key l)", self.action_land),
            ("Return to launch", "Send the selected vehicle home (key h)", self.action_rtl),
            ("Set mode", "Pick the selected vehicle's mode (key o)", self.action_pick_mode),
            ("Find vehicle", "Select a vehicle by its id (key /)", self.action_find_vehicle),
            ("Request parameters", "Ask the selected vehicle for all its parameters (key r, vehicle view)",
             self.action_fetch_params),
            ("Edit parameter", "Edit the parameter under the cursor (Enter, vehicle view)",
             self.action_edit_param),
            ("Previous vehicle", "Select the previous vehicle (key [, plots and vehicle views)",
             lambda: self.action_step_vehicle(-1)),
            ("Next vehicle", "Select the next vehicle (key ], plots and vehicle views)",
             lambda: self.action_step_vehicle(1)),
            ("Replay faster", "Play a recording twice as fast (key +)", lambda: self.action_replay("faster")),
            ("Replay slower", "Play a recording half as fast (key -)", lambda: self.action_replay("slower")),
            *((f"Show {title.lower()} view", f"Switch to the {title.lower()} view (key {key})",
               lambda tab=tab: self.action_view(tab)) for tab, title, key in VIEWS),
        ):
            yield SystemCommand(title, help_text, callback)


def make_app(service: FleetService, *, refresh_hz: float = REFRESH_HZ, quit_signals: Iterable[int] = (),
             freeze_after_s: float | None = None) -> ConcordApp:
    """The app over ``service``, reading a snapshot ``refresh_hz`` times a second, quitting
    on any of ``quit_signals`` and freezing what is alive ``freeze_after_s`` after it has
    mounted (:func:`freeze_survivors`; a process that runs one app, as ``concord up``)."""
    return ConcordApp(service, refresh_hz=refresh_hz, quit_signals=quit_signals, freeze_after_s=freeze_after_s)
