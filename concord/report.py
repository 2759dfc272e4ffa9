"""Figures and a summary of a mission run, like the thesis's (PNG files and summary.md).

Works on any run that has ``mission``, ``times`` (T,), ``positions`` (T, N, 2 or 3)
and ``events``; vehicle runs add ``velocities`` (T, N, 2), ``wheel_speeds`` (T, N, 2),
``attitudes`` (T, N, 3), ``attitude_refs`` (T, N, 2) and ``duties`` (T, N, 4), NaN where
an agent has none. Every legend lists only what its figure draws, and names each agent of
a fleet of at most :data:`LEGEND_AGENTS` (beyond that, colours alone tell them apart).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from mission import protocols  # noqa: E402
from mission.maths.agreement import verdict_lines  # noqa: E402
from mission.maths.linear_agents import Qbot  # noqa: E402
from mission.vocabulary import Kind  # noqa: E402
from mission.wire.actuators import DUTY_MAX_PCT, DUTY_MIN_PCT  # noqa: E402

if TYPE_CHECKING:
    from mission.files.summary import RunSummary
    from mission.maths.conditions import Condition
    from mission.maths.ideal import IdealRun

DPI = 110
LEGEND_AGENTS = 12  #: a legend names each agent up to this many (beyond, colours alone tell them apart)
WHEEL_PANELS = 8  #: the wheel-speed figure draws this many robots at most (the first ones)


def _labels(run) -> list[str]:
    return [f"{a.kind} {a.id}" for a in run.mission.agents]


def _legend(ax, run, **options) -> None:
    """``ax``'s legend, unless there are too many agents to name (:data:`LEGEND_AGENTS`)."""
    if len(run.mission.agents) <= LEGEND_AGENTS:
        ax.legend(**options)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def trajectories(run, path: Path) -> Path:
    """xy trajectories with start marks and the final positions drawn to scale (Figs. 3.5, 4.7, 5.5, 6.8)."""
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    radius = Qbot().diameter_m / 2
    for n, (agent, label) in enumerate(zip(run.mission.agents, _labels(run))):
        xy = run.positions[:, n, :2]
        color = f"C{n}"
        ax.plot(xy[:, 0], xy[:, 1], lw=1.4, label=label, color=color)
        ax.plot(*xy[0], "o", color=color, ms=5)
        if agent.kind == Kind.ROVER:
            ax.add_patch(Circle(tuple(xy[-1]), radius, fill=False, color=color, lw=1.2))
        else:
            ax.plot(*xy[-1], "x", color=color, ms=12, mew=2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{run.mission.name}: trajectories")
    ax.grid(alpha=0.3)
    kinds = {a.kind for a in run.mission.agents}
    marks = ["● start"] + (["○ robot at the end"] if Kind.ROVER in kinds else []) + (
        ["× quadrotor at the end"] if Kind.QUAD in kinds else [])
    many = len(run.mission.agents) > LEGEND_AGENTS  # then the marks alone
    ax.legend(handles=[] if many else None, loc="best", fontsize=8, title=", ".join(marks), title_fontsize=7)
    ax.autoscale_view()
    return _save(fig, path)


def _xy_panels(run, data: np.ndarray, path: Path, ylabel: str, title: str) -> Path:
    """Every agent's x and y components of ``data`` (T, N, ≥ 2) against time, one panel each."""
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    for n, label in enumerate(_labels(run)):
        for axis, ax in enumerate(axes):
            ax.plot(run.times, data[:, n, axis], label=label, lw=1.2, color=f"C{n}")
    for ax, name in zip(axes, "xy"):
        ax.set_ylabel(ylabel.format(name))
        ax.grid(alpha=0.3)
    _legend(axes[0], run, fontsize=8, ncol=len(run.mission.agents))
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(f"{run.mission.name}: {title}")
    return _save(fig, path)


def time_responses(run, path: Path) -> Path:
    """x(t) and y(t) of every agent (Figs. 3.4, 4.6, 5.4, 6.7)."""
    return _xy_panels(run, run.positions, path, "{} (m)", "positions")


def velocities(run, path: Path) -> Path | None:
    """v_x(t) and v_y(t) of every agent (Figs. 3.8, 5.4): the vehicles' measured velocities,
    or for ideal agents whose protocol exchanges velocities the positions' finite differences
    (v is part of their state)."""
    data = getattr(run, "velocities", None)
    source = "measured"
    if data is None:
        if "vx" not in getattr(run.mission.protocol, "exchanged", ()) or len(run.times) < 2:
            return None
        data, source = np.gradient(run.positions[:, :, :2], run.times, axis=0), "from the positions"
    return _xy_panels(run, data, path, "v_{} (m/s)", f"velocities ({source})")


def _agents_with(run, data, kind: Kind | None = None) -> list[int]:
    """The agents (indices) with data in ``data`` (T, N, ...), of ``kind`` if given."""
    if data is None:
        return []
    return [n for n, a in enumerate(run.mission.agents)
            if not np.isnan(data[:, n]).all() and (kind is None or a.kind == kind)]


def wheels(run, path: Path) -> Path | None:
    """Each robot's wheel speeds v_l, v_r in a panel of its own (Fig. 4.5 draws robot 1's)."""
    data = getattr(run, "wheel_speeds", None)
    robots = _agents_with(run, data, Kind.ROVER)
    if not robots:
        return None
    shown = robots[:WHEEL_PANELS]
    assert data is not None  # the robots have data in it
    fig, axes = plt.subplots(len(shown), 1, figsize=(7.5, 1.7 * len(shown) + 1), sharex=True, squeeze=False)
    for ax, n in zip(axes[:, 0], shown):
        agent = run.mission.agents[n]
        ax.plot(run.times, data[:, n, 0], lw=1.0, color="C0", label="v_l")
        ax.plot(run.times, data[:, n, 1], lw=1.0, color="C3", ls="--", label="v_r")
        ax.set_ylabel(f"robot {agent.id} (m/s)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, ncol=2, loc="upper right")
    of = f" (the first {len(shown)} robots of {len(robots)})" if len(shown) < len(robots) else ""
    axes[0, 0].set_title(f"{run.mission.name}: wheel speeds{of}")
    axes[-1, 0].set_xlabel("t (s)")
    return _save(fig, path)


def attitude(run, path: Path) -> Path | None:
    """The quadrotors' roll and pitch with their references drawn over them (Figs. 6.4, 6.5),
    and every agent's yaw (a robot's heading θ)."""
    data, refs = getattr(run, "attitudes", None), getattr(run, "attitude_refs", None)
    headings = getattr(run, "headings", None)
    if headings is None and data is not None:
        headings = data[:, :, 2]
    quads, everyone = _agents_with(run, data, Kind.QUAD), _agents_with(run, headings)
    if not everyone:
        return None
    assert headings is not None  # everyone has a heading in it
    robots = any(run.mission.agents[n].kind == Kind.ROVER for n in everyone)
    panels = (["roll φ", "pitch θ"] if quads else []) + (["yaw ψ, heading θ"] if robots else ["yaw ψ"])
    fig, axes = plt.subplots(len(panels), 1, figsize=(7.5, 1.9 * len(panels) + 1), sharex=True, squeeze=False)
    axes = axes[:, 0]
    for c, ax in enumerate(axes[:-1]):  # roll and pitch: there are quadrotors
        assert data is not None  # the quadrotors have their attitudes in it
        for n in quads:
            agent = run.mission.agents[n]
            ax.plot(run.times, data[:, n, c], lw=1.0, label=f"{agent.kind} {agent.id}", color=f"C{n}")
            if refs is not None and not np.isnan(refs[:, n, c]).all():
                ax.plot(run.times, refs[:, n, c], ls="--", lw=1.3, color="k", zorder=3,
                        label=f"reference, {agent.kind} {agent.id}")
    for n in everyone:
        agent = run.mission.agents[n]
        axes[-1].plot(run.times, headings[:, n], lw=1.0, label=f"{agent.kind} {agent.id}", color=f"C{n}")
    for ax, column in zip(axes, panels):
        ax.set_ylabel(f"{column} (rad)")
        ax.grid(alpha=0.3)
        _legend(ax, run, fontsize=7, ncol=4, loc="upper right")
    axes[0].set_title(f"{run.mission.name}: attitude")
    axes[-1].set_xlabel("t (s)")
    return _save(fig, path)


def pwm(run, path: Path) -> Path | None:
    """Each quadrotor motor's PWM duty, the samples at the 5 % or 10 % limits marked as
    saturated: the series the summary's ``pwm_duty_range`` is taken from."""
    data = getattr(run, "duties", None)
    quads = _agents_with(run, data, Kind.QUAD)
    if not quads:
        return None
    assert data is not None  # the quadrotors have data in it
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 8.6), sharex=True)
    saturated = 0
    for motor, ax in enumerate(axes):
        for n in quads:
            agent = run.mission.agents[n]
            duty = data[:, n, motor]
            ax.plot(run.times, duty, lw=1.0, label=f"{agent.kind} {agent.id}", color=f"C{n}")
            at_limit = (duty >= DUTY_MAX_PCT - 1e-6) | (duty <= DUTY_MIN_PCT + 1e-6)
            saturated += int(at_limit.sum())
            if at_limit.any():
                ax.plot(run.times[at_limit], duty[at_limit], "v", ms=4, color="red", label="saturated")
        low, high = ax.get_ylim()
        for limit in (DUTY_MIN_PCT, DUTY_MAX_PCT):
            if low - 0.3 <= limit <= high + 0.3:
                ax.axhline(limit, color="red", lw=0.8, ls=":", label=f"limit {limit:g} %")
        ax.set_ylabel(f"motor {motor + 1} (%)")
        ax.grid(alpha=0.3)
        _legend(ax, run, fontsize=7, ncol=4, loc="upper right")
    verdict = (f"{saturated} samples saturated" if saturated
               else f"never saturated ({DUTY_MIN_PCT:g}–{DUTY_MAX_PCT:g} %)")
    axes[0].set_title(f"{run.mission.name}: PWM duty, {verdict}")
    axes[-1].set_xlabel("t (s)")
    return _save(fig, path)


