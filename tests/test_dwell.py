"""Chapters 5 and 6: neighbour averaging, Φ(t_k), D(t_k), Lemma 5.3 and T_k (5.32)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.maths.graphs import Graph, is_sia, is_stochastic
from mission.maths.linear_agents import Qbot, axis_models, quad_axis, robot_axis
from mission.protocols.heterogeneous import IsmcAveraging, LqrAveraging
from mission.protocols.heterogeneous.dwell import (
    agent_dwell_bound,
    averaging_matrix,
    decay_constants,
    decay_rate,
    dwell_matrix,
    dwell_time_bound,
    fleet_dwell_bound,
    neighbour_averages,
)
from tests.strategies import spanning_tree_graphs


@pytest.mark.parametrize("protocol", [LqrAveraging, IsmcAveraging])
def test_a_vehicles_target_is_its_neighbour_average_by_hand(protocol):
    """(5.18), (6.6) on the graph a vehicle steps on: itself and its neighbours, any weights."""
    star = Graph((1, 2, 3), np.array([[0.0, 0.3, 2.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    z = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    motion = protocol.step(z, star, np.zeros((3, 0)), (), 5.0)[0]
    np.testing.assert_allclose(motion.target(5.0), [1.0, 1.0])
    np.testing.assert_allclose(motion.v0, [0.0, 0.0])
    alone = protocol.step(np.array([[2.0, 1.0]]), Graph((4,), np.zeros((1, 1))), np.zeros((1, 0)), (), 5.0)
    np.testing.assert_allclose(alone.target(5.0)[0], [2.0, 1.0])


def test_averaging_ignores_weights():
    g = Graph.from_edges([1, 2], [(1, 2, 0.025)])
    np.testing.assert_allclose(averaging_matrix(g), [[1.0, 0.0], [0.5, 0.5]])
    np.testing.assert_allclose(dwell_matrix(g, np.ones(2)), averaging_matrix(g))
    np.testing.assert_allclose(neighbour_averages(g, np.array([[0.0, 0.0], [2.0, 2.0]])), [[0, 0], [1, 1]])


def test_dwell_matrix_with_partial_progress():
    g = Graph.from_edges([1, 2], [(1, 2)])
    # agent 2 covers half of the way to (x1 + x2)/2
    np.testing.assert_allclose(dwell_matrix(g, np.array([1.0, 0.5])), [[1.0, 0.0], [0.25, 0.75]])


def test_lemma_5_3_constants_of_a_scalar_decay():
    a = np.array([[-2.0]])
    assert decay_rate(a) == pytest.approx(2.0)
    assert decay_constants(a, 1.0) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        decay_constants(a, 2.5)
    with pytest.raises(ValueError):
        decay_rate(np.array([[0.0]]))


def test_lemma_5_3_bound_holds_for_the_robot():
    a_hat = robot_axis().closed_loop
    mu = 0.5 * decay_rate(a_hat)
    h = decay_constants(a_hat, mu)
    assert h >= 1.0
    from scipy.linalg import expm

    for t in np.linspace(0.0, 20.0, 201):
        assert np.linalg.norm(expm(a_hat * t), 2) <= h * np.exp(-mu * t) * (1 + 1e-9)


def test_agent_dwell_bound_scalar_by_hand():
    a = np.array([[-1.0]])
    # At rest: T = min over μ of ln(d H)/μ with H = 1, i.e. ln d at the largest μ on the grid.
    assert agent_dwell_bound(a, 1.0, 1.0, 1) == 0.0
    assert agent_dwell_bound(a, 1.0, 1.0, 2) == pytest.approx(np.log(2) / 0.98)
    assert agent_dwell_bound(a, 1.0, 1.0, 0) == 0.0
    assert agent_dwell_bound(a, 0.0, 0.0, 3) == 0.0


def test_dwell_bound_guarantees_5_29():
    """After T_(i)k the agent is closer to its target than |x̄ − x̃| / d (5.29)."""
    from scipy.linalg import expm

    model = quad_axis("x")
    a_hat = model.closed_loop
    error = np.array([0.8, 0.1, 0.02, 0.0, 0.0])
    d = 3
    t = agent_dwell_bound(a_hat, float(np.linalg.norm(error)), abs(error[0]), d)
    later = expm(a_hat * t) @ error
    assert abs(later[0]) < abs(error[0]) / d


def test_rotation_time_and_t_k():
    assert Qbot().max_rotation_time_s(0.2) == pytest.approx(np.pi * 0.34 / 0.8)
    assert dwell_time_bound(np.array([1.0, 2.5]), 1.3) == pytest.approx(3.8)
    g = Graph.from_edges([1, 2], [(1, 2)])
    models = [axis_models("rover"), axis_models("quad")]
    at_rest = fleet_dwell_bound(g, models, np.array([[0.0, 0.0], [1.0, 1.0]]), None, 0.0)
    # Only the quadrotor (d = 1) has a neighbour; at rest its error is its 0.5 m to the target.
    expected = max(agent_dwell_bound(quad_axis(ax).closed_loop, 0.5, 0.5, 1) for ax in ("x", "y"))
    assert at_rest == pytest.approx(expected) and at_rest > 0
    moving = [
        [np.array([0.0, 0.0]), np.array([0.0, 0.0])],
        [np.array([1.0, 0.5, 0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0, 0.0])],
    ]
    assert fleet_dwell_bound(g, models, np.array([[0.0, 0.0], [1.0, 1.0]]), moving, 0.0) > 0.0


def test_linear_models():
    robot = robot_axis()
    np.testing.assert_allclose(robot.k, [[1.0, np.sqrt(2.0)]])  # LQR of a double integrator, Q = diag(1, 0)
    for model in (robot, quad_axis("x"), quad_axis("y")):
        assert np.linalg.eigvals(model.closed_loop).real.max() < 0
    assert quad_axis("x").a[1, 2] == pytest.approx(9.81)
    assert quad_axis("y").a[1, 2] == pytest.approx(-9.81)
    assert quad_axis("x").a[3, 4] == pytest.approx(2 * 120 * 0.2 / 0.03)
    with pytest.raises(ValueError):
        axis_models("boat")


@given(spanning_tree_graphs(max_agents=6), st.integers(0, 2**16))
@settings(max_examples=40, deadline=None)
def test_phi_and_d_stochastic_and_products_converge(g, seed):
    """Theorems 5.1 and 6.1: Φ(t_k) with 0 < ρ_i < (d_i+1)/d_i and D(t_k) are stochastic with a
    positive diagonal and SIA; their products converge to rank one."""
    rng = np.random.default_rng(seed)
    d = g.neighbour_counts()
    product = np.eye(g.size)
    for k in range(5000):
        rho = rng.uniform(0.2, 1.0, g.size) * np.where(d > 0, (d + 1) / np.maximum(d, 1), 1.0)
        phi = dwell_matrix(g, rho)
        if k < 50:
            assert is_stochastic(phi) and np.diag(phi).min() > 0
        product = phi @ product
        if k % 50 == 49 and np.ptp(product, axis=0).max() < 1e-6:
            break
    assert np.ptp(product, axis=0).max() < 1e-6
    big_d = averaging_matrix(g)
    assert is_stochastic(big_d) and np.diag(big_d).min() > 0 and is_sia(big_d, tol=1e-9)
