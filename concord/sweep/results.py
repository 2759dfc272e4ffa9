"""A sweep's results as data: the rows of results.csv, summary.json and summary.md.

Pure: everything here is computed from the sweep, its runs and their outcomes (by run
index; a run without one was not run). An outcome is the :data:`~concord.sweep.compute.OUTCOME`
fields, or only ``error``: ``"invalid: ..."`` for a run whose mission failed validation,
any other text for a run that failed.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from typing import TypeGuard

from concord.sweep.bounds import bound_at
from concord.sweep.compute import OUTCOME, Outcome
from mission.command_line import Record
from mission.files.sweepfile import Run, Sweep

INVALID = "invalid: "  #: how an invalid run's error begins


def invalid_outcome(run: Run) -> Outcome:
    """The outcome of a run whose mission is invalid: its error, nothing else."""
    assert run.invalid is not None  # a run without a mission says why
    return Outcome(error=INVALID + run.invalid)


def ran(outcome: Outcome | None) -> TypeGuard[Outcome]:
    """The run was run to its end (it may or may not have converged)."""
    return outcome is not None and not outcome.get("error")


def is_invalid(outcome: Outcome | None) -> bool:
    """The run's mission did not pass validation."""
    return outcome is not None and str(outcome.get("error") or "").startswith(INVALID)


def failed(outcome: Outcome | None) -> bool:
    """The run errored: it raised, or its worker died twice."""
    return outcome is not None and bool(outcome.get("error")) and not is_invalid(outcome)


# --- results.csv -----------------------------------------------------------------


def columns(sweep: Sweep) -> list[str]:
    """results.csv's header: one column per dotted path, the seed, then the outcome."""
    seed = [] if "seed" in sweep.paths else ["seed"]
    return [*sweep.paths, *seed, *OUTCOME]


