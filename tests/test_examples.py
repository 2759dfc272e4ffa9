"""The scripts in examples/ run, unmodified, against real vehicle processes as a user runs them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sitl.autopilot_params import build_params
from tests.sitl_process import sitl_vehicle  # noqa: F401  (the fixture)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
SPEEDUP = 4.0  #: the vehicles' pace: the scripts' own waits are wall time, MAVSDK's too


def run(script: str, *args: str, timeout_s: float = 120.0) -> list[str]:
    """Run ``examples/script`` with ``args``; its output lines (it must exit 0)."""
    done = subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout_s)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout.splitlines()


@pytest.mark.timeout(150)
def test_mavsdk_takeoff_and_land(sitl_vehicle):  # noqa: F811
    pytest.importorskip("mavsdk.asyncio")
    v = sitl_vehicle("quad", speedup=SPEEDUP)
    lines = run("takeoff_and_land.py", "--url", v.api_url, "--hover-s", "1")
    assert lines[-1] == "landed and disarmed" and "armed; taking off" in lines


@pytest.mark.timeout(150)
def test_mavsdk_mission_from_a_qgroundcontrol_plan(sitl_vehicle):  # noqa: F811
    pytest.importorskip("mavsdk.asyncio")
    v = sitl_vehicle("quad", speedup=SPEEDUP)
    lines = run("mission_from_plan.py", str(EXAMPLES / "square.plan"), "--url", v.api_url)
    assert lines[0] == f"uploaded 5 items from {EXAMPLES / 'square.plan'}"
    assert lines[-1] == "mission done, landed and disarmed"
    reached = [int(line.split()[1]) for line in lines if line.startswith("item ")]
    assert reached == sorted(reached) and len(reached) >= 3, lines


@pytest.mark.timeout(60)
def test_pymavlink_parameters(sitl_vehicle):  # noqa: F811
    v = sitl_vehicle("quad", speedup=SPEEDUP)
    lines = run("parameters.py", "MPC_XY_CRUISE", "1.5", "--url", v.api_client_url, timeout_s=50.0)
    assert lines[-1] == "MPC_XY_CRUISE set to 1.5"
    assert lines[0] == f"system {v.sysid}: {len(build_params('quad'))} parameters"  # the whole list came
    done = subprocess.run([sys.executable, str(EXAMPLES / "parameters.py"), "NO_SUCH_PARAM", "1", "--url",
                           v.api_client_url], capture_output=True, text=True, cwd=ROOT, timeout=50)
    assert done.returncode == 1 and done.stdout.splitlines()[-1] == "NO_SUCH_PARAM: no such parameter"


@pytest.mark.timeout(120)
def test_the_pytest_example_passes():
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           str(EXAMPLES / "test_with_a_fleet.py")], capture_output=True, text=True, cwd=ROOT,
                          timeout=110)
    assert done.returncode == 0 and "1 passed" in done.stdout, done.stdout + done.stderr
