"""sitl.batched: every example mission with the vehicles in the loop, within every physical limit."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from mission.files.missionfile import load_mission
from mission.maths.linear_agents import Qbot
from sitl.batched import simulate_fleet
from tests.recorded import recorded, same

EXAMPLES = Path(__file__).resolve().parents[1] / "mission" / "examples"
NAMES = [p.stem for p in sorted(EXAMPLES.glob("*.toml"))]
D = Qbot().diameter_m


#: Simulated seconds each example runs here at most: every one is in consensus well before
#: (ch4-event-triggered at 66 s of its 900; the slowest, ch5-lqr-large, at 100 s of 180)
LONGEST_S = 300.0


@pytest.fixture(scope="module")
def runs():
    return {name: simulate_fleet(capped(load_mission(EXAMPLES / f"{name}.toml"))) for name in NAMES}


def capped(mission):
    """``mission`` with its duration cut to :data:`LONGEST_S`."""
    return dataclasses.replace(mission, duration_s=min(mission.duration_s, LONGEST_S))


@pytest.mark.parametrize("name", NAMES)
def test_consensus_within_the_physical_limits(runs, name):
    run = runs[name]
    s = run.summary()
    assert s["model"] == "vehicles"
    assert s["reached"], s
    assert s["max_wheel_speed_mps"] <= 0.5 + 1e-12
    assert s["min_robot_separation_m"] >= D - 1e-3
    # every robot's edge touches another's within 5 cm at the end (Section 3.5.1)
    robots = [n for n, a in enumerate(run.mission.agents) if a.kind == "rover"]
    final = run.positions[-1, robots]
    gaps = np.linalg.norm(final[:, None] - final[None], axis=-1) + np.eye(len(robots)) * 1e9
    assert (gaps.min(axis=1) <= D + 0.05).all()
    wheels = run.wheel_speeds[:, robots]
    assert np.nanmax(np.abs(wheels)) <= 0.5 + 1e-12


@pytest.mark.parametrize("name", NAMES)
def test_every_example_gives_the_result_it_gave_before_the_protocols_moved(runs, name):
    """The batched summary, to rounding, as before the thesis's protocols became plug-ins
    (``tests/data/before-protocols``, made at 84425d1 with the same cap)."""
    new = json.loads(json.dumps(runs[name].summary()))
    assert same(new, recorded(name, "batched")) == []


@pytest.mark.parametrize("name", ["ch5-lqr", "ch6-ismc"])
def test_quadrotor_hovers_over_the_robots(runs, name):
    run = runs[name]
    s = run.summary()
    quad = next(n for n, a in enumerate(run.mission.agents) if a.kind == "quad")
    robots = [n for n, a in enumerate(run.mission.agents) if a.kind == "rover"]
    height = 0.5 if name == "ch5-lqr" else 0.3
    assert s["final_altitude_m"]["4"] == pytest.approx(height, abs=0.02)
    assert 5.0 <= s["pwm_duty_range"][0] <= s["pwm_duty_range"][1] <= 10.0
    assert s["max_tilt_deg"] < 20.0
    centre = run.positions[-1, robots].mean(axis=0)
    spread = np.linalg.norm(run.positions[-1, robots] - centre, axis=1).max()
    assert np.linalg.norm(run.positions[-1, quad] - centre) <= spread
    duties = run.duties[:, quad]
    assert np.nanmin(duties) >= 5.0 and np.nanmax(duties) <= 10.0


def test_ch4_rendezvous_ends_around_the_initial_average(runs):
    s = runs["ch4-event-triggered"].summary()
    offset = np.subtract(s["final_average"], s["initial_average"])
    assert np.linalg.norm(offset) < D
    # Robots stop when their bumpers meet: their triggers go quiet and broadcasts drop below checks.
    for agent, checks in s["event_checks"].items():
        assert 1 <= s["broadcasts"][agent] <= checks + 1


def test_fleet_is_deterministic():
    mission = dataclasses.replace(load_mission(EXAMPLES / "ch6-ismc.toml"), duration_s=15.0)
    a, b = simulate_fleet(mission), simulate_fleet(mission)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.duties, b.duties)


def test_robots_stay_put_while_the_quadrotor_takes_off():
    run = simulate_fleet(dataclasses.replace(load_mission(EXAMPLES / "ch5-lqr.toml"), duration_s=1.0))
    s = run.summary()
    assert 0 < s["takeoff_s"] < 20.0
    start = np.array([[a.x, a.y] for a in run.mission.agents if a.kind == "rover"])
    np.testing.assert_allclose(run.positions[0, :3], start)


def test_series_have_every_agent(runs):
    run = runs["ch5-lqr"]
    t = len(run.times)
    assert run.velocities.shape == (t, 4, 2) and run.headings.shape == (t, 4)
    assert np.isnan(run.wheel_speeds[:, 3]).all() and not np.isnan(run.wheel_speeds[:, :3]).any()
    assert np.isnan(run.duties[:, :3]).all() and not np.isnan(run.duties[:, 3]).any()
    assert {"k", "t_s", "graph"} <= set(run.samples[0])


def test_the_pwm_summary_reads_the_series_the_figure_draws(runs):
    """``pwm_duty_range`` and ``max_tilt_deg`` are the recorded series' (the batched
    simulator once took them over every tick, take-off included: 10 % against a plot's 8.8 %)."""
    run = runs["ch6-ismc"]
    quads = [n for n, a in enumerate(run.mission.agents) if a.kind == "quad"]
    duty = run.duties[:, quads]
    assert run.summary()["pwm_duty_range"] == [float(np.nanmin(duty)), float(np.nanmax(duty))]
    tilt = np.degrees(np.nanmax(np.abs(run.attitudes[:, quads, :2])))
    assert run.summary()["max_tilt_deg"] == pytest.approx(tilt)
