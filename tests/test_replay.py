"""``concord replay``: a run folder played back in the terminal app.

One real run folder per module (``concord up --headless --speedup 10`` on Chapter 3's four
robots, as tests/test_up.py runs it): :func:`gcs.replay.load_run` rebuilds the vehicles from
its tlog and the mission from its records (the last frame agrees with summary.json, the
mission reaches "done", the events are there), a folder with only the tlog replays its
vehicles, broken folders are one clear error; the app over the replay shows the fleet, the
map and the mission at 80×24 and takes + / - / p; the command's errors are one line, exit 2.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess

import numpy as np
import pytest

from concord.cli import main
from gcs.app.canvas import heading_glyph
from gcs.app.service import RecordedService
from gcs.replay import ReplayError, load_run
from tests.test_gcs_app import drive, screen_text, view
from tests.test_up import EXAMPLES, FREE, concord, run_folder

MISSION = EXAMPLES / "ch3-first-order.toml"
ROBOTS = (1, 2, 3, 4)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A run folder of ch3-first-order at 10x (about 10 s of wall time)."""
    tmp = tmp_path_factory.mktemp("replay")
    done = subprocess.run(concord("up", "--headless", "--speedup", "10", str(MISSION), *FREE,
                                  "--runs-dir", str(tmp / "runs")),
                          capture_output=True, text=True, timeout=150, cwd=tmp)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return run_folder(done.stdout)


@pytest.fixture(scope="module")
def replay(run_dir):
    return load_run(run_dir)


def xy_of(snapshot):
    return np.array([v.pos_enu_m[:2] for v in snapshot.vehicles])


@pytest.mark.timeout(180)
def test_frames_follow_the_robots_to_summary_final_positions(replay, run_dir):
    frames = replay.frames
    assert all(tuple(v.sysid for v in snap.vehicles) == ROBOTS for _, snap, _ in frames)
    assert [t for t, _, _ in frames] == sorted(t for t, _, _ in frames)
    assert {kind for _, kind in replay.vehicles} == {"rover"}
    placed = [xy_of(snap) for _, snap, _ in frames if np.isfinite(xy_of(snap)).all()]
    assert len(placed) > 10
    assert np.linalg.norm(placed[-1] - placed[0], axis=1).min() > 0.3  # every robot moved
    final = json.loads((run_dir / "summary.json").read_text())["final"]
    last = frames[-1][1]
    for v in last.vehicles:
        assert np.allclose(v.pos_enu_m[:2], final[str(v.sysid)], atol=0.05), (v.sysid, v.pos_enu_m)
        assert v.kind == "rover" and v.rate_hz > 0 and math.isfinite(v.link_age_s)


def test_the_mission_runs_to_done_with_samples_and_events(replay, run_dir):
    summary = json.loads((run_dir / "summary.json").read_text())
    states = [snap.mission.state for _, snap, _ in replay.frames]
    assert states[0] == "idle" and states[-1] == "done" and "running" in states
    running = [snap.mission for _, snap, _ in replay.frames if snap.mission.state == "running"]
    taus = [m.mission_s for m in running]
    assert taus == sorted(taus) and taus[0] < 2.0
    ks = [m.k for m in running if m.k is not None]
    assert ks == sorted(ks) and ks[-1] >= 5
    end = replay.frames[-1][1].mission
    assert (end.name, end.protocol, end.duration_s, end.graph_count) == ("ch3-first-order", "sampled-first-order",
                                                                         120.0, 3)
    assert end.mission_s == pytest.approx(summary["reached_at_s"]) == end.reached_at_s
    assert end.broadcasts == sum(summary["broadcasts"].values())
    assert ([c.source for c in end.conditions] == ["Theorem 3.1", "Lemma 3.1", "Section 3.3.1"]
            and all(c.holds for c in end.conditions))
    assert end.disagreement_m == pytest.approx(summary["max_pairwise_distance_m"], abs=0.05)
    assert len(end.disagreement_history) > 5 and end.edges
    texts = [e.text for e in replay.frames[-1][1].events]
    start = next(e for e in replay.frames[-1][1].events if e.text.startswith("started: every vehicle"))
    assert start.mission_s == 0.0
    assert any(t.startswith("mission done") for t in texts)
    assert not any(t.startswith("t = ") for t in texts)  # concord up's status lines are not events
    shown = [len(snap.events) for _, snap, _ in replay.frames]  # each event from its time on
    assert shown == sorted(shown) and shown[0] < shown[-1] == len(texts)


