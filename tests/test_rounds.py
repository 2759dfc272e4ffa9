"""The rounds of the synchronous protocols (mission.maths.rounds): one owner for G(t_k) and the
protocol's draws, periods and common values (m_k and the gains of Ch. 3)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mission.files.missionfile import load_mission
from mission.maths.rounds import Rounds
from mission.protocols.sampled.gains import first_order_beta_bound

EXAMPLES = Path(__file__).resolve().parents[1] / "mission" / "examples"


def rounds(name: str, n: int, **changes) -> list:
    mission = load_mission(EXAMPLES / f"{name}.toml")
    if changes:
        mission = dataclasses.replace(mission, **changes)
    r, out, t = Rounds(mission), [], 0.0
    for _ in range(n):
        out.append(r.next(t))
        t += out[-1].period_s
    return out


def test_the_same_mission_draws_the_same_rounds_and_another_seed_others():
    a, b = rounds("ch3-first-order", 40), rounds("ch3-first-order", 40)
    assert [x.record() for x in a] == [x.record() for x in b]
    other = rounds("ch3-first-order", 40, seed=7)
    assert [x.tick.record["m"] for x in a] != [x.tick.record["m"] for x in other]


def test_sampling_periods_are_drawn_from_gamma_and_first_order_gains_keep_lemma_3_1():
    mission = load_mission(EXAMPLES / "ch3-first-order.toml")
    s = mission.protocol
    seen = set()
    for k, r in enumerate(rounds("ch3-first-order", 200)):
        m = r.tick.record["m"]
        assert r.k == k and m in s.multiples and r.period_s == pytest.approx(m * s.h_s)
        assert r.graph is r.full_graph
        np.testing.assert_array_equal(r.full_graph.adjacency, mission.schedule().graphs[r.graph_index].adjacency)
        assert r.tick.record["alpha"] is None
        (beta,) = r.tick.common
        bound = first_order_beta_bound(r.graph.laplacian(), r.period_s)
        assert beta == r.tick.record["beta"] == s.policy.first_order(r.graph.laplacian(), m).beta
        if s.beta is None:
            assert 0 < beta < bound
        seen.add(m)
    assert seen == set(s.multiples)  # every m ∈ Γ comes up in 200 draws


def test_second_order_gains_use_the_previous_and_the_present_multiple():
    mission = load_mission(EXAMPLES / "ch3-second-order.toml")
    policy_rounds = rounds("ch3-second-order", 30)
    for k, expected in enumerate(policy_rounds):
        m = expected.tick.record["m"]
        previous = policy_rounds[k - 1].tick.record["m"] if k else m
        gains = mission.protocol.policy.second_order(expected.graph.laplacian(), previous, m)
        assert expected.tick.common == (gains.beta, gains.alpha)


def test_dwell_rounds_have_the_dwell_time_and_no_gains():
    mission = load_mission(EXAMPLES / "ch6-ismc.toml")
    period = mission.protocol.period_s
    for k, r in enumerate(rounds("ch6-ismc", 20)):
        assert r.tick.common == () and r.period_s == period
        assert r.t_s == pytest.approx(k * period)
        assert r.record() == {"k": k, "t_s": r.t_s, "period_s": period, "graph": r.graph_index, "common": []}
        with_states = r.record([1, 2], np.array([[0.0, 1.0], [2.0, 3.0]]))
        assert with_states["agents"] == [1, 2] and with_states["positions"] == {"1": [0.0, 1.0], "2": [2.0, 3.0]}
        assert "velocities" not in with_states


@given(st.sets(st.sampled_from([1, 2, 3, 4]), max_size=4))
def test_a_round_among_some_agents_is_over_their_graph_and_keeps_the_draws(present):
    """Agents not taking part leave the graph and the gains, never the draws: the next
    rounds are the ones the whole fleet would have had."""
    mission = load_mission(EXAMPLES / "ch3-first-order.toml")
    whole, some = Rounds(mission), Rounds(mission)
    for t in (0.0, 1.0, 2.0):
        a, b = whole.next(t), some.next(t, among=present)
        assert (a.tick.record["m"], a.graph_index) == (b.tick.record["m"], b.graph_index)
        assert set(b.graph.ids) == present
        assert (b.tick.record["beta"] is None) == (not present)


def test_the_network_is_seeded_by_the_mission():
    mission = load_mission(EXAMPLES / "ch4-event-triggered.toml")
    graph = mission.schedule().graph(0)
    models = [mission.protocol.network(mission), mission.protocol.network(mission)]
    delays = [[model.broadcast(i, 0.0, graph).delay_s for i in mission.ids] for model in models]
    assert delays[0] == delays[1]
    e = mission.protocol
    assert all(e.min_delay_s <= d <= e.max_delay_s for d in delays[0])
    assert np.ptp(delays[0]) > 0
