"""``concord up --headless``: real vehicle processes on loopback, the ground station, a run folder.

End to end as a user runs it (a subprocess of the ``concord`` command, free ports, hard
time-outs): the embedded default mission (Chapter 6's fleet) at 10x reaches consensus,
the run folder holds what issue 5 asks for, ``concord mission simulate`` gives the same
summary, SIGTERM stops every process, and bad flags are one line with exit status 2.
"""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from concord.cli import main
from concord.up import DEFAULT_MISSION, NO_APP_LINE, default_mission_path
from tests.recorded import HELD_BY_UP, recorded, same
from tests.run_mcap import check_run_mcap
from tests.terminal import terminal_app

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "mission" / "examples"
BIN = Path(sys.executable).parent
FREE = ["--gcs-port", "free", "--api-ports", "free"]
FIXED_MISSION = [str(EXAMPLES / "ch3-first-order.toml")]  #: four robots: the quickest to start


def concord(*argv: str) -> list[str]:
    """The command line of ``concord ARGV`` (this interpreter, no PATH needed)."""
    return [sys.executable, "-m", "concord", *argv]


def vehicles_of(gcs_port: int) -> list[int]:
    """The pid of each vehicle sending to ``gcs_port`` (from /proc): a host's once for
    each vehicle its command line names."""
    mark = f"--gcs-url=udpout:127.0.0.1:{gcs_port}".encode()
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes()
            except OSError:
                continue
            if b"sitl" in cmdline:
                pids += [int(entry.name)] * cmdline.count(mark)
    return pids


def run_folder(stdout: str) -> Path:
    """The run folder named by the last line of ``concord up``'s output."""
    lines = stdout.strip().splitlines()
    assert lines, "concord up printed nothing"
    folder = Path(lines[-1])
    assert folder.is_dir(), f"the last line is not the run folder: {lines[-1]!r}"
    return folder


#: summary.json fields of a run that say how it ran, not what happened
HOW_IT_RAN = {"model", "mission_id", "speedup", "real_time_factor", "lockstep", "link", "interrupted"}


