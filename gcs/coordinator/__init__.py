"""The consensus coordinator: the ground station's side of a consensus mission, headless.

It runs a mission file's protocol over MAVLink as the thesis distributes it (docs/design.md,
"Who computes what in a consensus mission"); the message flow it follows is docs/internals.md's
"The consensus messages, step by step", typed in :mod:`mission.dialect.consensus`;
what it runs of the protocol itself is the protocol's (:mod:`mission.protocols.base`).
It never imports the vehicles: it reaches them only through a *link* with
``send(sysid, msg)``, ``command(sysid, command_id, *params)`` and
``set_mode(sysid, mode)`` (:class:`gcs.link.GcsLink`), and reads their states from a
*fleet model* whose ``vehicles`` map system ids to states with ``pos_enu_m``,
``vel_enu_mps``, ``armed``, ``mode``, ``last_update`` (:class:`gcs.fleet_model.FleetModel`).
Pure apart from those two: the caller passes ``now``, simulated seconds from one
:class:`mission.clock.Clock`, into every call, feeds every received message to
:meth:`Coordinator.handle` (after the model's ``update``) and calls :meth:`Coordinator.step`
at 50 Hz or more. Free-running at 10x, say::

    clock = PacedClock(10.0)                     # mission.clock
    link = GcsLink(clock=lambda: clock.now_s)
    model = FleetModel()
    coordinator = Coordinator(load_mission(path), link, model, wall=time.monotonic)
    coordinator.start(clock.now_s)               # prepares first, then starts
    while not coordinator.state.final:
        now = clock.now_s
        for sysid, msg in link.poll(now):
            model.update(sysid, msg, now)
            coordinator.handle(sysid, msg, now)
        link.tick(now)
        coordinator.step(now)
    Path("summary.json").write_text(json.dumps(coordinator.outcome.summary()))

Its states, preparing, starting, time, consensus, pause and abort, drop-outs and record,
step by step, are in docs/internals.md, "The ground station's coordinator, step by step".

The package: :mod:`~gcs.coordinator.coordinator` (the states and the operator's actions,
starting, the end), :mod:`~gcs.coordinator.bringup` (preparing: arming and take-off),
:mod:`~gcs.coordinator.clock` (mission time),
:mod:`~gcs.coordinator.setups` (the mission's setups and the end-of-mission ones),
:mod:`~gcs.coordinator.presence` (which vehicles take part, every loss),
:mod:`~gcs.coordinator.modes` (the modes asked of the vehicles),
:mod:`~gcs.coordinator.reports` (what the vehicles tell: statuses, refusals, texts),
:mod:`~gcs.coordinator.outcome` (consensus declared, the agreement, the summary and record),
:mod:`~gcs.coordinator.rounds`,
:mod:`~gcs.coordinator.network`, :mod:`~gcs.coordinator.graphs`,
:mod:`~gcs.coordinator.recorder`, :mod:`~gcs.coordinator.view` (what it reads of the
fleet model) and :mod:`~gcs.coordinator.common` (errors, the log, what it keeps per agent).
"""

from gcs.coordinator.common import (
    ABORT_HOVER_S,
    LOST_AFTER_S,
    MAX_ATTEMPTS,
    RETRY_S,
    STATUS_NAMES,
    Agent,
    ConditionsFailed,
    CoordinatorError,
    CoordinatorEvent,
    CoordinatorRun,
    Timeouts,
)
from gcs.coordinator.coordinator import Coordinator

__all__ = ["ABORT_HOVER_S", "LOST_AFTER_S", "MAX_ATTEMPTS", "RETRY_S", "STATUS_NAMES", "Agent", "ConditionsFailed",
           "Coordinator", "CoordinatorError", "CoordinatorEvent", "CoordinatorRun", "Timeouts"]
