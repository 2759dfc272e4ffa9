"""A widget that shows a character picture (:class:`gcs.app.canvas.Canvas`) drawn at its size."""

from __future__ import annotations

from textual.strip import Strip
from textual.widget import Widget

from gcs.app.canvas import Canvas


class Picture(Widget):
    """Draws its canvas (:meth:`draw`) when it is first shown at a size, after
    :meth:`redraw`, or after a change of theme, and hands Textual the rows as strips
    (its line API). A picture returned as Rich text, as before, was laid out again by
    Textual at every redraw, which cost several times the drawing: with strips the map
    view's key→redraw at 50 vehicles went from 36–49 to 21–28 ms, at 200 from 69–84 to
    35–39 ms (``tests/bench/bench_gcs_app.py``; the drawing alone: ``bench_canvas.py``)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._strips: list[Strip] = []  #: the rows drawn, for :attr:`_drawn_at`
        self._drawn_at: tuple[int, int] | None = None  #: the size they were drawn at (None: draw again)
        self.draws = 0  #: canvases drawn

    def draw(self, width: int, height: int) -> Canvas:
        """The picture at ``width`` × ``height`` cells."""
        raise NotImplementedError

    def redraw(self) -> None:
        """Draw the picture again (what it shows has changed)."""
        self._drawn_at = None
        self.refresh()

    def render_line(self, y: int) -> Strip:
        """Row ``y`` of the picture, drawn at the widget's size."""
        size = (self.content_size.width, self.content_size.height)
        if size != self._drawn_at:
            self._drawn_at = size
            self.draws += 1
            self._strips = self.draw(*size).to_strips(self.rich_style)
        return self._strips[y] if y < len(self._strips) else Strip.blank(size[0], self.rich_style)

    def notify_style_update(self) -> None:
        """The theme changed: draw again in its colours."""
        super().notify_style_update()
        self._drawn_at = None
