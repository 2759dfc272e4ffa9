"""Tests of mission/files/sweepfile.py: sweep files, their grids, draws, seeds and dotted paths."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.files.missionfile import MissionError, examples_dir, load_mission
from mission.files.sweepfile import (
    MAX_RUNS,
    Axis,
    Draw,
    PathError,
    SweepError,
    load_sweep,
    parse_sweep,
    set_path,
)

CH4 = "ch4-event-triggered"
CH3 = "ch3-first-order"


def sweep(body: str, mission: str = CH4, model: str = "ideal", directory="."):
    return parse_sweep(f'mission = "{mission}"\nmodel = "{model}"\n{body}', "s.toml", directory)


def error_of(body: str, mission: str = CH4, **kw) -> SweepError:
    with pytest.raises(SweepError) as caught:
        sweep(body, mission, **kw)
    assert "\n" not in str(caught.value)
    return caught.value


# --- grids --------------------------------------------------------------------


def test_a_list_a_linear_and_a_log_range():
    s = sweep('[axes]\n"event.sigma" = [1.0, 2.4]\n"event.h_s" = {start = 4, stop = 5, num = 3}\n'
              '"event.max_delay_s" = {start = 0.01, stop = 1, num = 3, log = true}')
    assert s.axes == (
        Axis("event.sigma", (1.0, 2.4)),
        Axis("event.h_s", (4.0, 4.5, 5.0)),
        Axis("event.max_delay_s", (0.01, 0.1, 1.0), log=True),
    )
    assert s.size == 2 * 3 * 3 and len(s.runs()) == 18
    first, second, last = s.runs()[0], s.runs()[1], s.runs()[-1]
    assert first.values == {"event.sigma": 1.0, "event.h_s": 4.0, "event.max_delay_s": 0.01}
    assert second.values["event.max_delay_s"] == 0.1  # the last axis varies fastest
    assert last.values == {"event.sigma": 2.4, "event.h_s": 5.0, "event.max_delay_s": 1.0}
    assert (last.mission.protocol.sigma == 2.4 and last.mission.protocol.h_s == 5.0
            and last.mission.protocol.max_delay_s == 1.0)
    assert [r.index for r in s.runs()] == list(range(18))


def test_ranges_read_as_a_person_wrote_them():
    s = sweep('[axes]\n"event.sigma" = {start = 0.1, stop = 0.5, num = 5}\n"seed" = {start = 1, stop = 4, num = 4}')
    assert s.axes[0].values == (0.1, 0.2, 0.3, 0.4, 0.5)
    assert s.axes[1].values == (1, 2, 3, 4) and all(isinstance(v, int) for v in s.axes[1].values)
    assert [r.seed for r in s.runs()[:4]] == [1, 2, 3, 4]


def test_one_value_axes_set_the_mission_but_are_no_dimension():
    s = sweep('[axes]\n"event.sigma" = [1.0, 2.0]\n"duration_s" = [100.0]\n"agents.3.x" = [0.5]')
    assert [a.path for a in s.dimensions] == ["event.sigma"]
    mission = s.runs()[0].mission
    assert mission.duration_s == 100.0
    assert mission.agent(3).x == 0.5 and mission.agent(1).x == -1.0


def test_every_value_is_validated_as_a_mission_file_and_invalid_runs_are_kept():
    """A value within its field's range may still make an invalid mission with the others
    (min_delay_s past max_delay_s): that run is kept, as invalid, with the message."""
    runs = sweep('[axes]\n"event.min_delay_s" = [0.9, 0.1]').runs()
    assert runs[0].mission is None
    assert runs[0].invalid.endswith("ch4-event-triggered.toml: event.min_delay_s: "
                                    "must be <= max_delay_s (0.6), got 0.9")
    assert runs[1].mission is not None and runs[1].invalid is None


@pytest.mark.parametrize("text, field, says", [
    ('[axes]\n"event.sigma" = [2.4, 0.0]', 'axes."event.sigma"[1]', "event.sigma must be within (0, 1000], got 0.0"),
    ('[axes]\n"event.h_s" = {start = 1e-6, stop = 4, num = 3}', 'axes."event.h_s"[0]',
     "event.h_s must be within [0.02, 3600] s, got 1e-06"),
    ('[axes]\n"topology.graphs.0.edges.0.2" = [1.0, 1e308]', 'axes."topology.graphs.0.edges.0.2"[1]',
     "must be within (0, 1000], got 1e+308"),
    ('[axes]\n"agents.1.heading_deg" = [1e308]', 'axes."agents.1.heading_deg"[0]', "must be within [-360, 360] °"),
    ('[random]\ncount = 3\n"agents.1.x" = {uniform = [0, 5000]}', 'random."agents.1.x".uniform[1]',
     "agents.1.x must be within [-1000, 1000] m, got 5000.0"),
])
def test_a_value_out_of_its_field_s_range_is_refused_with_the_sweep_file_s_field(text, field, says):
    """One range for each field, whoever gives its value: a sweep refuses an axis value, or a
    uniform draw's bounds, that the mission file would refuse, before any run is made."""
    error = error_of(text)
    assert (error.field, says in error.problem) == (field, True), error


