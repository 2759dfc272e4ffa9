"""The mission panel: the protocol and where it is, every condition with its verdict, and
how far the fleet agrees (now and over time)."""

from __future__ import annotations

import math

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import VerticalScroll
from textual.widgets import Sparkline

from gcs.app.snapshot import FleetSnapshot, MissionSnapshot
from gcs.app.widgets.readout import Readout

STATE_STYLES = {"running": "bold green", "paused": "bold yellow", "done": "bold cyan",
                "failed": "bold red", "aborted": "bold red", "expired": "bold red"}


def _t(value: float | None, fmt: str = ".2f", unit: str = " s") -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:{fmt}}{unit}"


def summary_text(m: MissionSnapshot) -> Text:
    """Protocol, state, the sampling (k, t_k, next sample, graph) or the broadcasts, and the
    disagreement, a few short lines."""
    text = Text()
    text.append(f"{m.name or 'mission'}  ", style="bold")
    text.append(f"{m.protocol}\n")
    text.append("state ")
    text.append(m.state, style=STATE_STYLES.get(m.state, "bold"))
    text.append(f"   t = {_t(m.mission_s)}")
    if m.duration_s is not None:
        text.append(f" of {m.duration_s:g} s")
    if m.override_used:
        text.append("   override", style="bold yellow")
    text.append("\n")
    if m.synchronous:
        graph = "-" if m.graph_index is None else f"G{m.graph_index}"
        if m.graph_index is not None and m.graph_count:
            graph += f" of {m.graph_count}"
        text.append(f"k = {m.k if m.k is not None else '-'}   t_k = {_t(m.t_k)}   "
                    f"next sample in {_t(m.next_sample_s)}   graph {graph}\n")
    else:
        text.append(f"graph {'-' if m.graph_index is None else f'G{m.graph_index}'}\n")
    saved = m.periodic_broadcasts - m.broadcasts
    text.append(f"broadcasts {m.broadcasts} (periodic sampling: {m.periodic_broadcasts}")
    text.append(f", {saved} saved)\n" if not m.synchronous and saved > 0 else ")\n")
    text.append(f"disagreement max‖x_i − x_j‖ = {_t(m.disagreement_m, '.3f', ' m')}, over time:")
    if m.reached_at_s is not None and m.agreed is False:
        text.append(f"\nconsensus not reached: the vehicles met at t = {m.reached_at_s:.2f} s, but the "
                    "protocol diverges", style="bold yellow")
    elif m.reached_at_s is not None:
        text.append(f"\nconsensus reached at t = {m.reached_at_s:.2f} s", style="bold green")
    if m.agreement is not None:
        text.append(f"\n{m.agreement}")
    if m.error:
        text.append(f"\nerror: {m.error}", style="bold red")
    return text


def conditions_text(m: MissionSnapshot) -> Text:
    """Every condition: ✓/✗, where in the thesis, what it asks, and its numbers."""
    text = Text()
    if not m.conditions:
        return Text("no conditions checked", style="dim")
    for n, c in enumerate(m.conditions):
        if n:
            text.append("\n")
        text.append(c.mark, style="bold green" if c.holds else "bold red")
        text.append(f" {c.source}: ", style="bold")
        text.append(f"{c.statement} — {c.detail}")
    return text


class MissionPanel(VerticalScroll):
    """The mission, its conditions and the disagreement over time (a sparkline)."""

    DEFAULT_CSS = """
    MissionPanel Sparkline { height: 1; margin-bottom: 1; }
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.summary, self.spread = Readout(id="summary"), Sparkline([], id="spread")
        self.conditions = Readout(id="conditions")

    def compose(self) -> ComposeResult:
        """The summary, the disagreement's sparkline and the conditions."""
        yield self.summary
        yield self.spread
        yield self.conditions

    def show(self, snapshot: FleetSnapshot) -> None:
        """Redraw from ``snapshot.mission``."""
        m = snapshot.mission
        self.summary.show(summary_text(m))
        self.spread.data = [d for d in m.disagreement_history if math.isfinite(d)]
        self.conditions.show(conditions_text(m))
