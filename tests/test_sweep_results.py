"""Tests of concord.sweep's pure parts: outcomes, the boundary, results.csv rows, cache keys, batching, progress."""

from __future__ import annotations

import dataclasses
import io
import json

import pytest

from concord.sweep import results
from concord.sweep.bounds import bound_along, bound_at
from concord.sweep.cache import Cache, canonical, run_key
from concord.sweep.cluster import Timing
from concord.sweep.compute import OUTCOME, broadcast_ratio, outcome, run_batch
from concord.sweep.progress import Progress
from mission.files.missionfile import examples_dir, load_mission
from mission.files.sweepfile import parse_sweep

CH4 = examples_dir() / "ch4-event-triggered.toml"


def sweep(body: str, mission: str = "ch4-event-triggered"):
    return parse_sweep(f'mission = "{mission}"\nmodel = "ideal"\n{body}', "s.toml")


def done(reached: bool, holds: bool, **more) -> dict:
    """A hand-made outcome of a run that ran."""
    return {"reached": reached, "protocol_agreement": reached, "physical_rendezvous": True,
            "time_to_consensus_s": 10.0 if reached else None, "max_pairwise_distance_m": 0.01,
            "broadcasts": 8, "broadcast_ratio": 1.0, "conditions_hold": holds, "error": None} | more


# --- outcomes ----------------------------------------------------------------------


def test_broadcast_ratio_to_periodic_sampling():
    assert broadcast_ratio({"broadcasts": {"1": 3, "2": 5}, "periodic_broadcasts": {"1": 8, "2": 8}}) == 0.5
    # sampled protocols broadcast at every sampling instant: periodic sampling itself
    assert broadcast_ratio({"broadcasts": {"1": 9}, "periodic_broadcasts": None}) == 1.0
    assert broadcast_ratio({"broadcasts": {"1": 9}}) == 1.0


def test_outcome_of_a_summary():
    from mission.maths.conditions import check_mission
    from mission.maths.ideal import simulate_ideal

    mission = load_mission(CH4)
    summary = simulate_ideal(mission).summary()
    row = outcome(summary, check_mission(mission))
    assert tuple(row) == OUTCOME
    assert row["reached"] is True and row["time_to_consensus_s"] == summary["time_to_consensus_s"]
    assert row["broadcasts"] == sum(summary["broadcasts"].values()) and row["conditions_hold"] is True
    assert row["broadcast_ratio"] == pytest.approx(1.0) and row["error"] is None
    assert row["protocol_agreement"] is True and row["physical_rendezvous"] is True


def test_a_run_that_raises_is_an_outcome_of_its_batch():
    mission = load_mission(CH4)
    broken = dataclasses.replace(mission, topology=None)
    (k1, bad, _), (k2, good, seconds) = run_batch([("a", broken), ("b", mission)], "ideal")
    assert (k1, k2) == ("a", "b")
    assert bad["error"].startswith("AttributeError: ") and "\n" not in bad["error"]
    assert good["reached"] is True and seconds > 0


# --- the boundary --------------------------------------------------------------------


def test_edge_by_hand():
    # value, converged, conditions hold: guaranteed up to 2, converges through 5, fails at 6,
    # converges again at 8
    points = [(1, True, True), (2, True, True), (3, True, False), (5, True, False), (6, False, False),
              (8, True, False), (9, False, False)]
    assert results.edge(points[::-1]) == {
        "theorem_max": 2, "converged_through": 5, "diverged_from": 6, "converged_max": 8}


def test_edge_when_the_conditions_hold_nowhere_starts_from_the_first_that_converged():
    points = [(1, False, False), (2, True, False), (3, True, False), (4, False, False)]
    assert results.edge(points) == {"theorem_max": None, "converged_through": 3, "diverged_from": 4,
                                    "converged_max": 3}


def test_edge_when_the_guarantee_does_not_converge_in_time():
    """Small gains the lemma admits may miss the tolerance within the duration: the walk
    starts at the largest guaranteed value that converged."""
    points = [(1, False, True), (2, True, True), (3, False, True), (4, True, False), (5, False, False)]
    assert results.edge(points) == {"theorem_max": 3, "converged_through": 2, "diverged_from": 3, "converged_max": 4}
    assert results.edge([(1, False, True), (2, True, False)]) == {
        "theorem_max": 1, "converged_through": 2, "diverged_from": None, "converged_max": 2}
    # the conditions hold everywhere (the axis is not in the theorem) but the top fails
    assert results.edge([(0.0, True, True), (0.1, True, True), (0.3, False, True)]) == {
        "theorem_max": 0.3, "converged_through": 0.1, "diverged_from": 0.3, "converged_max": 0.1}
    assert results.edge([(1, True, True), (2, True, True)]) == {
        "theorem_max": 2, "converged_through": 2, "diverged_from": None, "converged_max": 2}
    assert results.edge([]) == {"theorem_max": None, "converged_through": None, "diverged_from": None,
                                "converged_max": None}


