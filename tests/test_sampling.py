"""Chapter 3 protocols: (3.2)–(3.17), Lemmas 3.1 and 3.5, Theorems 3.1 and 3.2."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.maths.graphs import Graph, is_sia, is_stochastic
from mission.protocols.parts import Motion
from mission.protocols.sampled import FirstOrder, SecondOrder
from mission.protocols.sampled.gains import (
    GainPolicy,
    alpha_bounds,
    first_order_beta_bound,
    first_order_matrix,
    gamma_interval,
    running_fraction,
    second_order_beta_bounds,
    second_order_h,
    second_order_matrix,
    second_order_row_margins,
)
from tests.strategies import spanning_tree_graphs


def local_graph(own: int, neighbours: dict[int, float]) -> Graph:
    """The graph a vehicle steps on: itself (row 0) and its neighbours with a_ij."""
    ids = [own, *neighbours]
    a = np.zeros((len(ids), len(ids)))
    a[0, 1:] = list(neighbours.values())
    return Graph(tuple(ids), a)

MULTIPLES = st.lists(st.integers(1, 6), min_size=1, max_size=4).map(tuple)


def test_first_order_step_by_hand():
    z = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    motion = FirstOrder.step(z, local_graph(1, {2: 1.0, 3: 0.5}), np.zeros((3, 0)), (0.2,), 2.0)[0]
    np.testing.assert_allclose(motion.v0, [0.2, 0.2])  # u_i = −β Σ_j a_ij (x_i − x_j) (3.2)
    np.testing.assert_allclose(motion.target(2.0), [0.4, 0.4])  # x̂_i(t_{k+1}) (3.3)


def test_first_order_vehicle_rule_matches_network_matrix():
    g = Graph.from_edges([1, 2, 3], [(1, 2, 2.0), (2, 3, 1.0), (1, 3, 0.5)])
    x = np.array([[0.0, 1.0], [2.0, -1.0], [1.0, 3.0]])
    beta, period = 0.1, 1.5
    psi = first_order_matrix(g.laplacian(), beta, period)
    for n, agent in enumerate(g.ids):
        nbrs = [g.index(j) for j in g.neighbours(agent)]
        local = local_graph(agent, {j: g.adjacency[n, g.index(j)] for j in g.neighbours(agent)})
        target = FirstOrder.step(x[[n, *nbrs]], local, np.zeros((len(nbrs) + 1, 0)), (beta,), period)[0]
        np.testing.assert_allclose(target.target(period), psi[n] @ x)


def test_lemma_3_1_bound_by_hand():
    g = Graph.from_edges([1, 2, 3], [(1, 2, 2.0), (3, 2, 0.0 + 1.0)])
    # max in-degree 3, period 1.5 s → β < 1/(1.5·3)
    assert first_order_beta_bound(g.laplacian(), 1.5) == pytest.approx(1 / 4.5)
    assert first_order_beta_bound(Graph.from_edges([1, 2], []).laplacian(), 1.0) == float("inf")


def test_lemma_3_1_bound_is_sharp():
    g = Graph.from_edges([1, 2], [(1, 2, 1.0)])
    bound = first_order_beta_bound(g.laplacian(), 2.0)
    assert np.diag(first_order_matrix(g.laplacian(), 0.999 * bound, 2.0)).min() > 0
    assert np.diag(first_order_matrix(g.laplacian(), 1.001 * bound, 2.0)).min() < 0


def test_rho_lambda_scales_rows():
    g = Graph.from_edges([1, 2], [(1, 2, 1.0)])
    psi = first_order_matrix(g.laplacian(), 0.2, 2.0, lam=np.array([1.0, 0.5]))
    np.testing.assert_allclose(psi, [[1.0, 0.0], [0.2, 0.8]])


def test_second_order_update_by_hand():
    motion = Motion.accelerate(np.zeros(2), np.ones(2), np.full(2, 2.0))
    np.testing.assert_allclose(motion.target(0.5), [0.75, 0.75])  # (3.6)
    np.testing.assert_allclose(motion.end_velocity(0.5), [2.0, 2.0])
    z = np.array([[0.0, 0.0, 1.0, 0.0], [1.0, 1.0, 0.0, 0.0]])
    step = SecondOrder.step(z, local_graph(1, {2: 2.0}), np.zeros((2, 0)), (0.1, 0.5), 1.0)[0]
    np.testing.assert_allclose(step.a, [-0.5 + 0.2, 0.2])  # u_i of (3.8)


def test_second_order_matrix_is_the_discretisation():
    g = Graph.from_edges([1, 2, 3], [(1, 2, 1.0), (2, 3, 0.7), (3, 1, 0.2)])
    lap = g.laplacian()
    rng = np.random.default_rng(0)
    x, v = rng.normal(size=3), rng.normal(size=3)
    alpha, beta, period = 0.8, 0.05, 1.5
    zero = np.zeros(3)  # the y axis, at rest
    motion = SecondOrder.step(np.c_[x, zero, v, zero], g, np.zeros((3, 0)), (beta, alpha), period)
    pos, vel = motion.target(period)[:, 0], motion.end_velocity(period)[:, 0]
    np.testing.assert_allclose(second_order_matrix(lap, alpha, beta, period) @ np.r_[x, v], np.r_[pos, vel])


def test_gamma_interval_and_alpha_bounds_by_hand():
    assert gamma_interval((2, 3, 4)) == (1.0, 1.5)
    low, high = alpha_bounds(2, 4, 0.5)
    assert (low, high) == (0.5, 0.75)
    # The upper bound as printed in (3.16), m_{k-1} / (m_k² h), lies below the lower one.
    assert 2 / (4**2 * 0.5) < low


def test_3_17_by_hand():
    lap = Graph.from_edges([1, 2], [(1, 2, 1.0)]).laplacian()
    b1, b2 = second_order_beta_bounds(lap, m_prev=2, m=4, h_s=0.5, gamma=1.25)
    # β̂1 = 2[m_k(1−γ) + m_{k−1}] / (m_{k−1} (m_k h)² l_ii) = 2·1 / (2·4·1)
    assert b1 == pytest.approx(0.25)
    # β̂2 = −2(1−γ) / ((m_k h)² l_ii) = 0.5 / 4
    assert b2 == pytest.approx(0.125)



def test_3_17_where_lemma_3_4_excludes_gamma_2():
    """α_{k−1} m_{k−1} h = 2 makes Π_{k−1,12} singular: no β_k is guaranteed, and the
    checker and the simulator go on (they divided by zero there)."""
    lap = Graph.from_edges([1, 2], [(1, 2, 1.0)]).laplacian()
    b1, b2 = second_order_beta_bounds(lap, m_prev=4, m=2, h_s=0.5, gamma=1.0, gamma_prev=2.0)
    assert b1 == 0.0 and b2 == 0.0
    gains = GainPolicy(0.5, (2, 3, 4), beta=0.05, alpha=1.0).second_order(lap, 4, 2)
    assert gains.beta == 0.05 and gains.beta_bound == 0.0

def test_auto_gains_respect_their_bounds():
    lap = Graph.from_edges([1, 2, 3], [(1, 2), (2, 3)]).laplacian()
    policy = GainPolicy(0.5, (2, 3, 4))
    assert policy.gamma == pytest.approx(1.25)
    g = policy.second_order(lap, 2, 4)
    assert g.alpha == pytest.approx(1.25 / 2.0)
    assert g.alpha_bounds[0] < g.alpha < g.alpha_bounds[1]
    assert 0 < g.beta < g.beta_bound
    f = policy.first_order(lap, 3)
    assert f.beta == pytest.approx(0.5 * f.beta_bound)
    assert GainPolicy(0.5, (2,), beta=0.3).first_order(lap, 2).beta == 0.3


def _psd_checks(psi1, psi2, h_k):
    assert np.diag(psi1).min() > 0 and np.diag(psi2).min() > 0
    assert psi1.min() >= -1e-12 and psi2.min() >= -1e-12
    assert is_stochastic(h_k, tol=1e-9)


@given(
    st.lists(spanning_tree_graphs(max_agents=5, weighted=False), min_size=1, max_size=3),
    MULTIPLES,
    st.floats(0.1, 1.0),
    st.floats(0.2, 0.95),
    st.integers(0, 2**16),
)
@settings(max_examples=40, deadline=None)
def test_first_order_products_reach_consensus(graphs, multiples, h, fraction, seed):
    """Lemma 3.1 and Theorem 3.1: Ψ_k stochastic with positive diagonal; products → 1cᵀ."""
    n = graphs[0].size
    graphs = [Graph(graphs[0].ids, g.adjacency[:n, :n]) if g.size >= n else None for g in graphs]
    graphs = [g for g in graphs if g is not None and g.has_spanning_tree()] or [None]
    if graphs[0] is None:
        return
    rng = np.random.default_rng(seed)
    product = np.eye(n)
    for k in range(4000):
        g = graphs[rng.integers(len(graphs))]
        period = multiples[rng.integers(len(multiples))] * h
        beta = fraction * first_order_beta_bound(g.laplacian(), period)
        psi = first_order_matrix(g.laplacian(), beta, period)
        assert is_stochastic(psi) and np.diag(psi).min() > 0
        if k < len(graphs):
            assert is_sia(psi, tol=1e-7)
        product = psi @ product
        if k % 50 == 49 and np.ptp(product, axis=0).max() < 1e-6:
            break
    assert np.ptp(product, axis=0).max() < 1e-6


def _same_size(graphs):
    n = min(g.size for g in graphs)
    trimmed = [Graph(tuple(range(1, n + 1)), g.adjacency[:n, :n]) for g in graphs]
    return [g for g in trimmed if g.has_spanning_tree()]


@given(
    st.lists(spanning_tree_graphs(max_agents=6), min_size=1, max_size=3),
    MULTIPLES,
    st.floats(0.05, 2.0),
    st.integers(0, 2**16),
)
@settings(max_examples=60, deadline=None)
def test_lemma_3_5_auto_gains_keep_h_stochastic(graphs, multiples, h, seed):
    """(3.16)–(3.17) with the auto gains: Ψ_k1, Ψ_k2 ≥ 0 with positive diagonals, H_k stochastic,
    for any sequence of graphs and multiples."""
    graphs = _same_size(graphs)
    if not graphs:
        return
    policy = GainPolicy(h, multiples)
    rng = np.random.default_rng(seed)
    pi_prev, m_prev = None, None
    for _ in range(30):
        g = graphs[rng.integers(len(graphs))]
        m = multiples[rng.integers(len(multiples))]
        gains = policy.second_order(g.laplacian(), m if m_prev is None else m_prev, m)
        pi = second_order_matrix(g.laplacian(), gains.alpha, gains.beta, m * h)
        if pi_prev is not None:
            _psd_checks(*second_order_h(pi_prev, pi))
        pi_prev, m_prev = pi, m


@given(
    st.lists(spanning_tree_graphs(max_agents=5, weighted=False), min_size=1, max_size=2),
    MULTIPLES,
    st.floats(0.1, 1.0),
    st.integers(0, 2**16),
)
@settings(max_examples=25, deadline=None)
def test_theorem_3_2_products_rank_one(graphs, multiples, h, seed):
    """With every graph held for three samples the products of H_k converge to rank one,
    positions agree and velocities vanish (Theorem 3.2, Lemma 3.4)."""
    graphs = _same_size(graphs)
    if not graphs:
        return
    n = graphs[0].size
    policy = GainPolicy(h, multiples)
    rng = np.random.default_rng(seed)
    product = np.eye(2 * n)
    state = np.r_[rng.normal(size=n), np.zeros(n)]
    pi_prev, m_prev = None, None
    for k in range(5000):
        g = graphs[(k // 3) % len(graphs)]
        m = multiples[rng.integers(len(multiples))]
        gains = policy.second_order(g.laplacian(), m if m_prev is None else m_prev, m)
        pi = second_order_matrix(g.laplacian(), gains.alpha, gains.beta, m * h)
        if pi_prev is not None:
            product = second_order_h(pi_prev, pi)[2] @ product
        state = pi @ state
        pi_prev, m_prev = pi, m
        if k % 50 == 49 and np.ptp(product, axis=0).max() < 1e-6:
            break
    assert np.ptp(product, axis=0).max() < 1e-6
    assert np.ptp(state[:n]) < 1e-4 * max(1.0, np.abs(state[:n]).max())
    assert np.abs(state[n:]).max() < 1e-4


def test_running_fraction_is_lemma_3_5s_rho():
    """ρ_i = (m_k h − ΔT) / (m_k h): a 0.534 s turn in a 3 s period leaves 0.822 of it."""
    assert running_fraction(3.0, 0.534) == pytest.approx(0.822)
    assert running_fraction(2.0, 0.0) == 1.0


@settings(max_examples=60, deadline=None)
@given(
    prev=spanning_tree_graphs(max_agents=5), now=spanning_tree_graphs(max_agents=5),
    gains=st.tuples(*[st.floats(0.05, 2.0)] * 4), periods=st.tuples(st.floats(0.3, 4.0), st.floats(0.3, 4.0)),
    rho=st.lists(st.floats(0.05, 1.0), min_size=10, max_size=10),
)
def test_row_margins_are_the_entries_of_psi_k1_and_psi_k2(prev, now, gains, periods, rho):
    """The closed form of :func:`second_order_row_margins` against (3.11)–(3.12) computed
    with matrices, for every row, its own degrees and a ρ_i of its own."""
    n = min(prev.size, now.size)
    lp, lk = prev.laplacian()[:n, :n], now.laplacian()[:n, :n]
    lp, lk = lp - np.diag(lp.sum(axis=1)), lk - np.diag(lk.sum(axis=1))  # Laplacians of the induced subgraphs
    alpha_prev, beta_prev, alpha, beta = gains
    rho_prev, rho_now = np.array(rho[:n]), np.array(rho[5:5 + n])
    pi_prev = second_order_matrix(lp, alpha_prev, beta_prev, periods[0], rho_prev)
    tau_prev = rho_prev * periods[0]
    if np.abs(tau_prev - 0.5 * alpha_prev * tau_prev**2).min() < 1e-6:
        return  # Lemma 3.4's excluded case: Π_{k−1,12} is singular
    psi1, psi2, _ = second_order_h(pi_prev, second_order_matrix(lk, alpha, beta, periods[1], rho_now))
    for i in range(n):
        diag1, off, diag2 = second_order_row_margins(alpha_prev, beta_prev, tau_prev[i], lp[i, i],
                                                     alpha, beta, rho_now[i] * periods[1], lk[i, i])
        scale = 1.0 + np.abs(psi1).max() + np.abs(psi2).max()
        assert diag1 == pytest.approx(psi1[i, i], abs=1e-9 * scale)
        assert diag2 == pytest.approx(psi2[i, i], abs=1e-9 * scale)
        for j in range(n):
            if j != i:
                assert psi2[i, j] == pytest.approx(-lp[i, j] * beta_prev * tau_prev[i] * off, abs=1e-9 * scale)
