"""concord sweep on real Dask clusters, on loopback only: the embedded LocalCluster, a
`dask scheduler` and `dask worker` processes reached with --scheduler, a worker killed in
the middle, a run that kills every worker it is given, Ctrl-C, and a re-run from the cache.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from concord.cli import main
from concord.sweep import cluster
from concord.sweep.cache import Cache, run_key
from concord.sweep.cluster import Timing, dask_client, run_all
from concord.sweep.compute import run_batch, run_mission
from concord.sweep.run import run_sweep
from mission.files.missionfile import examples_dir, load_mission
from mission.files.sweepfile import load_sweep
from tests.dask_cluster import running_cluster, stop

ROOT = Path(__file__).resolve().parents[1]
POISON_LOG = "CONCORD_TEST_POISON_LOG"
POISON_SIGMA = 13.0


def write_sweep(folder: Path, body: str, mission: str = "ch3-first-order") -> Path:
    path = folder / "sweep.toml"
    path.write_text(f'mission = "{mission}"\nmodel = "ideal"\n{body}\n')
    return path


def concord(*argv: str) -> list[str]:
    return [sys.executable, "-m", "concord", *argv]


def cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def table(folder: Path) -> list[str]:
    return (folder / "results.csv").read_text().splitlines()


# --- the embedded cluster --------------------------------------------------------


@pytest.mark.timeout(90)
def test_local_cluster_runs_a_tiny_grid_then_the_cache_runs_nothing(capsys, tmp_path, monkeypatch):
    # h_s = 1000 s is a period in range, but its multiples run past an hour: those runs are invalid
    sweep_file = write_sweep(tmp_path, 'repeat = 2\n[axes]\n"sampling.beta" = [0.1, 0.5, 1.2]\n'
                                       '"sampling.h_s" = [1000.0, 0.5]')
    out = tmp_path / "out"
    code, stdout, err = cli(capsys, "sweep", str(sweep_file), "--out", str(out), "--workers", "2", "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["counts"] == {"runs": 12, "ran": 6, "cached": 0, "invalid": 6, "errors": 0, "not_run": 0,
                                 "converged": summary["counts"]["converged"], "conditions_hold": 2,
                                 "protocol_agreement": summary["counts"]["protocol_agreement"],
                                 "physical_rendezvous": summary["counts"]["physical_rendezvous"]}
    assert summary["run"]["workers"] == 2 and summary["run"]["scheduler"] == "embedded LocalCluster"
    assert any(line["theorem_bound"] == pytest.approx(0.25) for line in summary["boundary"]["lines"])
    header, *rows = table(out)
    assert header == ("sampling.beta,sampling.h_s,seed,reached,time_to_consensus_s,max_pairwise_distance_m,broadcasts,"
                      "broadcast_ratio,conditions_hold,error,protocol_agreement,physical_rendezvous")
    assert len(rows) == 12 and rows[0].startswith("0.1,1000.0,") and "invalid: " in rows[0]
    for name in ("sweep.png", "summary.md", "summary.json"):
        assert (out / name).stat().st_size > 1000
    # each row is what running its mission in this process gives
    sweep = load_sweep(sweep_file)
    for run, row in zip(sweep.runs(), rows):
        if run.mission is not None:
            expected = run_mission(run.mission, "ideal")
            assert row.split(",")[3] == str(expected["reached"]).lower()
            assert float(row.split(",")[5]) == expected["max_pairwise_distance_m"]
    assert Cache(out / "cache").damaged() == [] and len(Cache(out / "cache").keys()) == 6

    def no_cluster(*args, **kwargs):
        raise AssertionError("a fully cached sweep started a cluster")

    monkeypatch.setattr("concord.sweep.run.dask_client", no_cluster)
    code, stdout, _ = cli(capsys, "sweep", str(sweep_file), "--out", str(out), "--json")
    again = json.loads(stdout)
    assert code == 0 and again["counts"]["ran"] == 0 and again["counts"]["cached"] == 6
    assert table(out) == [header, *rows]
    monkeypatch.undo()
    # one worker gives the same table as two
    code, _, err = cli(capsys, "sweep", str(sweep_file), "--out", str(tmp_path / "one"), "--workers", "1")
    assert code == 0, err
    assert table(tmp_path / "one") == [header, *rows]


def poisoned(batch: list, model: str) -> list:
    """run_batch, but a run with σ = POISON_SIGMA kills its worker process (and says so first)."""
    for _key, mission in batch:
        if mission.protocol.sigma == POISON_SIGMA:
            with open(os.environ[POISON_LOG], "a") as log:
                log.write(f"{len(batch)}\n")
            os._exit(3)
    return run_batch(batch, model)


@pytest.mark.timeout(120)
def test_a_run_that_kills_its_workers_is_retried_once_and_only_it_is_lost(tmp_path, monkeypatch):
    log = tmp_path / "deaths"
    monkeypatch.setenv(POISON_LOG, str(log))  # the workers inherit it
    sweep = load_sweep(write_sweep(tmp_path, '[axes]\n"event.sigma" = [1.0, 13.0, 2.0, 3.0, 4.0, 5.0]\n'
                                             '"duration_s" = [100.0]', "ch4-event-triggered"))
    todo = [(run_key(r.mission, "ideal"), r.mission) for r in sweep.runs()]
    outcomes = {}
    with dask_client(workers=2) as client:
        # a run timed at a microsecond: the first tasks are batches of two
        run_all(client, todo, "ideal", outcomes.__setitem__, compute=poisoned, timing=Timing(1, 1e-6))
    poison = todo[1][0]
    assert outcomes[poison] == {"error": "a worker died running it, and again on its retry (KilledWorker)"}
    assert all(outcomes[key]["error"] is None and "reached" in outcomes[key] for key, _ in todo if key != poison)
    # its batch of two died twice, was split, and it alone died twice more
    assert log.read_text().split() == ["2", "2", "1", "1"]


# --- a running cluster: dask scheduler and dask worker processes --------------------


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """Two workers of one thread on 127.0.0.1, the scheduler set up as the embedded
    cluster's (one retry of a task whose worker died, one task at a time per worker);
    yields (address, the worker commands' processes)."""
    with running_cluster(tmp_path_factory.mktemp("dask"), workers=2, env=cluster.scheduler_environment()) as found:
        yield found


@pytest.mark.timeout(90)
def test_a_sweep_through_a_running_scheduler(capsys, tmp_path, dask_cluster):
    address, _ = dask_cluster
    sweep_file = write_sweep(tmp_path, '[axes]\n"sampling.beta" = [0.1, 0.2, 0.6]\n"sampling.h_s" = [0.25, 0.5]')
    code, stdout, err = cli(capsys, "sweep", str(sweep_file), "--out", str(tmp_path / "out"), "--scheduler", address,
                            "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["counts"]["ran"] == 6 and summary["counts"]["errors"] == 0
    assert summary["run"]["scheduler"] == address and summary["run"]["workers"] == 2
    lines = summary["boundary"]["lines"]
    assert [line["sampling.h_s"] for line in lines] == [0.25, 0.5]
    assert [line["theorem_bound"] for line in lines] == [pytest.approx(0.5), pytest.approx(0.25)]


@pytest.mark.timeout(120)
def test_a_worker_killed_in_the_middle_costs_nothing(tmp_path, dask_cluster):
    address, workers = dask_cluster
    sweep_file = write_sweep(tmp_path, '[axes]\n"event.sigma" = {start = 0.5, stop = 30, num = 40, log = true}',
                             "ch4-event-triggered")
    out = tmp_path / "out"
    sweep = subprocess.Popen(concord("sweep", str(sweep_file), "--out", str(out), "--scheduler", address, "--json"),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                             start_new_session=True)
    try:
        cache = Cache(out / "cache")
        deadline = time.monotonic() + 60
        while len(cache.keys()) < 4 and time.monotonic() < deadline and sweep.poll() is None:
            time.sleep(0.05)
        victims = [c for c in psutil.Process(workers[0].pid).children()
                   if "resource_tracker" not in " ".join(c.cmdline())]
        assert victims and sweep.poll() is None and len(cache.keys()) < 40
        for victim in victims:
            victim.kill()
        stdout, stderr = sweep.communicate(timeout=90)
    finally:
        stop(sweep)
    assert sweep.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["counts"]["ran"] == 40 and summary["counts"]["errors"] == 0
    assert len(table(out)) == 41
    assert len(cache.keys()) == 40 and cache.damaged() == []
    mission = load_mission(examples_dir() / "ch4-event-triggered.toml")
    first = dataclasses.replace(mission, protocol=dataclasses.replace(mission.protocol, sigma=0.5))
    assert cache.get(run_key(first, "ideal")) == run_mission(first, "ideal")


# --- Ctrl-C ------------------------------------------------------------------------------


@pytest.mark.timeout(120)
def test_ctrl_c_writes_what_is_done_and_a_rerun_runs_only_the_rest(tmp_path):
    sweep_file = write_sweep(tmp_path, '[axes]\n"event.sigma" = {start = 0.5, stop = 30, num = 30, log = true}',
                             "ch4-event-triggered")
    out = tmp_path / "out"
    sweep = subprocess.Popen(concord("sweep", str(sweep_file), "--out", str(out), "--workers", "2"),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                             start_new_session=True)
    try:
        cache = Cache(out / "cache")
        deadline = time.monotonic() + 60
        while len(cache.keys()) < 3 and time.monotonic() < deadline and sweep.poll() is None:
            time.sleep(0.05)
        assert sweep.poll() is None
        os.killpg(sweep.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole process group
        stdout, stderr = sweep.communicate(timeout=60)
    finally:
        stop(sweep)
    assert sweep.returncode == 130, stderr
    assert "Traceback" not in stderr and "concord: interrupted: " in stderr
    summary = json.loads((out / "summary.json").read_text())
    done = len(cache.keys())
    assert summary["run"]["interrupted"] is True and summary["counts"]["not_run"] == 30 - done > 0
    assert len(table(out)) == 1 + done and cache.damaged() == []
    assert (out / "results.csv").name in stdout
    again = subprocess.run(concord("sweep", str(sweep_file), "--out", str(out), "--workers", "2", "--json"),
                           capture_output=True, text=True, cwd=ROOT, timeout=90)
    assert again.returncode == 0, again.stderr
    counts = json.loads(again.stdout)["counts"]
    assert (counts["cached"], counts["ran"], counts["not_run"]) == (done, 30 - done, 0)


def test_bad_flags_and_files_exit_2_in_one_line(capsys, tmp_path):
    sweep_file = write_sweep(tmp_path, '[axes]\n"sampling.bta" = [0.1]')
    code, out, err = cli(capsys, "sweep", str(sweep_file))
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith(f"concord: invalid sweep: {sweep_file}: axes.\"sampling.bta\": not in the mission: ")
    for argv in (["--workers", "0"], ["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], ["--speed"]):
        with pytest.raises(SystemExit) as exit_info:
            main(["sweep", str(sweep_file), *argv])
        assert exit_info.value.code == 2
        assert capsys.readouterr().err.count("\n") == 1


@pytest.mark.timeout(60)
def test_a_scheduler_that_is_not_there_exits_2(capsys, tmp_path, monkeypatch):
    from gcs.launcher import remote

    monkeypatch.setattr(remote, "CONNECT_TIMEOUT_S", 1.0)
    sweep_file = write_sweep(tmp_path, '[axes]\n"sampling.beta" = [0.1, 0.2]')
    code, out, err = cli(capsys, "sweep", str(sweep_file), "--out", str(tmp_path / "out"),
                         "--scheduler", "tcp://127.0.0.1:9")
    assert code == 2 and err.splitlines()[-1].startswith("concord: cannot reach the scheduler at tcp://127.0.0.1:9: ")
    plan, error = err.splitlines()  # what it was to do, then why it cannot
    assert "Traceback" not in err and plan.startswith("concord sweep: 2 runs (2) of ch3-first-order")


def test_run_sweep_with_every_run_invalid_needs_no_cluster(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path, '[axes]\n"sampling.h_s" = [1000.0, 2000.0]'))  # h_s × m past an hour
    result = run_sweep(sweep, sweep.runs(), tmp_path / "out")
    assert result.ran_now == 0 and len(result.outcomes) == 2 and result.how["workers"] == 0
