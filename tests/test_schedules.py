"""Topology schedules G(t_k)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mission.maths.graphs import Graph
from mission.maths.schedules import TopologySchedule

IDS = (1, 2, 3)
G = [
    Graph.from_edges(IDS, [(1, 2), (2, 3)]),
    Graph.from_edges(IDS, [(2, 1), (1, 3)]),
    Graph.from_edges(IDS, [(3, 1), (3, 2)]),
]


def test_fixed_schedule():
    s = TopologySchedule("fixed", G[:1])
    assert [s.index(k) for k in range(5)] == [0] * 5
    assert not s.can_switch()
    with pytest.raises(ValueError):
        TopologySchedule("fixed", G)


def test_cycle_holds_each_graph():
    s = TopologySchedule("cycle", G, switch_every=2)
    assert [s.index(k) for k in range(8)] == [0, 0, 1, 1, 2, 2, 0, 0]
    assert s.graph(3) is G[1]


def test_random_is_seeded_and_order_independent():
    a = TopologySchedule("random", G, switch_every=3, seed=7)
    b = TopologySchedule("random", G, switch_every=3, seed=7)
    late_first = [b.index(k) for k in reversed(range(60))][::-1]
    assert [a.index(k) for k in range(60)] == late_first
    seq = [a.index(k) for k in range(60)]
    assert all(seq[k] == seq[k - k % 3] for k in range(60))
    assert set(seq) == {0, 1, 2}
    other = TopologySchedule("random", G, switch_every=3, seed=8)
    assert [other.index(k) for k in range(60)] != seq


def test_markov_follows_transitions():
    p = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    s = TopologySchedule("markov", G, transition=p, initial=1, seed=3)
    assert [s.index(k) for k in range(6)] == [1, 2, 0, 1, 2, 0]


def test_markov_reachable_graphs():
    p = np.array([[1.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.0, 0.0, 1.0]])
    s = TopologySchedule("markov", G, transition=p, initial=1)
    assert s.possible_indices() == (0, 1)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"kind": "sometimes", "graphs": G},
        {"kind": "cycle", "graphs": []},
        {"kind": "cycle", "graphs": G, "switch_every": 0},
        {"kind": "markov", "graphs": G},
        {"kind": "markov", "graphs": G, "transition": np.ones((3, 3))},
        {"kind": "cycle", "graphs": [G[0], Graph.from_edges((1, 2), [])]},
        {"kind": "markov", "graphs": G, "transition": np.eye(3), "initial": 3},
    ],
)
def test_invalid_schedules(kwargs):
    with pytest.raises(ValueError):
        TopologySchedule(**kwargs)


@given(st.integers(1, 5), st.integers(0, 1000), st.lists(st.integers(0, 200), min_size=1, max_size=20))
def test_markov_choices_hold_and_have_positive_probability(switch, seed, ks):
    p = np.array([[0.2, 0.8, 0.0], [0.0, 0.5, 0.5], [0.3, 0.0, 0.7]])
    s = TopologySchedule("markov", G, switch_every=switch, transition=p, seed=seed)
    for k in ks:
        assert s.index(k) == s.index(k - k % switch)
        seg = k // switch
        if seg:
            prev = s.index((seg - 1) * switch)
            assert p[prev, s.index(k)] > 0
