"""Ideal-agent runs: every example reaches consensus; Theorem 4.1 as a property."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.files.missionfile import AgentSpec, Mission, NetworkSpec, TopologySpec, load_mission
from mission.maths.graphs import Graph
from mission.maths.ideal import simulate_ideal
from mission.protocols.event_triggered import EventTriggered
from tests.strategies import connected_undirected_graphs

EXAMPLES = Path(__file__).resolve().parents[1] / "mission" / "examples"
NAMES = [p.stem for p in sorted(EXAMPLES.glob("*.toml"))]


@pytest.fixture(scope="module")
def runs():
    return {name: simulate_ideal(load_mission(EXAMPLES / f"{name}.toml")) for name in NAMES}


@pytest.mark.parametrize("name", NAMES)
def test_every_example_reaches_consensus(runs, name):
    summary = runs[name].summary()
    assert summary["reached"], summary
    assert summary["max_pairwise_distance_m"] < summary["tolerance_m"]
    assert 0 < summary["time_to_consensus_s"] < summary["duration_s"]
    assert set(summary["final"]) == {str(i) for i in runs[name].mission.ids}


def test_runs_are_deterministic():
    mission = load_mission(EXAMPLES / "ch3-first-order.toml")
    a, b = simulate_ideal(mission), simulate_ideal(mission)
    np.testing.assert_array_equal(a.positions, b.positions)
    other = simulate_ideal(dataclasses.replace(mission, seed=2))
    assert not np.array_equal(a.positions[-1], other.positions[-1])


def test_ch4_rendezvous_at_the_initial_average(runs):
    """Theorem 4.1: average consensus; with the thesis's h and σ nearly every check fires."""
    summary = runs["ch4-event-triggered"].summary()
    final = np.array(list(summary["final"].values()))
    np.testing.assert_allclose(final.mean(axis=0), summary["initial_average"], atol=1e-9)
    np.testing.assert_allclose(final, np.tile(summary["initial_average"], (4, 1)), atol=1e-3)
    checks, sent = summary["event_checks"], summary["broadcasts"]
    for agent in checks:
        assert sent[agent] <= checks[agent] + 1  # at most one broadcast per check, plus t_0
        assert sent[agent] >= 0.95 * (checks[agent] + 1)
    assert summary["periodic_broadcasts"] == {a: c + 1 for a, c in checks.items()}


def test_ch4_events_are_recorded_with_bounded_delays(runs):
    run = runs["ch4-event-triggered"]
    starts = {a.id: a.start_s for a in run.mission.agents}
    sent = [e for e in run.events if e["kind"] == "broadcast"]
    assert all(0 <= e["delay_s"] <= 0.6 for e in sent)
    for e in sent:
        assert (e["t_s"] - starts[e["agent"]]) / 4.0 == pytest.approx(round((e["t_s"] - starts[e["agent"]]) / 4.0))
    deliveries = [e for e in run.events if e["kind"] == "delivery"]
    assert deliveries and all(e["agent"] in run.mission.ids for e in deliveries)


def test_first_order_average_moves_on_directed_graphs(runs):
    """Directed graphs weigh the roots more: the consensus value need not be the average."""
    summary = runs["ch3-first-order"].summary()
    assert summary["final_average"] != pytest.approx(summary["initial_average"], abs=1e-3)


def test_ch5_dwell_bound_reported_at_every_sample(runs):
    run = runs["ch5-lqr"]
    bounds = [s["dwell_bound_s"] for s in run.samples]
    assert len(bounds) == 24 and all(b >= 0 for b in bounds)
    assert run.summary()["dwell_bound_held"] is True


def test_ch6_agents_reach_their_targets(runs):
    run = runs["ch6-ismc"]
    step = int(round(5.0 / 0.1))
    first = run.positions[step]
    x0 = run.positions[0]
    from mission.protocols.heterogeneous.dwell import neighbour_averages

    graph = run.mission.schedule().graphs[run.samples[0]["graph"]]
    np.testing.assert_allclose(first, neighbour_averages(graph, x0), atol=1e-12)


def test_lossy_network_still_records_losses():
    mission = load_mission(EXAMPLES / "ch4-event-triggered.toml")
    run = simulate_ideal(dataclasses.replace(mission, network=NetworkSpec(loss_probability=0.3), duration_s=200.0))
    assert run.summary()["lost_deliveries"] > 0


@st.composite
def event_missions(draw):
    graph = draw(connected_undirected_graphs(max_agents=5))
    graph = Graph(graph.ids, (graph.adjacency > 0).astype(float))
    h, sigma = 1.0, draw(st.floats(0.1, 1.0))
    lam_target = draw(st.floats(0.3, 0.95)) / (2 * h + 1.5 * sigma)
    graph = Graph(graph.ids, graph.adjacency * lam_target / graph.lambda_max())
    starts = draw(st.lists(st.floats(0.0, 0.5), min_size=graph.size, max_size=graph.size))
    max_delay = draw(st.floats(0.0, 0.45))
    xy = st.floats(-2.0, 2.0)
    agents = tuple(
        AgentSpec(i, "rover", draw(xy), draw(xy), start_s=s) for i, s in zip(graph.ids, starts)
    )
    duration = 12.0 / graph.lambda_2()
    return Mission(
        name="property",
        protocol=EventTriggered(h, sigma, max_delay),
        duration_s=duration,
        seed=draw(st.integers(0, 1000)),
        tolerance_m=0.05,
        agents=agents,
        topology=TopologySpec("fixed", 1, (graph,)),
    )


@given(event_missions())
@settings(max_examples=25, deadline=None)
def test_theorem_4_1_event_triggered_average_consensus(mission):
    """Within (4.11) and the delay bound, the ideal run keeps the average and converges to it."""
    run = simulate_ideal(mission)
    x0 = run.positions[0]
    np.testing.assert_allclose(run.positions[-1].mean(axis=0), x0.mean(axis=0), atol=1e-9)
    spread = run.spread()
    assert spread[-1] <= 0.02 * spread[0] + 1e-9
    summary = run.summary()
    for agent, checks in summary["event_checks"].items():
        assert 1 <= summary["broadcasts"][agent] <= checks + 1
