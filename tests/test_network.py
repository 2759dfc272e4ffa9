"""The network model: bounded delays, losses, who hears whom."""

import pytest

from mission.maths.graphs import Graph
from mission.maths.network import NetworkModel

G = Graph.from_edges([1, 2, 3, 4], [(1, 2), (1, 3), (2, 1), (4, 1)])


def test_receivers_are_the_out_neighbours_with_one_delay():
    net = NetworkModel(max_delay_s=0.6, seed=1)
    b = net.broadcast(1, 10.0, G)
    assert [d.receiver for d in b.deliveries] == [2, 3]
    assert 0.0 <= b.delay_s <= 0.6
    assert {d.arrival_s for d in b.deliveries} == {10.0 + b.delay_s}
    assert net.broadcast(3, 1.0, G).deliveries == ()


def test_delays_stay_in_bounds_and_are_seeded():
    a = NetworkModel(max_delay_s=0.6, min_delay_s=0.1, seed=5)
    b = NetworkModel(max_delay_s=0.6, min_delay_s=0.1, seed=5)
    da = [a.broadcast(1, t, G).delay_s for t in range(500)]
    db = [b.broadcast(1, t, G).delay_s for t in range(500)]
    assert da == db
    assert min(da) >= 0.1 and max(da) <= 0.6
    assert max(da) - min(da) > 0.4
    assert NetworkModel(max_delay_s=0.6, seed=6).broadcast(1, 0, G).delay_s != da[0]


def test_losses_follow_their_probability():
    net = NetworkModel(loss_probability=0.3, seed=2)
    lost = sum(len(net.broadcast(1, t, G).lost) for t in range(2000))
    assert lost / 4000 == pytest.approx(0.3, abs=0.03)
    assert all(not NetworkModel(seed=2).broadcast(1, t, G).lost for t in range(100))


@pytest.mark.parametrize(
    "kwargs", [{"max_delay_s": -1.0}, {"max_delay_s": 0.1, "min_delay_s": 0.2}, {"loss_probability": 1.0}]
)
def test_invalid_network(kwargs):
    with pytest.raises(ValueError):
        NetworkModel(**kwargs)
