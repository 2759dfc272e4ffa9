"""Inputs that cannot hurt (issue 28): every number, size, name and file is answered in
seconds, with one line naming what is wrong, and never a hang, a traceback or NaN as JSON.

Each case is one a careless or hostile user met before: the command as they run it (a
subprocess of ``concord``), a hard time limit, and what it must say.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.replay import ReplayError, frame_times, load_run
from mission.files import bounds

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "mission" / "examples"
QUICK_S = 5.0  #: every refusal here comes within this much wall time


def concord(*argv: str, timeout: float = 60.0, **kwargs) -> tuple[subprocess.CompletedProcess, float]:
    """``concord ARGV`` as a user runs it; (what it did, its wall seconds)."""
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "concord", *argv], capture_output=True, text=True, timeout=timeout,
                          cwd=kwargs.pop("cwd", ROOT), **kwargs)
    return done, time.monotonic() - start


def changed(tmp_path: Path, example: str, old: str, new: str) -> Path:
    """The example mission with one line changed, as a file."""
    text = (EXAMPLES / f"{example}.toml").read_text()
    assert old in text, old
    path = tmp_path / f"{example}.toml"
    path.write_text(text.replace(old, new, 1))
    return path


ABSURD = [
    ("ch3-first-order", "h_s = 0.5", "h_s = 1e-6", "sampling.h_s", "[0.02, 3600] s"),
    ("ch3-first-order", "h_s = 0.5", "h_s = 1e-320", "sampling.h_s", "[0.02, 3600] s"),
    ("ch6-ismc", "period_s = 5.0", "period_s = 1e-6", "dwell.period_s", "[0.02, 3600] s"),
    ("ch3-first-order", "rotate_speed_mps = 0.4", "rotate_speed_mps = 1e-320", "sampling.rotate_speed_mps",
     "[0.01, 0.5] m/s"),
    ("ch3-first-order", "heading_deg = 30.0", "heading_deg = 1e308", "agents[0].heading_deg", "[-360, 360] °"),
    ("ch3-first-order", "edges = [[1, 2], [2, 3]", "edges = [[1, 2, 1e308], [2, 3]", "topology.graphs[0].edges[0][2]",
     "(0, 1000]"),
]


@pytest.mark.parametrize("example, old, new, field, within", ABSURD, ids=[c[2] for c in ABSURD])
@pytest.mark.parametrize("command", [["mission", "check"], ["mission", "simulate", "--ideal", "--json"],
                                     ["mission", "simulate", "--json"], ["up", "--headless"]])
def test_an_absurd_number_is_refused_at_once_naming_its_field_by_every_command(tmp_path, example, old, new, field,
                                                                               within, command):
    """Periods of a microsecond (the ideal run took gigabytes), weights of 1e308 (NaN as
    JSON), a heading of 1e308 (``mission check`` passed it and ``up`` failed after a
    minute): one validator refuses each, naming the field and its range, exit 2."""
    path = changed(tmp_path, example, old, new)
    done, took = concord(*command, str(path), "--runs-dir", str(tmp_path)) if command[0] == "up" else \
        concord(*command, str(path))
    assert done.returncode == 2 and took < QUICK_S, (done.stdout[-500:], done.stderr)
    assert f"{path}: {field}: must be within {within}" in done.stderr and "Traceback" not in done.stderr
    assert done.stdout == "" and len(done.stderr.strip().splitlines()) == 1
    assert not any(tmp_path.glob("2*"))  # no run folder


def test_a_sweep_axis_that_gives_an_absurd_number_is_refused_the_same(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text('mission = "ch3-first-order"\nmodel = "ideal"\n[axes]\n"sampling.h_s" = [0.5, 1e-6]\n')
    done, took = concord("sweep", str(sweep), "--out", str(tmp_path / "out"))
    assert done.returncode == 2 and took < QUICK_S
    assert 'axes."sampling.h_s"[1]: sampling.h_s must be within [0.02, 3600] s, got 1e-06' in done.stderr
    assert not (tmp_path / "out").exists()


def test_a_run_that_overflows_stops_with_the_input_that_caused_it_and_no_json_nan(tmp_path):
    """β past Lemma 3.1's bound a millionfold (in range, and run with the conditions failing):
    the ideal agents' states overflow; it says so, naming β, instead of printing NaN."""
    path = changed(tmp_path, "ch3-first-order", 'beta = "auto"', "beta = 1e6")
    done, took = concord("mission", "simulate", str(path), "--ideal", "--json")
    assert done.returncode == 1 and took < QUICK_S and done.stdout == ""
    assert "the ideal agents' states overflowed" in done.stderr and "β (given) = 1e+06" in done.stderr
    assert "NaN" not in done.stderr and "RuntimeWarning" not in done.stderr


