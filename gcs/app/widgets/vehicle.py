"""The vehicle view: everything known of the selected vehicle (state, position, attitude,
link, consensus, its recent STATUSTEXTs) and its parameters table (Enter edits a row)."""

from __future__ import annotations

import math

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.widgets import DataTable

from gcs.app.messages import ParamEditRequested
from gcs.app.snapshot import FleetSnapshot, VehicleRow
from gcs.app.widgets.fleet import number
from gcs.app.widgets.readout import Readout

#: the keys that step the selection through the fleet (the views of one vehicle offer them)
_STEP = Binding.Group("Vehicle", compact=True)
#: the vehicle's own actions (the app's keys, named in the vehicle view's footer)
ACTION_BINDINGS = [Binding(key, f"app.{action}", title) for key, action, title in (
    ("m", "arm", "Arm"), ("d", "disarm", "Disarm"), ("t", "takeoff", "Take off"), ("l", "land", "Land"),
    ("h", "rtl", "RTL"), ("o", "pick_mode", "Mode"))]
STEP_BINDINGS: list[BindingType] = [
    Binding("left_square_bracket", "app.step_vehicle(-1)", "Previous vehicle", group=_STEP),
    Binding("right_square_bracket", "app.step_vehicle(1)", "Next vehicle", group=_STEP)]
TEXT_STYLES = {"EMERGENCY": "bold red", "ALERT": "bold red", "CRITICAL": "bold red", "ERROR": "red",
               "WARNING": "yellow"}


def _yes(value: bool | None) -> str:
    return "-" if value is None else "yes" if value else "no"


def _xyz(values: tuple[float, float, float], unit: str) -> str:
    return " ".join(number(v, "+.2f") for v in values) + f" {unit}"


def details_text(v: VehicleRow) -> Text:
    """The vehicle's state, one item a line (angles in degrees), then its recent STATUSTEXTs."""
    roll, pitch, yaw = (number(math.degrees(a), "+.1f", "°") for a in v.attitude_rad)
    consensus = v.consensus_state or "-"
    if v.consensus_k is not None:
        consensus += f" k{v.consensus_k}"
    where = "" if v.address is None else f" · system {v.address[1]} of network {v.address[0]}"
    rows = (("vehicle", f"{v.sysid} · {v.kind or 'kind unknown'}{where}"), ("mode", v.mode), ("armed", _yes(v.armed)),
            ("in air", _yes(v.in_air)), ("failsafe", "YES" if v.failsafe else "no"),
            ("battery", f"{number(v.battery_pct, '.0f', '%')} · {number(v.battery_v, '.2f', ' V')}"),
            ("position", _xyz(v.pos_enu_m, "m")), ("velocity", _xyz(v.vel_enu_mps, "m/s")),
            ("attitude", f"roll {roll} pitch {pitch} yaw {yaw}"),
            ("link", f"{number(v.rate_hz, '.1f', ' Hz')} · loss {number(v.loss_pct, '.1f', '%')}"),
            ("heard", f"{number(v.link_age_s, '.1f', ' s')} ago" + (" · LOST" if v.lost else "")),
            ("consensus", consensus))
    text = Text()
    for label, value in rows:
        text.append(f"{label:<10}", style="bold")
        alarm = (label == "failsafe" and v.failsafe) or (label == "heard" and v.lost)
        text.append(value + "\n", style="bold red" if alarm else "")
    text.append("recent messages" if v.texts else "no messages", style="bold")
    for line in v.texts:
        text.append("\n  " + line, style=TEXT_STYLES.get(line.partition(" ")[0], ""))
    return text


def params_caption(v: VehicleRow | None) -> str:
    """How many of the vehicle's parameters have come, and the keys."""
    if v is None or v.params_total is None:
        return "no parameters yet\nr requests them"
    return f"parameters: {len(v.params)} of {v.params_total} received\nr requests all · Enter edits"


class VehicleView(Horizontal):
    """The selected vehicle's details (left) and parameters (right)."""

    DEFAULT_CSS = """
    VehicleView #vehicle-details { width: 3fr; padding: 0 1; }
    VehicleView #vehicle-params { width: 2fr; }
    VehicleView #params-caption { height: auto; }
    """
    BINDINGS = [*STEP_BINDINGS, Binding("r", "app.fetch_params", "Params"), *ACTION_BINDINGS]

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.sysid: int | None = None  #: the selected vehicle
        self.snapshot = FleetSnapshot()
        self.details, self.caption = Readout(id="details"), Readout(id="params-caption")
        self.table: DataTable[str] = DataTable(cursor_type="row", zebra_stripes=True, id="params-table")
        self._params: tuple[tuple[str, float], ...] | None = None  #: what the table shows

    def compose(self) -> ComposeResult:
        """Details on the left, the parameters on the right."""
        with VerticalScroll(id="vehicle-details"):
            yield self.details
        with Vertical(id="vehicle-params"):
            yield self.caption
            yield self.table

    def on_mount(self) -> None:
        """Add the table's columns."""
        self.table.add_column("name", key="name")
        self.table.add_column("value", key="value")

    def focus(self, scroll_visible: bool = True) -> VehicleView:
        """Focus the parameters table (its Enter edits a parameter)."""
        self.table.focus(scroll_visible)
        return self

    @property
    def vehicle(self) -> VehicleRow | None:
        """The selected vehicle's row, or None."""
        return None if self.sysid is None else self.snapshot.vehicle(self.sysid)

    def select(self, sysid: int | None) -> None:
        """Show vehicle ``sysid``."""
        self.sysid = sysid
        self.show(self.snapshot)

    def show(self, snapshot: FleetSnapshot) -> None:
        """Redraw for ``snapshot`` (the table only when the parameters changed)."""
        self.snapshot = snapshot
        v = self.vehicle
        if v is not None:
            self.details.show(details_text(v))
        elif self.sysid is not None:
            self.details.show(f"vehicle {self.sysid}: not heard")
        else:
            self.details.show("no vehicle selected")
        self.caption.show(params_caption(v))
        params = v.params if v is not None else ()
        if params != self._params:
            row = self.table.cursor_row
            self.table.clear()
            for name, value in params:
                self.table.add_row(name, f"{value:g}", key=name)
            if params:
                self.table.move_cursor(row=min(row, len(params) - 1))
            self._params = params

    @property
    def highlighted_param(self) -> tuple[str, float] | None:
        """(name, value) of the parameter under the cursor, or None."""
        if self._params and 0 <= self.table.cursor_row < len(self._params):
            return self._params[self.table.cursor_row]
        return None

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        """Enter on a parameter: ask for it to be edited."""
        event.stop()
        param = self.highlighted_param
        if param is not None and self.sysid is not None:
            self.post_message(ParamEditRequested(self.sysid, *param))
