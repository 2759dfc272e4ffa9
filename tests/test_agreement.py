"""mission.maths.agreement: the protocol-agreement verdict, by hand and on the runs that make it."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mission.files.missionfile import load_mission
from mission.maths.agreement import (
    AGREED_M,
    agreement_line,
    protocol_agreement,
    round_pairs,
    spread,
    verdict,
)
from mission.maths.ideal import simulate_ideal

EXAMPLES = Path(__file__).resolve().parents[1] / "mission" / "examples"
SQUARE = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])


def complete_mission(protocol_file: str = "ch3-first-order"):
    """The example with one graph, complete on its four agents, in force at every t_k."""
    mission = load_mission(EXAMPLES / f"{protocol_file}.toml")
    graph = mission.topology.graphs[0]
    complete = dataclasses.replace(graph, adjacency=np.ones((4, 4)) - np.eye(4))
    topology = dataclasses.replace(mission.topology, graphs=(complete,), schedule="fixed", transition=None)
    return dataclasses.replace(mission, topology=topology)


def record(positions, beta=0.1, alpha=None, period=1.0, velocities=None, common=None):
    ids = [1, 2, 3, 4]
    common = common if common is not None else [beta] if alpha is None else [beta, alpha]
    out = {"k": 0, "t_s": 0.0, "period_s": period, "graph": 0, "m": 2, "beta": beta, "alpha": alpha,
           "common": common, "agents": ids, "positions": {str(i): list(p) for i, p in zip(ids, positions)}}
    if velocities is not None:
        out["velocities"] = {str(i): list(v) for i, v in zip(ids, velocities)}
    return out


def test_spread_is_the_disagreement_about_the_mean():
    assert spread(SQUARE) == pytest.approx(np.sqrt(8.0))
    assert spread(SQUARE + 5.0) == pytest.approx(np.sqrt(8.0))
    assert spread(np.ones((3, 2))) == 0.0


@pytest.mark.parametrize("beta, ratio", [(0.1, 0.6), (0.25, 0.0), (0.4, 0.6), (0.6, 1.4)])
def test_first_order_on_a_complete_graph_contracts_by_one_minus_beta_t_n(beta, ratio):
    """On K_4, L = 4 I − 1 1ᵀ, so Ψ_k z − z̄ = (1 − 4 β m_k h)(z − z̄): hand-worked ratios."""
    mission = complete_mission()
    (z, xi), = round_pairs(mission, [record(SQUARE, beta=beta)])
    assert spread(xi) / spread(z) == pytest.approx(ratio, abs=1e-12)
    v = verdict([(z, xi)])
    assert v.holds is (ratio < 1.0) and v.exchanges == 1


def test_the_verdict_is_the_geometric_mean_of_the_ratios():
    z = SQUARE
    pairs = [(z, 0.5 * z), (z, 1.6 * z)]  # 0.5 × 1.6 = 0.8: contracts on the whole
    v = verdict(pairs)
    assert v.contraction == pytest.approx(np.sqrt(0.8)) and v.holds and v.exchanges == 2
    assert not verdict([(z, 0.5 * z), (z, 2.5 * z)]).holds  # 1.25


def test_states_that_already_agree_are_skipped_and_nothing_left_agrees():
    same = np.zeros((4, 2)) + 0.3
    v = verdict([(same, same), (same + AGREED_M / 10 * SQUARE, SQUARE)])
    assert v.holds and v.contraction is None and v.exchanges == 0
    assert "agreed at every exchange" in agreement_line(v.as_dict())


def test_second_order_predicts_the_positions_at_the_next_instant():
    """(3.6), (3.8) by hand: at rest, x + ½ T² (−β L x); moving apart at v, + T v − α T² v / 2."""
    mission = complete_mission("ch3-second-order")
    rest = record(SQUARE, beta=0.1, alpha=0.5, period=2.0, velocities=np.zeros((4, 2)))
    (z, xi), = round_pairs(mission, [rest])
    assert spread(xi) / spread(z) == pytest.approx(abs(1 - 0.5 * 4 * 0.1 * 4))  # 0.2
    moving = record(SQUARE, beta=0.1, alpha=0.5, period=2.0, velocities=0.1 * SQUARE)
    (_, xi), = round_pairs(mission, [moving])
    assert spread(xi) / spread(z) == pytest.approx(0.2 + 2 * 0.1 - 0.5 * 0.5 * 4 * 0.1)  # 0.3


def test_the_dwell_protocols_ask_for_the_neighbour_averages():
    """(5.18), (6.6): on K_4 every agent's target is the average, so one exchange agrees."""
    mission = complete_mission("ch6-ismc")
    (z, xi), = round_pairs(mission, [record(SQUARE, common=[])])
    assert spread(xi) == pytest.approx(0.0, abs=1e-12)