def test_json_is_strict_and_a_name_s_escapes_are_escaped_everywhere(tmp_path):
    """A mission name with terminal escapes and a right-to-left override: shown escaped by
    ``mission check``, in the text and the JSON of ``simulate`` (which stays strict JSON)."""
    evil = r"evil\u001b[2J\u001b[31mred\u202etxt.exe"
    path = changed(tmp_path, "ch3-first-order", 'name = "ch3-first-order"', f'name = "{evil}"')
    for command in (["mission", "check"], ["mission", "simulate", "--ideal"],
                    ["mission", "simulate", "--ideal", "--json"]):
        done, _ = concord(*command, str(path))
        assert done.returncode in (0, 1), done.stderr
        assert "\x1b" not in done.stdout and "\u202e" not in done.stdout, command
    summary = json.loads(done.stdout, parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))
    assert summary["name"] == "evil\x1b[2J\x1b[31mred\u202etxt.exe"  # the name itself is kept, as written


@pytest.mark.parametrize("text, says", [
    ("x" + ".a" * 30_000 + " = 1\n", "nested 30001 deep, more than 32"),
    ("x = " + "[" * 500 + "]" * 500 + "\n", "nested 500 deep, more than 32"),
])
def test_a_file_nested_too_deep_is_refused_before_it_is_parsed(tmp_path, text, says):
    """30,000 dotted key levels cost 3.6 GB and 12 s inside tomllib before "name: missing"."""
    path = tmp_path / "deep.toml"
    path.write_text(text)
    done, took = concord("mission", "check", str(path))
    assert done.returncode == 2 and took < QUICK_S and says in done.stderr


def test_a_file_too_large_is_refused_unread(tmp_path):
    """A 200 MB mission file was read whole; now its size alone refuses it (a sparse file
    here: reading it would take seconds, refusing it none)."""
    path = tmp_path / "huge.toml"
    with open(path, "wb") as f:
        f.truncate(200 * 1024 * 1024)
    for command in (["mission", "check", str(path)], ["up", "--headless", str(path), "--runs-dir", str(tmp_path)]):
        done, took = concord(*command)
        assert done.returncode == 2 and took < QUICK_S
        assert "209,715,200 bytes: larger than 1,048,576, so not read" in done.stderr


@pytest.mark.timeout(60)
def test_a_million_run_sweep_says_what_it_will_do_in_a_second_and_ctrl_c_is_130(tmp_path):
    """The largest sweep there is: its plan (the runs, about how long) comes within a second,
    then progress while the runs are made; Ctrl-C then is exit 130, one line, no traceback."""
    sweep = tmp_path / "million.toml"
    sweep.write_text('mission = "ch3-first-order"\nmodel = "ideal"\n[axes]\n'
                     '"sampling.beta" = {start = 0.01, stop = 0.2, num = 100}\n'
                     '"agents.1.x" = {start = -1, stop = 1, num = 100}\n'
                     '"agents.2.x" = {start = -1, stop = 1, num = 100}\n')
    start = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "concord", "sweep", str(sweep), "--out", str(tmp_path / "out")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    first = proc.stderr.readline()
    assert time.monotonic() - start < 1.0 + 1.0  # (an interpreter's start-up is the other second)
    assert first.startswith("concord sweep: 1,000,000 runs (100 × 100 × 100) of ch3-first-order") and "about" in first
    progress = proc.stderr.readline()
    assert "runs made" in progress and "ETA" in progress
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "Traceback" not in err and "KeyboardInterrupt" not in err
    assert err.strip().splitlines()[-1].startswith("concord: interrupted while making the runs")