def test_a_point_is_the_mission_file_with_its_values_set():
    """No value changed: the run's mission is the example itself (but for where it came from)."""
    run = sweep('[axes]\n"event.sigma" = [2.4]\n"seed" = [1]').runs()[0]
    example = load_mission(examples_dir() / f"{CH4}.toml")
    assert run.mission == example


def test_a_table_value_replaces_the_table():
    runs = sweep('[axes]\n"network" = [{loss_probability = 0.1}, {loss_probability = 0.2}]').runs()
    assert [r.mission.network.loss_probability for r in runs] == [0.1, 0.2]


def test_an_array_is_indexed_from_zero():
    runs = sweep('[axes]\n"topology.graphs.0.edges.0" = [[1, 3, 0.5]]').runs()
    assert runs[0].mission.topology.graphs[0].adjacency[2, 0] == 0.5


# --- dotted paths -----------------------------------------------------------------


def test_set_path_finds_agents_by_id_and_names_the_field():
    data = {"agents": [{"id": 4, "x": 0.0}, {"id": 2, "x": 1.0}], "event": {"sigma": 1.0}}
    assert set_path(data, "agents.2.x", 5.0) == "agents[1].x"
    assert set_path(data, "event.sigma", 3.0) == "event.sigma"
    assert set_path(data, "network.loss_probability", 0.1) == "network.loss_probability"
    assert data == {"agents": [{"id": 4, "x": 0.0}, {"id": 2, "x": 5.0}], "event": {"sigma": 3.0},
                    "network": {"loss_probability": 0.1}}


@pytest.mark.parametrize(("path", "problem"), [
    ("agents.3.x", "no agent with id 3 (ids: 4, 2)"),
    ("agents.first.x", "no agent with id first"),
    ("event.sigma.x", "event.sigma is a float, not a table or an array"),
    ("event..sigma", "not a dotted path"),
    ("list.2", "list has no entry 2 (indices 0 to 1)"),
])
def test_set_path_refuses_paths_that_go_nowhere(path, problem):
    data = {"agents": [{"id": 4}, {"id": 2}], "event": {"sigma": 1.0}, "list": [1, 2]}
    with pytest.raises(PathError, match=problem.replace("(", r"\(").replace(")", r"\)")):
        set_path(data, path, 1)


@pytest.mark.parametrize(("body", "mission", "field", "problem"), [
    ('[axes]\n"event.sigmaa" = [1.0]', CH4, 'axes."event.sigmaa"',
     "not in the mission: event.sigmaa: unknown field (allowed here: h_s, sigma, max_delay_s, min_delay_s)"),
    ('[axes]\n"evnt.sigma" = [1.0]', CH4, 'axes."evnt.sigma"', "not in the mission: evnt: unknown section"),
    ('[axes]\n"event.sigma" = [1.0]', CH3, 'axes."event.sigma"',
     "not in the mission: event: not used by protocol sampled-first-order"),
    ('[axes]\n"sampling.alpha" = [1.0]', CH3, 'axes."sampling.alpha"',
     "not in the mission: sampling.alpha: only used by protocol sampled-second-order"),
    ('[axes]\n"agents.2.start_s" = [0.5]', CH3, 'axes."agents.2.start_s"',
     "not in the mission: agents[1].start_s: not used by protocol sampled-first-order: only the vehicles of an "
     "asynchronous protocol keep their own clocks"),
    ('[axes]\n"agents.9.x" = [1.0]', CH4, 'axes."agents.9.x"', "no agent with id 9 (ids: 1, 2, 3, 4)"),
    ('[random]\ncount = 2\n"agents.1.z" = {uniform = [0, 1]}', CH4, 'random."agents.1.z"',
     "not in the mission: agents[0].z: unknown field"),
])
def test_a_bad_path_is_an_error_of_the_sweep_file_naming_it(body, mission, field, problem):
    error = error_of(body, mission)
    assert (error.source, error.field) == ("s.toml", field)
    assert error.problem.startswith(problem)
    assert isinstance(error, MissionError)


def test_optional_fields_the_mission_leaves_out_can_be_swept():
    runs = sweep('[axes]\n"event.min_delay_s" = [0.1]\n"network.loss_probability" = [0.2]\n'
                 '"agents.2.heading_deg" = [90.0]').runs()
    m = runs[0].mission
    assert m.protocol.min_delay_s == 0.1 and m.network.loss_probability == 0.2
    assert m.agent(2).heading_rad == pytest.approx(math.pi / 2)