def test_an_agent_missing_from_a_round_is_left_out_of_its_graph():
    mission = complete_mission()
    r = record(SQUARE, beta=0.2)
    r["positions"].pop("4")
    (z, xi), = round_pairs(mission, [r])
    assert z.shape == (3, 2)  # on K_3: 1 − 3 β T = 0.4
    assert spread(xi) / spread(z) == pytest.approx(0.4)
    assert list(round_pairs(mission, [{k: v for k, v in r.items() if k != "positions"}])) == []


def test_event_triggered_judges_the_latest_broadcasts_once_everyone_has_made_one():
    mission = load_mission(EXAMPLES / "ch4-event-triggered.toml")
    graph = mission.schedule().graph(0)
    h = mission.protocol.h_s
    events = [{"t_s": 0.1 * n, "kind": "broadcast", "agent": i, "x": True, "y": True,
               "value_x": float(p[0]), "value_y": float(p[1])} for n, (i, p) in enumerate(zip(graph.ids, SQUARE))]
    events.insert(1, {"t_s": 0.05, "kind": "check", "agent": 1, "x": False, "y": False})
    events.append({"t_s": 1.0, "kind": "broadcast", "agent": graph.ids[0], "x": False, "y": True,
                   "value_x": None, "value_y": 0.0})  # one axis fired: only y changes
    pairs = list(mission.protocol.broadcast_pairs(mission, events))
    assert len(pairs) == 2
    (z0, xi0), (z1, xi1) = pairs
    np.testing.assert_allclose(z0, SQUARE)
    np.testing.assert_allclose(xi0, SQUARE - h * graph.laplacian() @ SQUARE)
    np.testing.assert_allclose(z1[0], [1.0, 0.0])


def test_ideal_runs_of_every_example_agree_where_they_converge():
    """For ideal synchronous agents ξ_k is z_{k+1}: the product telescopes to D(z_K)/D(z_0)."""
    for path in sorted(EXAMPLES.glob("*.toml")):
        s = simulate_ideal(load_mission(path)).summary()
        assert s["protocol_agreement"] and s["physical_rendezvous"] and s["reached"], path.stem
        assert s["protocol_contraction"] < 1.0 and s["protocol_exchanges"] > 0


def test_first_order_ideal_contraction_telescopes():
    run = simulate_ideal(load_mission(EXAMPLES / "ch3-first-order.toml"))
    pairs = list(round_pairs(run.mission, run.samples))
    judged = [(z, xi) for z, xi in pairs if spread(z) > AGREED_M]
    v = protocol_agreement(run.mission, run.samples, run.events)
    assert v.contraction ** v.exchanges == pytest.approx(spread(judged[-1][1]) / spread(judged[0][0]), rel=1e-6)


def beyond_lemma_3_1(scale: float = 5.0):
    """Chapter 3's first-order example with a constant β ``scale`` times Lemma 3.1's bound (0.25)."""
    mission = load_mission(EXAMPLES / "ch3-first-order.toml")
    return dataclasses.replace(mission, protocol=dataclasses.replace(mission.protocol, beta=0.25 * scale))


def test_beta_beyond_lemma_3_1_is_no_protocol_agreement_though_the_robots_touch():
    """The issue's case: at 5× the bound ideal agents diverge, the robots' speed clip and
    bumpers hold them together, and only the physical verdict holds."""
    from concord.simulate import simulate_vehicles
    from gcs.session import verdict_line

    mission = beyond_lemma_3_1()
    ideal = simulate_ideal(mission).summary()
    assert not ideal["protocol_agreement"] and not ideal["physical_rendezvous"]
    fleet = simulate_vehicles(mission)
    s = fleet.summary()
    assert s["physical_rendezvous"] and s["state"] == "done"
    assert s["protocol_agreement"] is False and s["protocol_contraction"] > 1.5
    assert s["reached"] is False
    line = verdict_line(fleet.coordinator)
    assert line.startswith("consensus not reached: the vehicles met at t = ") and "the protocol diverges" in line
    assert any("the vehicles met, but protocol agreement: no" in e.text for e in fleet.coordinator.log.events)
