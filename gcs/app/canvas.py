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

from rich.text import Text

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

    def to_text(self) -> Text:
        """The grid as Rich text, one line a row."""
        text = Text(no_wrap=True, overflow="crop")
        for row in range(self.height):
            styles = self.styles[row]
            start = 0
            for col in range(1, self.width + 1):  # one span per run of cells of one style
                if col == self.width or styles[col] != styles[start]:
                    text.append("".join(self.chars[row][start:col]), styles[start] or None)
                    start = col
            if row < self.height - 1:
                text.append("\n")
        return text


def fit_scale(points: Iterable[tuple[float, float]], width: int, height: int,
              bounds_m: tuple[float, float, float, float] | None = None) -> tuple[float, float, float, float]:
    """The rectangle (x_min, x_max, y_min, y_max) to draw on a ``width`` × ``height`` grid:
    ``bounds_m`` (or the points' extent plus :data:`MARGIN_M`) grown in one direction so
    that a metre is as long across as it is up (a row spans :data:`CELL_ASPECT` columns)."""
    if bounds_m is not None:
        x0, x1, y0, y1 = bounds_m
    else:
        finite = [(x, y) for x, y in points if math.isfinite(x) and math.isfinite(y)]
        if not finite:
            finite = [(0.0, 0.0)]
        xs, ys = [p[0] for p in finite], [p[1] for p in finite]
        x0, x1 = min(xs) - MARGIN_M, max(xs) + MARGIN_M
        y0, y1 = min(ys) - MARGIN_M, max(ys) + MARGIN_M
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
    trail (.), every target (+) and each agent as its heading arrow and its id; the last
    row is a scale bar."""
    map_h = max(1, height - 1)
    points = [v.xy for v in snapshot.vehicles]
    for v in snapshot.vehicles:
        points += list(v.trail_xy_m)
        if v.target_xy_m is not None:
            points.append(v.target_xy_m)
    bounds = fit_scale(points, width, map_h, snapshot.arena_m)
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
    for v in snapshot.vehicles:
        for p in v.trail_xy_m:
            c = canvas.cell(*p)
            if c is not None:
                canvas.put(*c, ".", STYLES["trail"])
    for v in snapshot.vehicles:
        if v.target_xy_m is not None:
            c = canvas.cell(*v.target_xy_m)
            if c is not None:
                canvas.put(*c, "+", STYLES["target"])
    for v in snapshot.vehicles:
        c = canvas.cell(*v.xy)
        if c is not None:
            canvas.text_at(c[0], c[1], heading_glyph(v.heading_rad) + str(v.sysid), _style(v))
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


def _runs(trace: Trace) -> list[list[tuple[float, float]]]:
    """The trace's unbroken stretches of finite points."""
    runs: list[list[tuple[float, float]]] = [[]]
    for t, v in zip(trace.t, trace.v):
        if math.isfinite(t) and math.isfinite(v):
            runs[-1].append((t, v))
        elif runs[-1]:
            runs.append([])
    return [run for run in runs if run]


def _tick(value: float, span: float) -> str:
    """A value-axis label with as many decimals as the axis's span calls for."""
    decimals = min(3, max(0, 2 - math.floor(math.log10(span)))) if span > 0 else 2
    return f"{value:.{decimals}f}"


def draw_chart(title: str, traces: Sequence[Trace], width: int, height: int) -> Canvas:
    """A line chart on a ``width`` × ``height`` grid: ``title`` (its unit in it) and a legend on
    the first row, the value axis with its range on the left, the time axis with its range (s)
    on the last row, and each trace in braille dots between (the last drawn wins a shared cell)."""
    canvas = Canvas(width, height)
    canvas.text_at(0, 0, title, "bold")
    col = len(title) + 2
    for trace in traces:
        canvas.text_at(col, 0, "━", trace.style)
        canvas.text_at(col + 1, 0, f" {trace.label}")
        col += len(trace.label) + 3
    runs = [(trace.style, run) for trace in traces for run in _runs(trace)]
    rows = canvas.height - 2
    if rows < 1 or not runs:
        canvas.text_at(2, min(1, canvas.height - 1), "no data", STYLES["axis"])
        return canvas
    ts = [t for _, run in runs for t, _ in run]
    vs = [v for _, run in runs for _, v in run]
    t0, t1, v0, v1 = min(ts), max(ts), min(vs), max(vs)
    if v1 - v0 < 1e-9:
        pad = max(abs(v0) * 0.05, 1e-3)
        v0, v1 = v0 - pad, v1 + pad
    # the value axis: the range at the top and bottom rows (and the middle row's value)
    labelled = {0: v1, rows - 1: v0}
    if rows >= 5:
        labelled[rows // 2] = v1 - (4 * (rows // 2) + 1.5) / (4 * rows - 1) * (v1 - v0)
    labels = {row: _tick(v, v1 - v0) for row, v in labelled.items()}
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
    # the lines: straight between points, in dots of a (2 plot_cols) × (4 rows) grid
    dot_cols, dot_rows, t_span = 2 * plot_cols, 4 * rows, max(t1 - t0, 1e-9)
    bits = [[0] * plot_cols for _ in range(rows)]
    for style, run in runs:
        dots = [((t - t0) / t_span * (dot_cols - 1), (v1 - v) / (v1 - v0) * (dot_rows - 1)) for t, v in run]
        for a, b in zip(dots, dots[1:] or dots):
            steps = max(1, math.ceil(max(abs(b[0] - a[0]), abs(b[1] - a[1]))))
            for n in range(steps + 1):
                x = round(a[0] + n / steps * (b[0] - a[0]))
                y = round(a[1] + n / steps * (b[1] - a[1]))
                row, col = y // 4, x // 2
                bits[row][col] |= BRAILLE_BITS[y % 4][x % 2]
                canvas.put(gutter + col, 1 + row, chr(0x2800 + bits[row][col]), style)
    return canvas