def write_report(run: IdealRun, out: Path, summary: RunSummary, conditions: list[Condition]) -> list[Path]:
    """Write every figure that applies to ``run`` and ``summary.md`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    written = [trajectories(run, out / "trajectories.png"), time_responses(run, out / "positions.png")]
    try:
        sections = run.mission.protocol.report(run, summary, lambda fig, name: _save(fig, out / name))
    except Exception as error:  # a plug-in's own sections that fail do not cost the run its report
        line = protocols.fault(error)
        if line is None:
            raise
        sections = [(f"{run.mission.protocol.name}'s own sections", [line], [])]
    written += [p for _, _, figures in sections for p in figures]
    for figure in (velocities(run, out / "velocities.png"), wheels(run, out / "wheels.png"),
                   attitude(run, out / "attitude.png"), pwm(run, out / "pwm.png")):
        if figure is not None:
            written.append(figure)
    lines = [f"# {run.mission.name}", "", f"Protocol `{run.mission.protocol.name}`.", ""]
    if run.mission.description:
        lines += [run.mission.description, ""]
    shaped = run.mission.protocol.shape(run.mission) is not None
    lines += ["## Verdict", ""] + [f"- {line}" for line in verdict_lines(summary, shaped)] + [""]
    for title, section, _ in sections:
        lines += [f"## {title}", ""] + [f"- {line}" for line in section] + [""]
    lines += ["## Conditions", ""]
    lines += [f"- {c.line()}" for c in conditions]
    lines += ["", "## Summary", "", "```json", json.dumps(summary, indent=2, ensure_ascii=False), "```", ""]
    lines += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in written]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    return written


def flight_test_figure(series: dict, path: Path, title: str, lost_control_s: float | None = None) -> Path:
    """x, y against the setpoint, θ, φ against their references and the four duties (Figs.
    6.3–6.6), with a line where control was lost if it was."""
    t = series["t"]
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 8.5), sharex=True)
    pos, euler, ref, duty = (series[name][:, 0] for name in ("pos", "euler", "attitude_ref", "duty"))
    for axis, name in enumerate("xyz"):
        axes[0].plot(t, pos[:, axis], label=name, color=f"C{axis}")
    axes[0].set_ylabel("position (m)")
    axes[1].plot(t, euler[:, 1], label="θ", color="C0")
    axes[1].plot(t, ref[:, 0], "--", label="θ_d", color="C0")
    axes[1].plot(t, euler[:, 0], label="φ", color="C1")
    axes[1].plot(t, ref[:, 1], "--", label="φ_d", color="C1")
    axes[1].set_ylabel("attitude (rad)")
    for axis, name in enumerate(("σ_x", "σ_y")):
        axes[2].plot(t, series["sigma"][:, 0, axis], lw=0.8, label=name)
    axes[2].set_ylabel("σ (ISMC)")
    for motor in range(4):
        axes[3].plot(t, 100 * duty[:, motor], lw=0.8, label=f"motor {motor + 1}")
    axes[3].set_ylabel("PWM duty (%)")
    axes[3].set_xlabel("t (s)")
    for ax in axes:
        if lost_control_s is not None:
            ax.axvline(lost_control_s, color="k", lw=0.8, ls=":", label="lost control" if ax is axes[0] else None)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=4)
    axes[0].set_title(f"flight test: {title}")
    return _save(fig, path)
