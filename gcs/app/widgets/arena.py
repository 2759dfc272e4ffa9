"""The arena map: the fleet drawn on a character canvas (:mod:`gcs.app.canvas`)."""

from __future__ import annotations

from rich.text import Text
from textual.widget import Widget

from gcs.app.canvas import draw_arena
from gcs.app.snapshot import FleetSnapshot


class ArenaMap(Widget):
    """Each agent's heading arrow and id, its trail, its target, the edges of the graph in
    force, and the robots' discs to scale when the zoom allows; fits the widget's size."""

    DEFAULT_CSS = """
    ArenaMap { width: 1fr; height: 1fr; }
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.snapshot = FleetSnapshot()

    def show(self, snapshot: FleetSnapshot) -> None:
        """Redraw for ``snapshot``."""
        self.snapshot = snapshot
        self.refresh()

    def render(self) -> Text:
        """The canvas at the widget's size."""
        width, height = self.content_size
        return draw_arena(self.snapshot, width, height).to_text()
