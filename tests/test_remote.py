"""Vehicle hosts on the workers of a running Dask cluster (:mod:`gcs.launcher.remote`,
``--scheduler``): they are heard and stop as local ones do, a host or a worker that dies is
each of its vehicles reported, and a cluster that cannot take the fleet is one clear line."""

import os
import signal
import subprocess
import time

import pytest

from gcs.launcher import Fleet, FleetSpec, FleetStartError, remote
from gcs.link import GcsLink
from tests.dask_cluster import running_cluster, worker_pids


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """One worker of four threads on 127.0.0.1: four hosts at most."""
    with running_cluster(tmp_path_factory.mktemp("dask"), threads=4) as (address, _):
        yield address


def heard(fleet: Fleet, seconds: float = 20.0) -> set[int]:
    """The system ids heard on the fleet's GCS port within ``seconds``."""
    link = GcsLink(f"udpin:127.0.0.1:{fleet.vehicles[0].gcs_port}")
    found: set[int] = set()
    deadline = time.monotonic() + seconds
    while len(found) < len(fleet) and time.monotonic() < deadline:
        time.sleep(0.05)
        found |= {sysid for sysid, _ in link.poll(time.monotonic())}
    link.close()
    return found


def wait_for(died: list, n: int, seconds: float = 10.0) -> None:
    deadline = time.monotonic() + seconds
    while len(died) < n and time.monotonic() < deadline:
        time.sleep(0.05)


@pytest.mark.timeout(120)
def test_hosts_on_a_cluster_run_in_lockstep_and_a_killed_host_is_each_of_its_vehicles(cluster):
    """Two hosts cut by work (the two quadrotors, the four robots), each a task on the
    worker; every vehicle heard on the GCS port here; a host killed on its machine is each
    of its vehicles reported ended, the other host's run on and end cleanly with their
    counts lines."""
    died: list = []
    spec = FleetSpec.from_counts(2, 4, speedup=5.0, gcs_port="free", api_ports="free").in_lockstep(
        speedup=5.0, port="free")
    with Fleet(spec, hosts=2, scheduler=cluster, on_exit=died.append) as fleet:
        assert [[v.sysid for v in h.vehicles] for h in fleet.hosts] == [[1, 2], [3, 4, 5, 6]]
        assert fleet.fork_server is None and fleet.world is not None and fleet.world.running
        assert all(h.pid > 0 for h in fleet.hosts) and len({h.pid for h in fleet.hosts}) == 2
        assert heard(fleet) == set(range(1, 7))
        os.kill(fleet.hosts[1].pid, signal.SIGKILL)  # the worker's machine is this one here
        wait_for(died, 4)
        assert sorted(v.sysid for v in died) == [3, 4, 5, 6] and all(v.returncode == -signal.SIGKILL for v in died)
        assert [v.sysid for v in fleet.running] == [1, 2]
    assert [v.returncode for v in fleet.vehicles] == [0, 0] + [-signal.SIGKILL] * 4
    assert all(any(line.startswith(f"concord sitl system {v.sysid}: counts ") for line in v.stdout)
               for v in fleet.vehicles[:2])


@pytest.mark.timeout(60)
def test_more_hosts_than_the_clusters_worker_threads_are_refused(cluster):
    with pytest.raises(FleetStartError, match="has 4 worker threads: at most that many hosts, not 5"):
        Fleet(FleetSpec.from_counts(0, 5, gcs_port="free", api_ports="free"), hosts=5, scheduler=cluster).start()


@pytest.mark.timeout(60)
def test_a_scheduler_that_cannot_be_reached_is_one_line(monkeypatch, capsys):
    from concord.cli import main

    monkeypatch.setattr(remote, "CONNECT_TIMEOUT_S", 1.0)
    code = main(["fleet", "up", "--rovers", "2", "--gcs-port", "free", "--api-ports", "free",
                 "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    assert err.splitlines()[-1].startswith("concord fleet up: cannot reach the scheduler at tcp://127.0.0.1:9: "), err


@pytest.mark.timeout(120)
def test_a_worker_that_dies_is_each_of_its_vehicles_lost_not_started_again(cluster):
    """The scheduler gives a dead worker's tasks to another worker (here its nanny's new
    one): a host's task run again says so and starts nothing."""
    died: list = []
    spec = FleetSpec.from_counts(1, 2, speedup=2.0, gcs_port="free", api_ports="free")
    with Fleet(spec, hosts=1, scheduler=cluster, on_exit=died.append) as fleet:
        assert heard(fleet) == {1, 2, 3}
        (worker,) = worker_pids(cluster)
        os.kill(worker, signal.SIGKILL)
        wait_for(died, 3, 20.0)
        assert sorted(v.sysid for v in died) == [1, 2, 3] and all(v.returncode == -signal.SIGKILL for v in died)
        assert any("worker" in line and "lost" in line for line in fleet.vehicles[0].stderr)
        assert not fleet.running
    time.sleep(1.5)  # the orphaned host notices its parent is gone within a second
    found = subprocess.run(["pgrep", "-f", f"--gcs-url=udpout:127.0.0.1:{fleet.vehicles[0].gcs_port} "],
                           capture_output=True, text=True).stdout.split()
    assert found == [], "a host outlived its worker"
