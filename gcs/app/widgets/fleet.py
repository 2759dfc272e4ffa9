"""The fleet table: one row per vehicle, its state and its link."""

from __future__ import annotations

import math

from textual.widgets import DataTable

from gcs.app.messages import VehicleSelected
from gcs.app.snapshot import FleetSnapshot, VehicleRow

COLUMNS = ("id", "kind", "mode", "arm", "batt", "x,y,z m", "hdg°", "link", "loss", "consensus")


def number(value: float, fmt: str, unit: str = "") -> str:
    """``value`` formatted, with its unit; a dash when it is not finite."""
    return f"{value:{fmt}}{unit}" if math.isfinite(value) else "-"


def row_cells(v: VehicleRow) -> tuple[str, ...]:
    """The table's cells for one vehicle (see :data:`COLUMNS`)."""
    x, y, z = v.pos_enu_m
    pos = "-" if not math.isfinite(x) else f"{x:+.2f},{y:+.2f},{z:.1f}"
    heading = number(math.degrees(v.heading_rad), ".0f")
    link = "LOST" if v.lost else number(v.link_age_s, ".1f", "s")
    consensus = v.consensus_state or "-"
    if v.consensus_k is not None:
        consensus += f" k{v.consensus_k}"
    return (str(v.sysid), v.kind or "?", v.mode, "yes" if v.armed else "no",
            number(v.battery_pct, ".0f", "%"), pos, heading, link, number(v.loss_pct, ".1f", "%"), consensus)


class FleetTable(DataTable):
    """Every vehicle: id, kind, mode, armed, battery, position, heading, link age, loss and
    consensus state; the cursor row is the vehicle the vehicle actions apply to."""

    def __init__(self, **kwargs) -> None:
        super().__init__(cursor_type="row", zebra_stripes=True, **kwargs)
        self._shown: dict[int, tuple[str, ...]] = {}

    def on_mount(self) -> None:
        """Add the columns."""
        for name in COLUMNS:
            self.add_column(name, key=name)

    @property
    def selected_sysid(self) -> int | None:
        """The system id under the cursor, or None with no rows."""
        if not self.row_count:
            return None
        key = self.coordinate_to_cell_key(self.cursor_coordinate).row_key
        return int(key.value)

    def show(self, snapshot: FleetSnapshot) -> None:
        """Bring the rows up to date (changed cells only, the cursor kept)."""
        wanted = {v.sysid: row_cells(v) for v in snapshot.vehicles}
        for sysid in [s for s in self._shown if s not in wanted]:
            self.remove_row(str(sysid))
            del self._shown[sysid]
        for sysid, cells in wanted.items():
            old = self._shown.get(sysid)
            if old is None:
                self.add_row(*cells, key=str(sysid))
            elif old != cells:
                for name, new, was in zip(COLUMNS, cells, old):
                    if new != was:
                        self.update_cell(str(sysid), name, new)
            self._shown[sysid] = cells

    def step(self, delta: int) -> None:
        """Move the cursor ``delta`` rows, wrapping round (selecting another vehicle)."""
        if self.row_count:
            self.move_cursor(row=(self.cursor_row + delta) % self.row_count)

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        """Say which vehicle is selected."""
        if event.row_key is not None and event.row_key.value is not None:
            self.post_message(VehicleSelected(int(event.row_key.value)))
