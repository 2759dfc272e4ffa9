"""run.mcap and ``concord.open_run`` (issue 33): the messages against Foxglove's published
schemas, a file cut short or corrupt, a folder that is not a run, an older run without
run.mcap, ``concord export`` and ``concord.open_sweep``; and a run killed mid-mission.
The whole file of a real run is held to the issue's "done when" in test_up
(:func:`tests.run_mcap.check_run_mcap`)."""

from __future__ import annotations

import json
import math
import shutil
import signal
import subprocess
import time
from pathlib import Path

import jsonschema
import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

import concord
from concord.cli import main
from concord.runs import TABLES, RunError
from gcs.record import messages
from gcs.record.reader import McapError, read_mcap
from gcs.record.writer import RunMcap
from gcs.runlog import RunFolder
from mission.frames import quaternion_to_euler
from tests.test_up import EXAMPLES, FREE
from tests.test_up import concord as concord_command

angles = st.floats(-math.pi, math.pi) | st.just(math.nan)


def valid(name: str, message: dict) -> None:
    jsonschema.Draft7Validator(messages.schema(name)).validate(json.loads(messages.encode(message)))


@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(0, 5) | st.just(math.nan), angles, angles, angles,
       st.floats(0, 1e6))
def test_a_pose_is_foxglove_s_pose_in_frame_and_its_quaternion_its_angles(x, y, z, roll, pitch, yaw, t):
    pose = messages.pose(t, x, y, z, roll, pitch, yaw)
    valid("foxglove.PoseInFrame", pose)
    q = pose["pose"]["orientation"]
    back = quaternion_to_euler((q["w"], q["x"], q["y"], q["z"]))
    want = [a if math.isfinite(a) else 0.0 for a in (roll, pitch, yaw)]
    if abs(want[1]) < 1.5:  # (away from the pitch singularity)
        assert np.allclose(np.cos(back), np.cos(want), atol=1e-5) and np.allclose(np.sin(back), np.sin(want), atol=1e-5)
    assert pose["timestamp"]["sec"] * 10**9 + pose["timestamp"]["nsec"] == messages.nanoseconds(t)


def test_lines_logs_and_concord_s_own_messages_are_valid():
    valid("foxglove.SceneUpdate", messages.lines(3.0, "topology", [((0, 0, 0), (1, 1, 0.3))]))
    valid("foxglove.SceneUpdate", messages.lines(3.0, "topology", []))
    for level in ("info", "warning", "error", "something else"):
        valid("foxglove.Log", messages.log(1.5, level, "vehicle 3: lost", "vehicle 3"))
    valid("concord.Setpoint", {"t": 1.0, "id": 3, "k": 2, "state": "RUNNING", "target_x": None, "target_y": 0.5})
    valid("concord.MissionState", {"session_s": 2.0, "t_s": None, "state": "preparing"})
    with pytest.raises(jsonschema.ValidationError):
        valid("foxglove.PoseInFrame", {"timestamp": {"sec": 0, "nsec": 0}, "frame_id": "arena"})
    with pytest.raises(ValueError):
        messages.encode({"x": math.nan})  # JSON has no NaN: the builders write null


def write_some(path: Path, rows: int, close: bool = True) -> RunMcap:
    mcap = RunMcap(path)
    mcap.metadata("mission", {"toml": "name = 'x'\n"})
    for k in range(rows):
        t = 0.1 * k
        mcap.write("/vehicle/1/pose", "foxglove.PoseInFrame", t, messages.pose(t, t, 0.0, 0.0, 0.0, 0.0, 0.0))
        mcap.write("/vehicle/1/state", "concord.VehicleState", t,
                   {"t": t, "id": 1, "kind": "rover", "x": t, "y": 0.0, "z": 0.0, "yaw": 0.0})
    if close:
        mcap.close()
    return mcap


