"""Figures and a summary of a mission run, like the thesis's (PNG files and summary.md).

Works on any run that has ``mission``, ``times`` (T,), ``positions`` (T, N, 2 or 3)
and ``events``; vehicle runs add ``wheel_speeds`` (T, N, 2), ``attitudes`` (T, N, 3),
``attitude_refs`` (T, N, 2) and ``duties`` (T, N, 4), NaN where an agent has none.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from mission.linear_agents import Qbot  # noqa: E402
from mission.vocabulary import Kind  # noqa: E402

DPI = 110


def _labels(run) -> list[str]:
    return [f"{a.kind} {a.id}" for a in run.mission.agents]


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
    ax.legend(loc="best", fontsize=8, title="● start, ○ robot at the end, × quadrotor", title_fontsize=7)
    ax.autoscale_view()
    return _save(fig, path)


def time_responses(run, path: Path) -> Path:
    """x(t) and y(t) of every agent (Figs. 3.4, 4.6, 5.4, 6.7)."""
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    for n, label in enumerate(_labels(run)):
        for axis, ax in enumerate(axes):
            ax.plot(run.times, run.positions[:, n, axis], label=label, lw=1.2, color=f"C{n}")
    for ax, name in zip(axes, "xy"):
        ax.set_ylabel(f"{name} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, ncol=len(run.mission.agents))
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(f"{run.mission.name}: positions")
    return _save(fig, path)


def broadcasts(run, path: Path) -> Path:
    """Broadcast x values (Fig. 4.8) and the instants each agent's x trigger fired (Fig. 4.9)."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    sent = [e for e in run.events if e["kind"] == "broadcast" and e["x"]]
    checks = [e for e in run.events if e["kind"] == "check"]
    for n, agent in enumerate(run.mission.agents):
        mine = [e for e in sent if e["agent"] == agent.id]
        t = [e["t_s"] for e in mine]
        color = f"C{n}"
        top.step(t, [e["value_x"] for e in mine], where="post", lw=1.0, color=color)
        top.plot(t, [e["value_x"] for e in mine], "*", ms=4, color=color, label=f"{agent.kind} {agent.id}")
        fired = [e["t_s"] for e in checks if e["agent"] == agent.id and e["x"]]
        quiet = [e["t_s"] for e in checks if e["agent"] == agent.id and not e["x"]]
        bottom.plot(fired, np.full(len(fired), n + 1), "|", ms=9, color=color)
        bottom.plot(quiet, np.full(len(quiet), n + 1), ".", color="0.7", ms=3)
    top.set_ylabel("broadcast x̂ (m)")
    top.legend(fontsize=8, ncol=len(run.mission.agents))
    top.grid(alpha=0.3)
    bottom.set_yticks(range(1, len(run.mission.agents) + 1), [str(a.id) for a in run.mission.agents])
    bottom.set_ylabel("agent (| fired, · quiet)")
    bottom.set_xlabel("t (s)")
    bottom.grid(alpha=0.3)
    top.set_title(f"{run.mission.name}: broadcasts and x-trigger checks")
    return _save(fig, path)


def _per_agent(run, name: str, path: Path, columns: list[str], unit: str, title: str, refs=None) -> Path | None:
    data = getattr(run, name, None)
    if data is None or np.isnan(data).all():
        return None
    agents = [n for n in range(data.shape[1]) if not np.isnan(data[:, n]).all()]
    fig, axes = plt.subplots(len(columns), 1, figsize=(7.5, 1.9 * len(columns) + 1), sharex=True, squeeze=False)
    for c, (ax, column) in enumerate(zip(axes[:, 0], columns)):
        for n in agents:
            agent = run.mission.agents[n]
            ax.plot(run.times, data[:, n, c], lw=1.0, label=f"{agent.kind} {agent.id}", color=f"C{n}")
            if refs is not None and c < refs.shape[2]:
                ax.plot(run.times, refs[:, n, c], "--", lw=0.8, color=f"C{n}")
        ax.set_ylabel(f"{column} ({unit})")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, ncol=max(1, len(agents)))
    axes[0, 0].set_title(f"{run.mission.name}: {title}")
    axes[-1, 0].set_xlabel("t (s)")
    return _save(fig, path)


def write_report(run, out: Path, summary: dict[str, Any], conditions: list) -> list[Path]:
    """Write every figure that applies to ``run`` and ``summary.md`` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    written = [trajectories(run, out / "trajectories.png"), time_responses(run, out / "positions.png")]
    if any(e["kind"] == "check" for e in run.events):
        written.append(broadcasts(run, out / "broadcasts.png"))
    for figure in (
        _per_agent(run, "wheel_speeds", out / "wheels.png", ["v_l", "v_r"], "m/s", "wheel speeds"),
        _per_agent(
            run,
            "attitudes",
            out / "attitude.png",
            ["roll φ", "pitch θ", "yaw ψ"],
            "rad",
            "attitude (dashed: references)",
            refs=getattr(run, "attitude_refs", None),
        ),
        _per_agent(run, "duties", out / "pwm.png", ["motor 1", "motor 2", "motor 3", "motor 4"], "%", "PWM duty"),
    ):
        if figure is not None:
            written.append(figure)
    lines = [f"# {run.mission.name}", "", f"Protocol `{run.mission.protocol}`.", "", "## Conditions", ""]
    lines += [f"- {c.line()}" for c in conditions]
    lines += ["", "## Summary", "", "```json", json.dumps(summary, indent=2, ensure_ascii=False), "```", ""]
    lines += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in written]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    return written


def flight_test_figure(series: dict, path: Path, title: str) -> Path:
    """x, y against the setpoint, θ, φ against their references and the four duties (Figs. 6.3–6.6)."""
    t = series["t"]
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 8.5), sharex=True)
    pos, euler, ref, duty = series["pos"][:, 0], series["euler"][:, 0], series["attitude_ref"][:, 0], series["duty"][:, 0]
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
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=4)
    axes[0].set_title(f"flight test: {title}")
    return _save(fig, path)
