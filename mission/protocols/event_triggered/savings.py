"""What Chapter 4's trigger saves: broadcasts against periodic sampling, when it saves,
from which σ it saves at all, and the figure of broadcasts and checks (Figs. 4.8, 4.9)."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, cast

import numpy as np

from mission.maths.ideal import broadcast_counts, simulate_ideal
from mission.protocols.event_triggered.conditions import rendezvous_turning_points

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mission.command_line import Record
    from mission.files.missionfile import Mission
    from mission.files.summary import RunSummary
    from mission.maths.ideal import IdealRun
    from mission.protocols.event_triggered import EventTriggered


#: A broadcast ratio at or below this is a saving: 5 % fewer broadcasts than periodic sampling
SAVING_RATIO = 0.95
#: σ, as multiples of (4.11)'s largest, at which :func:`savings_onset` runs the ideal agents
ONSET_FACTORS = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)


def savings_in_time(events: list[Record], split_s: float | None) -> Record:
    """When a run's trigger saved broadcasts: the first check of any agent that fired on
    neither axis, and the checks and the checks that broadcast before and after ``split_s``
    (when the vehicles met; None: the run never did, everything is before)."""
    checks = [e for e in events if e.get("kind") == "check"]
    quiet = [e["t_s"] for e in checks if not (e.get("x") or e.get("y"))]
    out: Record = {"first_saving_s": min(quiet) if quiet else None}
    for name, part in (("before", [e for e in checks if split_s is None or e["t_s"] < split_s]),
                       ("after", [e for e in checks if split_s is not None and e["t_s"] >= split_s])):
        out[f"checks_{name}"] = len(part)
        out[f"broadcasts_{name}"] = sum(bool(e.get("x") or e.get("y")) for e in part)
    return out


def savings_onset(mission: Mission, factors: tuple[float, ...] = ONSET_FACTORS) -> Record:
    """Where the event-triggered protocol (Ch. 4) begins to save broadcasts on ideal agents:
    ``mission`` rerun with σ at each of ``factors`` times (4.11)'s largest σ (2h + 3σ/2 =
    1/λ_N), everything else its own. ``onset_sigma`` is the least σ whose broadcast ratio
    is at most :data:`SAVING_RATIO` (None: none of them), ``bound_sigma`` (4.11)'s σ (None
    where (4.11) admits none, or says nothing: then the factors are of the mission's σ)."""
    e = cast("EventTriggered", mission.protocol)  # an event-triggered mission's
    turns = rendezvous_turning_points(mission)
    bound = turns[0] if turns is not None and turns[0] > 0 else None
    scale = bound if bound is not None else e.sigma
    table = []
    for f in factors:
        sigma = f * scale
        run = simulate_ideal(replace(mission, protocol=replace(e, sigma=sigma))).summary()
        table.append({"sigma": sigma, "ratio": run["broadcast_ratio"], "reached": run["reached"]})
    saving = [row for row in table if row["ratio"] <= SAVING_RATIO]
    onset = saving[0] if saving else None
    return {"bound_sigma": bound, "onset_sigma": onset["sigma"] if onset else None,
            "onset_ratio": onset["ratio"] if onset else None, "table": table}


def broadcasts_figure(run: IdealRun) -> Figure:
    """Broadcast x values (Fig. 4.8) and the instants each agent's x trigger fired (Fig. 4.9)."""
    import matplotlib.pyplot as plt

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
    return fig


def savings_lines(run: IdealRun, summary: RunSummary) -> list[str]:
    """What the trigger (4.5) saved against periodic sampling in this run, when, and from
    which σ it saves at all on ideal agents (:func:`mission.maths.ideal.savings_onset`)."""
    sent, periodic = broadcast_counts(summary)
    met = summary["time_to_consensus_s"] if summary["physical_rendezvous"] else None
    when = savings_in_time(run.events, met)
    first = when["first_saving_s"]
    out = [f"broadcast ratio to periodic sampling: {summary.get('broadcast_ratio', 1.0):.2f} "
           f"({sent} broadcasts where sampling at every check would make {periodic})",
           f"the trigger first let a check pass without a broadcast at t = {first:.1f} s" if first is not None
           else "the trigger never let a check pass without a broadcast"]
    if met is not None:
        out.append(f"before the vehicles met at t = {met:.1f} s, {when['broadcasts_before']} of "
                   f"{when['checks_before']} checks broadcast; after, {when['broadcasts_after']} of "
                   f"{when['checks_after']}")
    onset = savings_onset(run.mission)
    sigma, bound = cast("EventTriggered", run.mission.protocol).sigma, onset["bound_sigma"]
    if onset["onset_sigma"] is None:
        out.append(f"on ideal agents (this mission's graph, h and delays) no σ up to "
                   f"{onset['table'][-1]['sigma']:.3g} saves {100 * (1 - SAVING_RATIO):.0f} % of the broadcasts")
    else:
        against = (f"{onset['onset_sigma'] / bound:.2g}× the largest σ (4.11) admits, {bound:.3g}"
                   if bound is not None else "(4.11) admits no σ here")
        out.append(f"on ideal agents (this mission's graph, h and delays) savings begin at σ ≈ "
                   f"{onset['onset_sigma']:.3g} (ratio {onset['onset_ratio']:.2f}), {against}; "
                   f"this mission's σ is {sigma:g}")
    out.append("σ → ratio on ideal agents: " + ", ".join(f"{row['sigma']:.3g} → {row['ratio']:.2f}"
                                                         for row in onset["table"]))
    return out
