"""The fleet table: one row per vehicle, its state and its link."""

from __future__ import annotations

import math

from rich.segment import Segment
from textual import events
from textual.binding import Binding
from textual.geometry import Size
from textual.scroll_view import ScrollView
from textual.strip import Strip

from gcs.app.messages import VehicleSelected
from gcs.app.snapshot import FleetSnapshot, VehicleRow
from mission.vocabulary import Kind

#: the columns: title, width (characters) and alignment
COLUMNS = (("id", 3, ">"), ("kind", 5, "<"), ("mode", 9, "<"), ("arm", 3, "<"), ("batt", 4, ">"),
           ("x,y,z m", 15, "<"), ("hdg°", 4, ">"), ("link", 5, ">"), ("loss", 5, ">"), ("consensus", 11, "<"))


def number(value: float, fmt: str, unit: str = "") -> str:
    """``value`` formatted, with its unit; a dash when it is not finite (and never "-0":
    what rounds to zero shows as zero)."""
    if not math.isfinite(value):
        return "-"
    text = f"{value:{fmt}}"
    if text.startswith("-") and float(text) == 0.0:
        text = f"{0.0:{fmt}}"
    return text + unit


def row_cells(v: VehicleRow) -> tuple[str, ...]:
    """The table's cells for one vehicle (see :data:`COLUMNS`)."""
    x, y, z = v.pos_enu_m
    pos = "-" if not math.isfinite(x) else f"{number(x, '+.2f')},{number(y, '+.2f')},{number(z, '.1f')}"
    heading = number(math.degrees(v.heading_rad), ".0f")
    link = "LOST" if v.lost else number(v.link_age_s, ".1f", "s")
    consensus = v.consensus_state or "-"
    if v.consensus_k is not None:
        consensus += f" k{v.consensus_k}"
    return (str(v.sysid), v.kind or "?", v.mode, "yes" if v.armed else "no",
            number(v.battery_pct, ".0f", "%"), pos, heading, link, number(v.loss_pct, ".1f", "%"), consensus)


def line(cells: tuple[str, ...]) -> str:
    """The cells as one line, each padded to its column (a longer one pushes the rest)."""
    return " ".join(f"{cell:{align}{width}}" for cell, (_, width, align) in zip(cells, COLUMNS)).rstrip()


HEADER = line(tuple(title for title, _, _ in COLUMNS))

#: the orders the table's rows can take (key g cycles them): name → sort key of a row
ORDERS = {
    "id": lambda v: (v.sysid,),
    "lost first": lambda v: (not v.lost, v.sysid),
    "kind": lambda v: (v.kind or "~", v.sysid),
    "state": lambda v: (v.consensus_state or "~", v.mode, v.sysid),
}
#: which rows the table shows (key f cycles them): name → whether a row is shown
FILTERS = {
    "all": lambda v: True,
    "quads": lambda v: v.kind == Kind.QUAD,
    "rovers": lambda v: v.kind == Kind.ROVER,
    "lost": lambda v: v.lost,
}


def arrange(vehicles, order: str, shown: str) -> list[VehicleRow]:
    """The rows of ``vehicles`` that filter ``shown`` keeps, in ``order`` (:data:`ORDERS`, :data:`FILTERS`)."""
    keep = FILTERS[shown]
    return sorted((v for v in vehicles if keep(v)), key=ORDERS[order])


