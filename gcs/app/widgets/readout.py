"""A text that is redrawn only when it changes."""

from __future__ import annotations

from textual.geometry import Size
from textual.visual import VisualType
from textual.widgets import Static


class Readout(Static):
    """A :class:`~textual.widgets.Static` for text that comes again with every snapshot:
    :meth:`show` repaints it only when the text differs, and asks the screen for a layout
    only when its height changes. A ``Static.update`` lays out the whole screen each time,
    which at 8 snapshots a second was most of the layouts a view caused."""

    def show(self, content: VisualType) -> None:
        """Show ``content``."""
        if content == self.content:
            return
        height = self.content_size.height
        self.update(content, layout=False)
        width = self.content_size.width
        if not width or self.get_content_height(Size(0, 0), Size(0, 0), width) != height:
            self.refresh(layout=True)