def test_series_are_on_mission_time_once_started(replay):
    _, snap, series = replay.frames[-1]
    assert [s.sysid for s in series] == list(ROBOTS)
    for s in series:
        assert 0 < len(s.t_s) <= 200 and s.pwm_us == ()
        assert s.t_s[-1] == pytest.approx(snap.mission.mission_s, abs=3.0)
        assert np.isfinite(s.wheel_left_mps).any()


def test_a_folder_with_only_the_tlog_replays_the_vehicles(run_dir, tmp_path):
    shutil.copy(run_dir / "traffic.tlog", tmp_path / "traffic.tlog")
    only = load_run(tmp_path)
    last = only.frames[-1][1]
    assert tuple(v.sysid for v in last.vehicles) == ROBOTS and only.mission is None
    assert last.mission.name == "" and last.events == ()
    assert np.isfinite(xy_of(last)).all()


def test_broken_folders_are_one_clear_error(run_dir, tmp_path):
    with pytest.raises(ReplayError, match="not a folder"):
        load_run(tmp_path / "nowhere")
    with pytest.raises(ReplayError, match="no traffic.tlog"):
        load_run(tmp_path)
    (tmp_path / "traffic.tlog").write_bytes(b"")
    with pytest.raises(ReplayError, match="no frames"):
        load_run(tmp_path)
    shutil.copy(run_dir / "traffic.tlog", tmp_path / "traffic.tlog")
    (tmp_path / "record.json").write_text("{ cut short")
    with pytest.raises(ReplayError, match="record.json: cannot be read as JSON"):
        load_run(tmp_path)
    (tmp_path / "record.json").unlink()
    (tmp_path / "mission.toml").write_text("name = 3\n")
    with pytest.raises(ReplayError, match="invalid mission"):
        load_run(tmp_path)
    (tmp_path / "mission.toml").unlink()
    (tmp_path / "events.log").write_text("yesterday  something\nmore\n")
    with pytest.raises(ReplayError, match="events.log: line 1"):
        load_run(tmp_path)


def test_the_app_plays_the_run_back_at_80x24(replay):
    now = [0.0]
    service = RecordedService(replay.frames, clock=lambda: now[0])

    async def script(app, pilot):
        text = await view(app, pilot, "1")
        for sysid in ROBOTS:
            assert f"  {sysid} rover " in text
        # the map as the mission starts: at the end the robots have met, and one's label
        # may cover another's on 80 columns
        t_s, start, _ = next(f for f in replay.frames if f[1].mission.state == "running")
        now[0] = t_s - replay.frames[0][0]
        await pilot.pause(0.3)
        text = await view(app, pilot, "2")
        for v in start.vehicles:  # heading arrow + id
            assert f"{heading_glyph(v.heading_rad)}{v.sysid}" in text
        assert "robot Ø 0.34 m" in text
        now[0] = replay.duration_s + 1.0  # at the end
        await pilot.pause(0.3)
        text = await view(app, pilot, "3")
        for part in ("ch3-first-order", "sampled-first-order", "done", "✓ Theorem 3.1", "✓ Lemma 3.1",
                     "graph G"):
            assert part in text, part
        await pilot.press("plus")
        await pilot.pause(0.1)
        assert service.speed == 2.0 and "replay ×2" in screen_text(app)
        await pilot.press("minus", "minus")
        await pilot.pause(0.1)
        assert service.speed == 0.5
        service.start()  # from the beginning, then pause
        await pilot.press("p")
        await pilot.pause(0.2)
        assert "paused" in screen_text(app)
    drive(service, (80, 24), script)
    assert ("pause",) in service.calls


def test_the_command_says_what_it_replays_and_needs_a_terminal(run_dir, capsys):
    assert main(["replay", str(run_dir)]) == 2  # pytest's stdin is not a terminal
    out, err = capsys.readouterr()
    assert "ch3-first-order (sampled-first-order): 4 vehicles (1 rover, 2 rover, 3 rover, 4 rover)" in out
    assert "mission done at t = " in out
    assert err.strip() == "concord replay: error: the terminal app needs a terminal (stdin and stdout)"


@pytest.mark.parametrize("argv, says", [
    (["replay", "NOWHERE"], "not a folder"),
    (["replay", "EMPTY"], "no traffic.tlog"),
    (["replay", "EMPTY", "--speed", "0"], "argument --speed: expected a number from 0.0625 to 64"),
    (["replay", "EMPTY", "--speed", "fast"], "argument --speed"),
])
def test_command_errors_are_one_line_and_exit_2(argv, says, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    argv = [{"NOWHERE": str(tmp_path / "nowhere"), "EMPTY": str(tmp_path / "empty")}.get(a, a) for a in argv]
    try:
        code = main(argv)
    except SystemExit as exit:
        code = exit.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("concord replay: error: ") and says in err
