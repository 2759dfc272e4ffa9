"""The arena map: the fleet drawn on a character canvas (:mod:`gcs.app.canvas`)."""

from __future__ import annotations

from gcs.app.canvas import Canvas, draw_arena, heading_glyph
from gcs.app.snapshot import FleetSnapshot
from gcs.app.widgets.picture import Picture


class ArenaMap(Picture):
    """Each agent's heading arrow and id, its trail, its target, the edges of the graph in
    force, and the robots' discs to scale when the zoom allows; fits the widget's size."""

    DEFAULT_CSS = """
    ArenaMap { width: 1fr; height: 1fr; }
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.snapshot = FleetSnapshot()
        self._drawn: tuple | None = None  #: what the last redraw showed (:func:`drawn_from`)

    def show(self, snapshot: FleetSnapshot) -> None:
        """Redraw for ``snapshot`` if anything the map shows has changed (a fleet standing
        still costs nothing)."""
        self.snapshot = snapshot
        drawn = drawn_from(snapshot)
        if drawn != self._drawn:
            self._drawn = drawn
            self.redraw()

    def draw(self, width: int, height: int) -> Canvas:
        """The arena at ``width`` × ``height``."""
        return draw_arena(self.snapshot, width, height)


def drawn_from(snapshot: FleetSnapshot) -> tuple:
    """What :func:`gcs.app.canvas.draw_arena` draws of ``snapshot``, to compare."""
    return (snapshot.arena_m, snapshot.mission.edges,
            tuple((v.sysid, v.kind, v.lost, v.xy, heading_glyph(v.heading_rad), v.target_xy_m, v.diameter_m,
                   v.trail_xy_m) for v in snapshot.vehicles))
