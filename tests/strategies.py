"""Hypothesis strategies shared by the property tests: graphs with spanning trees."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from mission.maths.graphs import Graph


@st.composite
def spanning_tree_graphs(draw, min_agents: int = 2, max_agents: int = 7, weighted: bool = True) -> Graph:
    """A random directed graph that has a spanning tree: a random tree plus extra edges."""
    n = draw(st.integers(min_agents, max_agents))
    ids = tuple(range(1, n + 1))
    order = draw(st.permutations(range(n)))
    weight = st.floats(0.1, 3.0) if weighted else st.just(1.0)
    a = np.zeros((n, n))
    for pos in range(1, n):
        parent = order[draw(st.integers(0, pos - 1))]
        a[order[pos], parent] = draw(weight)
    extra = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=n * 2))
    for i, j in extra:
        if i != j:
            a[i, j] = draw(weight)
    return Graph(ids, a)


@st.composite
def connected_undirected_graphs(draw, min_agents: int = 2, max_agents: int = 6) -> Graph:
    """A random connected undirected weighted graph."""
    g = draw(spanning_tree_graphs(min_agents, max_agents))
    a = np.maximum(g.adjacency, g.adjacency.T)
    return Graph(g.ids, a)