def test_a_value_that_does_not_fit_is_the_run_s_business_not_the_path_s():
    runs = sweep('[axes]\n"protocol" = ["event-triggered", "sampled-first-order"]').runs()
    assert runs[0].mission is not None
    assert runs[1].invalid.endswith("agents[1].start_s: not used by protocol sampled-first-order: only the "
                                    "vehicles of an asynchronous protocol keep their own clocks")


# --- draws and seeds ----------------------------------------------------------------


def test_draws_come_from_the_sweep_seed():
    body = '[random]\ncount = 50\n"agents.1.x" = {uniform = [-1.5, 1.5]}\n"agents.2.y" = {normal = [0.5, 0.1]}\n'
    s = sweep("seed = 7\n" + body)
    assert s.draws == (Draw("agents.1.x", "uniform", (-1.5, 1.5)), Draw("agents.2.y", "normal", (0.5, 0.1)))
    runs = s.runs()
    xs = np.array([r.values["agents.1.x"] for r in runs])
    ys = np.array([r.values["agents.2.y"] for r in runs])
    assert len(runs) == 50 and xs.min() >= -1.5 and xs.max() <= 1.5 and abs(ys.mean() - 0.5) < 0.05
    assert [r.mission.agent(1).x for r in runs] == list(xs)
    assert [r.values for r in sweep("seed = 7\n" + body).runs()] == [r.values for r in runs]
    assert [r.values for r in sweep("seed = 8\n" + body).runs()] != [r.values for r in runs]
    # a path's draws do not depend on the paths after it
    alone = sweep('seed = 7\n[random]\ncount = 50\n"agents.1.x" = {uniform = [-1.5, 1.5]}').runs()
    assert [r.values["agents.1.x"] for r in alone] == list(xs)


def test_every_grid_point_gets_the_same_draws_and_seeds():
    s = sweep('repeat = 3\n[axes]\n"event.sigma" = [1.0, 2.0]\n[random]\ncount = 2\n'
              '"agents.1.x" = {uniform = [-1, 1]}')
    runs = s.runs()
    assert len(runs) == s.size == 2 * 2 * 3
    by_sigma = [[(r.values["agents.1.x"], r.seed) for r in runs if r.values["event.sigma"] == v] for v in (1.0, 2.0)]
    assert by_sigma[0] == by_sigma[1]
    seeds = s.seeds()
    assert len(set(seeds)) == 3 and all(0 <= x < 2**31 for x in seeds)
    assert [r.mission.seed for r in runs[:3]] == seeds


def test_without_repeat_each_run_keeps_the_mission_seed():
    assert {r.seed for r in sweep('[axes]\n"event.sigma" = [1.0, 2.0]').runs()} == {1}


@pytest.mark.parametrize(("body", "field", "problem"), [
    ("", "axes", "missing: nothing varies"),
    ("[axes]", "axes", "empty"),
    ('[axes]\n"event.sigma" = []', 'axes."event.sigma"', "must not be empty"),
    ('[axes]\n"event.sigma" = 2.4', 'axes."event.sigma"', "expected an array of values or {start, stop, num}"),
    ('[axes]\nevent.sigma = [1.0]', "axes.event", 'a dotted path must be quoted: "event.sigma"'),
    ('[axes]\n"event.sigma" = {start = 1, stop = 2}', 'axes."event.sigma".num', "missing"),
    ('[axes]\n"event.sigma" = {start = 1, stop = 2, num = 0}', 'axes."event.sigma".num', "must be within [1, 10000]"),
    ('[axes]\n"event.sigma" = {start = 1, stop = 2, num = 2.5}', 'axes."event.sigma".num', "expected an integer"),
    ('[axes]\n"event.sigma" = {start = 0, stop = 2, num = 3, log = true}', 'axes."event.sigma".start',
     "must be > 0"),
    ('[axes]\n"event.sigma" = {start = 1, stop = 2, num = 3, step = 1}', 'axes."event.sigma".step',
     "unknown field"),
    ('[axes]\n"event.sigma" = {start = "a", stop = 2, num = 3}', 'axes."event.sigma".start', "expected a number"),
    ("[random]\n\"agents.1.x\" = {uniform = [0, 1]}", "random.count", "missing"),
    ("[random]\ncount = 3", "random", "no path to draw"),
    ("[random]\ncount = 0\n\"agents.1.x\" = {uniform = [0, 1]}", "random.count", "must be within [1, 10000]"),
    ('[random]\ncount = 3\n"agents.1.x" = {uniform = [1, 0]}', 'random."agents.1.x".uniform', "expected a < b"),
    ('[random]\ncount = 3\n"agents.1.x" = {normal = [0, 0]}', 'random."agents.1.x".normal[1]', "must be > 0"),
    ('[random]\ncount = 3\n"agents.1.x" = {normal = [0]}', 'random."agents.1.x".normal', "expected two numbers"),
    ('[random]\ncount = 3\n"agents.1.x" = {uniform = [0, "1"]}', 'random."agents.1.x".uniform[1]',
     "expected a number"),
    ('[random]\ncount = 3\n"agents.1.x" = {beta = [1, 2]}', 'random."agents.1.x"',
     "expected {uniform = [a, b]} or {normal = [mu, sd]}"),
    ('[random]\ncount = 3\n"agents.1.x" = [0, 1]', 'random."agents.1.x"', "expected {uniform"),
    ('[random]\ncount = 3\n"seed" = {uniform = [0, 9]}', 'random.seed', "seeds are not drawn"),
    ('repeat = 2\n[axes]\n"seed" = [1, 2]', "repeat", "keep one"),
    ("repeat = 0", "repeat", "must be within [1, 10000]"),
    ("seed = -1\nrepeat = 2", "seed", "must be within [0, 2⁶³ − 1]"),
    ("repeat = 2\ncolour = 1", "colour", "unknown field"),
    ('[axes]\n"event.sigma" = {start = 1, stop = 2, num = 10000}\n"event.h_s" = {start = 4, stop = 5, num = 101}',
     "axes", f"10000 × 101 = 1010000 runs, more than {MAX_RUNS}"),
])
def test_bad_sweep_files_name_the_field(body, field, problem):
    error = error_of(body)
    assert (error.source, error.field) == ("s.toml", field)
    assert problem in error.problem
    assert str(error) == f"s.toml: {field}: {error.problem}"