def cell(value: object) -> str:
    """A value as results.csv writes it: empty for none, true/false, floats to round-trip."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, str)):
        return str(value)
    return json.dumps(value, sort_keys=True)


def rows(sweep: Sweep, runs: Sequence[Run], outcomes: dict[int, Outcome]) -> list[list[str]]:
    """One row per run that has an outcome, in run order."""
    out = []
    for run in runs:
        outcome = outcomes.get(run.index)
        if outcome is None:
            continue
        values = run.values | {"seed": run.seed}
        out.append([cell(values[c]) if c in values else cell(outcome.get(c)) for c in columns(sweep)])
    return out


# --- the boundary ----------------------------------------------------------------


def edge(points: Sequence[tuple[float, bool, bool]]) -> dict[str, float | None]:
    """Where convergence ends along one axis, beside where the theorem's conditions do.

    ``points`` are ``(value, converged, holds)`` for each value of the axis: every run
    there converged, and the conditions hold at every run there. Sorted by value:

    - ``theorem_max``: the largest value where the conditions hold;
    - ``converged_through``: the largest value up to which every value from the start
      converged. The start is the largest value where the conditions hold and the runs
      converged (a guaranteed value can still miss the tolerance within the mission's
      duration), or, where there is none, the smallest value that converged;
    - ``diverged_from``: the smallest value above the start that did not converge;
    - ``converged_max``: the largest value that converged at all, which lies above
      ``diverged_from`` when convergence comes back further out.

    Each is ``None`` where there is no such value.
    """
    points = sorted(points)
    values = [v for v, _, _ in points]
    holding = [n for n, (_, _, holds) in enumerate(points) if holds]
    converged = [n for n, (_, conv, _) in enumerate(points) if conv]
    guaranteed = [n for n in converged if n in holding]
    start = guaranteed[-1] if guaranteed else (converged[0] if converged else None)
    through = diverged = None
    if start is not None:
        for n in range(start, len(points)):
            if not points[n][1]:
                diverged = values[n]
                break
            through = values[n]
    return {
        "theorem_max": values[holding[-1]] if holding else None,
        "converged_through": through,
        "diverged_from": diverged,
        "converged_max": values[converged[-1]] if converged else None,
    }


def _numeric(values: Sequence[object]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _verdicts(runs: Sequence[Run], outcomes: dict[int, Outcome], path: str, values: Sequence[object]):
    """``(value, converged, holds)`` for each value of ``path`` where some run ran, and a run
    there (to read the other values from)."""
    points, examples = [], {}
    for value in values:
        done = [r for r in runs if r.values[path] == value and ran(outcomes.get(r.index))]
        if done:
            points.append((value, all(outcomes[r.index]["reached"] for r in done),
                           all(outcomes[r.index]["conditions_hold"] for r in done)))
            examples[value] = done[0]
    return points, examples


def boundary(sweep: Sweep, runs: Sequence[Run], outcomes: dict[int, Outcome]) -> Record | None:
    """The empirical boundary against the theorem's, along the first dimension of a 1-D or
    2-D grid (for each value of the second): :func:`edge` of each line, with
    ``theorem_bound``, the exact value where the theorem's closed-form condition turns
    (:mod:`concord.sweep.bounds`, else ``None``), and ``ratio``, ``converged_through``
    over ``theorem_bound`` (without one, over ``theorem_max`` if the conditions fail
    further up the line, else ``None``: the axis does not bound them). ``None`` for other
    grids."""
    dims = sweep.dimensions
    if len(dims) not in (1, 2) or not _numeric(dims[0].values):
        return None
    axis = dims[0]
    along = dims[1] if len(dims) == 2 else None
    lines = []
    for fixed in along.values if along else [None]:
        mine = [r for r in runs if along is None or r.values[along.path] == fixed]
        points, examples = _verdicts(mine, outcomes, axis.path, axis.values)
        line: Record = {along.path: fixed} if along else {}
        line |= edge(points)
        example = examples.get(line["converged_through"]) or next(iter(examples.values()), None)
        line["theorem_bound"] = bound_at(sweep, example.values, axis.path) if example else None
        reference, last = line["theorem_bound"], line["theorem_max"]
        if reference is None and last is not None and any(v > last and not holds for v, _, holds in points):
            reference = last  # the grid shows where the conditions stop
        through = line["converged_through"]
        line["ratio"] = through / reference if through is not None and reference and reference > 0 else None
        lines.append(line)
    return {"axis": axis.path, "along": along.path if along else None, "lines": lines}


# --- summary.json and summary.md ---------------------------------------------------


def _share(hits: int, of: int) -> float | None:
    return hits / of if of else None


def summary(sweep: Sweep, runs: Sequence[Run], outcomes: dict[int, Outcome], *, ran_now: int,
            cached: int, how: Record) -> dict:
    """summary.json: what was swept, the counts (``ran_now`` runs run by this sweep,
    ``cached`` taken from the cache), the share converged where the conditions hold and
    where they do not, the boundary, and ``how`` it ran (workers, times) as ``run``."""
    done = [outcomes[r.index] for r in runs if ran(outcomes.get(r.index))]
    holding = [o for o in done if o["conditions_hold"]]
    failing = [o for o in done if not o["conditions_hold"]]
    all_outcomes = [outcomes.get(r.index) for r in runs]
    counts = {
        "runs": len(runs),
        "ran": ran_now,
        "cached": cached,
        "invalid": sum(map(is_invalid, all_outcomes)),
        "errors": sum(map(failed, all_outcomes)),
        "not_run": sum(o is None for o in all_outcomes),
        "converged": sum(o["reached"] for o in done),
        "protocol_agreement": sum(bool(o.get("protocol_agreement")) for o in done),
        "physical_rendezvous": sum(bool(o.get("physical_rendezvous")) for o in done),
        "conditions_hold": len(holding),
    }
    return {
        "sweep": sweep.source,
        "description": sweep.description,
        "mission": sweep.mission_source,
        "mission_name": sweep.base.name,
        "protocol": str(sweep.base.protocol),
        "model": sweep.model,
        "seed": sweep.seed,
        "repeat": sweep.repeat,
        "axes": {a.path: list(a.values) for a in sweep.axes},
        "random": {"count": sweep.count, **{d.path: {d.distribution: list(d.parameters)} for d in sweep.draws}}
        if sweep.draws else None,
        "counts": counts,
        "share_converged": {
            "conditions_hold": _share(sum(o["reached"] for o in holding), len(holding)),
            "conditions_fail": _share(sum(o["reached"] for o in failing), len(failing)),
        },
        "boundary": boundary(sweep, runs, outcomes),
        "run": how,
    }


def _g(value: object) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return "∞" if math.isinf(value) else f"{value:.4g}"
    return str(value)


def boundary_lines(data: Record) -> list[str]:
    """The boundary of a summary, a sentence per line of the grid."""
    b = data["boundary"]
    if b is None:
        return []
    out = []
    for line in b["lines"]:
        at = f"at {b['along']} = {_g(line[b['along']])}: " if b["along"] else ""
        bound = f" (bound {_g(line['theorem_bound'])})" if line["theorem_bound"] is not None else ""
        ratio = f", {line['ratio']:.2f}× the theorem's" if line["ratio"] is not None else ""
        again = (f"; converges again up to {_g(line['converged_max'])}"
                 if line["converged_max"] is not None and line["diverged_from"] is not None
                 and line["converged_max"] > line["diverged_from"] else "")
        out.append(f"{at}conditions hold up to {b['axis']} = {_g(line['theorem_max'])}{bound}; "
                   f"converged through {_g(line['converged_through'])}{ratio}; "
                   f"first failure at {_g(line['diverged_from'])}{again}")
    return out


def _percent(share: float | None) -> str:
    return "–" if share is None else f"{100 * share:.0f} %"


def markdown(data: Record, figure: str | None) -> str:
    """summary.md: the summary for a person, with the figure."""
    c = data["counts"]
    share = data["share_converged"]
    axes = ", ".join(f"`{p}` ({len(v)} values)" for p, v in data["axes"].items()) or "none"
    lines = [
        f"# Sweep: {data['mission_name']} ({data['protocol']}, {data['model']} model)",
        "",
        data["description"].strip(),
        "",
        f"- sweep file: `{data['sweep']}`; mission: `{data['mission']}`",
        f"- axes: {axes}; random draws: {data['random']['count'] if data['random'] else 0}; "
        f"seeds per point: {data['repeat']}",
        f"- runs: {c['runs']} ({c['ran']} run now, {c['cached']} from the cache, {c['invalid']} invalid, "
        f"{c['errors']} errors, {c['not_run']} not run)",
        f"- converged: {c['converged']} of {c['runs'] - c['invalid'] - c['errors'] - c['not_run']}; "
        f"where the conditions hold: {_percent(share['conditions_hold'])} ({c['conditions_hold']} runs), "
        f"where they do not: {_percent(share['conditions_fail'])}",
    ]
    if data["boundary"]:
        lines += ["", "## Where convergence ends, against the theorem", ""]
        lines += [f"- {line}" for line in boundary_lines(data)]
    if figure:
        lines += ["", f"![the sweep]({figure})"]
    lines += ["", "## summary.json", "", "```json", json.dumps(data, indent=2, ensure_ascii=False), "```", ""]
    return re.sub(r"\n{3,}", "\n\n", "\n".join(lines))
