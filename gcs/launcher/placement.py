"""Which vehicles of a fleet share a host process (:mod:`sitl.host`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs.launcher.processes import VehicleProcess

#: a vehicle's CPU per simulated second in a host, a robot's taken as 1, for cutting a fleet
#: into hosts of even work: measured in fleets of 50, 200 and 1000 in a world's lockstep, each
#: host's CPU over the simulated time it ran (``tests/bench/bench_hosts.py --per-host``: a
#: quadrotor, its steps taken with its host's others, 3.6-5.2 ms, a robot 1.3-2.5 ms; in one
#: run after another 2.1, 2.4 and 2.7 robots at 50, 200 and 1000, a quadrotor's steps gaining
#: more from a larger host). With 2.4 every host came within 10 % of the busiest at all three.
HOST_WORK = {"quad": 2.4, "rover": 1.0}


def cut_into_hosts(vehicles: Sequence[VehicleProcess], hosts: int) -> list[list[VehicleProcess]]:
    """``vehicles`` in plan order cut into ``hosts`` runs (fewer if there are fewer vehicles)
    of work as even as can be (:data:`HOST_WORK`): in a world's lockstep every host waits
    for the busiest, so a run of quadrotors beside a run of robots would leave a core idle.
    Each cut is where the work so far comes closest to its share (at a tie, the later)."""
    n = len(vehicles)
    k = min(hosts, n)
    work = [HOST_WORK.get(str(v.spec.kind), 1.0) for v in vehicles]
    total, cuts, done, end = sum(work), [0], 0.0, 0
    for i in range(1, k):
        share = total * i / k
        end, done = end + 1, done + work[end]  # every run holds one vehicle at least...
        while end < n - (k - i) and abs(done + work[end] - share) <= abs(done - share):  # ...and leaves one each
            end, done = end + 1, done + work[end]
        cuts.append(end)
    cuts.append(n)
    return [list(vehicles[a:b]) for a, b in zip(cuts, cuts[1:])] if k else []