def test_the_top_level_fields():
    assert error_of("repeat = 2", model="gazebo").field == "model"
    with pytest.raises(SweepError) as caught:
        parse_sweep('model = "ideal"\nrepeat = 2', "s.toml")
    assert caught.value.field == "mission" and caught.value.problem == "missing"
    with pytest.raises(SweepError) as caught:
        parse_sweep("mission = ", "s.toml")
    assert caught.value.field == "syntax"


def test_the_mission_is_a_path_beside_the_sweep_file_or_an_example(tmp_path):
    mission = (examples_dir() / f"{CH3}.toml").read_text().replace("seed = 1", "seed = 5")
    (tmp_path / "missions").mkdir()
    (tmp_path / "missions" / "mine.toml").write_text(mission)
    (tmp_path / "s.toml").write_text('mission = "missions/mine.toml"\nmodel = "vehicles"\nrepeat = 2\n')
    s = load_sweep(tmp_path / "s.toml")
    assert s.base.seed == 5 and s.model == "vehicles" and s.mission_source == str(tmp_path / "missions" / "mine.toml")
    assert sweep("repeat = 2", mission=f"{CH3}.toml").base.name == CH3
    error = error_of("repeat = 2", mission="nowhere")
    assert error.field == "mission" and "no example named 'nowhere' (examples: ch3-first-order," in error.problem
    (tmp_path / "bad.toml").write_text(mission.replace("tolerance_m = 0.05", "tolerance_m = 0"))
    error = error_of("repeat = 2", mission="bad.toml", directory=tmp_path)
    assert error.field == "mission" and error.problem.endswith(
        "bad.toml: tolerance_m: must be within (0, 1000] m, got 0.0")


def test_load_sweep_names_an_unreadable_file(tmp_path):
    with pytest.raises(SweepError) as caught:
        load_sweep(tmp_path / "none.toml")
    assert caught.value.field == "file" and "cannot read" in caught.value.problem


def test_the_examples_parse():
    for path in sorted((examples_dir() / "sweeps").glob("*.toml")):
        s = load_sweep(path)
        assert s.model == "ideal" and 1 <= len(s.dimensions) <= 2 and s.description
        assert all(r.mission is not None for r in s.runs()), path


@settings(max_examples=40, deadline=None)
@given(start=st.floats(0.01, 10), ratio=st.floats(1.01, 100), num=st.integers(1, 40), log=st.booleans())
def test_ranges_run_from_start_to_stop(start, ratio, num, log):
    stop = start * ratio
    s = sweep(f'[axes]\n"event.sigma" = {{start = {start!r}, stop = {stop!r}, num = {num}, log = {str(log).lower()}}}')
    values = s.axes[0].values
    assert len(values) == num and values[0] == pytest.approx(start, rel=1e-11)
    if num > 1:
        assert values[-1] == pytest.approx(stop, rel=1e-11) and list(values) == sorted(values)
        steps = np.diff(np.log(values)) if log else np.diff(values)
        assert np.allclose(steps, steps[0], rtol=1e-6)


def test_runs_copy_the_mission_data():
    s = sweep('[axes]\n"event.sigma" = [1.0, 2.0]')
    before = copy.deepcopy(s.mission_data)
    s.runs()
    assert s.mission_data == before
