"""The consensus criterion shared by the simulator and the ground station."""

import numpy as np

from mission.maths.criteria import in_consensus
from mission.maths.linear_agents import Qbot
from mission.protocols import load


def test_touching_robots_and_a_quad_over_them_are_in_consensus():
    kinds = ["rover", "rover", "quad"]
    together = np.array([[0.0, 0.0], [0.36, 0.0], [0.2, 0.05]])
    apart = np.array([[0.0, 0.0], [0.5, 0.0], [0.2, 0.05]])
    quad_away = np.array([[0.0, 0.0], [0.36, 0.0], [1.0, 0.0]])
    assert bool(in_consensus(kinds, together, 0.05))
    assert not in_consensus(kinds, apart, 0.05)
    assert not in_consensus(kinds, quad_away, 0.05)
    series = in_consensus(kinds, np.stack([apart, together]), 0.05)
    assert series.tolist() == [False, True]


def test_quadrotors_alone_must_be_within_the_tolerance_of_each_other():
    assert in_consensus(["quad", "quad"], np.array([[0.0, 0.0], [0.04, 0.0]]), 0.05)
    assert not in_consensus(["quad", "quad"], np.array([[0.0, 0.0], [0.06, 0.0]]), 0.05)


def test_quadrotors_wait_lower_in_the_ismc_missions():
    assert load("heterogeneous-ismc").safety_height_m == 0.3
    assert load("heterogeneous-lqr").safety_height_m == 0.5


def test_max_pairwise_distance_is_the_widest_pair():
    from mission.maths.criteria import max_pairwise_distance

    assert max_pairwise_distance(np.array([[0.0, 0.0], [3.0, 4.0], [1.0, 1.0]])) == 5.0
    assert np.isnan(max_pairwise_distance(np.array([[1.0, 2.0]])))
    assert np.isnan(max_pairwise_distance(np.empty((0, 2))))


def test_the_criterion_at_a_thousand_robots_needs_no_n_by_n_matrix():
    """Issue 32: a row of 1000 robots in a touching chain is one group, broken once it is not;
    the whole run is judged an instant at a time (a T × N × N array was 3 GB at the end of a
    6 s, 1000-robot run)."""
    import tracemalloc

    d = Qbot().diameter_m
    chain = np.column_stack((np.arange(1000) * (d + 0.01), np.zeros(1000)))
    broken = chain.copy()
    broken[500:, 0] += 0.2
    tracemalloc.start()
    ok = in_consensus(["rover"] * 1000, np.stack([chain] * 30 + [broken]), 0.05)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert ok[:30].all() and not ok[30] and peak < 50e6
    assert not in_consensus(["rover"] * 2, np.array([[0.0, 0.0], [np.nan, 0.0]]), 0.05)