def test_boundary_of_a_2d_grid_with_hand_made_outcomes():
    s = sweep('repeat = 2\n[axes]\n"event.sigma" = [1.0, 2.0, 4.0, 8.0]\n"event.h_s" = [4.0, 5.0]')
    runs = s.runs()
    made = {}
    for r in runs:
        sigma, h = r.values["event.sigma"], r.values["event.h_s"]
        # h = 4: every run converges up to 4, at 8 one of the two seeds fails; h = 5: fails from 4
        reached = sigma < 8 if h == 4.0 else sigma < 4 or (sigma == 8 and r.seed == runs[0].seed)
        made[r.index] = done(reached, holds=sigma < 2.477 if h == 4.0 else sigma < 1.144)
    b = results.boundary(s, runs, made)
    assert b["axis"] == "event.sigma" and b["along"] == "event.h_s"
    four, five = b["lines"]
    assert four | {"theorem_bound": round(four["theorem_bound"], 3)} == {
        "event.h_s": 4.0, "theorem_max": 2.0, "converged_through": 4.0, "diverged_from": 8.0,
        "converged_max": 4.0, "theorem_bound": 2.477, "ratio": pytest.approx(4.0 / 2.4771, rel=1e-4)}
    assert five["theorem_max"] == 1.0 and five["converged_through"] == 2.0 and five["diverged_from"] == 4.0
    assert five["converged_max"] == 2.0  # at 8 only one seed of two converged
    assert five["theorem_bound"] == pytest.approx((1 / 0.0853553 - 10) / 1.5, rel=1e-5)


def test_boundary_leaves_out_invalid_and_failed_runs_and_other_grids():
    s = sweep('[axes]\n"event.sigma" = [0.5, 1.0, 3.0]')
    runs = s.runs()
    runs[0] = dataclasses.replace(runs[0], mission=None, invalid="an invalid mission")
    made = {0: results.invalid_outcome(runs[0]), 1: done(True, True), 2: {"error": "a worker died"}}
    b = results.boundary(s, runs, made)
    assert b["along"] is None and b["lines"][0]["theorem_max"] == 1.0
    assert b["lines"][0]["diverged_from"] is None and b["lines"][0]["converged_through"] == 1.0
    # no closed form along the delay bound: the ratio is to the last grid value where the conditions hold
    delays = sweep('[axes]\n"event.max_delay_s" = [0.1, 0.5, 0.8, 1.2]')
    runs = delays.runs()
    made = {0: done(True, True), 1: done(True, True), 2: done(True, False), 3: done(False, False)}
    line = results.boundary(delays, runs, made)["lines"][0]
    assert line["theorem_bound"] is None and line["ratio"] == pytest.approx(0.8 / 0.5)
    made = {n: done(n < 2, True) for n in range(4)}  # conditions hold all along: no ratio
    assert results.boundary(delays, runs, made)["lines"][0]["ratio"] is None
    three = sweep('[axes]\n"event.sigma" = [1.0, 2.0]\n"event.h_s" = [4.0, 5.0]\n"event.max_delay_s" = [0.1, 0.2]')
    assert results.boundary(three, three.runs(), {}) is None
    words = sweep('[axes]\n"topology.schedule" = ["fixed", "cycle"]')
    assert results.boundary(words, words.runs(), {}) is None


def test_the_theorems_closed_forms():
    ch4 = load_mission(CH4)
    assert bound_along(ch4, "event.sigma") == pytest.approx((11.7157 - 8) / 1.5, rel=1e-4)  # 2.477, Section 4.5
    assert bound_along(ch4, "event.h_s") == pytest.approx((11.7157 - 3.6) / 2, rel=1e-4)
    assert bound_along(ch4, "event.max_delay_s") is None
    ch3 = load_mission(examples_dir() / "ch3-first-order.toml")
    assert bound_along(ch3, "sampling.beta") == pytest.approx(0.25)  # 1 / (4 · 0.5 · 2)
    s = sweep('[axes]\n"sampling.beta" = [0.1, 0.2]', "ch3-first-order")
    assert bound_at(s, {"sampling.h_s": 0.25}, "sampling.beta") == pytest.approx(0.5)
    assert bound_at(s, {"sampling.h_s": -1.0}, "sampling.beta") is None


# --- results.csv, summary.json -----------------------------------------------------


def test_rows_of_results_csv():
    s = sweep('[axes]\n"event.sigma" = [0.5, 1.0, 3.0]\n"topology.graphs.0.edges" = [[[1, 2], [2, 3], [3, 4]]]')
    runs = s.runs()
    runs[0] = dataclasses.replace(runs[0], mission=None, invalid="case.toml: event.sigma: an invalid mission")
    assert results.columns(s) == ["event.sigma", "topology.graphs.0.edges", "seed", *OUTCOME]
    made = {0: results.invalid_outcome(runs[0]), 1: done(True, True, max_pairwise_distance_m=0.1 + 0.2)}
    first, second = results.rows(s, runs, made)  # the run without an outcome is left out
    assert first[:3] == ["0.5", "[[1, 2], [2, 3], [3, 4]]", "1"] and first[3:-3] == [""] * 6
    assert first[-3] == "invalid: case.toml: event.sigma: an invalid mission"
    assert second[2:] == ["1", "true", "10.0", "0.30000000000000004", "8", "1.0", "true", "", "true", "true"]
    assert first[-2:] == ["", ""]
    seeded = sweep('[axes]\n"seed" = [3, 4]')
    assert results.columns(seeded) == ["seed", *OUTCOME]


