"""sweep.png: where a sweep's runs converged, how fast, and how much they broadcast, with the theorem's bound.

- a 2-D grid (or more: the first two dimensions, the others pooled): three heat maps,
  share converged, median time to consensus of the runs that converged, and mean
  broadcast ratio to periodic sampling, with the theorem's line where it has a closed
  form (:mod:`concord.sweep.bounds`, e.g. (4.11) 2h + 3σ/2 = 1/λ_N in the σ×h plane)
  or else the outline of the grid cells where the checker's conditions hold;
- a 1-D grid: the same three as curves over the axis, the bound a vertical line (or the
  values where the conditions hold shaded);
- no grid (only draws or seeds): the draws coloured by convergence, and the times.

Matplotlib is imported with this module (it is slow to import): import it only to draw.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from concord.sweep.bounds import bound_at, has_closed_form, line_name  # noqa: E402
from concord.sweep.compute import Outcome
from concord.sweep.results import ran  # noqa: E402
from mission.files.sweepfile import Axis, Run, Sweep  # noqa: E402

if TYPE_CHECKING:
    from mission.command_line import Record
    from mission.protocols.base import Protocol

DPI = 110
BOUND_STYLE = {"color": "black", "lw": 2.0, "ls": "--"}


class _LineStyle(TypedDict):
    """A :class:`matplotlib.collections.LineCollection`'s style keywords."""

    colors: str
    linewidths: float
    linestyles: str
    capstyle: str


OUTLINE_STYLE: _LineStyle = {"colors": "black", "linewidths": 1.6, "linestyles": "--", "capstyle": "round"}
_LABELS = {
    "duration_s": "mission duration (s)",
    "tolerance_m": "consensus tolerance (m)",
    "network.loss_probability": "probability a delivery is lost",
    "seed": "mission seed",
}
_UNITS = (("_mps", "m/s"), ("_deg", "°"), ("_s", "s"), ("_m", "m"))


def axis_label(path: str, protocol: Protocol) -> str:
    """A dotted path as an axis label, with its symbol and unit where known: a parameter of
    the mission's ``protocol`` as it describes it (:meth:`~mission.protocols.parts.Parameter.label`)."""
    table, _, name = path.partition(".")
    parameters = protocol.parameters() if table == protocol.table else {}
    if name in parameters:
        return parameters[name].label()
    if path in _LABELS:
        return _LABELS[path]
    parts = path.split(".")
    if len(parts) == 3 and parts[0] == "agents" and parts[2] in ("x", "y"):
        return f"{parts[2]} of agent {parts[1]} (m)"
    unit = next((u for suffix, u in _UNITS if path.endswith(suffix)), None)
    return f"{path} ({unit})" if unit else path


def _cells(runs: Sequence[Run], outcomes: dict[int, Outcome], paths: Sequence[str],
           values: Sequence[Sequence[object]]) -> dict[str, np.ndarray]:
    """Per grid cell of ``paths`` (its shape is the values'): the share converged, the median
    time of the runs that converged, the mean broadcast ratio, and whether the conditions
    hold at every run there; NaN where no run ran."""
    shape = tuple(len(v) for v in values)
    pooled: dict[tuple[int, ...], list[Outcome]] = {}
    position = [{v: n for n, v in enumerate(vs)} for vs in values]
    for run in runs:
        outcome = outcomes.get(run.index)
        if ran(outcome):
            cell = tuple(position[d][run.values[p]] for d, p in enumerate(paths))
            pooled.setdefault(cell, []).append(outcome)
    out = {name: np.full(shape, np.nan) for name in ("converged", "time", "ratio", "holds")}
    for cell, group in pooled.items():
        times = [t for o in group if o["reached"] and (t := o["time_to_consensus_s"]) is not None]
        out["converged"][cell] = np.mean([o["reached"] for o in group])
        out["time"][cell] = np.median(times) if times else np.nan
        out["ratio"][cell] = np.mean([o["broadcast_ratio"] for o in group])
        out["holds"][cell] = all(o["conditions_hold"] for o in group)
    return out


def _positions(axis: Axis) -> tuple[np.ndarray, np.ndarray, list[str] | None]:
    """Cell centres and edges of an axis; tick labels when its values are not numbers."""
    values = axis.values
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        centres = np.arange(len(values), dtype=float)
        return centres, np.arange(len(values) + 1) - 0.5, [str(v) for v in values]
    centres = np.array(values, dtype=float)
    scaled = np.log(centres) if axis.log else centres
    if len(scaled) == 1:
        edges = scaled[0] + np.array([-0.5, 0.5])
    else:
        mid = (scaled[1:] + scaled[:-1]) / 2
        edges = np.concatenate([[2 * scaled[0] - mid[0]], mid, [2 * scaled[-1] - mid[-1]]])
    return centres, np.exp(edges) if axis.log else edges, None