class FleetTable(ScrollView, can_focus=True):
    """Every vehicle: id, kind, mode, armed, battery, position, heading, link age, loss and
    consensus state, a line each under a header; the cursor row is the vehicle the vehicle
    actions apply to (arrows, page keys, home/end, a click).

    Drawn line by line (Textual's line API) from one cached strip per row, remade only
    when the row's text changes: a DataTable renders each visible cell again on any
    update, which made a table of 50 vehicles cost most of a core at 8 refreshes a second."""

    COMPONENT_CLASSES = {"fleet-table--header", "fleet-table--cursor", "fleet-table--even", "fleet-table--lost"}
    DEFAULT_CSS = """
    FleetTable { height: 1fr; }
    FleetTable > .fleet-table--header { text-style: bold; background: $panel; }
    FleetTable > .fleet-table--cursor { background: $accent 40%; text-style: bold; }
    FleetTable:focus > .fleet-table--cursor { background: $accent; color: $text; }
    FleetTable > .fleet-table--even { background: $surface-lighten-1 30%; }
    FleetTable > .fleet-table--lost { color: $error; }
    """
    BINDINGS = [
        Binding("up", "move(-1)", "Up", show=False), Binding("down", "move(1)", "Down", show=False),
        Binding("pageup", "page(-1)", show=False), Binding("pagedown", "page(1)", show=False),
        Binding("home", "to(0)", show=False), Binding("end", "to(-1)", show=False),
        Binding("g", "cycle_order", "Order"), Binding("f", "cycle_filter", "Filter"),
    ]

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._rows: list[tuple[int, str, bool]] = []  #: (sysid, line, lost), in the table's order
        self._strips: dict[tuple, Strip] = {}  #: (line, lost, role, width) → its strip
        self.cursor = 0  #: index of the selected row
        self.order, self.shown = "id", "all"  #: the rows' order and filter (:data:`ORDERS`, :data:`FILTERS`)
        self.snapshot = FleetSnapshot()  #: the last one shown
        self._status = ""  #: the order and filter when not the defaults: a line above the header

    @property
    def selected_sysid(self) -> int | None:
        """The system id under the cursor, or None with no rows."""
        return self._rows[self.cursor][0] if self._rows else None

    def show(self, snapshot: FleetSnapshot) -> None:
        """Bring the rows up to date, the cursor kept on its vehicle."""
        self.snapshot = snapshot
        vehicles = arrange(snapshot.vehicles, self.order, self.shown)
        rows = [(v.sysid, line(row_cells(v)), v.lost) for v in vehicles]
        status = "" if (self.order, self.shown) == ("id", "all") else (
            f"order: {self.order} (g) · showing {self.shown}: {len(rows)} of {len(snapshot.vehicles)} (f)")
        if rows == self._rows and status == self._status:
            return
        self._status = status
        selected = self.selected_sysid
        self._rows = rows
        ids = [r[0] for r in rows]
        self.cursor = ids.index(selected) if selected in ids else min(self.cursor, max(0, len(rows) - 1))
        if len(self._strips) > 8 * len(rows) + 64:  # forget the strips of lines long gone
            self._strips.clear()
        self.virtual_size = Size(max([len(HEADER)] + [len(r[1]) for r in rows]), len(rows) + self.top)
        self.refresh()
        if self.selected_sysid is not None and self.selected_sysid != selected:
            self.post_message(VehicleSelected(self.selected_sysid))

    @property
    def top(self) -> int:
        """Lines above the rows: the header, and the status line when there is one."""
        return 2 if self._status else 1

    def _strip(self, text: str, role: str, lost: bool, width: int) -> Strip:
        key = (text, lost, role, width)
        strip = self._strips.get(key)
        if strip is None:
            style = self.get_component_rich_style(f"fleet-table--{role}") if role else self.rich_style
            if lost:
                style += self.get_component_rich_style("fleet-table--lost", partial=True)
            strip = self._strips[key] = Strip([Segment(text.ljust(width), style)])
        return strip

    def render_line(self, y: int) -> Strip:
        """The header on the first line, then the rows from the scroll position."""
        width = max(self.size.width, self.virtual_size.width)
        scroll_x = int(self.scroll_offset.x)
        if y < self.top:
            strip = self._strip(HEADER if y == self.top - 1 else self._status, "header", False, width)
        else:
            index = int(self.scroll_offset.y) + y - self.top
            if index >= len(self._rows):
                return Strip.blank(self.size.width, self.rich_style)
            _, text, lost = self._rows[index]
            role = "cursor" if index == self.cursor else ("even" if index % 2 else "")
            strip = self._strip(text, role, lost, width)
        return strip.crop(scroll_x, scroll_x + self.size.width)

    def notify_style_update(self) -> None:
        """The theme changed: draw the rows again in its colours."""
        super().notify_style_update()
        self._strips.clear()

    def _set_cursor(self, index: int) -> None:
        if not self._rows:
            return
        index = max(0, min(len(self._rows) - 1, index))
        moved = index != self.cursor
        self.cursor = index
        visible = max(1, self.size.height - self.top)  # rows under the header
        top = int(self.scroll_offset.y)
        if index < top:
            self.scroll_to(y=index, animate=False)
        elif index >= top + visible:
            self.scroll_to(y=index - visible + 1, animate=False)
        self.refresh()
        if moved:
            self.post_message(VehicleSelected(self._rows[index][0]))

    def action_move(self, delta: int) -> None:
        """Move the cursor up or down a row."""
        self._set_cursor(self.cursor + delta)

    def action_page(self, direction: int) -> None:
        """Move the cursor a screen up or down."""
        self._set_cursor(self.cursor + direction * max(1, self.size.height - self.top))

    def action_to(self, index: int) -> None:
        """The first row (0) or the last (-1)."""
        self._set_cursor(index % len(self._rows) if self._rows else 0)

    def action_cycle_order(self) -> None:
        """The next order of the rows: by id, lost first, by kind, by consensus state."""
        names = list(ORDERS)
        self.order = names[(names.index(self.order) + 1) % len(names)]
        self.show(self.snapshot)

    def action_cycle_filter(self) -> None:
        """The next filter: every vehicle, the quadrotors, the robots, the lost ones."""
        names = list(FILTERS)
        self.shown = names[(names.index(self.shown) + 1) % len(names)]
        self.show(self.snapshot)

    def select(self, sysid: int) -> bool:
        """Put the cursor on vehicle ``sysid``'s row (showing every vehicle again if the
        filter hides it); whether the fleet has it."""
        ids = [r[0] for r in self._rows]
        if sysid not in ids and self.snapshot.vehicle(sysid) is not None:
            self.shown = "all"
            self.show(self.snapshot)
            ids = [r[0] for r in self._rows]
        if sysid not in ids:
            return False
        self._set_cursor(ids.index(sysid))
        return True

    def step(self, delta: int) -> None:
        """Move the cursor ``delta`` rows, wrapping round (selecting another vehicle)."""
        if self._rows:
            self._set_cursor((self.cursor + delta) % len(self._rows))

    def on_click(self, event: events.Click) -> None:
        """A click on a row selects its vehicle."""
        if event.y >= self.top:
            self._set_cursor(int(self.scroll_offset.y) + event.y - self.top)
