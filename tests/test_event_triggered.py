"""Chapter 4: the integral-type trigger, check instants, Theorem 4.1's bounds."""

import numpy as np
import pytest

from mission.protocols.event_triggered.trigger import (
    EventTrigger,
    check_instants,
    delay_condition,
    event_control,
    rendezvous_limits,
    rendezvous_margin,
)


def test_check_instants_every_h_from_own_offset():
    np.testing.assert_allclose(check_instants(1.0, 4.0, 20.0), [5.0, 9.0, 13.0, 17.0])
    np.testing.assert_allclose(check_instants(2.2, 4.0, 10.2), [6.2, 10.2])
    assert len(check_instants(0.0, 4.0, 3.9)) == 0


def test_event_control_is_minus_the_disagreement():
    u = event_control(np.array([1.0, 0.0]), np.array([[0.0, 0.0], [1.0, 2.0]]), np.array([0.5, 0.25]))
    np.testing.assert_allclose(u, [-0.5, 0.5])


def test_trigger_fires_per_axis_by_hand():
    trig = EventTrigger(h_s=4.0, sigma=2.4, broadcast=np.zeros(2))
    trig.integrating[:] = True
    trig.accumulate(np.array([1.0, 0.5]), 4.0)
    # thresholds σ √(∫u²/h): x 2.4·√(4/4) = 2.4, y 2.4·√(1/4) = 1.2
    np.testing.assert_allclose(trig.threshold(), [2.4, 1.2])
    fired = trig.check(np.array([3.0, 1.0]))
    np.testing.assert_array_equal(fired, [True, False])
    np.testing.assert_allclose(trig.broadcast, [3.0, 0.0])
    # The fired axis waits for its delivery before integrating again.
    np.testing.assert_array_equal(trig.integrating, [False, True])
    trig.accumulate(np.array([1.0, 1.0]), 0.5)
    np.testing.assert_allclose(trig.integral, [0.0, 0.5])
    trig.delivered(np.array([True, False]))
    np.testing.assert_array_equal(trig.integrating, [True, True])


def test_trigger_never_fires_at_rest():
    trig = EventTrigger(h_s=4.0, sigma=2.4, broadcast=np.array([0.3, -0.2]))
    assert not trig.check(np.array([0.3, -0.2])).any()


def test_steady_motion_fires_every_check_with_the_thesis_h_and_sigma():
    """An integrator moving at constant |u| covers h|u| between checks, against σ|u|√((h−τ)/h)."""
    h, sigma, u, tau = 4.0, 2.4, 0.01, 0.3
    trig = EventTrigger(h, sigma, np.zeros(2))
    x = np.zeros(2)
    fired_count = 0
    for _ in range(10):
        trig.accumulate(np.array([u, 0.0]), h - tau)
        x += np.array([u * h, 0.0])
        fired = trig.check(x)
        fired_count += fired[0]
        trig.delivered(fired)
    assert fired_count == 10
    assert h * u > sigma * u * np.sqrt((h - tau) / h)


def test_theorem_4_1_numbers_for_the_thesis_experiment():
    left, right = rendezvous_margin(4.0, 2.4, 0.0854)
    assert left == pytest.approx(11.6)
    assert right == pytest.approx(11.71, abs=0.01)
    assert left < right
    assert delay_condition(3.0, 0.6, 4.0)
    assert not delay_condition(3.5, 0.6, 4.0)
    assert rendezvous_margin(4.0, 2.4, 0.0)[1] == float("inf")


def test_where_4_11_turns():
    """(4.11) at the thesis's h = 4 s admits σ < 2.47 (Section 4.5 uses 2.4), and at its σ, h < 4.06 s."""
    sigma, h = rendezvous_limits(4.0, 2.4, 0.0854)
    assert sigma == pytest.approx(2.47, abs=0.01) and h == pytest.approx(4.05, abs=0.01)
    assert rendezvous_margin(4.0, sigma, 0.0854)[0] == pytest.approx(rendezvous_margin(4.0, sigma, 0.0854)[1])
    assert rendezvous_margin(h, 2.4, 0.0854)[0] == pytest.approx(rendezvous_margin(h, 2.4, 0.0854)[1])


def test_event_network_controls_are_each_agents_own_rule():
    """The network's vectorised (4.2) equals what every agent computes from the values it holds."""
    from mission.maths.graphs import Graph
    from mission.maths.network import NetworkModel
    from mission.protocols.event_triggered.trigger import EventNetwork

    graph = Graph.from_edges([1, 2, 3, 4], [(1, 3, 0.025), (1, 4, 0.025), (2, 3, 0.025)], undirected=True)
    net = EventNetwork(graph, [0.0, 1.0, 2.2, 3.0], 4.0, 2.4, NetworkModel(0.6, seed=3), until_s=40.0)
    x = np.array([[-1.0, 1.2], [1.1, 0.9], [0.8, -1.1], [-1.2, -0.7]])
    u = np.zeros_like(x)
    t = 0.0
    while (t_next := net.next_time()) is not None:
        x = x + (t_next - t) * u
        net.accumulate(u, t_next - t)
        t = t_next
        net.process(t, x)
        u = net.controls()
        active = graph.adjacency * (net.received & net.received.T)
        for i in range(4):
            np.testing.assert_allclose(u[i], event_control(net.seen[i, i], net.seen[i], active[i]), atol=1e-15)
    assert all(net.broadcasts[i] >= 1 for i in graph.ids)
    assert sum(e["kind"] == "delivery" for e in net.events) > 0
    np.testing.assert_allclose(x.mean(axis=0), [-0.075, 0.075], atol=1e-12)
