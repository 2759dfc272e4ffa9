"""The plots view: every vehicle's x(t) and y(t) overlaid, then the selected vehicle's wheel
speeds (robot) or roll, pitch and PWM duty (quadrotor), each a braille line chart
(:func:`gcs.app.canvas.draw_chart`) drawn from the service's series."""

from __future__ import annotations

import math
from collections.abc import Sequence

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import VerticalScroll

from gcs.app.canvas import TRACE_STYLES, Canvas, Trace, draw_chart
from gcs.app.snapshot import SeriesData
from gcs.app.widgets.picture import Picture
from gcs.app.widgets.readout import Readout
from gcs.app.widgets.vehicle import STEP_BINDINGS
from mission.vocabulary import Kind
from mission.wire.actuators import pwm_us_to_duty_pct

CHART_MIN_ROWS = 6  #: a chart's height at least (title, 4 rows of dots, the time axis)
#: the charts, in order: key, title (with the unit)
CHARTS = (("x", "x(t), m"), ("y", "y(t), m"), ("wheels", "wheel speed, m/s"),
          ("attitude", "roll and pitch, °"), ("duty", "PWM duty, %"))


def _style(n: int) -> str:
    return TRACE_STYLES[n % len(TRACE_STYLES)]


def chart_traces(series: Sequence[SeriesData], sysid: int | None) -> dict[str, tuple[Trace, ...]]:
    """The traces of each chart shown: x and y of every vehicle, then the wheel speeds of the
    selected vehicle if it is a robot, or its roll, pitch and motor duty if a quadrotor."""
    traces = {
        "x": tuple(Trace(str(s.sysid), _style(n), s.t_s, s.x_m) for n, s in enumerate(series)),
        "y": tuple(Trace(str(s.sysid), _style(n), s.t_s, s.y_m) for n, s in enumerate(series)),
    }
    s = next((s for s in series if s.sysid == sysid), None)
    if s is not None and s.kind == Kind.ROVER:
        traces["wheels"] = (Trace("left", _style(0), s.t_s, s.wheel_left_mps),
                            Trace("right", _style(1), s.t_s, s.wheel_right_mps))
    if s is not None and s.kind == Kind.QUAD:
        traces["attitude"] = (Trace("roll", _style(0), s.t_s, tuple(map(math.degrees, s.roll_rad))),
                              Trace("pitch", _style(1), s.t_s, tuple(map(math.degrees, s.pitch_rad))))
        traces["duty"] = tuple(Trace(f"m{n + 1}", _style(n), s.t_s, tuple(pwm_us_to_duty_pct(pwm).tolist()))
                               for n, pwm in enumerate(s.pwm_us))
    return traces


class Chart(Picture):
    """One line chart, drawn at the widget's size."""

    def __init__(self, title: str, **kwargs) -> None:
        super().__init__(**kwargs)
        self.title = title
        self.traces: tuple[Trace, ...] = ()

    def plot(self, traces: tuple[Trace, ...]) -> None:
        """Redraw with ``traces``."""
        self.traces = traces
        self.redraw()

    def draw(self, width: int, height: int) -> Canvas:
        """The chart at ``width`` × ``height``."""
        return draw_chart(self.title, self.traces, width, height)


class PlotsView(VerticalScroll, can_focus=True):
    """A line saying whose history is shown, then the charts that apply to the selected
    vehicle (scrolls when they do not fit)."""

    BINDINGS = STEP_BINDINGS

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.sysid: int | None = None  #: the selected vehicle
        self.series: tuple[SeriesData, ...] = ()
        self.caption = Readout(id="plots-caption")
        self.charts = {key: Chart(title, id=f"chart-{key}") for key, title in CHARTS}

    def compose(self) -> ComposeResult:
        """The caption and every chart (those that do not apply hidden)."""
        yield self.caption
        yield from self.charts.values()

    def _fit(self) -> None:
        """Share the height among the charts shown (each at least :data:`CHART_MIN_ROWS`);
        a hidden view (no size) keeps its heights, so showing it again needs no new ones."""
        if not self.size.height:
            return
        shown = [chart for chart in self.charts.values() if chart.display]
        rows = max(CHART_MIN_ROWS, (self.size.height - 1) // max(1, len(shown)))
        for chart in shown:
            chart.styles.height = rows

    def on_resize(self) -> None:
        """Fit the charts to the new size."""
        self._fit()

    def select(self, sysid: int | None) -> None:
        """Show the charts of vehicle ``sysid``."""
        self.sysid = sysid
        self.show_series(self.series)

    def show_series(self, series: tuple[SeriesData, ...]) -> None:
        """Redraw from the service's series."""
        self.series = series
        traces = chart_traces(series, self.sysid)
        for key, chart in self.charts.items():
            chart.display = key in traces
            chart.plot(traces.get(key, ()))
        self._fit()
        s = next((s for s in series if s.sysid == self.sysid), None)
        if not series:
            caption = "no history yet"
        elif s is None:
            caption = f"vehicle {self.sysid}: no history · x(t), y(t): every vehicle"
        else:
            caption = f"vehicle {s.sysid} ({s.kind or 'kind unknown'}) · x(t), y(t): every vehicle"
        self.caption.show(Text(caption + " · [ ] other vehicle", style="bold"))
