"""Pictures drawn as characters: a grid of cells, each a character and a Rich style, turned
into a :class:`rich.text.Text`. Two pictures use it: the arena (:func:`draw_arena`) and the
line charts of the plots view (:func:`draw_chart`).

The arena is filled in layers (the graph's edges, robots' discs, trails, targets, the agents).
A terminal cell is about twice as tall as it is wide, so a row spans twice the metres of a
column (:func:`fit_scale`); a robot's disc (0.34 m) is drawn to that scale once it covers
at least two columns, and as a point below that. A chart draws its lines in braille dots,
2 × 4 to a cell, between a labelled value axis and a labelled time axis.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from rich.segment import Segment
from rich.style import Style
from rich.text import Text
from textual.strip import Strip

from gcs.app.snapshot import ROBOT_DIAMETER_M, FleetSnapshot, VehicleRow
from mission.vocabulary import Kind

CELL_ASPECT = 2.0  #: a cell's height over its width
MARGIN_M = 0.3  #: space around what is drawn when the map fits itself to the fleet
#: heading glyphs, anticlockwise from +x (East) in steps of 45°
ARROWS = "→↗↑↖←↙↓↘"
STYLES = {
    Kind.ROVER: "bold cyan", Kind.QUAD: "bold magenta", None: "bold white", "lost": "bold red",
    "edge": "yellow", "trail": "dim", "target": "bold green", "disc": "cyan", "axis": "dim",
}


class Canvas:
    """A ``width`` × ``height`` grid of cells over the arena rectangle ``bounds_m``
    (x_min, x_max, y_min, y_max); (x, y) in metres maps to a column and row (+y up). A chart
    places its cells itself and leaves ``bounds_m`` at its default."""

    def __init__(self, width: int, height: int,
                 bounds_m: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 1.0)) -> None:
        self.width, self.height = max(1, width), max(1, height)
        self.x0, self.x1, self.y0, self.y1 = bounds_m
        self.chars = [[" "] * self.width for _ in range(self.height)]
        self.styles: list[list[str]] = [[""] * self.width for _ in range(self.height)]

    @property
    def m_per_col(self) -> float:
        """Metres a column spans."""
        return (self.x1 - self.x0) / self.width

    def cell(self, x: float, y: float) -> tuple[int, int] | None:
        """(column, row) of the point, or None off the grid or not finite."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return None
        col = int((x - self.x0) / (self.x1 - self.x0) * self.width)
        row = int((self.y1 - y) / (self.y1 - self.y0) * self.height)
        if 0 <= col < self.width and 0 <= row < self.height:
            return col, row
        return None

    def cells(self, xy: np.ndarray) -> np.ndarray:
        """The distinct (column, row) pairs (k, 2) of the points ``xy`` (n, 2) on the grid, as
        :meth:`cell` places them: a trail of any length costs one cell per cell it crosses."""
        xy = xy[np.isfinite(xy).all(axis=1)]
        cols = np.trunc((xy[:, 0] - self.x0) / (self.x1 - self.x0) * self.width)
        rows = np.trunc((self.y1 - xy[:, 1]) / (self.y1 - self.y0) * self.height)
        inside = (cols >= 0) & (cols < self.width) & (rows >= 0) & (rows < self.height)
        flat = np.unique(rows[inside].astype(np.int64) * self.width + cols[inside].astype(np.int64))
        return np.column_stack((flat % self.width, flat // self.width))

    def put(self, col: int, row: int, char: str, style: str = "") -> None:
        """Set one cell (ignored off the grid)."""
        if 0 <= col < self.width and 0 <= row < self.height:
            self.chars[row][col] = char
            self.styles[row][col] = style

    def text_at(self, col: int, row: int, text: str, style: str = "") -> None:
        """Write ``text`` from a cell rightwards."""
        for n, char in enumerate(text):
            self.put(col + n, row, char, style)

    def line(self, a: tuple[float, float], b: tuple[float, float], char: str, style: str = "") -> None:
        """A straight line of ``char`` between two points (clipped to the grid)."""
        if not all(math.isfinite(v) for v in (*a, *b)):
            return
        cols = abs(b[0] - a[0]) / (self.x1 - self.x0) * self.width
        rows = abs(b[1] - a[1]) / (self.y1 - self.y0) * self.height
        steps = max(1, min(2 * max(self.width, self.height), math.ceil(2 * max(cols, rows))))
        for n in range(steps + 1):
            f = n / steps
            c = self.cell(a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
            if c is not None:
                self.put(*c, char, style)

    def disc(self, centre: tuple[float, float], radius_m: float, char: str, style: str = "") -> None:
        """Fill the cells whose centres are within ``radius_m`` of ``centre``."""
        cx, cy = centre
        if not (math.isfinite(cx) and math.isfinite(cy)):
            return
        dx = (self.x1 - self.x0) / self.width
        dy = (self.y1 - self.y0) / self.height
        rows = range(max(0, math.floor((self.y1 - cy - radius_m) / dy)),
                     min(self.height, math.ceil((self.y1 - cy + radius_m) / dy) + 1))
        cols = range(max(0, math.floor((cx - radius_m - self.x0) / dx)),
                     min(self.width, math.ceil((cx + radius_m - self.x0) / dx) + 1))
        for row in rows:  # the cells of the disc's bounding box
            y = self.y1 - (row + 0.5) * dy
            for col in cols:
                x = self.x0 + (col + 0.5) * dx
                if (x - cx) ** 2 + (y - cy) ** 2 <= radius_m ** 2:
                    self.put(col, row, char, style)

    def runs(self, row: int) -> Iterable[tuple[str, str]]:
        """One row as (characters, style) runs: each run the longest stretch of one style."""
        styles, chars = self.styles[row], self.chars[row]
        start = 0
        for col in range(1, self.width + 1):
            if col == self.width or styles[col] != styles[start]:
                yield "".join(chars[start:col]), styles[start]
                start = col

    def to_text(self) -> Text:
        """The grid as Rich text, one line a row."""
        text = Text(no_wrap=True, overflow="crop")
        for row in range(self.height):
            for chars, style in self.runs(row):
                text.append(chars, style or None)
            if row < self.height - 1:
                text.append("\n")
        return text

    def to_strips(self, base: Style) -> list[Strip]:
        """The grid as Textual strips, one a row, each run's style over ``base`` (what a
        line-API widget returns: Textual then has no text to lay out)."""
        styled = {"": base}
        strips = []
        for row in range(self.height):
            segments = []
            for chars, name in self.runs(row):
                if (style := styled.get(name)) is None:
                    style = styled[name] = base + Style.parse(name)
                segments.append(Segment(chars, style))
            strips.append(Strip(segments, self.width))
        return strips


def fit_scale(points: Iterable[tuple[float, float]] | np.ndarray, width: int, height: int,
              bounds_m: tuple[float, float, float, float] | None = None) -> tuple[float, float, float, float]:
    """The rectangle (x_min, x_max, y_min, y_max) to draw on a ``width`` × ``height`` grid:
    ``bounds_m`` (or the extent of the points, pairs or an (n, 2) array, plus
    :data:`MARGIN_M`) grown in one direction so that a metre is as long across as it is up
    (a row spans :data:`CELL_ASPECT` columns)."""
    if bounds_m is not None:
        x0, x1, y0, y1 = bounds_m
    else:
        xy = np.asarray(points if isinstance(points, np.ndarray) else list(points), dtype=float).reshape(-1, 2)
        xy = xy[np.isfinite(xy).all(axis=1)]
        if not len(xy):
            xy = np.zeros((1, 2))
        (x0, y0), (x1, y1) = xy.min(axis=0) - MARGIN_M, xy.max(axis=0) + MARGIN_M
    width, height = max(1, width), max(1, height)
    span_x, span_y = max(x1 - x0, 1e-6), max(y1 - y0, 1e-6)
    per_col = max(span_x / width, span_y / (height * CELL_ASPECT))
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    half_x, half_y = per_col * width / 2, per_col * CELL_ASPECT * height / 2
    return (cx - half_x, cx + half_x, cy - half_y, cy + half_y)


def heading_glyph(heading_rad: float) -> str:
    """The arrow nearest a heading (anticlockwise from +x); ● when it is not known."""
    if not math.isfinite(heading_rad):
        return "●"
    return ARROWS[round(heading_rad / (math.pi / 4)) % 8]


def _style(v: VehicleRow) -> str:
    return STYLES["lost"] if v.lost else STYLES.get(v.kind, STYLES[None])


def draw_arena(snapshot: FleetSnapshot, width: int, height: int) -> Canvas:
    """The arena for ``snapshot`` on a ``width`` × ``height`` grid: robots' discs to scale
    (when a disc covers two columns or more), the edges of the graph in force (·), every
    trail (.), every target (+) and each agent as its heading arrow and its id (the id
    only where all of it fits beside the arrow, alone in its cell, covering no other
    agent or id: a dense fleet shows arrows, never a misleading cut id); the last row is
    a scale bar."""
    map_h = max(1, height - 1)
    trails = np.array([p for v in snapshot.vehicles for p in v.trail_xy_m], dtype=float).reshape(-1, 2)
    points = [v.xy for v in snapshot.vehicles] + [v.target_xy_m for v in snapshot.vehicles if v.target_xy_m is not None]
    drawn = np.vstack((np.array(points, dtype=float).reshape(-1, 2), trails))
    bounds = fit_scale(drawn, width, map_h, snapshot.arena_m)
    canvas = Canvas(width, map_h, bounds)
    at = {v.sysid: v.xy for v in snapshot.vehicles}
    for j, i in snapshot.mission.edges:
        if j in at and i in at:
            canvas.line(at[j], at[i], "·", STYLES["edge"])
    discs = False
    for v in snapshot.vehicles:
        if v.diameter_m and v.diameter_m / canvas.m_per_col >= 2:
            canvas.disc(v.xy, v.diameter_m / 2, "░", STYLES["disc"])
            discs = True
    for col, row in canvas.cells(trails).tolist():
        canvas.put(col, row, ".", STYLES["trail"])
    for v in snapshot.vehicles:
        if v.target_xy_m is not None:
            c = canvas.cell(*v.target_xy_m)
            if c is not None:
                canvas.put(*c, "+", STYLES["target"])
    placed = [(v, c) for v in snapshot.vehicles if (c := canvas.cell(*v.xy)) is not None]
    sharing: dict[tuple[int, int], int] = {}
    for v, c in placed:
        canvas.put(*c, heading_glyph(v.heading_rad), _style(v))
        sharing[c] = sharing.get(c, 0) + 1
    taken = set(sharing)
    for v, (col, row) in placed:  # an id only where all of it fits beside its own arrow
        cells = [(col + 1 + n, row) for n in range(len(str(v.sysid)))]
        if sharing[col, row] == 1 and cells[-1][0] < canvas.width and taken.isdisjoint(cells):
            canvas.text_at(col + 1, row, str(v.sysid), _style(v))
            taken.update(cells)
    full = Canvas(width, height, bounds)
    full.chars[:map_h], full.styles[:map_h] = canvas.chars, canvas.styles
    bar_m = _nice_length(canvas.m_per_col * width / 5)
    cols = max(1, round(bar_m / canvas.m_per_col))
    disc = f"░ robot Ø {ROBOT_DIAMETER_M:g} m  " if discs else ""
    legend = f"├{'─' * max(0, cols - 2)}┤ {bar_m:g} m   {disc}· edge  + target  . trail"
    full.text_at(0, height - 1, legend[:width], STYLES["axis"])
    return full


def _nice_length(m: float) -> float:
    """1, 2 or 5 × a power of ten, at most ``m`` (and positive)."""
    if not (math.isfinite(m) and m > 0):
        return 1.0
    power = 10 ** math.floor(math.log10(m))
    return max(f * power for f in (1, 2, 5) if f * power <= m)


#: a braille cell's dot bits, by dot row (top first) and dot column
BRAILLE_BITS = ((0x01, 0x08), (0x02, 0x10), (0x04, 0x20), (0x40, 0x80))
_BRAILLE = np.array(BRAILLE_BITS, dtype=np.int64)
#: the colours of a chart's lines, in turn
TRACE_STYLES = ("cyan", "magenta", "green", "yellow", "bright_blue", "red", "bright_white", "bright_green")


@dataclass(frozen=True)
class Trace:
    """One line of a chart: its legend label, its Rich style and its points (t, value);
    a non-finite value breaks the line."""

    label: str
    style: str
    t: Sequence[float]
    v: Sequence[float]


def _line_dots(t: np.ndarray, v: np.ndarray, trace: np.ndarray, t0: float, t_span: float, v0: float,
               v1: float, dot_cols: int, dot_rows: int) -> tuple[np.ndarray, np.ndarray]:
    """The dots (k, 2) of the traces' lines on a ``dot_cols`` × ``dot_rows`` grid and the
    trace each belongs to (k,), from all traces' points (t, v) laid end to end with their
    trace numbers ``trace``: straight lines between consecutive finite points of a trace
    (a non-finite value breaks the line, a lone point is a dot), each sampled at every dot
    it crosses."""
    finite = np.isfinite(t) & np.isfinite(v)
    first = np.ones(len(t), dtype=bool)
    first[1:] = trace[1:] != trace[:-1]
    run = np.cumsum(~finite | first)[finite]  # the stretch each finite point belongs to
    owner = trace[finite]
    x = (t[finite] - t0) / t_span * (dot_cols - 1)
    y = (v1 - v[finite]) / (v1 - v0) * (dot_rows - 1)
    joined = run[1:] == run[:-1]
    alone = np.ones(len(x), dtype=bool)  # a point with no neighbour in its stretch
    alone[1:] &= ~joined
    alone[:-1] &= ~joined
    start = np.concatenate((np.flatnonzero(joined), np.flatnonzero(alone)))
    stop = np.concatenate((np.flatnonzero(joined) + 1, np.flatnonzero(alone)))
    ax, ay, dx, dy = x[start], y[start], x[stop] - x[start], y[stop] - y[start]
    steps = np.maximum(1, np.ceil(np.maximum(np.abs(dx), np.abs(dy)))).astype(np.int64)
    segment = np.repeat(np.arange(len(steps)), steps + 1)
    n = np.arange(len(segment)) - np.repeat(np.cumsum(steps + 1) - (steps + 1), steps + 1)
    f = n / steps[segment]
    dots = np.column_stack((np.round(ax[segment] + f * dx[segment]), np.round(ay[segment] + f * dy[segment])))
    return dots.astype(np.int64), owner[start][segment]


def _tick(value: float, span: float) -> str:
    """A value-axis label with as many decimals as the axis's span calls for."""
    decimals = min(3, max(0, 2 - math.floor(math.log10(span)))) if span > 0 else 2
    return f"{value:.{decimals}f}"


def _value_axis(v0: float, v1: float, rows: int) -> tuple[float, float, dict[int, str]]:
    """A chart's value range (widened when flat) and its axis labels by row: the range at
    the top and bottom rows, and the middle row's value when there are five rows or more."""
    if v1 - v0 < 1e-9:
        pad = max(abs(v0) * 0.05, 1e-3)
        v0, v1 = v0 - pad, v1 + pad
    labelled = {0: v1, rows - 1: v0}
    if rows >= 5:
        labelled[rows // 2] = v1 - (4 * (rows // 2) + 1.5) / (4 * rows - 1) * (v1 - v0)
    return v0, v1, {row: _tick(v, v1 - v0) for row, v in labelled.items()}


def draw_chart(title: str, traces: Sequence[Trace], width: int, height: int) -> Canvas:
    """A line chart on a ``width`` × ``height`` grid: ``title`` (its unit in it) and a legend on
    the first row (as many traces as fit, then how many more), the value axis with its range
    on the left, the time axis with its range (s)
    on the last row, and each trace in braille dots between (the last drawn wins a shared cell)."""
    canvas = Canvas(width, height)
    canvas.text_at(0, 0, title, "bold")
    col = len(title) + 2
    for n, trace in enumerate(traces):
        after = len(traces) - n - 1  # the traces after this one
        if col + len(trace.label) + 3 + (len(f"… +{after}") if after else 0) > canvas.width:
            canvas.text_at(col, 0, f"… +{after + 1}", STYLES["axis"])  # the legend says how many it leaves out
            break
        canvas.text_at(col, 0, "━", trace.style)
        canvas.text_at(col + 1, 0, f" {trace.label}")
        col += len(trace.label) + 3
    times = np.concatenate([np.asarray(tr.t, dtype=float) for tr in traces]) if traces else np.empty(0)
    values = np.concatenate([np.asarray(tr.v, dtype=float) for tr in traces]) if traces else np.empty(0)
    trace_of = np.repeat(np.arange(len(traces)), [len(tr.t) for tr in traces])  # each point's trace
    finite = np.isfinite(times) & np.isfinite(values)
    rows = canvas.height - 2
    if rows < 1 or not finite.any():
        canvas.text_at(2, min(1, canvas.height - 1), "no data", STYLES["axis"])
        return canvas
    t0, t1 = float(times[finite].min()), float(times[finite].max())
    v0, v1, labels = _value_axis(float(values[finite].min()), float(values[finite].max()), rows)
    gutter = max(len(text) for text in labels.values()) + 1
    for row in range(rows):
        text = labels.get(row)
        canvas.text_at(0, 1 + row, f"{text or '':>{gutter - 1}}{'┤' if text else '│'}", STYLES["axis"])
    # the time axis: its range
    plot_cols = max(1, canvas.width - gutter)
    canvas.text_at(gutter - 1, 1 + rows, "└" + "─" * plot_cols, STYLES["axis"])
    canvas.text_at(gutter, 1 + rows, f" {t0:.1f} s ", STYLES["axis"])
    end = f" {t1:.1f} s"
    canvas.text_at(max(gutter, canvas.width - len(end)), 1 + rows, end, STYLES["axis"])
    # the lines in dots of a (2 plot_cols) × (4 rows) grid: a cell's dots are every trace's,
    # its colour the last trace's to touch it
    dot_cols, dot_rows, t_span = 2 * plot_cols, 4 * rows, max(t1 - t0, 1e-9)
    dots, owners = _line_dots(times, values, trace_of, t0, t_span, v0, v1, dot_cols, dot_rows)
    cells = (dots[:, 1] // 4) * plot_cols + dots[:, 0] // 2
    bits = np.zeros(rows * plot_cols, dtype=np.int64)
    np.bitwise_or.at(bits, cells, _BRAILLE[dots[:, 1] % 4, dots[:, 0] % 2])
    owner = np.full(rows * plot_cols, -1)
    np.maximum.at(owner, cells, owners)
    for cell in np.flatnonzero(owner >= 0).tolist():
        row, col = divmod(cell, plot_cols)
        canvas.put(gutter + col, 1 + row, chr(0x2800 + int(bits[cell])), traces[owner[cell]].style)
    return canvas
