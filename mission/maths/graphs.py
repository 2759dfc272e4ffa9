"""Directed weighted communication graphs over agent ids (thesis Section 3.2).

Information flows from agent j to agent i when a_ij > 0: j is a neighbour of i,
i ∈ successors of j. Rows of the adjacency matrix belong to receivers, columns to
senders, so the Laplacian L = D − A (l_ii = Σ_j a_ij, l_ij = −a_ij) acts on a stacked
state vector as in (3.3).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np

#: Default numerical tolerance for symmetry, row sums and limits.
TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class Graph:
    """A directed weighted graph G = (V, E, A) over agent ids.

    Parameters
    ----------
    ids
        Agent ids in the order used by every matrix of this graph.
    adjacency
        A = [a_ij], shape (N, N), a_ij ≥ 0 the weight of the edge j → i, a_ii = 0.
    """

    ids: tuple[int, ...]
    adjacency: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        a = np.array(self.adjacency, dtype=float)
        n = len(self.ids)
        if a.shape != (n, n):
            raise ValueError(f"adjacency must be {n}×{n}, got {a.shape}")
        if len(set(self.ids)) != n:
            raise ValueError(f"agent ids must be distinct: {self.ids}")
        if (a < 0).any():
            raise ValueError("adjacency weights must be non-negative")
        if np.diag(a).any():
            raise ValueError("no agent is its own neighbour (a_ii = 0)")
        a.setflags(write=False)
        object.__setattr__(self, "ids", tuple(int(i) for i in self.ids))
        object.__setattr__(self, "adjacency", a)

    @classmethod
    def from_edges(
        cls,
        ids: Sequence[int],
        edges: Iterable[tuple[int, int] | tuple[int, int, float]],
        undirected: bool = False,
    ) -> Graph:
        """Build a graph from ``(from j, to i[, weight a_ij])`` triples (weight 1 by default).

        With ``undirected`` every edge also runs the other way with the same weight.
        """
        index = {agent: n for n, agent in enumerate(ids)}
        a = np.zeros((len(ids), len(ids)))
        for edge in edges:
            j, i = edge[0], edge[1]
            w = float(edge[2]) if len(edge) > 2 else 1.0
            a[index[i], index[j]] = w
            if undirected:
                a[index[j], index[i]] = w
        return cls(tuple(ids), a)

    @property
    def size(self) -> int:
        """N, the number of agents."""
        return len(self.ids)

    def index(self, agent: int) -> int:
        """Row/column of ``agent`` in this graph's matrices."""
        return self.ids.index(agent)

    def edges(self) -> list[tuple[int, int, float]]:
        """All edges as ``(from j, to i, a_ij)``."""
        rows, cols = np.nonzero(self.adjacency)
        return [(self.ids[j], self.ids[i], float(self.adjacency[i, j])) for i, j in zip(rows, cols)]

    def neighbours(self, agent: int) -> tuple[int, ...]:
        """N_i: the agents whose information ``agent`` receives."""
        row = self.adjacency[self.index(agent)]
        return tuple(self.ids[j] for j in np.flatnonzero(row))

    def in_degree(self) -> np.ndarray:
        """Weighted in-degrees Σ_j a_ij (the Laplacian's diagonal), shape (N,)."""
        degrees: np.ndarray = self.adjacency.sum(axis=1)
        return degrees

    def neighbour_counts(self) -> np.ndarray:
        """d_i, the number of neighbours of each agent (5.18), shape (N,)."""
        counts: np.ndarray = (self.adjacency > 0).sum(axis=1)
        return counts

    def laplacian(self) -> np.ndarray:
        """L = D − A with l_ii = Σ_j a_ij and l_ij = −a_ij (Section 3.2)."""
        laplacian: np.ndarray = np.diag(self.in_degree()) - self.adjacency
        return laplacian

    def unweighted(self) -> Graph:
        """The same edges with weight 1: the graph the averaging rules (5.18), (6.6) use."""
        return Graph(self.ids, (self.adjacency > 0).astype(float))

    def _reachable_from(self, start: int) -> set[int]:
        seen = {start}
        queue = deque([start])
        successors = self.adjacency.T > 0  # successors[j, i]: j → i
        while queue:
            j = queue.popleft()
            for i in np.flatnonzero(successors[j]):
                if i not in seen:
                    seen.add(int(i))
                    queue.append(int(i))
        return seen

    def spanning_tree_roots(self) -> tuple[int, ...]:
        """Every agent from which a directed path reaches all the others."""
        n = self.size
        return tuple(self.ids[r] for r in range(n) if len(self._reachable_from(r)) == n)

    def spanning_tree_root(self) -> int | None:
        """A root of a directed spanning tree (the smallest id), or None if there is none."""
        roots = self.spanning_tree_roots()
        return roots[0] if roots else None

    def has_spanning_tree(self) -> bool:
        """Whether some agent's information reaches every agent."""
        return self.spanning_tree_root() is not None

    def is_undirected(self, tol: float = TOLERANCE) -> bool:
        """Whether a_ij = a_ji for every pair (Section 4.2)."""
        return bool(np.allclose(self.adjacency, self.adjacency.T, atol=tol, rtol=0.0))

    def is_connected(self) -> bool:
        """Whether the graph is connected when edge directions are ignored.

        For an undirected graph this is the connectivity of Section 4.2.
        """
        if self.size == 0:
            return False
        symmetric = Graph(self.ids, self.adjacency + self.adjacency.T)
        return len(symmetric._reachable_from(0)) == self.size

    def laplacian_eigenvalues(self) -> np.ndarray:
        """λ_1 ≤ … ≤ λ_N of the symmetric Laplacian of an undirected graph."""
        if not self.is_undirected():
            raise ValueError("Laplacian eigenvalues λ_2, λ_N are defined here for undirected graphs only")
        return np.linalg.eigvalsh(self.laplacian())

    def lambda_2(self) -> float:
        """λ_2, the algebraic connectivity (Lemma 4.1); > 0 iff connected."""
        return float(self.laplacian_eigenvalues()[1]) if self.size > 1 else 0.0

    def lambda_max(self) -> float:
        """λ_N, the largest Laplacian eigenvalue, used in (4.11)."""
        return float(self.laplacian_eigenvalues()[-1])

    def without(self, dropped: Iterable[int]) -> Graph:
        """The subgraph induced by the agents that remain when ``dropped`` leave."""
        gone = set(dropped)
        keep = [n for n, agent in enumerate(self.ids) if agent not in gone]
        return Graph(tuple(self.ids[n] for n in keep), self.adjacency[np.ix_(keep, keep)])

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Graph)
            and self.ids == other.ids
            and bool(np.array_equal(self.adjacency, other.adjacency))
        )

    def __hash__(self) -> int:
        return hash((self.ids, self.adjacency.tobytes()))