def test_summary_counts_and_shares():
    s = sweep('[axes]\n"event.sigma" = [0.5, 1.0, 2.0, 3.0, 4.0, 5.0]')
    runs = s.runs()
    runs[0] = dataclasses.replace(runs[0], mission=None, invalid="an invalid mission")
    made = {0: results.invalid_outcome(runs[0]), 1: done(True, True), 2: done(True, True), 3: done(True, False),
            4: done(False, False), 5: {"error": "ZeroDivisionError: no"}}
    data = results.summary(s, runs, made, ran_now=4, cached=1, how={"workers": 2})
    assert data["counts"] == {"runs": 6, "ran": 4, "cached": 1, "invalid": 1, "errors": 1, "not_run": 0,
                              "converged": 3, "conditions_hold": 2, "protocol_agreement": 3,
                              "physical_rendezvous": 4}
    assert data["share_converged"] == {"conditions_hold": 1.0, "conditions_fail": 0.5}
    assert data["run"] == {"workers": 2} and data["axes"] == {"event.sigma": [0.5, 1.0, 2.0, 3.0, 4.0, 5.0]}
    json.dumps(data, allow_nan=False)
    text = results.markdown(data, "sweep.png")
    assert "![the sweep](sweep.png)" in text and "where the conditions hold: 100 %" in text
    assert "converged through 3" in text


# --- cache keys ----------------------------------------------------------------------


def test_cache_key_is_the_mission_and_the_model():
    mission = load_mission(CH4)
    key = run_key(mission, "ideal")
    assert len(key) == 64 and key == run_key(load_mission(CH4), "ideal")
    assert run_key(dataclasses.replace(mission, source="elsewhere.toml"), "ideal") == key
    assert run_key(mission, "vehicles") != key
    assert run_key(dataclasses.replace(mission, seed=2), "ideal") != key
    assert run_key(dataclasses.replace(mission, protocol=dataclasses.replace(mission.protocol, sigma=2.4 + 1e-15)),
                   "ideal") != key
    assert "source" not in canonical(mission) and canonical(mission)["protocol"]["sigma"] == 2.4
    # a sweep point with no value changed is the mission file's own key
    run = sweep('[axes]\n"event.sigma" = [2.4]\n"seed" = [1]').runs()[0]
    assert run_key(run.mission, "ideal") == key


def test_cache_entries_are_whole_and_checked(tmp_path):
    cache = Cache(tmp_path / "cache")
    mission = load_mission(CH4)
    key = run_key(mission, "ideal")
    assert cache.get(key) is None
    cache.put(key, mission, "ideal", done(True, True))
    assert cache.get(key) == done(True, True) and cache.keys() == [key] and cache.damaged() == []
    assert not list((tmp_path / "cache").glob(".*"))  # no temporary file left
    cache.path("0" * 64).write_text(cache.path(key).read_text())
    cache.path("1" * 64).write_text("{")
    assert cache.damaged() == ["0" * 64, "1" * 64] and cache.get("1" * 64) is None


# --- batching and progress -----------------------------------------------------------


def test_batches_hold_half_a_second_of_runs_but_leave_every_worker_work():
    timing = Timing()
    assert timing.batch_size(1000, 2) == 1  # nothing timed yet
    for _ in range(4):
        timing.add(0.005)
    assert timing.batch_size(1000, 2) == 100  # 0.5 s / 5 ms
    assert timing.batch_size(40, 2) == 10  # 40 runs left: 4 tasks, 2 per worker
    assert timing.batch_size(1, 2) == 1
    slow = Timing(runs=2, seconds=3.0)
    assert slow.batch_size(1000, 2) == 1


def test_progress_on_a_terminal_and_elsewhere():
    now = [0.0]
    tty = io.StringIO()
    bar = Progress(10, done=2, stream=tty, tty=True, clock=lambda: now[0])
    now[0] = 4.0
    bar.advance(4)
    assert tty.getvalue() == "\r\x1b[2K[##############----------]  6/10 runs  1.0 runs/s  ETA 0:04"
    bar.close()
    assert tty.getvalue().endswith("\n")
    log = io.StringIO()
    lines = Progress(100, stream=log, tty=False, clock=lambda: now[0])
    for _ in range(50):
        now[0] += 0.2
        lines.advance()
    lines.close()
    printed = log.getvalue().splitlines()
    assert printed[0].startswith("concord sweep: 1/100 runs") and len(printed) == 3  # the first, 5 s on, the end
    assert printed[-1] == "concord sweep: 50/100 runs  5.0 runs/s  ETA 0:10"
