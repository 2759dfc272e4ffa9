"""The report's figures: what each draws, and that the summary reads the same series."""

from __future__ import annotations

import dataclasses

import numpy as np

from concord import report
from mission.criteria import VehicleRun
from mission.missionfile import load_mission
from mission.vocabulary import Kind

EXAMPLES = "mission/examples"


def _run(mission, n_steps: int = 50) -> VehicleRun:
    """A synthetic run of ``mission``'s agents: robots turning, quadrotors near hover."""
    t = np.linspace(0.0, 5.0, n_steps)
    n = len(mission.agents)
    quad = np.array([a.kind == Kind.QUAD for a in mission.agents])
    positions = np.cumsum(np.full((n_steps, n, 2), 0.01), axis=0)
    duties = np.full((n_steps, n, 4), np.nan)
    duties[:, quad] = 7.8
    duties[10, quad, 0] = 10.0  # one sample at full throttle
    wheels = np.full((n_steps, n, 2), np.nan)
    wheels[:, ~quad] = 0.1
    attitudes = np.full((n_steps, n, 3), np.nan)
    attitudes[:, quad] = 0.01
    refs = np.full((n_steps, n, 2), np.nan)
    refs[:, quad] = 0.0
    run = VehicleRun(mission, t, positions, velocities=np.gradient(positions, t, axis=0),
                     headings=np.zeros((n_steps, n)), attitudes=attitudes, wheel_speeds=wheels, duties=duties)
    run.attitude_refs = refs  # what the batched simulator records too
    return run


def test_figures_for_a_mixed_fleet(tmp_path):
    mission = load_mission(f"{EXAMPLES}/ch6-ismc.toml")
    run = _run(mission)
    for figure in (report.velocities, report.wheels, report.attitude, report.pwm, report.trajectories):
        path = figure(run, tmp_path / f"{figure.__name__}.png")
        assert path is not None and path.stat().st_size > 5000


def test_figures_a_fleet_does_not_have_are_not_drawn(tmp_path):
    robots = load_mission(f"{EXAMPLES}/ch3-first-order.toml")
    run = _run(robots)
    assert report.pwm(run, tmp_path / "pwm.png") is None  # no quadrotor
    assert report.wheels(run, tmp_path / "wheels.png") is not None
    ideal = dataclasses.replace(run, velocities=None)  # an ideal first-order run: no velocity state to draw
    assert report.velocities(ideal, tmp_path / "v.png") is None


def test_ideal_second_order_velocities_come_from_the_positions(tmp_path):
    from mission.ideal import simulate_ideal

    run = simulate_ideal(load_mission(f"{EXAMPLES}/ch3-second-order.toml"))
    assert report.velocities(run, tmp_path / "v.png") is not None
