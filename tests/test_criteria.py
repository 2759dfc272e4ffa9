"""The consensus criterion shared by the simulator and the ground station."""

import numpy as np

from mission.maths.criteria import in_consensus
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
