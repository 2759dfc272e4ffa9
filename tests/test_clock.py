"""The simulated clock: speedup, pacing, lateness accounting (with a fake wall clock)."""

import pytest

from sitl.clock import SimClock


class FakeWall:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_paces_at_the_speedup():
    wall = FakeWall()
    clock = SimClock(dt_s=0.005, speedup=10.0, wall=wall)
    assert clock.tick() == 0.0
    assert clock.wait_s() == pytest.approx(0.0005)  # 5 ms simulated is 0.5 ms of wall time at 10×
    wall.t += 0.0005
    assert clock.wait_s() == 0.0
    assert clock.tick() == pytest.approx(0.005)
    assert clock.late_steps == 0


def test_late_steps_are_counted_and_time_does_not_jump():
    wall = FakeWall()
    clock = SimClock(dt_s=0.01, speedup=1.0, wall=wall)
    clock.tick()
    wall.t += 0.1  # the loop stalled for 100 ms: ten steps overdue
    times = [clock.tick() for _ in range(3)]
    assert times == pytest.approx([0.01, 0.02, 0.03])
    assert clock.late_steps == 3
    assert clock.worst_lateness_s == pytest.approx(0.09)
    assert clock.wait_s() == 0.0


def test_invalid_clock():
    with pytest.raises(ValueError):
        SimClock(dt_s=0.0)
    with pytest.raises(ValueError):
        SimClock(dt_s=0.01, speedup=-1.0)


def test_the_lateness_quantiles_come_from_the_histogram():
    now = [0.0]
    clock = SimClock(dt_s=0.01, wall=lambda: now[0])
    for k in range(100):
        now[0] = k * 0.01 + (0.005 if k % 10 == 0 else 0.0)  # every tenth step 5 ms late
        clock.tick()
    assert clock.lateness_quantile_s(0.5) == pytest.approx(1e-4)
    assert clock.lateness_quantile_s(0.95) == pytest.approx(5.1e-3)
    assert clock.late_steps == 10
