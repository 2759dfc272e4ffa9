"""What a Dask worker does with a sweep's runs: run each mission, keep the numbers of results.csv.

This module is what workers import (``run_batch`` is the task, :func:`dask_setup` the
embedded cluster's preload), so it imports the simulators only when it runs one.
"""

from __future__ import annotations

import signal
import time
from typing import TYPE_CHECKING, TypedDict

import numpy as np

from mission.files.missionfile import Mission
from mission.maths.ideal import broadcast_ratio

if TYPE_CHECKING:
    from distributed import Worker

    from mission.files.summary import RunSummary
    from mission.maths.conditions import Condition


class Outcome(TypedDict, total=False):
    """A run's outcome: its row of results.csv after the values and the seed, in this order
    (an outcome of a run that raised, or whose mission is invalid, has only ``error``)."""

    reached: bool
    time_to_consensus_s: float | None  #: None: not reached
    max_pairwise_distance_m: float
    broadcasts: int
    broadcast_ratio: float  #: broadcasts over periodic sampling's (1 for a synchronous protocol)
    conditions_hold: bool
    error: str | None
    protocol_agreement: bool  # after the columns, so that they keep their places
    physical_rendezvous: bool


#: the columns of results.csv after the values and the seed
OUTCOME = tuple(Outcome.__annotations__)


def outcome(summary: RunSummary, conditions: list[Condition]) -> Outcome:
    """A run's row of results.csv from its mission summary (``concord mission simulate
    --json``'s) and its conditions (:func:`mission.maths.conditions.check_mission`)."""
    return Outcome(
        reached=bool(summary["reached"]),
        time_to_consensus_s=summary["time_to_consensus_s"],
        max_pairwise_distance_m=float(summary["max_pairwise_distance_m"]),
        broadcasts=int(sum(summary["broadcasts"].values())),
        broadcast_ratio=broadcast_ratio(summary),
        conditions_hold=all(c.holds for c in conditions),
        error=None,
        protocol_agreement=bool(summary["protocol_agreement"]),
        physical_rendezvous=bool(summary["physical_rendezvous"]),
    )


def run_mission(mission: Mission, model: str) -> Outcome:
    """Check and run ``mission`` on ``model`` (``ideal`` or ``vehicles``); its outcome.

    A diverging run is a finding, not an error: ideal agents whose states overflow
    (:class:`mission.maths.ideal.Diverged`) did not converge, their spread unbounded (inf).
    """
    from mission.maths.conditions import check_mission

    with np.errstate(all="ignore"):
        conditions = check_mission(mission)
        if model == "ideal":
            from mission.maths.ideal import Diverged, simulate_ideal

            try:
                summary = simulate_ideal(mission).summary()
            except Diverged:
                summary = {"reached": False, "time_to_consensus_s": None, "max_pairwise_distance_m": float("inf"),
                           "broadcasts": {}, "protocol_agreement": False, "physical_rendezvous": False}
        else:
            from concord.simulate import simulate_vehicles

            summary = simulate_vehicles(mission).summary()
    return outcome(summary, conditions)


def run_batch(batch: list[tuple[str, Mission]], model: str) -> list[tuple[str, Outcome, float]]:
    """The task: run each ``(key, mission)`` of ``batch``; ``(key, outcome, wall seconds)`` each.

    A run that raises is an outcome too, its ``error`` the exception in one line, so
    that one bad run does not cost the others of its batch.
    """
    out = []
    for key, mission in batch:
        start = time.perf_counter()
        try:
            result = run_mission(mission, model)
        except Exception as error:  # noqa: BLE001 - any failure of one run is that run's result
            result = Outcome(error=" ".join(f"{type(error).__name__}: {error}".split()))
        out.append((key, result, time.perf_counter() - start))
    return out


def dask_setup(worker: Worker) -> None:
    """Dask's preload hook, run in each worker process of the embedded cluster as it starts.

    Ctrl-C at a terminal reaches the whole process group; only the client is to answer
    it (it stops the cluster and writes what is done), so its workers ignore it.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
