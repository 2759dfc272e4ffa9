"""A full disk under the runs folder (issue 11, defect 3): ``concord up`` on Chapter 6's
example, whose every file write is limited to 1500 bytes from the moment the fleet is
ready (``prlimit`` of ``RLIMIT_FSIZE`` on the ground-station process alone, SIGXFSZ
ignored, so a write past it fails with EFBIG as a write to a full disk fails with ENOSPC).

Only the ground station is limited: the vehicles, already running, write nothing of the
run, and a vehicle under the limit would leave .pyc files cut short (CPython installs
them), which break every later import of those modules.

run.json, mission.toml and conditions.json were written before; the events log, the tlog,
summary.json, record.json and the figures cannot be. Each failing file is one line on
stderr, never a traceback; the vehicles are stopped; summary.json is retried once and then
given on stderr; the last line is still the run folder; and the exit status tells
"consensus reached, but the run folder is incomplete" (3) from "not reached" (1, or 4).
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess

from gcs.runlog import RunFolder
from tests.test_up import EXAMPLES, FREE, concord, run_folder, vehicles_of

LIMIT_B = 1500


def run_on_a_full_disk(runs_dir) -> tuple[int, str, str]:
    """``concord up`` on Chapter 6's example into ``runs_dir``, its writes limited to
    :data:`LIMIT_B` once the fleet is ready: (exit status, stdout, stderr)."""
    up = subprocess.Popen(concord("up", str(EXAMPLES / "ch6-ismc.toml"), "--headless", "--speedup", "max",
                                  "--runs-dir", str(runs_dir), *FREE),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          preexec_fn=lambda: signal.signal(signal.SIGXFSZ, signal.SIG_IGN),
                          env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
    try:
        lines = []
        for line in up.stdout:
            lines.append(line)
            if line.startswith("ready: every vehicle armed"):
                resource.prlimit(up.pid, resource.RLIMIT_FSIZE, (LIMIT_B, LIMIT_B))
                break
        out, err = up.communicate(timeout=120)
    finally:
        up.kill()
        up.wait()
    return up.returncode, "".join(lines) + out, err


def test_a_full_disk_is_one_line_per_file_and_exit_status_3(tmp_path):
    code, stdout, err = run_on_a_full_disk(tmp_path)
    assert "Traceback" not in err, err
    folder = run_folder(stdout)
    assert "consensus reached" in stdout
    assert code == 3, (code, err)
    said = err.splitlines()
    assert any("summary.json" in line and "File too large" in line for line in said), said
    (kept,) = [json.loads(line) for line in said if line.startswith("{")]
    assert kept["reached"] is True and kept["name"] == "ch6-ismc"
    assert said[-1].endswith("is incomplete (consensus reached; exit status 3)"), said
    for name in ("record.json", "the figures", "events.log", "traffic.tlog"):
        assert sum(name in line for line in said) == 1, (name, said)
    assert len(said) <= 8, said  # one line per file, not one per frame or event
    assert (folder / "run.json").exists() and (folder / "conditions.json").exists()
    assert not (folder / "summary.json").exists() and not list(folder.glob(".*.tmp"))
    gcs_port = json.loads((folder / "run.json").read_text())["gcs_port"]
    assert vehicles_of(gcs_port) == []


def test_the_run_folder_counts_what_it_could_not_write(tmp_path):
    folder = RunFolder.create(tmp_path, mission_text="x = 1\n")
    assert not folder.incomplete
    folder._events.close()  # as a write on a full disk fails
    folder.log_event("one")
    folder.log_event("two")
    assert folder.incomplete and folder.failures == ["events.log: I/O operation on closed file."]
    folder.close()


def test_a_reader_that_goes_away_stops_the_printing_not_the_run(tmp_path):
    """``concord up | head -3``: the pipe breaks, the run goes on and writes its folder."""
    up = subprocess.Popen(concord("up", str(EXAMPLES / "ch6-ismc.toml"), "--headless", "--speedup", "max",
                                  "--runs-dir", str(tmp_path), *FREE),
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        up.stdout.readline()
        up.stdout.close()
        err = up.stderr.read()
        up.wait(timeout=120)
    finally:
        up.kill()
        up.wait()
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert up.returncode == 0, err
    (folder,) = tmp_path.iterdir()
    assert json.loads((folder / "summary.json").read_text())["reached"] is True