def _example_values(runs: Sequence[Run]) -> Record:
    """The values of the first valid run: what the theorem's line holds fixed."""
    return next((r.values for r in runs if r.mission is not None), {})


def _bound_curve(sweep: Sweep, runs: Sequence[Run], bound_path: str, other: Axis, across: np.ndarray):
    """The closed-form bound of ``bound_path`` at each value ``across`` of the axis ``other``."""
    base = _example_values(runs)
    bounds = [bound_at(sweep, base | {other.path: float(v)}, bound_path) for v in across]
    return np.array([np.nan if b is None else b for b in bounds], dtype=float)


def _outline(inside: np.ndarray, xe: np.ndarray, ye: np.ndarray) -> list:
    """The edges between the cells ``inside`` (shape (x, y)) and the rest, as line segments."""
    nx, ny = inside.shape
    padded = np.zeros((nx + 2, ny + 2), dtype=bool)
    padded[1:-1, 1:-1] = inside
    segments = []
    for i in range(nx + 1):  # the vertical edge at xe[i], between cells i - 1 and i
        for j in range(ny):
            if padded[i, j + 1] != padded[i + 1, j + 1]:
                segments.append([(xe[i], ye[j]), (xe[i], ye[j + 1])])
    for j in range(ny + 1):  # the horizontal edge at ye[j]
        for i in range(nx):
            if padded[i + 1, j] != padded[i + 1, j + 1]:
                segments.append([(xe[i], ye[j]), (xe[i + 1], ye[j])])
    return segments


def _fine(edges: np.ndarray, log: bool) -> np.ndarray:
    return np.geomspace(edges[0], edges[-1], 200) if log else np.linspace(edges[0], edges[-1], 200)


#: The three panels: name in :func:`_cells`, colour bar or y label, colour map, limits.
PANELS = (
    ("converged", "converged (share of runs)", "RdYlGn", (0.0, 1.0)),
    ("time", "time to consensus (s)", "viridis", None),
    ("ratio", "broadcasts / periodic sampling", "cividis", (0.0, 1.0)),
)
_TITLES = {"converged": "converged", "time": "time to consensus, median of the runs that converged",
           "ratio": "broadcasts / periodic sampling"}


def _heat_maps(sweep: Sweep, runs: Sequence[Run], outcomes: dict[int, Outcome], title: str):
    x_axis, y_axis = sweep.dimensions[:2]
    cells = _cells(runs, outcomes, [x_axis.path, y_axis.path], [x_axis.values, y_axis.values])
    (xc, xe, xt), (yc, ye, yt) = _positions(x_axis), _positions(y_axis)
    exact = len(sweep.dimensions) == 2 and xt is None and yt is None
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2))
    for ax, (name, label, cmap, limits) in zip(axes, PANELS):
        grid = np.ma.masked_invalid(cells[name].T)
        vmin, vmax = limits if limits else (None, None)
        mesh = ax.pcolormesh(xe, ye, grid, cmap=cmap, vmin=vmin, vmax=vmax, shading="flat")
        fig.colorbar(mesh, ax=ax, label=label, shrink=0.9)
        if x_axis.log:
            ax.set_xscale("log")
        if y_axis.log:
            ax.set_yscale("log")
        for ticks, set_ticks, centres in ((xt, ax.set_xticks, xc), (yt, ax.set_yticks, yc)):
            if ticks is not None:
                set_ticks(centres, ticks)
        ax.set_xlim(xe[0], xe[-1])
        ax.set_ylim(ye[0], ye[-1])
        ax.set_xlabel(axis_label(x_axis.path, sweep.base.protocol))
        ax.set_ylabel(axis_label(y_axis.path, sweep.base.protocol))
        ax.set_title(_TITLES[name], fontsize=10)
        if exact and has_closed_form(sweep, x_axis.path):
            across = _fine(ye, y_axis.log)
            ax.plot(_bound_curve(sweep, runs, x_axis.path, y_axis, across), across,
                    label=f"{line_name(sweep, x_axis.path)}, guaranteed left of it", **BOUND_STYLE)
        elif exact and has_closed_form(sweep, y_axis.path):
            across = _fine(xe, x_axis.log)
            ax.plot(across, _bound_curve(sweep, runs, y_axis.path, x_axis, across),
                    label=f"{line_name(sweep, y_axis.path)}, guaranteed below it", **BOUND_STYLE)
        elif np.nanmax(cells["holds"], initial=0) > 0:
            ax.add_collection(LineCollection(_outline(cells["holds"] == 1, xe, ye), **OUTLINE_STYLE))
            ax.plot([], [], color="black", lw=1.6, ls="--", label="the conditions hold inside (checker, per cell)")
        else:
            ax.plot([], [], " ", label="the conditions hold at no grid point")
    axes[0].legend(loc="upper right", fontsize=8, framealpha=0.9)
    fig.suptitle(title)
    return fig


