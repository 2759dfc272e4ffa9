"""Short versions of the long campaigns of :mod:`tests.campaign`, in the default suite.

Each section runs one campaign's ``run(args)`` with small numbers (the arguments parsed by
its own ``add_arguments``, so they are the command line's) and asserts that no row of its
table failed; the table is printed, so ``pytest -s`` shows it.
"""

from __future__ import annotations

import argparse

import pytest


def campaign_args(module, *argv: str) -> argparse.Namespace:
    """``argv`` parsed as ``python -m tests.campaign NAME ARGV`` would parse it for ``module``."""
    parser = argparse.ArgumentParser()
    module.add_arguments(parser)
    return parser.parse_args(list(argv))


# --- fuzz ---


@pytest.mark.timeout(120)
def test_fuzz_campaign_short_signed_rover_and_ground_station():
    """20,000 fuzzed frames at a rover standing armed in Hold and at the ground station
    running Chapter 3's first-order mission, both signed (tests/test_fuzz.py has the
    unsigned quad): every row holds. About 25 s wall."""
    from tests.campaign import fuzz

    results = fuzz.run(campaign_args(fuzz, "--frames", "20000", "--targets", "rover,gcs", "--signing", "on"))
    results.print()
    assert len(results.rows) > 20
    assert not results.failed, [(r.check, r.value, r.must) for r in results.failed]


# --- station ---


@pytest.mark.timeout(180)
def test_station_campaign_short_forty_robots():
    """The station campaign for 24 s wall on a ring of 40 robots, sampled every second: the run
    ends with a summary when interrupted, nothing refused, the memory's rows reported (25 %
    allowed for a run this short)."""
    from tests.campaign import station

    args = campaign_args(station, "--agents", "40", "--minutes", "0.4", "--sample-s", "1")
    results = station.run(args, max_growth=0.25)
    assert not results.failed, [(r.check, r.value) for r in results.failed]
    assert any(r.check.startswith("mission time reached") for r in results.rows)


# --- soak ---


@pytest.mark.timeout(120)
def test_soak_campaign_short_two_quads_two_rovers():
    """The soak campaign for 12 s wall: 2 quads + 2 rovers at 10x flying and driving from a
    ground station, memory sampled every 2.5 s: every row holds, with 25 % allowed for the
    memory growth (a process still settles in its first minute; the campaign's own bound,
    5 %, is for 30 minutes; 20 s gave +1.8 % at worst). About 14 s wall."""
    from tests.campaign import soak

    args = campaign_args(soak, "--minutes", str(12 / 60), "--quads", "2", "--rovers", "2", "--speedup", "10",
                         "--sample-s", "2.5")
    results = soak.run(args, max_growth=0.25)
    results.print()
    assert any(r.check.startswith("memory of quad vehicles") for r in results.rows)
    assert not results.failed, [(r.check, r.value, r.must) for r in results.failed]


# --- faults ---


@pytest.mark.timeout(120)
def test_faults_campaign_short_commands_params_and_unsigned_heartbeats():
    """Three of the six injections on real processes (the full disk is tests/test_full_disk.py;
    the forger and the outage run whole missions: the campaign's own): every row holds."""
    from tests.campaign import faults

    results = faults.run(campaign_args(faults, "--only", "commands,corrupt-params,unsigned-heartbeat"))
    results.print()
    assert sum(r.check.startswith("corrupt-params") for r in results.rows) == len(faults.CORRUPTIONS) + 1
    assert not results.failed, [(r.check, r.value, r.must) for r in results.failed]


# --- repeat ---


@pytest.mark.timeout(120)
def test_repeat_campaign_short_twice_the_quickest_example():
    """Chapter 3's first-order example twice end to end: no flake, the two summaries the
    same as each other and as the simulator's."""
    from tests.campaign import repeat

    results = repeat.run(campaign_args(repeat, "--times", "2", "--examples", "ch3-first-order"))
    results.print()
    assert not results.failed, [(r.check, r.value, r.must) for r in results.failed]


# --- sweep ---


@pytest.mark.timeout(120)
def test_sweep_campaign_short_the_chapter_3_beta_example():
    """Chapter 3's β example sweep on 2 workers, again from the cache, and on 1 worker: every
    row holds, issue 15's finding (convergence to 2.5–3.5× Lemma 3.1's bound) with them.
    About 10 s wall."""
    from tests.campaign import sweep

    results = sweep.run(campaign_args(sweep, "--examples", "ch3-beta-scale", "--no-vehicles"))
    results.print()
    assert any(r.check.startswith("ch3-beta-scale: converged through") for r in results.rows)
    assert not results.failed, [(r.check, r.value, r.must) for r in results.failed]


