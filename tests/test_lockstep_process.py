"""A fleet in a world, on real processes (``concord up``): robots cannot
overlap, and the same mission gives the same summary.json at any pace, under a CPU hog on
both cores, on one core, and with a vehicle paused (SIGSTOP) for less than the barrier's
time-out; a vehicle killed mid-mission is dropped and the rest go on within 3 s of wall
time."""

import json
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.launcher import child_environment, free_udp_ports

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "mission" / "examples" / "ch6-ismc.toml"
#: what may differ between two runs of one mission: the run's random id and the wall clock
WALL_FIELDS = {"mission_id", "real_time_factor", "speedup"}


def start(tmp_path, name, speedup="max", prefix=(), hosts="2", extra=(), mission=MISSION):
    """``concord up`` (in lockstep, its default) headless on its own ports, its four vehicles
    in ``hosts`` (``--hosts``: by default two hosts of two), after the command ``prefix``
    (such as taskset's); (process, GCS port)."""
    gcs_port, api_base = free_udp_ports(2)
    proc = subprocess.Popen(
        [*prefix, sys.executable, "-m", "concord", "up", str(mission), "--headless", "--speedup", speedup,
         "--runs-dir", str(tmp_path / name), "--gcs-port", str(gcs_port), "--api-ports", "free", "--hosts", hosts,
         *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=child_environment(),
    )  # fmt: skip
    return proc, gcs_port


def finish(proc):
    out, err = proc.communicate(timeout=240)
    folder = Path(out.splitlines()[-1])
    return proc.returncode, out, err, json.loads((folder / "summary.json").read_text()), folder


def same(a, b):
    return {k: v for k, v in a.items() if k not in WALL_FIELDS} == {k: v for k, v in b.items() if k not in WALL_FIELDS}


def vehicle_pid(gcs_port, sysid):
    found = subprocess.run(["pgrep", "-f", "--", f"--sysid={sysid} --gcs-url=udpout:127.0.0.1:{gcs_port} "],
                           capture_output=True, text=True).stdout.split()
    assert len(found) == 1, found
    return int(found[0])


def wait_for_running(proc):
    """Read progress lines until the mission runs; the lines read."""
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if "started: every vehicle to CONSENSUS" in line:
            return lines
    raise AssertionError("the mission never started:\n" + "".join(lines))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    proc, _ = start(tmp_path_factory.mktemp("lockstep"), "reference")
    code, out, err, summary, _ = finish(proc)
    assert code == 0, out[-2000:] + err[-2000:]
    return summary


@pytest.mark.timeout(300)
def test_robots_never_overlap_and_the_pace_is_recorded(reference):
    assert reference["lockstep"] and reference["reached"] and reference["state"] == "done"
    assert reference["min_robot_separation_m"] >= 0.32  # the world's contacts: discs never overlap
    assert reference["real_time_factor"] > 0 and reference["speedup"] == "max"


@pytest.mark.timeout(300)
def test_the_same_summary_at_10x(reference, tmp_path):
    """Paced, and with one process per vehicle (the reference ran in hosts): neither the
    pace nor where the vehicles run changes the result."""
    code, out, err, summary, _ = finish(start(tmp_path, "paced", "10", hosts="each")[0])
    assert code == 0, err[-2000:]
    # paced, not at the fleet's full speed (tens of x): the world releases grants at most 10x
    # from its own start, and catches up a lag shorter than its stall timeout, so the
    # mission's window (from the instant the station saw it running) may run a little faster
    # (11.1x seen on a loaded machine)
    assert summary["speedup"] == 10 and summary["real_time_factor"] <= 12.5
    assert same(summary, reference)


@pytest.mark.timeout(300)
def test_the_same_summary_with_the_hosts_on_a_dask_cluster(reference, tmp_path):
    """``--scheduler``: the vehicles' two hosts are tasks on a running cluster's worker,
    the world and the ground station here; where the vehicles run changes nothing."""
    from tests.dask_cluster import running_cluster

    with running_cluster(tmp_path, threads=2) as (address, _):
        code, out, err, summary, _ = finish(start(tmp_path, "on-a-cluster", extra=("--scheduler", address))[0])
    assert code == 0, out[-2000:] + err[-2000:]
    assert same(summary, reference)


@pytest.mark.timeout(300)
def test_the_same_summary_from_a_fleet_split_across_two_machines(reference, tmp_path):
    """Two "machines" (tests/netns.py: this network namespace and another, a veth pair
    between them with 1 ms of delay each way where the kernel has netem): the scheduler,
    the world and the ground station here, a worker on each machine, so that one host runs
    here and one there, their vehicles talking to the world and the ground station over
    the pair. The same summary as the reference's on one machine."""
    from tests.dask_cluster import running_cluster
    from tests.netns import two_machines

    with two_machines() as machines, running_cluster(tmp_path, workers=2, host=machines.here,
                                                     prefixes=((), machines.prefix)) as (address, _):
        proc, _ = start(tmp_path, "split", extra=("--scheduler", address))
        code, out, err, summary, _ = finish(proc)
    assert code == 0, out[-2000:] + err[-2000:]
    assert f"ground station on udp {machines.here}:" in out
    # the host of the three robots here, the quadrotor's there (cut by work)
    heard = "heard on the GCS link, first heard from"
    assert all(f"vehicle {n} (rover): {heard} {machines.here}:" in out for n in (1, 2, 3))
    assert f"vehicle 4 (quad): {heard} {machines.there}:" in out
    assert same(summary, reference), machines


@pytest.mark.timeout(300)
def test_four_quadrotors_in_one_host_fly_as_four_processes(tmp_path):
    """The reference's fleet made all quadrotors (15 s of it): in one host, where their
    sensors, controllers and plants run as one kernel call each tick
    (sitl.vehicle_quad.step_each), the summary is that of one process each."""
    quads = tmp_path / "quads.toml"
    quads.write_text(MISSION.read_text().replace('kind = "rover"', 'kind = "quad"')
                     .replace("duration_s = 120.0", "duration_s = 15.0"))
    summaries = []
    for hosts in ("1", "each"):
        code, out, err, summary, _ = finish(start(tmp_path, f"quads-{hosts}", hosts=hosts, mission=quads)[0])
        assert code == 1 and "consensus not reached within" in out, out[-2000:] + err[-2000:]  # (in 15 s)
        summaries.append(summary)
    assert len(summaries[0]["final_altitude_m"]) == 4 and summaries[0]["pwm_duty_range"]
    assert same(*summaries)


def _hog(seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


@pytest.mark.timeout(300)
def test_the_same_summary_with_a_cpu_hog_on_both_cores(reference, tmp_path):
    hogs = [multiprocessing.Process(target=_hog, args=(60.0,), daemon=True) for _ in range(2)]
    for hog in hogs:
        hog.start()
    try:
        code, out, err, summary, _ = finish(start(tmp_path, "loaded")[0])
    finally:
        for hog in hogs:
            hog.terminate()
            hog.join(5)
    assert code == 0, err[-2000:]
    assert same(summary, reference)


@pytest.mark.timeout(300)
@pytest.mark.skipif(shutil.which("taskset") is None, reason="needs taskset (util-linux)")
def test_the_same_summary_on_one_core(reference, tmp_path):
    code, out, err, summary, _ = finish(start(tmp_path, "one-core", prefix=("taskset", "-c", "0"))[0])
    assert code == 0, err[-2000:]
    assert same(summary, reference)


@pytest.mark.timeout(300)
def test_a_vehicle_paused_for_less_than_the_timeout_changes_nothing(reference, tmp_path):
    """At 2x (so with the runs at max and 10x, the lockstep test of ArduPilot's maintainers:
    the same result at every speedup), robot 2's process SIGSTOPped for 1 s, then SIGCONT
    (with the vehicles in hosts, robot 2 and those it shares its process with)."""
    proc, gcs_port = start(tmp_path, "paused", "2")
    wait_for_running(proc)
    pid = vehicle_pid(gcs_port, 2)
    os.kill(pid, signal.SIGSTOP)
    time.sleep(1.0)  # the world drops a participant after 2 s
    os.kill(pid, signal.SIGCONT)
    code, out, err, summary, _ = finish(proc)
    assert code == 0, err[-2000:]
    assert same(summary, reference)


@pytest.mark.timeout(300)
def test_a_vehicle_killed_mid_mission_is_dropped_and_the_rest_go_on(tmp_path):
    proc, gcs_port = start(tmp_path, "killed", hosts="each")
    wait_for_running(proc)
    os.kill(vehicle_pid(gcs_port, 2), signal.SIGKILL)
    killed = time.monotonic()
    for line in proc.stdout:
        if "vehicle 2: dropped from the world's lockstep" in line:
            break
    assert time.monotonic() - killed < 3.0  # the barrier's time-out (2 s) and a boundary
    code, out, err, summary, folder = finish(proc)
    assert 2 in summary["lost"]
    (outage,) = summary["outages"]  # lost, never recovered
    assert outage["sysid"] == 2 and outage["lost_s"] > 0 and outage["recovered_s"] is None and outage["wall_s"] is None
    log = (folder / "events.log").read_text()
    assert "vehicle 2: dropped from the world's lockstep" in log and "vehicle 2 lost" in log
    # the others meet without it: consensus, but not a clean run (its own exit status)
    assert summary["reached"] and code == 5 and "but after losing vehicle 2 on the way: not a clean run" in out