def _lines(sweep: Sweep, runs: Sequence[Run], outcomes: dict[int, Outcome], title: str):
    axis = sweep.dimensions[0]
    cells = _cells(runs, outcomes, [axis.path], [axis.values])
    centres, edges, ticks = _positions(axis)
    fig, axes = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
    bound = bound_at(sweep, _example_values(runs), axis.path) if has_closed_form(sweep, axis.path) else None
    times = [(r.values[axis.path], outcomes[r.index]["time_to_consensus_s"]) for r in runs
             if ran(outcomes.get(r.index)) and outcomes[r.index]["reached"]]
    for ax, (name, label, _, limits) in zip(axes, PANELS):
        if name == "time" and times:
            position = dict(zip(axis.values, centres))
            ax.plot([position[v] for v, _ in times], [t for _, t in times], ".", color="0.6", ms=4,
                    label="a converged run")
        ax.plot(centres, cells[name], "o-", color="C0", ms=4, label="median" if name == "time" else None)
        ax.set_ylabel(label.replace(" (", "\n(").replace(" / ", " /\n"))
        if limits:
            ax.set_ylim(limits[0] - 0.05, limits[1] + 0.05)
        ax.grid(alpha=0.3)
        first = name == "converged"
        if bound is not None:
            ax.axvline(bound, label=f"{line_name(sweep, axis.path)} = {bound:.4g}, guaranteed left of it"
                       if first else None, **BOUND_STYLE)
        else:
            holding = [n for n, holds in enumerate(cells["holds"]) if holds == 1]
            for n in holding:
                ax.axvspan(edges[n], edges[n + 1], color="C2", alpha=0.15, lw=0,
                           label="the conditions hold (checker)" if first and n == holding[0] else None)
        if ax.get_legend_handles_labels()[1]:
            ax.legend(loc="best", fontsize=8)
    if axis.log:
        axes[-1].set_xscale("log")
    if ticks is not None:
        axes[-1].set_xticks(centres, ticks)
    axes[-1].set_xlim(edges[0], edges[-1])
    axes[-1].set_xlabel(axis_label(axis.path, sweep.base.protocol))
    if bound is not None and bound > 0:
        top = axes[0].secondary_xaxis("top", functions=(lambda x: x / bound, lambda x: x * bound))
        top.set_xlabel("× the theorem's bound")
    fig.suptitle(title)
    return fig


def _draws(sweep: Sweep, runs: Sequence[Run], outcomes: dict[int, Outcome], title: str):
    done = [r for r in runs if ran(outcomes.get(r.index))]
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 5))
    paths = [d.path for d in sweep.draws][:2]
    for reached, color, label in ((True, "C2", "converged"), (False, "C3", "did not converge")):
        mine = [r for r in done if outcomes[r.index]["reached"] == reached]
        if not mine:
            continue
        xs = [r.values[paths[0]] for r in mine] if paths else [r.index for r in mine]
        ys = [r.values[paths[1]] for r in mine] if len(paths) > 1 else [
            outcomes[r.index]["max_pairwise_distance_m"] for r in mine]
        left.plot(xs, ys, "o", color=color, ms=4, label=label)
    left.set_xlabel(axis_label(paths[0], sweep.base.protocol) if paths else "run")
    left.set_ylabel(axis_label(paths[1], sweep.base.protocol) if len(paths) > 1 else "spread at the end (m)")
    if len(paths) < 2:
        left.set_yscale("log")
    left.legend(loc="best", fontsize=8)
    left.set_title("runs by their drawn values" if paths else "runs by seed")
    times = [outcomes[r.index]["time_to_consensus_s"] for r in done if outcomes[r.index]["reached"]]
    right.hist(times, bins=20, color="C0")
    right.set_xlabel("time to consensus (s)")
    right.set_ylabel("converged runs")
    right.set_title("time to consensus")
    fig.suptitle(title)
    return fig


def sweep_figure(sweep: Sweep, runs: Sequence[Run], outcomes: dict[int, Outcome], path: Path) -> Path:
    """Draw the sweep's figure into ``path`` (PNG)."""
    done = sum(ran(outcomes.get(r.index)) for r in runs)
    dims = sweep.dimensions
    title = f"{sweep.base.name}: {done} runs on the {sweep.model} model"
    if len(dims) > 2:
        title += f" (pooled over {', '.join(a.path for a in dims[2:])})"
    per_point = [f"{n} {what}" for n, what in ((sweep.count, "draws"), (sweep.repeat, "seeds")) if n > 1]
    if per_point:
        title += f"; {' × '.join(per_point)} per grid point"
    draw = _heat_maps if len(dims) >= 2 else _lines if dims else _draws
    fig = draw(sweep, runs, outcomes, title)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
