"""The app's dialogs (modal screens): a parameter's new value, a vehicle's mode, and a
vehicle to find by its id. Each dismisses with the choice, or None when Escape cancels it."""

from __future__ import annotations

import math

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Input, Label, OptionList, Static

from mission.wire.modes import Mode


def parse_value(text: str) -> float:
    """The number ``text`` spells, or ValueError with a message for the operator."""
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"not a number: {text.strip()!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"not a finite number: {text.strip()!r}")
    return value


class Dialog(ModalScreen):
    """A small box in the middle of the screen; Escape dismisses it with None."""

    DEFAULT_CSS = """
    Dialog { align: center middle; }
    Dialog > Vertical { width: 60; max-width: 100%; height: auto; border: thick $primary;
                        background: $surface; padding: 0 1; }
    Dialog .error { color: $error; }
    Dialog .hint { color: $text-muted; }
    Dialog OptionList { height: auto; max-height: 14; }
    """
    BINDINGS = [Binding("escape", "dismiss(None)", "Cancel")]

    def dismiss_parsed(self, parse, text: str, error: Static) -> None:
        """Dismiss with ``parse(text)``, or show its ValueError's message in ``error``."""
        try:
            self.dismiss(parse(text))
        except ValueError as why:
            error.update(str(why))


class ParamEditor(Dialog):
    """A parameter's new value: Enter sets it (a number, else a message here), Escape cancels."""

    def __init__(self, sysid: int, name: str, value: float) -> None:
        super().__init__()
        self.sysid, self.param, self.value = sysid, name, value
        self.error = Static("", classes="error")

    def compose(self) -> ComposeResult:
        """What is edited, the input, a line for the error, the keys."""
        with Vertical():
            yield Label(f"vehicle {self.sysid}: {self.param} = {self.value:g}")
            yield Input(value=f"{self.value:g}", placeholder="new value")
            yield self.error
            yield Label("Enter sets · Escape cancels", classes="hint")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """Dismiss with the number, or say why it is not one."""
        self.dismiss_parsed(parse_value, event.value, self.error)


class ModePicker(Dialog):
    """A vehicle's mode, from :class:`mission.wire.modes.Mode`'s labels: Enter picks, Escape cancels."""

    def __init__(self, sysid: int, current: str | None = None) -> None:
        super().__init__()
        self.sysid = sysid
        self.labels = [mode.label for mode in Mode]
        mode = Mode.from_label(current) if current else None
        self.options = OptionList(*self.labels)
        self.options.highlighted = self.labels.index(mode.label) if mode is not None else 0

    def compose(self) -> ComposeResult:
        """The vehicle, the modes, the keys."""
        with Vertical():
            yield Label(f"vehicle {self.sysid}: mode")
            yield self.options
            yield Label("Enter picks · Escape cancels", classes="hint")

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        """Dismiss with the mode picked."""
        self.dismiss(self.labels[event.option_index])


def parse_sysid(text: str) -> int:
    """The system id ``text`` spells (1–255), or ValueError with a message for the operator."""
    try:
        sysid = int(text.strip())
    except ValueError:
        raise ValueError(f"not a vehicle id: {text.strip()!r}") from None
    if not 1 <= sysid <= 255:
        raise ValueError(f"a vehicle id is 1–255, not {sysid}")
    return sysid


class FindVehicle(Dialog):
    """A vehicle to select by its system id: Enter finds it, Escape cancels."""

    def __init__(self) -> None:
        super().__init__()
        self.error = Static("", classes="error")

    def compose(self) -> ComposeResult:
        """The question, the input, a line for the error, the keys."""
        with Vertical():
            yield Label("find vehicle: its id")
            yield Input(placeholder="system id, 1–255", type="integer")
            yield self.error
            yield Label("Enter finds · Escape cancels", classes="hint")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        """Dismiss with the id, or say why it is not one."""
        self.dismiss_parsed(parse_sysid, event.value, self.error)