def test_a_file_cut_short_is_read_up_to_its_last_chunk(tmp_path):
    """A run killed mid-way: the chunks finished (every CHUNK_EVERY_S of simulated time) are
    there, the file says it is partial, never a traceback."""
    whole = tmp_path / "whole.mcap"
    mcap = write_some(whole, 200, close=False)  # 20 s: three chunks finished, the fourth open
    cut = tmp_path / "cut.mcap"
    shutil.copyfile(whole, cut)  # what a SIGKILL leaves
    mcap.close()
    full, part = read_mcap(whole), read_mcap(cut)
    assert full.complete and full.problem is None and len(full.topics["/vehicle/1/pose"]) == 200
    assert not part.complete and part.problem
    assert 100 <= len(part.topics["/vehicle/1/pose"]) < 200
    assert [t for t, _ in part.topics["/vehicle/1/pose"]] == [t for t, _ in full.topics["/vehicle/1/pose"]][
        :len(part.topics["/vehicle/1/pose"])]
    for size in (20, 1000, whole.stat().st_size - 7):  # cut anywhere
        (tmp_path / "short.mcap").write_bytes(whole.read_bytes()[:size])
        short = read_mcap(tmp_path / "short.mcap")
        assert not short.complete and short.problem


def test_a_corrupt_file_or_no_run_is_a_clear_error(tmp_path, capsys):
    (tmp_path / "garbage.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(McapError, match="not an MCAP file"):
        read_mcap(tmp_path / "garbage.mcap")
    good = tmp_path / "good.mcap"
    write_some(good, 50)
    data = bytearray(good.read_bytes())
    data[200:260] = b"\xff" * 60  # a chunk's bytes overwritten
    (tmp_path / "bad.mcap").write_bytes(bytes(data))
    assert read_mcap(tmp_path / "bad.mcap").problem  # what came before stands; no exception
    run = tmp_path / "run"
    run.mkdir()
    shutil.copyfile(tmp_path / "garbage.mcap", run / "run.mcap")
    with pytest.raises(RunError, match="not an MCAP file"):
        concord.open_run(run)
    with pytest.raises(RunError, match="not a run folder"):
        concord.open_run(tmp_path)
    with pytest.raises(RunError, match="not a folder"):
        concord.open_run(tmp_path / "nothing")
    assert main(["export", str(run), "--to", "csv"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not an MCAP file" in err and "Traceback" not in err
    with pytest.raises(RunError, match="not a sweep folder"):
        concord.open_sweep(tmp_path)


def test_a_full_disk_ends_the_file_s_writing_and_is_counted(tmp_path):
    folder = RunFolder.create(tmp_path, mission_text="x = 1\n")
    folder.mcap._file.close()  # as a write on a full disk fails
    folder.mcap.write("/log", "foxglove.Log", 1.0, messages.log(1.0, "info", "one"))
    folder.mcap.write("/log", "foxglove.Log", 6.0, messages.log(6.0, "info", "two"))  # a chunk due: written
    folder.mcap.write("/log", "foxglove.Log", 12.0, messages.log(12.0, "info", "three"))  # nothing more tried
    assert folder.incomplete and folder.mcap.errors == 1
    assert [line for line in folder.failures if line.startswith("run.mcap")]
    folder.close()


@pytest.fixture(scope="module")
def a_run(tmp_path_factory) -> Path:
    """Chapter 3's four robots through ``concord up --headless --speedup max``: its run folder."""
    runs = tmp_path_factory.mktemp("runs")
    mission = str(EXAMPLES / "ch3-first-order.toml")
    argv = concord_command("up", "--headless", "--speedup", "max", mission, *FREE, "--runs-dir", str(runs))
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    return Path(done.stdout.strip().splitlines()[-1])


def test_export_writes_every_table_as_parquet_and_csv(a_run, tmp_path, capsys):
    run = concord.open_run(a_run)
    assert main(["export", str(a_run), "--to", "parquet", "--out", str(tmp_path / "p")]) == 0
    assert main(["export", str(a_run), "--to", "csv", "--out", str(tmp_path / "c")]) == 0
    for name in TABLES:
        table = run.table(name)
        assert len(table) > 0, name
        parquet = pd.read_parquet(tmp_path / "p" / f"{name}.parquet")
        csv = pd.read_csv(tmp_path / "c" / f"{name}.csv")
        assert list(parquet.columns) == list(table.columns) == list(csv.columns)
        assert len(parquet) == len(csv) == len(table)
    out = capsys.readouterr().out
    assert "positions.parquet" in out and "events.csv" in out
    assert (run.broadcasts["kind"] == "round").all() and set(run.broadcasts["id"]) == {1, 2, 3, 4}
    started = run.events[run.events["text"].str.contains("started: every vehicle")]
    assert len(started) == 1 and started["t"].iloc[0] == pytest.approx(0.0, abs=0.2)
    final = run.positions.groupby("id").last()
    for agent, xy in run.summary["final"].items():
        assert final.loc[int(agent), ["x", "y"]].tolist() == pytest.approx(xy, abs=0.01)


def test_an_older_run_is_read_from_its_tlog_and_says_what_it_lacks(a_run, tmp_path):
    older = tmp_path / "older"
    shutil.copytree(a_run, older)
    (older / "run.mcap").unlink()
    run = concord.open_run(older)
    assert run.source == "traffic.tlog" and any("older run" in line for line in run.partial)
    assert sorted(run.positions["id"].unique()) == [1, 2, 3, 4]
    new = concord.open_run(a_run)
    for agent, xy in run.summary["final"].items():  # the tlog's last positions are the run's last
        last = run.positions[run.positions["id"] == int(agent)].iloc[-1]
        assert [last["x"], last["y"]] == pytest.approx(xy, abs=0.05)
    during = run.positions["t"].dropna()
    assert during.min() == pytest.approx(0.0, abs=0.5)
    assert during.max() == pytest.approx(new.positions["t"].max(), abs=0.5)
    assert len(run.broadcasts) == len(new.broadcasts) and len(run.events) > 0


@pytest.mark.timeout(120)
def test_a_ground_station_killed_mid_mission_leaves_a_readable_run_mcap(tmp_path):
    """SIGKILL (nothing closes the file): open_run reads the rows up to the last finished
    chunk and says the file is partial."""
    runs = tmp_path / "runs"
    up = subprocess.Popen(concord_command("up", "--headless", "--speedup", "2", str(EXAMPLES / "ch3-first-order.toml"),
                                          *FREE, "--runs-dir", str(runs)),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        for line in up.stdout:
            if line.startswith("t =") and float(line.split()[2]) >= 8.0 or time.monotonic() > deadline:
                break
        up.send_signal(signal.SIGKILL)
        up.wait(timeout=30)
    finally:
        subprocess.run(["pkill", "-9", "-s", str(up.pid)], check=False)  # its vehicles, in its session
        if up.poll() is None:
            up.kill()
            up.wait()
    (folder,) = runs.iterdir()
    run = concord.open_run(folder)
    said = " ".join(run.partial)
    assert "run.mcap: the file is cut short" in said and "summary.json: missing" in said, run.partial
    assert sorted(run.positions["id"].unique()) == [1, 2, 3, 4]
    assert run.positions["t"].max() >= 2.0  # a chunk every 5 s of the session's time: up to 10 s of it


def test_a_fleet_beyond_fifty_takes_turns_and_every_vehicle_ends_where_the_run_did(tmp_path):
    """120 vehicles: each written every third record step, in turn, and all at the end."""
    from gcs.record.follow import RunFollower
    from tests.bench.bench_mcap import WIDTH, fake_coordinator

    coordinator = fake_coordinator(120)
    mcap = RunMcap(tmp_path / "run.mcap")
    follower = RunFollower(mcap, coordinator, lambda: 1.0 + len(written))
    written: list[np.ndarray] = []
    for k in range(10):
        per = np.full((120, WIDTH), float(k))
        written.append(per)
        coordinator.recorder.on_row(0.1 * k, per)
    follower.finish()
    mcap.close()
    content = read_mcap(tmp_path / "run.mcap")
    poses = {topic: rows for topic, rows in content.topics.items() if topic.endswith("/pose")}
    assert len(poses) == 120
    assert {len(rows) for rows in poses.values()} <= {4, 5}  # 10 steps / 3, and the last one
    assert all(rows[-1][1]["pose"]["position"]["x"] == 9.0 for rows in poses.values())
    per_step = [sum(1 for rows in poses.values() for t, _ in rows if t == 1.0 + k + 1) for k in range(9)]
    assert per_step == [40] * 9  # an even load: a third of the fleet a step


@pytest.mark.timeout(120)
def test_concord_up_serves_the_run_live_to_foxglove(tmp_path):
    """`concord up --foxglove 127.0.0.1:0`: a Foxglove WebSocket client (the protocol as
    Foxglove speaks it) is advertised run.mcap's topics with their schemas and receives every
    vehicle's pose while the mission runs."""
    from tests.foxglove_client import collect

    up = subprocess.Popen(concord_command("up", "--headless", "--speedup", "2", "--foxglove", "127.0.0.1:0",
                                          str(EXAMPLES / "ch3-first-order.toml"), *FREE,
                                          "--runs-dir", str(tmp_path / "runs")),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = up.stdout.readline()
        assert "serving the run live to Foxglove at ws://127.0.0.1:" in first, first
        url = first.split(" at ")[1].split()[0]
        poses = {f"/vehicle/{i}/pose" for i in (1, 2, 3, 4)}
        got, info = collect(url, 60, poses | {"/log"})
        up.send_signal(signal.SIGTERM)
        out, err = up.communicate(timeout=60)
    finally:
        if up.poll() is None:
            up.kill()
            up.wait()
    assert poses <= set(got), ({t: len(m) for t, m in got.items()}, out[-2000:], err[-2000:])
    assert info["name"] == "concord"
    schemas = {c["topic"]: (c["schemaName"], c["schemaEncoding"], c["encoding"]) for c in info["channels"]}
    assert all(schemas[t] == ("foxglove.PoseInFrame", "jsonschema", "json") for t in poses)
    for topic in poses:
        valid("foxglove.PoseInFrame", got[topic][-1])
    assert got.get("/log"), (info.get("closed"), {t: len(m) for t, m in got.items()}, out[-3000:], err[-2000:])


def test_a_bad_or_busy_foxglove_address_is_one_line(tmp_path, capsys):
    from gcs.record.live import LiveServer

    with pytest.raises(SystemExit) as exited:
        main(["up", "--headless", "--foxglove", "nowhere:port", "--runs-dir", str(tmp_path)])
    assert exited.value.code == 2 and "expected [HOST:]PORT" in capsys.readouterr().err
    taken = LiveServer("127.0.0.1", 0)
    try:
        code = main(["up", "--headless", "--foxglove", f"127.0.0.1:{taken.port}", "--runs-dir", str(tmp_path)])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "cannot serve Foxglove on 127.0.0.1:" in err, err
        assert not list(tmp_path.iterdir())  # nothing started, no run folder
    finally:
        taken.close()


def test_the_foxglove_layout_names_only_what_a_run_writes_and_docs_hold_the_default_s(a_run, tmp_path):
    """Every panel of the layout tree is configured and every configured panel placed; each
    topic and plotted field is one run.mcap has, in its schema; docs/foxglove-layout.json is
    the embedded default mission's; ``concord export --foxglove-layout`` writes a run's."""
    from concord.up import default_mission_path
    from gcs.record.follow import run_topics
    from gcs.record.layout import foxglove_layout
    from mission.files.missionfile import load_mission

    mission = load_mission(default_mission_path())
    layout = foxglove_layout([(a.id, str(a.kind)) for a in mission.agents])
    docs = Path(__file__).resolve().parents[1] / "docs" / "foxglove-layout.json"
    assert json.loads(docs.read_text()) == json.loads(json.dumps(layout))

    def placed(node) -> list[str]:
        return [node] if isinstance(node, str) else placed(node["first"]) + placed(node["second"])

    assert sorted(placed(layout["layout"])) == sorted(layout["configById"])
    topics = run_topics(mission.ids)
    config = layout["configById"]
    assert set(config["3D!arena"]["topics"]) <= set(topics)
    paths = [p["value"] for panel in config.values() for p in panel.get("paths", [])]
    assert paths and config["RosOut!log"]["topicToRender"] in topics
    for path in paths:
        topic, field = path.rsplit(".", 1)
        assert field in messages.schema(topics[topic])["properties"], path
    assert main(["export", str(a_run), "--foxglove-layout", "--out", str(tmp_path)]) == 0
    written = json.loads((tmp_path / "foxglove-layout.json").read_text())
    assert set(written["configById"]["3D!arena"]["topics"]) == {f"/vehicle/{i}/pose" for i in (1, 2, 3, 4)} | {
        "/topology"}
    assert "Plot!attitude" not in written["configById"]  # four robots: no quadrotor to plot