# --- gcs ---


@pytest.mark.timeout(120)
def test_gcs_campaign_short_ten_vehicles():
    """The ground-station campaign at 10 synthetic vehicles for 2 s: no frame lost, every
    key's view drawn (no timing target is set at 10 vehicles: the suite shares the machine).
    About 10 s wall."""
    from tests.campaign import gcs

    results = gcs.run(campaign_args(gcs, "--vehicles", "10", "--runs", "1", "--seconds", "2"))
    results.print()
    assert any(r.check.endswith("key→redraw worst") for r in results.rows)
    assert not results.failed, [(r.check, r.value, r.must) for r in results.failed]


# --- networks ---


@pytest.mark.timeout(180)
def test_networks_campaign_short_a_ring_of_251_robots():
    """The networks campaign at 251 robots for 2 s (the last on network 1): every agent
    in, nothing refused, two traffic logs. About 12 s wall."""
    from tests.campaign import networks

    results = networks.run(campaign_args(networks, "--agents", "251", "--seconds", "2"))
    results.print()
    assert any(r.check.endswith("traffic logs") for r in results.rows)
    assert not results.failed, [(r.check, r.value, r.must) for r in results.failed]


# --- px4 ---

PX4_CONFTEST = '''
def pytest_addoption(parser):
    parser.addoption("--url", default="udpin://0.0.0.0:14540")
    parser.addoption("--speed-factor", type=float, default=None)
'''
PX4_TESTS = '''
import pytest
from pymavlink import mavutil


@pytest.fixture
def link(request):
    url = request.config.getoption("url").replace("udpin://", "udpin:")
    mav = mavutil.mavlink_connection(url, source_system=245)
    assert mav.wait_heartbeat(timeout=20) is not None
    yield mav
    mav.close()


@pytest.mark.multicopter
def test_ground_truth_streams(link):
    link.mav.command_long_send(link.target_system, 1, 511, 0, 115, 1e6 / 15, 0, 0, 0, 0, 0)
    assert link.recv_match(type="HIL_STATE_QUATERNION", blocking=True, timeout=10) is not None


@pytest.mark.multicopter
def test_a_parameter_px4_has(link):
    link.mav.param_request_read_send(link.target_system, 1, b"NO_SUCH_PARAM", -1)
    assert link.recv_match(type="PARAM_VALUE", blocking=True, timeout=3) is not None, "no NO_SUCH_PARAM"


@pytest.mark.vtol
def test_not_selected():
    raise AssertionError("a VTOL test is not PX4 CI's multicopter selection")
'''
PX4_VALIDATION = '''
print("  [PASS] first check")
print("  [\\033[31mFAIL\\033[0m] second check")
print("         expected 2, got 0")
'''


@pytest.mark.timeout(180)
def test_px4_campaign_short_runs_a_suite_test_by_test_against_fresh_vehicles(tmp_path, capsys):
    """A stand-in for PX4's suite (its conftest's --url and --speed-factor, markers, a file
    that does not collect, the validation script's [PASS]/[FAIL] lines) run by the campaign
    with this venv: each test against its own vehicle, a row per file and the share."""
    import sys
    from pathlib import Path

    from tests.campaign import px4

    (tmp_path / "conftest.py").write_text(PX4_CONFTEST)
    (tmp_path / "test_multicopter_stand_in.py").write_text(PX4_TESTS)
    (tmp_path / "test_multicopter_broken.py").write_text("import no_such_module\n")
    (tmp_path / px4.VALIDATION).write_text(PX4_VALIDATION)
    (tmp_path / "pytest.ini").write_text("[pytest]\naddopts = --strict-markers -p no:cacheprovider\n"
                                         "markers =\n    multicopter: a\n    offboard: b\n"
                                         "    offboard_attitude: c\n    vtol: d\n")
    venv = Path(sys.executable).parents[1]
    results = px4.run(campaign_args(px4, str(tmp_path), "--venv", str(venv), "--speedup", "2", "--timeout", "60"))
    rows = {r.check: r for r in results.rows}
    printed = capsys.readouterr().out
    assert "passed  test_multicopter_stand_in.py::test_ground_truth_streams" in printed
    assert "failed  test_multicopter_stand_in.py::test_a_parameter_px4_has" in printed and "no NO_SUCH_PARAM" in printed
    assert rows["test_multicopter_stand_in.py"].value == "1/2" and not rows["test_multicopter_stand_in.py"].ok
    assert rows["test_multicopter_broken.py"].value == "0/0 (+1 the suite cannot run)"
    assert "does not collect" in rows["  test_multicopter_broken.py: why"].value
    assert rows[px4.VALIDATION].value == "1/2" and "expected 2, got 0" in rows[f"  {px4.VALIDATION}: why"].value
    assert rows["total (tests and checks)"].value == "2/4 (50 %)" and not rows["total (tests and checks)"].ok
    assert rows["the suite's own errors (not counted)"].value == "1"
    assert "vtol" not in printed


