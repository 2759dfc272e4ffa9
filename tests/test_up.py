"""``concord up --headless``: real vehicle processes on loopback, the ground station, a run folder.

End to end as a user runs it (a subprocess of the ``concord`` command, free ports, hard
time-outs): the embedded default mission (Chapter 6's fleet) at 10x reaches consensus,
the run folder holds what issue 5 asks for, the final positions agree with ``concord
mission simulate`` to within a robot's size, SIGTERM stops every process, and bad flags
are one line with exit status 2.
"""

from __future__ import annotations

import csv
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
from tests.terminal import terminal_app

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "mission" / "examples"
BIN = Path(sys.executable).parent
ROBOT_DIAMETER_M = 0.34
FREE = ["--gcs-port", "free", "--api-ports", "free"]
FIXED_MISSION = [str(EXAMPLES / "ch3-first-order.toml")]  #: four robots: the quickest to start


def concord(*argv: str) -> list[str]:
    """The command line of ``concord ARGV`` (this interpreter, no PATH needed)."""
    return [sys.executable, "-m", "concord", *argv]


def vehicles_of(gcs_port: int) -> list[int]:
    """Pids of the vehicle processes sending to ``gcs_port`` (from /proc)."""
    mark = f"--gcs-url=udpout:127.0.0.1:{gcs_port}".encode()
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes()
            except OSError:
                continue
            if mark in cmdline and b"sitl" in cmdline:
                pids.append(int(entry.name))
    return pids


def run_folder(stdout: str) -> Path:
    """The run folder named by the last line of ``concord up``'s output."""
    lines = stdout.strip().splitlines()
    assert lines, "concord up printed nothing"
    folder = Path(lines[-1])
    assert folder.is_dir(), f"the last line is not the run folder: {lines[-1]!r}"
    return folder


@pytest.mark.timeout(150)
def test_default_mission_headless_reaches_consensus_like_the_simulator(tmp_path):
    """`concord up --headless --speedup 10` on the embedded default (ch6-ismc: three robots,
    one ISMC quadrotor, random graphs with spanning trees, dwell 5 s) reaches consensus,
    exits 0, prints the run folder last, leaves no process behind, and writes the tlog
    (mavlogdump reads it), the mission, the conditions, summary.json with simulate's fields,
    the events and the figures. Its final positions — taken when the coordinator declared
    consensus — agree agent by agent with `concord mission simulate`'s at that instant to
    half a robot's size: in the fleet's world the robots collide with the simulator's
    bumpers and every sample is x_i(t_k) exactly. Measured: 4 mm with 20 ms grants
    throughout, 8 cm with the world's longer grants while the robots are apart (the
    take-off and the start then fall on other instants, and Rotate&Run's turn choices
    amplify the difference); free-running, with no contacts and the latest telemetry as
    the sample, 0.18 m. The run is deterministic, so this is one number, not a spread.
    The simulator's own "time to consensus" is another criterion (robots touching, held
    to the end), so the comparison is at the coordinator's instant."""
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

    # summary.json: reached, and the fields of `concord mission simulate --json`
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["reached"] is True and summary["state"] == "done" and summary["model"] == "mavlink"
    sim_dir = tmp_path / "simulated"
    simulated = subprocess.run(
        concord("mission", "simulate", str(default_mission_path()), "--json", "--out", str(sim_dir)),
        capture_output=True, text=True, timeout=60)
    assert simulated.returncode == 0, simulated.stderr
    reference = json.loads(simulated.stdout)
    assert set(reference) <= set(summary)
    assert 0 < summary["max_wheel_speed_mps"] <= 0.5  # the Qbot's limit (SERVO_OUTPUT_RAW)
    low, high = summary["pwm_duty_range"]  # the quadrotor's motors: 5–10 % (1000–2000 µs of 20 ms)
    assert 5.0 <= low < high <= 10.0
    assert summary["samples"] >= 2 and summary["broadcasts"] == {str(i): summary["samples"] for i in (1, 2, 3, 4)}
    for name in ("trajectories.png", "positions.png", "wheels.png", "pwm.png", "attitude.png", "summary.md"):
        assert (folder / name).stat().st_size > 1000, name

    # final positions against the simulator's at the instant consensus was declared
    with open(sim_dir / "positions.csv", newline="") as f:
        rows = list(csv.reader(f))
    series = np.array(rows[1:], dtype=float)
    at = summary["reached_at_s"]
    assert 0 < at < reference["duration_s"]
    row = series[np.argmin(np.abs(series[:, 0] - at))]
    ids = [str(i) for i in (1, 2, 3, 4)]
    theirs = row[1:].reshape(len(ids), 2)
    ours = np.array([summary["final"][i] for i in ids])
    apart = np.linalg.norm(ours - theirs, axis=1)
    assert apart.max() < ROBOT_DIAMETER_M / 2, dict(zip(ids, apart.round(4)))
    assert summary["lockstep"] and summary["min_robot_separation_m"] >= 0.32


def simulated_at(mission: Path, at_s: float, out: Path) -> dict[str, np.ndarray]:
    """``concord mission simulate``'s positions of each agent at mission time ``at_s``."""
    done = subprocess.run(concord("mission", "simulate", str(mission), "--json", "--out", str(out)),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    with open(out / "positions.csv", newline="") as f:
        rows = list(csv.reader(f))
    series = np.array(rows[1:], dtype=float)
    row = series[np.argmin(np.abs(series[:, 0] - at_s))]
    ids = [name.split("_")[1] for name in rows[0][1::2]]  # x_<id>_m, y_<id>_m, ...
    return {i: row[1 + 2 * n: 3 + 2 * n] for n, i in enumerate(ids)}


@pytest.mark.timeout(150)
@pytest.mark.parametrize("name", ["ch3-first-order", "ch3-second-order", "ch4-event-triggered", "ch5-lqr"])
def test_every_example_mission_headless_reaches_consensus_where_the_simulator_does(name, tmp_path):
    """The other example missions (the default has its own test above) at 10x: consensus
    reached, exit 0, and each agent within a robot's size of where `concord mission
    simulate` has it at the instant the coordinator declared consensus (measured: 0.07 m
    for ch4 to 0.25 m for ch5's double integrators), the two groups' centres within 0.25 m."""
    mission = EXAMPLES / f"{name}.toml"
    done = subprocess.run(concord("up", "--headless", "--speedup", "10", str(mission), *FREE,
                                  "--runs-dir", str(tmp_path / "runs")),
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads((run_folder(done.stdout) / "summary.json").read_text())
    assert summary["reached"] is True
    theirs = simulated_at(mission, summary["reached_at_s"], tmp_path / "simulated")
    ours = {i: np.array(p) for i, p in summary["final"].items()}
    assert set(ours) == set(theirs)
    apart = {i: round(float(np.linalg.norm(ours[i] - theirs[i])), 3) for i in ours}
    assert max(apart.values()) < ROBOT_DIAMETER_M, apart
    centres = np.mean(list(ours.values()), axis=0) - np.mean(list(theirs.values()), axis=0)
    assert np.linalg.norm(centres) < 0.25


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
    from mission.missionfile import load_mission

    mission = load_mission(default_mission_path())
    assert sorted(a.kind for a in mission.agents) == ["quad", "rover", "rover", "rover"]
    assert mission.protocol == "heterogeneous-ismc" and mission.dwell.period_s == 5.0
    assert mission.topology.schedule == "random"
    assert all(g.has_spanning_tree() for g in mission.schedule().graphs)
    assert os.path.isfile(default_mission_path())
