"""The app's footer: the keys that work now, as one line of text.

Textual's Footer builds a widget for every key and builds them again whenever the focus
moves, which a change of view does. At 50 vehicles, with a view changed four times a
second (``tests/bench/bench_gcs_app.py``), this bar in its place took the ground
station's CPU from 60–66 % of a core to 45–49 %, and the full garbage collections from
10–11 pauses of 24–60 ms (median) to 7 of 12–17 ms. It draws the same keys as text,
again only when they change. Unlike Textual's, its keys are not buttons to click: press
them.
"""

from __future__ import annotations

from collections.abc import Iterator
from itertools import groupby

from rich.text import Text
from textual.app import RenderResult
from textual.binding import Binding
from textual.screen import Screen
from textual.widget import Widget


class KeyBar(Widget):
    """The shown bindings of the focused widget and its ancestors (keys, then what they
    do; a compact group as its keys and its name), and the command palette's key at the
    right."""

    DEFAULT_CSS = """
    KeyBar { dock: bottom; height: 1; background: $footer-background; color: $footer-foreground; }
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.entries: tuple[tuple[str, str], ...] = ()  #: (keys, what they do), in order

    def on_mount(self) -> None:
        """Follow the screen's bindings."""
        self.screen.bindings_updated_signal.subscribe(self, self._bindings_changed)
        self._bindings_changed(self.screen)

    def on_unmount(self) -> None:
        """Stop following them."""
        self.screen.bindings_updated_signal.unsubscribe(self)

    def _bindings_changed(self, screen: Screen) -> None:
        if screen is not self.screen:
            return
        entries = tuple(self._entries(screen))
        if entries != self.entries:
            self.entries = entries
            self.refresh()

    def _entries(self, screen: Screen) -> Iterator[tuple[str, str]]:
        by_action: dict[str, Binding] = {}
        for _node, binding, enabled, _tooltip in screen.active_bindings.values():
            if binding.show and enabled and binding.action not in by_action:
                by_action[binding.action] = binding
        for group, grouped in groupby(by_action.values(), lambda b: b.group):
            members = list(grouped)
            if group is not None and len(members) > 1:
                yield "".join(self.app.get_key_display(b) for b in members), group.description
            else:
                yield from ((self.app.get_key_display(b), b.description) for b in members)

    def render(self) -> RenderResult:
        """The keys, cropped to the width, and the palette's key at the right."""
        key_style, palette = "bold", Text("^p palette", style="dim")
        left = Text(" ")
        for keys, description in self.entries:
            left.append(keys, style=key_style)
            left.append(f" {description}  ")
        room = max(0, self.size.width - len(palette) - 1)
        left.truncate(room)
        left.pad_right(room - len(left))
        return left + Text(" ") + palette
