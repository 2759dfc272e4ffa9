"""Graphs, Laplacians, spanning trees, eigenvalues, SIA (Section 3.2, 4.2)."""

import numpy as np
import pytest
from hypothesis import given

from mission.maths.graphs import Graph, is_sia, is_stochastic, matrix_graph, sia_limit, union
from tests.strategies import spanning_tree_graphs

CH4_EDGES = [(1, 3, 0.025), (1, 4, 0.025), (2, 3, 0.025)]


def ch4_graph() -> Graph:
    return Graph.from_edges([1, 2, 3, 4], CH4_EDGES, undirected=True)


def test_ch4_laplacian_is_the_thesis_matrix():
    expected = np.array(
        [
            [0.05, 0, -0.025, -0.025],
            [0, 0.025, -0.025, 0],
            [-0.025, -0.025, 0.05, 0],
            [-0.025, 0, 0, 0.025],
        ]
    )
    np.testing.assert_allclose(ch4_graph().laplacian(), expected)


def test_ch4_eigenvalues():
    g = ch4_graph()
    assert g.lambda_max() == pytest.approx(0.0854, abs=5e-5)
    assert 1 / g.lambda_max() == pytest.approx(11.72, abs=5e-3)
    # By hand: the path 4–1–3–2 with weight w has eigenvalues 2w(1 − cos(kπ/4)).
    assert g.lambda_2() == pytest.approx(0.025 * (2 - np.sqrt(2)))
    assert g.lambda_max() == pytest.approx(0.025 * (2 + np.sqrt(2)))


def test_edge_direction_from_j_to_i():
    g = Graph.from_edges([1, 2, 3], [(1, 2, 0.5)])
    assert g.adjacency[g.index(2), g.index(1)] == 0.5
    assert g.neighbours(2) == (1,)
    assert g.neighbours(1) == ()
    np.testing.assert_allclose(g.in_degree(), [0, 0.5, 0])
    assert g.edges() == [(1, 2, 0.5)]


def test_default_weight_is_one_and_undirected_doubles():
    g = Graph.from_edges([1, 2], [(1, 2)], undirected=True)
    np.testing.assert_allclose(g.adjacency, [[0, 1], [1, 0]])
    assert g.is_undirected() and g.is_connected()


def test_spanning_tree_root_of_chain_and_none():
    chain = Graph.from_edges([1, 2, 3, 4], [(1, 2), (2, 3), (3, 4)])
    assert chain.spanning_tree_root() == 1
    assert chain.spanning_tree_roots() == (1,)
    two_roots = Graph.from_edges([1, 2, 3], [(1, 3), (2, 3)])
    assert two_roots.spanning_tree_root() is None
    assert not two_roots.has_spanning_tree()
    cycle = Graph.from_edges([5, 6, 7], [(5, 6), (6, 7), (7, 5)])
    assert cycle.spanning_tree_roots() == (5, 6, 7)


def test_directed_graph_connectivity_ignores_direction():
    g = Graph.from_edges([1, 2, 3], [(1, 2), (3, 2)])
    assert g.is_connected() and not g.has_spanning_tree() and not g.is_undirected()
    assert not Graph.from_edges([1, 2, 3], [(1, 2)]).is_connected()


def test_eigenvalues_need_undirected_graph():
    with pytest.raises(ValueError):
        Graph.from_edges([1, 2], [(1, 2)]).lambda_max()


def test_disconnected_graph_has_zero_lambda_2():
    g = Graph.from_edges([1, 2, 3, 4], [(1, 2), (3, 4)], undirected=True)
    assert g.lambda_2() == pytest.approx(0.0, abs=1e-12)


def test_union_adds_weights_and_can_create_a_tree():
    a = Graph.from_edges([1, 2, 3], [(1, 2, 1.0)])
    b = Graph.from_edges([1, 2, 3], [(2, 3, 2.0), (1, 2, 0.5)])
    u = union([a, b])
    assert u.adjacency[1, 0] == 1.5 and u.adjacency[2, 1] == 2.0
    assert not a.has_spanning_tree() and u.has_spanning_tree()
    with pytest.raises(ValueError):
        union([a, Graph.from_edges([1, 2], [])])


def test_dropping_an_agent_may_break_the_tree():
    chain = Graph.from_edges([1, 2, 3, 4], [(1, 2), (2, 3), (3, 4)])
    assert chain.without([4]).spanning_tree_root() == 1
    broken = chain.without([2])
    assert broken.ids == (1, 3, 4)
    assert broken.spanning_tree_root() is None
    assert Graph.from_edges([1, 2, 3], [(1, 2), (1, 3), (2, 3)]).without([2]).has_spanning_tree()


def test_invalid_graphs_are_refused():
    with pytest.raises(ValueError):
        Graph((1, 2), np.array([[0, -1], [0, 0]]))
    with pytest.raises(ValueError):
        Graph((1, 2), np.array([[1, 0], [0, 0]]))
    with pytest.raises(ValueError):
        Graph((1, 1), np.zeros((2, 2)))
    with pytest.raises(ValueError):
        Graph((1, 2), np.zeros((3, 3)))


def test_sia_examples():
    assert is_sia(np.array([[0.5, 0.5], [0.0, 1.0]]))
    np.testing.assert_allclose(sia_limit(np.array([[0.5, 0.5], [0.0, 1.0]])), [0, 1], atol=1e-9)
    assert not is_sia(np.array([[0.0, 1.0], [1.0, 0.0]]))  # periodic
    assert not is_sia(np.eye(3))  # decomposable
    with pytest.raises(ValueError):
        is_sia(np.array([[0.5, 0.6], [0.0, 1.0]]))


def test_stochastic_test():
    assert is_stochastic(np.array([[1.0, 0.0], [0.3, 0.7]]))
    assert not is_stochastic(np.array([[1.1, -0.1], [0.3, 0.7]]))
    assert not is_stochastic(np.array([[0.5, 0.4], [0.3, 0.7]]))


@given(spanning_tree_graphs())
def test_positive_diagonal_stochastic_with_tree_is_sia(g):
    """Lemma 3.2: a stochastic matrix with a positive diagonal and a spanning tree is SIA."""
    m = np.eye(g.size) - 0.5 * g.laplacian() / g.in_degree().max()
    assert is_stochastic(m)
    assert matrix_graph(m, g.ids).has_spanning_tree()
    assert is_sia(m, tol=1e-8)


@given(spanning_tree_graphs())
def test_laplacian_rows_sum_to_zero(g):
    np.testing.assert_allclose(g.laplacian().sum(axis=1), 0.0, atol=1e-12)
    assert g.spanning_tree_root() is not None