def union(graphs: Sequence[Graph]) -> Graph:
    """The union graph over the same agents: an edge wherever any graph has one.

    Weights add, so the union's Laplacian is the sum of the Laplacians.
    """
    if not graphs:
        raise ValueError("union of no graphs")
    ids = graphs[0].ids
    if any(g.ids != ids for g in graphs):
        raise ValueError("union needs graphs over the same agents in the same order")
    return Graph(ids, cast(np.ndarray, sum(g.adjacency for g in graphs)))  # not sum's 0: graphs is not empty


def is_stochastic(m: np.ndarray, tol: float = TOLERANCE) -> bool:
    """Whether ``m`` is non-negative with every row summing to 1 (Section 3.2)."""
    m = np.asarray(m, dtype=float)
    return bool(
        m.ndim == 2
        and m.shape[0] == m.shape[1]
        and (m >= -tol).all()
        and np.allclose(m.sum(axis=1), 1.0, atol=tol, rtol=0.0)
    )


def sia_limit(m: np.ndarray, tol: float = 1e-9, max_squarings: int = 64) -> np.ndarray | None:
    """The row c with lim M^k = 1 cᵀ if the stochastic matrix M is SIA, else None.

    Numerical test: M is squared repeatedly (M^(2^s)) until all rows agree to ``tol``;
    a periodic or decomposable M never gets there within ``max_squarings``.
    """
    p = np.asarray(m, dtype=float)
    if not is_stochastic(p, tol=max(tol, TOLERANCE)):
        raise ValueError("SIA is defined for stochastic matrices")
    for _ in range(max_squarings + 1):
        if np.ptp(p, axis=0).max() <= tol:
            limit: np.ndarray = p.mean(axis=0)
            return limit
        p = p @ p
    return None


def is_sia(m: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether the stochastic matrix M is stochastic, indecomposable and aperiodic."""
    return sia_limit(m, tol=tol) is not None


def matrix_graph(m: np.ndarray, ids: Sequence[int] | None = None, tol: float = TOLERANCE) -> Graph:
    """The directed graph associated with a non-negative matrix (edge j → i where m_ij > 0, i ≠ j)."""
    m = np.asarray(m, dtype=float)
    a = np.where(m > tol, m, 0.0)
    np.fill_diagonal(a, 0.0)
    return Graph(tuple(ids) if ids is not None else tuple(range(1, m.shape[0] + 1)), a)