def simulated(mission: Path, out: Path | None = None) -> dict:
    """``concord mission simulate --json``'s summary of ``mission`` (its series in ``out``)."""
    extra = ["--out", str(out)] if out is not None else []
    done = subprocess.run(concord("mission", "simulate", str(mission), "--json", *extra),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def without(summary: dict, keys: set[str]) -> dict:
    """``summary`` without the fields ``keys``."""
    return {k: v for k, v in summary.items() if k not in keys}


def assert_same_run(summary: dict, reference: dict) -> None:
    """``concord up``'s summary.json and the simulator's say the same about the mission:
    every field but :data:`HOW_IT_RAN` equal (final positions, times, samples, limits)."""
    assert reference["model"] == "vehicles" and summary["model"] == "mavlink"
    differ = {k: (summary.get(k), reference.get(k)) for k in (set(summary) | set(reference)) - HOW_IT_RAN
              if summary.get(k) != reference.get(k)}
    assert not differ, differ


@pytest.mark.timeout(150)
def test_default_mission_headless_reaches_consensus_like_the_simulator(tmp_path):
    """`concord up --headless --speedup 10` on the embedded default (ch6-ismc: three robots,
    one ISMC quadrotor, random graphs with spanning trees, dwell 5 s) reaches consensus,
    exits 0, prints the run folder last, leaves no process behind, and writes the tlog
    (mavlogdump reads it), the mission, the conditions, summary.json with simulate's fields,
    the events and the figures. `concord mission simulate` runs the same vehicle and
    ground-station code in one process (:mod:`concord.simulate`), so its summary is the
    run's: the same final positions to the last bit, the same instant of consensus."""
    runs = tmp_path / "runs"
    done = subprocess.run(concord("up", "--headless", "--speedup", "10", *FREE, "--runs-dir", str(runs)),
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    folder = run_folder(done.stdout)
    assert folder.parent == runs
    info = json.loads((folder / "run.json").read_text())
    assert info["default_mission"] is True and vehicles_of(info["gcs_port"]) == []
    assert "consensus reached at t = " in done.stdout.splitlines()[-2]
    assert "Traceback" not in done.stderr

    # the mission, the conditions, the events
    assert default_mission_path().name == DEFAULT_MISSION
    assert (folder / "mission.toml").read_bytes() == default_mission_path().read_bytes()
    conditions = json.loads((folder / "conditions.json").read_text())
    assert conditions and all(c["holds"] for c in conditions)
    events = (folder / "events.log").read_text()
    assert "started: every vehicle to CONSENSUS" in events and "consensus: the criterion has held" in events

    # the tlog: pymavlink's mavlogdump reads every vehicle's HEARTBEAT and ours
    dump = subprocess.run([sys.executable, str(BIN / "mavlogdump.py"), "--show-source", "--types", "HEARTBEAT",
                           str(folder / "traffic.tlog")], capture_output=True, text=True, timeout=60)
    assert dump.returncode == 0, dump.stderr
    sources = {int(word.split("=")[1]) for word in dump.stdout.split() if word.startswith("srcSystem=")}
    assert sources == {1, 2, 3, 4, 255}

    # summary.json: reached, the limits, the figures
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["reached"] is True and summary["state"] == "done" and summary["model"] == "mavlink"
    assert 0 < summary["max_wheel_speed_mps"] <= 0.5  # the Qbot's limit (SERVO_OUTPUT_RAW)
    low, high = summary["pwm_duty_range"]  # the quadrotor's motors: 5–10 % (1000–2000 µs of 20 ms)
    assert 5.0 <= low < high <= 10.0
    assert summary["samples"] >= 2 and summary["broadcasts"] == {str(i): summary["samples"] for i in (1, 2, 3, 4)}
    for name in ("trajectories.png", "positions.png", "wheels.png", "pwm.png", "attitude.png", "summary.md"):
        assert (folder / name).stat().st_size > 1000, name
    assert summary["lockstep"] and summary["min_robot_separation_m"] >= 0.32
    check_run_mcap(folder)

    # the simulator: the same run, and its series ends where the run's final positions are
    reference = simulated(default_mission_path(), tmp_path / "simulated")
    assert_same_run(summary, reference)
    with open(tmp_path / "simulated" / "positions.csv", newline="") as f:
        last = np.array(list(csv.reader(f))[-1], dtype=float)
    assert last[0] == pytest.approx(summary["reached_at_s"], abs=1e-6)
    final = np.array([summary["final"][str(i)] for i in (1, 2, 3, 4)]).reshape(-1)
    assert np.abs(last[1:] - final).max() < 1e-6  # the CSV's 6 decimals
    # the quadrotor's attitude references came over MAVLink (ATTITUDE_TARGET) and it follows them
    with open(tmp_path / "simulated" / "vehicles.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for axis in ("roll", "pitch"):
        ref = np.array([float(r[f"{axis}_ref_4_rad"]) for r in rows])
        measured = np.array([float(r[f"{axis}_4_rad"]) for r in rows])
        assert np.isfinite(ref).all() and np.ptp(ref) > 0.01
        assert np.sqrt(np.mean((measured - ref) ** 2)) < 0.02, axis


@pytest.mark.timeout(150)
@pytest.mark.parametrize("name", HELD_BY_UP)
def test_every_example_mission_headless_reaches_consensus_where_the_simulator_does(name, tmp_path):
    """The other example missions at 10x (the default has its own test above, and
    ch3-first-order runs twice at full speed in test_campaigns' repeat): consensus
    reached, exit 0, and `concord mission simulate`'s summary is the run's (final
    positions, the instant of consensus, the samples or the broadcasts and deliveries),
    to rounding: the simulator's as recorded, which test_protocols holds it to."""
    mission = EXAMPLES / f"{name}.toml"
    done = subprocess.run(concord("up", "--headless", "--speedup", "10", str(mission), *FREE,
                                  "--runs-dir", str(tmp_path / "runs")),
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads((run_folder(done.stdout) / "summary.json").read_text())
    assert summary["reached"] is True
    reference = recorded(name, "vehicles")
    assert reference["model"] == "vehicles" and summary["model"] == "mavlink"
    assert same(without(summary, HOW_IT_RAN), without(reference, HOW_IT_RAN)) == []
    topics = check_run_mcap(run_folder(done.stdout))  # run.mcap: poses, schemas, the final positions
    rounds = topics.get("/coordinator/rounds", [])
    assert len(rounds) == summary.get("samples", 0)
    assert len(topics.get("/topology", [])) == len(rounds) + (name == "ch4-event-triggered")


@pytest.mark.timeout(90)
def test_sigterm_mid_mission_stops_every_vehicle_and_still_writes_the_run_folder(tmp_path):
    """SIGTERM while the mission runs: every vehicle process stops, the run folder is written
    (summary.json says not reached, interrupted) and its path is still the last line; exit 1.
    Without --headless and not on a terminal it says so in its first line and runs headless."""
    runs = tmp_path / "runs"
    process = subprocess.Popen(
        concord("up", "--speedup", "2", *FIXED_MISSION, *FREE, "--runs-dir", str(runs)),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    lines = []
    try:
        deadline = time.monotonic() + 60
        for line in process.stdout:
            lines.append(line)
            if "started: every vehicle to CONSENSUS" in line or time.monotonic() > deadline:
                break
        assert any("started:" in line for line in lines), "".join(lines)
        assert lines[0].strip() == NO_APP_LINE
        folder = sorted(runs.iterdir())[-1]
        port = json.loads((folder / "run.json").read_text())["gcs_port"]
        assert len(vehicles_of(port)) == 4
        process.send_signal(signal.SIGTERM)
        rest, err = process.communicate(timeout=40)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 1, err
    assert run_folder(rest) == folder
    assert vehicles_of(port) == []
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["reached"] is False and summary["interrupted"] is True
    assert "interrupted" in rest and "Traceback" not in err


@pytest.mark.timeout(120)
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_a_signal_under_the_app_stops_every_vehicle_and_writes_the_run_folder(tmp_path, sig):
    """On a terminal, SIGTERM or SIGHUP (the terminal closed) quits the app as q does."""
    runs = tmp_path / "runs"
    with terminal_app(concord("up", "--speedup", "2", *FIXED_MISSION, *FREE, "--runs-dir", str(runs))) as app:
        app.wait_for(b"IDLE k0", 60, count=4)  # every robot's row
        folder = sorted(runs.iterdir())[-1]
        port = json.loads((folder / "run.json").read_text())["gcs_port"]
        assert len(vehicles_of(port)) == 4
        os.kill(app.pid, sig)
        rest, code = app.finish(40)
    assert code == 1, rest[-2000:]  # consensus not reached
    assert "stopping the fleet and writing the run folder" in rest and "Traceback" not in rest
    assert str(folder) in rest and (folder / "summary.json").is_file()
    assert vehicles_of(port) == []


@pytest.mark.timeout(120)
def test_ctrl_c_while_the_app_closes_waits_for_the_run_folder(tmp_path):
    """q, then Ctrl-C while the fleet stops and the folder is written: it says it is still
    at it, finishes the folder (figures too) and exits as it would have."""
    runs = tmp_path / "runs"
    with terminal_app(concord("up", "--speedup", "2", *FIXED_MISSION, *FREE, "--runs-dir", str(runs))) as app:
        app.wait_for(b"IDLE k0", 60)
        app.type(b"s")
        app.wait_for(b"RUN", 30)  # a robot's consensus column
        app.type(b"q")
        app.wait_for(b"stopping the fleet and writing the run folder", 30)
        os.kill(app.pid, signal.SIGINT)
        rest, code = app.finish(60)
    assert "still stopping the fleet" in rest and "Traceback" not in rest, rest[-2000:]
    assert code == 1, rest[-2000:]  # interrupted: consensus not reached
    folder = sorted(runs.iterdir())[-1]
    assert str(folder) in rest
    assert json.loads((folder / "summary.json").read_text())["interrupted"] is True
    assert all((folder / name).is_file() for name in ("trajectories.png", "positions.png", "wheels.png"))


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--speedup", "0"], "--speedup"),
        (["--bogus"], "unrecognized arguments: --bogus"),
        (["a.toml", "b.toml"], "unrecognized arguments: b.toml"),
        (["--gcs-port", "seventy"], "--gcs-port"),
        (["/no/such/mission.toml"], "invalid mission"),
    ],
)
def test_bad_flags_and_missions_are_one_line_and_exit_2(capsys, argv, says):
    """Bad flags or a missing mission file: one line on stderr naming the problem, exit 2."""
    try:
        code = main(["up", "--headless", *argv])
    except SystemExit as exit_info:
        code = exit_info.code
    out, err = capsys.readouterr()
    assert code == 2
    assert out == "" and len(err.strip().splitlines()) == 1 and says in err, err


def test_an_invalid_mission_file_is_one_line_naming_the_field(tmp_path):
    """A mission file that does not validate: `concord up` (a real process) says which file
    and field in one line, no traceback, exit 2, and starts nothing."""
    bad = tmp_path / "bad.toml"
    bad.write_text((EXAMPLES / "ch6-ismc.toml").read_text().replace('kind = "quad"', 'kind = "blimp"'))
    done = subprocess.run(concord("up", str(bad), "--headless", "--runs-dir", str(tmp_path / "runs")),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.toml" in lines[0] and "agents[3].kind" in lines[0], done.stderr
    assert not (tmp_path / "runs").exists()


def test_the_embedded_default_is_the_chapter_6_fleet():
    """The default mission: three robots and one ISMC quadrotor, a graph drawn at random at
    every interaction instant from graphs that each have a spanning tree, dwell time 5 s."""
    from mission.files.missionfile import load_mission

    mission = load_mission(default_mission_path())
    assert sorted(a.kind for a in mission.agents) == ["quad", "rover", "rover", "rover"]
    assert mission.protocol.name == "heterogeneous-ismc" and mission.protocol.period_s == 5.0
    assert mission.topology.schedule == "random"
    assert all(g.has_spanning_tree() for g in mission.schedule().graphs)
    assert os.path.isfile(default_mission_path())


def test_history_len_bounds_every_vehicle_s_history(tmp_path, capsys):
    """``--history-len`` reaches the station's fleet model: an attached session's model keeps
    that many rows a vehicle, and a bad value is one line, exit 2."""
    from gcs.session import Session

    session = Session(None, None, listen="udpin:127.0.0.1:0", runs_dir=tmp_path, command="concord gcs",
                      history_len=7, out=io.StringIO())
    assert session.open() is None
    try:
        assert session.model is not None and session.model.history_len == 7
    finally:
        session.end()
    for bad in ("0", "ten"):
        try:
            code = main(["up", "--headless", "--history-len", bad])
        except SystemExit as exit_info:
            code = exit_info.code
        out, err = capsys.readouterr()
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and "--history-len" in err, err