# --- examples ---

EXAMPLE_STAND_INS = {
    # imports as the published examples do; exits 0 only when the client's import names mavsdk_grpc
    "tune.py": "from mavsdk import System\nimport sys\n"
               "sys.exit(0 if System.__module__.startswith('mavsdk_grpc') else 3)\n",
    # runs until stopped: passes; the child it starts (as an example starts its mavsdk_server) goes with it
    "telemetry.py": "import os, subprocess, sys, time\nchild = subprocess.Popen(['sleep', '600'])\n"
                    "open(os.environ['CHILD_PID_FILE'], 'w').write(str(child.pid))\nprint('printing for ever')\n"
                    "time.sleep(600)\n",
    # mavsdk_server 4 refuses the example's fence before sending it: ends as against PX4
    "geofence.py": "import time\nprint('GeofenceError: INVALID_ARGUMENT: Invalid Argument')\ntime.sleep(600)\n",
    "telemetry_flight_mode.py": "print('flight mode: HOLD')\n",  # ends where it should run on: fails
    # runs on, but a task of it died with a traceback: fails
    "telemetry_status_text.py": "import time, traceback\ntry:\n    1 / 0\nexcept ZeroDivisionError:\n"
                                "    traceback.print_exc()\ntime.sleep(600)\n",
    "camera.py": "raise SystemExit(1)\n",  # not applicable: never run
    "a_new_example.py": "",  # not in the campaign's table: fails, asking for its expected end
}


@pytest.mark.timeout(120)
def test_examples_campaign_short_runs_each_example_unmodified_against_a_fresh_vehicle(tmp_path, capsys, monkeypatch):
    """A stand-in examples folder run by the campaign with this venv's mavsdk-grpc: the import
    migrated, an exit, a run-on and a client's refusal judged by how they end against PX4 SITL,
    an example stopped with what it started, the not-applicable listed and never run, an
    example the campaign does not know failed, the folder untouched."""
    import os
    import sys

    pytest.importorskip("mavsdk_grpc")
    from tests.campaign import examples

    for name, text in EXAMPLE_STAND_INS.items():
        (tmp_path / name).write_text(text)
    child_pid_file = tmp_path.parent / f"{tmp_path.name}-child.pid"
    monkeypatch.setenv("CHILD_PID_FILE", str(child_pid_file))
    args = campaign_args(examples, str(tmp_path), "--clients", "grpc4", "--python", sys.executable,
                         "--speedup", "30")
    results = examples.run(args)
    rows = {r.check: r for r in results.rows}
    printed = capsys.readouterr().out
    assert "passed  tune" in printed and "passed  telemetry  " in printed and "passed  geofence" in printed
    child = int(child_pid_file.read_text())
    with pytest.raises(ProcessLookupError):  # the example's whole process group was stopped
        os.kill(child, 0)
    assert "not applicable  camera" in printed
    assert rows["grpc4"].value == "3/6 (1 not applicable)" and not rows["grpc4"].ok
    assert "ended (exit 0)" in rows["  grpc4: telemetry_flight_mode"].value
    assert "a traceback" in rows["  grpc4: telemetry_status_text"].value
    assert "new example" in rows["  grpc4: a_new_example"].value
    assert "takeoff_and_land" in rows["examples the folder lacks"].value
    assert (tmp_path / "tune.py").read_text() == EXAMPLE_STAND_INS["tune.py"]
    assert not examples.run(campaign_args(examples, str(tmp_path), "--clients", "mavsdk3,nope")).rows[0].ok