@pytest.mark.parametrize("when_s", [0.4, 0.9])
def test_ctrl_c_at_any_instant_of_start_up_exits_cleanly_and_leaves_nothing(tmp_path, when_s):
    """SIGINT while the commands were imported gave a traceback, and while the fleet came up
    exit 1 with no word. (The first few tens of milliseconds, before Python runs any of
    Concord, are Python's own: on a loaded machine 0.2 s may still be in them.)"""
    proc = subprocess.Popen([sys.executable, "-m", "concord", "up", "--headless", "--speedup", "max",
                             "--gcs-port", "free", "--api-ports", "free", "--runs-dir", str(tmp_path / "runs")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    time.sleep(when_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    # 130, or killed by SIGINT (which a shell reports as 130 too): CPython ends so after an
    # interrupt that fell inside a compiled module's start-up (scipy's), even one we caught
    assert proc.returncode in (130, -signal.SIGINT), (proc.returncode, err)
    assert "Traceback" not in err and "interrupted" in err.strip().splitlines()[-1]
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_an_interrupt_python_could_only_report_is_not_lost():
    """A Ctrl-C raised inside the import machinery's weakref callback was printed as
    "Exception ignored" and the run went on to its end (exit 0)."""
    from concord.entry import EarlyInterrupts
    from gcs.session.signals import StopSignals, handling_signals

    stop = StopSignals()
    with pytest.raises(KeyboardInterrupt):
        stop.handle(signal.SIGINT, None)  # raised where nothing passes it on: lost
    with pytest.raises(KeyboardInterrupt):
        stop.check(taken=False)
    stop.check(taken=True)  # the run took it: nothing more

    early, handled = EarlyInterrupts(), []
    previous = signal.signal(signal.SIGINT, early)
    try:
        with handling_signals(lambda signum, frame: handled.append(signum)):
            assert handled == []  # nothing came before the block
        with pytest.raises(KeyboardInterrupt):
            early(signal.SIGINT, None)
        with handling_signals(lambda signum, frame: handled.append(signum)):
            assert handled == [signal.SIGINT]  # the noted one is the new handler's
    finally:
        signal.signal(signal.SIGINT, previous)


def test_the_embedded_cluster_serves_no_dashboard_unless_asked(tmp_path):
    """The docs said there was none, yet the scheduler served HTTP on 127.0.0.1:8787."""
    from concord.sweep.cluster import DASHBOARD_ADDRESS, dask_client

    with dask_client(1) as client:
        port = client.cluster.scheduler.services["dashboard"].port
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            probe.bind(("127.0.0.1", int(DASHBOARD_ADDRESS.rsplit(":", 1)[1])))  # 8787 is nobody's
        assert port != 8787


# --- run folders are untrusted input --------------------------------------------------------------


def _tlog(path: Path, stamps: list[float]) -> None:
    """A traffic.tlog of a rover's HEARTBEATs (system 1) at Unix times ``stamps``."""
    from mission.dialect import concord as M

    mav = M.MAVLink(None, 1, 1)
    with open(path, "wb") as f:
        for t in stamps:
            frame = M.MAVLink_heartbeat_message(10, 12, 0, 0, 3, 3).pack(mav)
            f.write(struct.pack(">Q", int(t * 1e6)) + frame)


@pytest.mark.parametrize("gap_s", [3600.0, 86400.0])
def test_replay_bounds_its_frames_by_the_traffic_not_by_the_timestamps(tmp_path, gap_s):
    """A last frame an hour (1.46 GB) or a day (ArrayMemoryError) after the rest: two frames
    for the quiet span, whatever its length."""
    now = time.time()
    _tlog(tmp_path / "traffic.tlog", [now + 0.1 * n for n in range(50)] + [now + gap_s])
    start = time.monotonic()
    replay = load_run(tmp_path)
    assert time.monotonic() - start < QUICK_S and len(replay.frames) < 100
    assert replay.frames[-1][0] == pytest.approx(gap_s, abs=1e-3)
    assert frame_times([0.0, 0.1, 0.2, 1e6], 0.05, 2.0) == pytest.approx([0.0, 0.05, 0.1, 0.15, 0.2, 1e6])


def test_an_absurd_timestamp_is_a_corrupt_file_in_one_line(tmp_path):
    """A first timestamp of 0xFF… asked for 537 TiB."""
    _tlog(tmp_path / "traffic.tlog", [time.time()] * 3)
    data = bytearray((tmp_path / "traffic.tlog").read_bytes())
    data[:8] = b"\xff" * 8
    (tmp_path / "traffic.tlog").write_bytes(bytes(data))
    with pytest.raises(ReplayError, match=r"frame 1 is stamped .* not a time a run was made at: the file is corrupt"):
        load_run(tmp_path)


def test_replay_of_a_lockstep_run_without_its_record_takes_its_pace_from_the_run(tmp_path):
    """``run.json`` of a run at ``--speedup max`` says "max": replay said it was not a number."""
    _tlog(tmp_path / "traffic.tlog", [time.time() + 0.1 * n for n in range(20)])
    (tmp_path / "run.json").write_text(json.dumps({"speedup": "max", "lockstep": True}))
    assert load_run(tmp_path).frames


# --- messages that name the real cause -------------------------------------------------------------


def test_a_taken_world_port_names_the_world_and_its_command(tmp_path):
    """It showed ``python3 -m concord sitl --listen=…`` as the world's command."""
    from gcs.launcher import Fleet, FleetSpec, FleetStartError, free_udp_ports

    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    (port,) = free_udp_ports(1)
    spec = FleetSpec.from_counts(0, 1, gcs_port="free", api_ports="free").in_lockstep(port=port)
    holder.bind(("127.0.0.1", port))  # taken after the plan, before the start
    try:
        with pytest.raises(FleetStartError) as caught:
            Fleet(spec).start()
    finally:
        holder.close()
    assert str(caught.value) == (f"the world's port {port} on 127.0.0.1 is taken (another fleet's world holds it): "
                                 "try --world-port free")


def test_a_failed_start_leaves_no_run_folder(tmp_path):
    env = {**os.environ, "CONCORD_SITL_COMMAND": f"{sys.executable} {ROOT / 'tests' / 'fake_vehicle.py'}",
           "FAKE_VEHICLE": "fail=2"}
    done, took = concord("up", "--headless", "--free-run", "--gcs-port", "free", "--api-ports", "free", "--runs-dir",
                         str(tmp_path / "runs"), str(EXAMPLES / "ch3-first-order.toml"), env=env)
    assert done.returncode == 1 and "fake failure of system 2" in done.stderr and took < 30
    assert not any((tmp_path / "runs").iterdir())


def test_the_range_table_is_one_for_every_reader():
    """The one validator: the parser's fields and the sweep's paths find the same bounds."""
    assert bounds.bound_for_path("agents.3.x") is bounds.MISSION["agents[].x"]
    assert bounds.bound_for_path("topology.graphs.0.edges.1.2") is bounds.MISSION["topology.graphs[].edges[].weight"]
    assert bounds.bound_for_path("topology.graphs.0.edges.1.0") is None and bounds.bound_for_path("name") is None
    assert bounds.mission_key("topology.transition[1][0]") == "topology.transition[][]"
