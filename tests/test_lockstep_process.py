"""A fleet in a world, on real processes: robots cannot overlap, and the same mission in
lockstep gives the same summary.json at different paces."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.launcher import child_environment

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "mission" / "examples" / "ch6-ismc.toml"
WALL_FIELDS = {"mission_id", "real_time_factor", "speedup"}


def lockstep_run(tmp_path, speedup):
    runs = tmp_path / f"runs-{speedup}"
    done = subprocess.run(
        [sys.executable, "-m", "concord", "up", str(MISSION), "--headless", "--lockstep", "--speedup", speedup,
         "--runs-dir", str(runs), "--gcs-port", "free", "--api-ports", "free"],
        capture_output=True, text=True, cwd=ROOT, timeout=240, env=child_environment(),
    )  # fmt: skip
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    folder = Path(done.stdout.splitlines()[-1])
    return json.loads((folder / "summary.json").read_text())


@pytest.mark.timeout(300)
def test_the_same_mission_in_lockstep_gives_the_same_summary_at_any_pace(tmp_path):
    fast, paced = lockstep_run(tmp_path, "max"), lockstep_run(tmp_path, "10")
    assert fast["lockstep"] and fast["reached"]
    assert fast["min_robot_separation_m"] >= 0.32  # the world's contacts: robots' discs never overlap
    assert fast["real_time_factor"] > 0 and fast["speedup"] == "max" and paced["speedup"] == 10
    assert {k: v for k, v in fast.items() if k not in WALL_FIELDS} == \
        {k: v for k, v in paced.items() if k not in WALL_FIELDS}
