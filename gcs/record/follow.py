"""What a coordinator's run puts into ``run.mcap`` (:mod:`gcs.record.writer`), as it goes:
each record step's poses and states (the rows :class:`gcs.coordinator.recorder.Recorder`
takes, handed over as they are taken), and, at the same steps, the rounds broadcast since
the last one, their graphs, an asynchronous protocol's network exchanges (Ch. 4) and the vehicles'
changed setpoints."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING

import numpy as np

from gcs.coordinator.recorder import ROW_FIELDS
from gcs.record import messages
from gcs.record.writer import Sink
from mission.command_line import json_ready
from mission.vocabulary import Kind

if TYPE_CHECKING:
    from gcs.coordinator import Coordinator
    from gcs.coordinator.common import Agent
    from mission.maths.graphs import Graph

#: where each field of a recorder row starts in a vehicle's floats
_AT = {}
_start = 0
for _name, _width in ROW_FIELDS:
    _AT[_name] = _start
    _start += _width
del _start, _name, _width


#: the fleet's topics and their schemas (each vehicle's: ``/vehicle/<id>/`` and VEHICLE_SCHEMAS)
TOPICS = {"/log": "foxglove.Log", "/coordinator/state": "concord.MissionState", "/coordinator/rounds": "concord.Round",
          "/topology": "foxglove.SceneUpdate", "/network/events": "concord.NetworkEvent"}
VEHICLE_SCHEMAS = ("foxglove.PoseInFrame", "concord.VehicleState", "concord.Setpoint")  #: pose, state, setpoint
FULL_RECORD_FLEET = 50  #: vehicles written at every record step; a larger fleet's take turns


def vehicle_topic(agent: int, stream: str) -> str:
    """``/vehicle/<id>/<stream>``: pose, state or setpoint."""
    return f"/vehicle/{agent}/{stream}"


def run_topics(agents: Iterable[int]) -> dict[str, str]:
    """Every topic a run of ``agents`` (ids) writes, and its schema's name."""
    topics = dict(TOPICS)
    for agent in agents:
        topics.update((vehicle_topic(agent, stream), schema)
                      for stream, schema in zip(("pose", "state", "setpoint"), VEHICLE_SCHEMAS))
    return topics


class RunFollower:
    """Writes ``coordinator``'s run into ``mcap`` (run.mcap, perhaps live too: see the module
    docstring); ``now`` is the station's simulated time, the file's log time."""

    def __init__(self, mcap: Sink, coordinator: Coordinator, now: Callable[[], float]) -> None:
        self.mcap, self.coordinator, self.now = mcap, coordinator, now
        self.agents = sorted(coordinator.vehicles.values(), key=lambda a: a.index)
        self._topics = {a.sysid: tuple(vehicle_topic(a.sysid, s) for s in ("pose", "state", "setpoint"))
                        for a in self.agents}
        self._rounds = 0  #: rounds already written
        self._exchanges = 0  #: network events already written
        self._states = 0  #: mission state changes already written
        self._statuses: dict[int, object] = {}  #: each vehicle's CONCORD_STATUS last written
        self._z = np.zeros(len(self.agents))  #: each vehicle's last known height, for the graph's lines
        self._graph: Graph | None = None
        self._rows = 0  #: record steps seen
        self._written = [0] * len(self.agents)  #: the step each vehicle was last written at
        self._last: tuple[float, float, np.ndarray] | None = None  #: (now, tau, row) of the last step
        coordinator.recorder.on_row = self.row
        for topic, schema in run_topics([a.sysid for a in self.agents]).items():
            mcap.declare(topic, schema)

    def row(self, tau: float, per: np.ndarray) -> None:
        """One record step at mission time ``tau``: ``per`` (N, fields) in ROW_FIELDS order.
        Beyond :data:`FULL_RECORD_FLEET` vehicles each is written every ``ceil(N / 50)``
        steps, in turn by its place in the mission, so the file grows as a 50-vehicle fleet's."""
        now = self.now()
        if not self.mcap.writing:
            return
        self._rows += 1
        every = math.ceil(len(self.agents) / FULL_RECORD_FLEET)
        due = self.agents if every == 1 else [a for a in self.agents if (self._rows + a.index) % every == 0]
        self._last = (now, tau, per)
        self._vehicles(now, tau, per, due)
        self._changes(now, tau)

    def _vehicles(self, now: float, tau: float, per: np.ndarray, agents: list[Agent]) -> None:
        """The poses and states of ``agents`` from the row ``per``."""
        values = np.round(per, messages.DECIMALS)
        rows, known = values.tolist(), np.isfinite(values).tolist()
        xy, z, vel, heading = _AT["xy"], _AT["z"], _AT["vel"], _AT["heading"]
        att, ref, wheels, duty = _AT["att"], _AT["ref"], _AT["wheels"], _AT["duty"]
        t = round(tau, messages.DECIMALS)
        for a in agents:
            f, ok = rows[a.index], known[a.index]
            if not ok[xy]:
                continue  # not heard yet: nothing to draw
            v = [x if good else None for x, good in zip(f, ok)]
            yaw = v[att + 2] if a.kind == Kind.QUAD and ok[att + 2] else v[heading]
            height = f[z] if ok[z] else 0.0
            self._z[a.index] = height
            self._written[a.index] = self._rows
            pose_topic, state_topic, _ = self._topics[a.sysid]
            self.mcap.write(pose_topic, "foxglove.PoseInFrame", now, messages.pose(
                now, f[xy], f[xy + 1], height, f[att], f[att + 1], yaw if yaw is not None else math.nan))
            self.mcap.write(state_topic, "concord.VehicleState", now, {
                "t": t, "id": a.sysid, "kind": str(a.kind), "x": v[xy], "y": v[xy + 1], "z": v[z], "vx": v[vel],
                "vy": v[vel + 1], "yaw": yaw, "roll": v[att], "pitch": v[att + 1], "roll_ref": v[ref],
                "pitch_ref": v[ref + 1], "wheel_left": v[wheels], "wheel_right": v[wheels + 1],
                "duty": v[duty:duty + 4]})

    def finish(self) -> None:
        """What changed after the last record step (the end's states and setpoints), and the
        last step of every vehicle it skipped (so each topic ends where the run did)."""
        if not self.mcap.writing:
            return
        if self._last is not None:
            now, tau, per = self._last
            self._vehicles(now, tau, per, [a for a in self.agents if self._written[a.index] != self._rows])
        t_end = self.coordinator.clock.t_end
        self._changes(self.now(), t_end if t_end is not None else 0.0)

    def _changes(self, now: float, tau: float) -> None:
        for change in self.coordinator.log.states[self._states:]:
            self.mcap.write("/coordinator/state", "concord.MissionState", now,
                            {"session_s": change["wall_s"], "t_s": change["t_s"], "state": str(change["state"])})
        self._states = len(self.coordinator.log.states)
        self._setpoints(now, tau)
        self._protocol(now)

    def _setpoints(self, now: float, tau: float) -> None:
        for a in self.agents:
            status = a.status
            if status is None or self._statuses.get(a.sysid) == status:
                continue
            self._statuses[a.sysid] = status
            self.mcap.write(self._topics[a.sysid][2], "concord.Setpoint", now, {
                "t": round(tau, messages.DECIMALS), "id": a.sysid, "k": int(status.k), "state": status.state_name,
                "target_x": messages.number(status.target_x), "target_y": messages.number(status.target_y)})

    def _protocol(self, now: float) -> None:
        protocol, graphs = self.coordinator.protocol, self.coordinator.graphs
        for sample in protocol.samples[self._rounds:]:
            graph = graphs.among(self.coordinator.mission.topology.graphs[sample["graph"]], sample.get("agents", ()))
            edges = [[j, i] for j, i, _ in graph.edges()]
            self.mcap.write("/coordinator/rounds", "concord.Round", now, json_ready({**sample, "edges": edges}))
            self._draw(now, graph, sample.get("positions", {}))
        self._rounds = len(protocol.samples)
        events = getattr(protocol, "protocol_events", [])
        for event in events[self._exchanges:]:
            self.mcap.write("/network/events", "concord.NetworkEvent", now, json_ready(event))
        self._exchanges = len(events)
        if not protocol.samples and graphs.graph is not None and graphs.graph is not self._graph:
            where = {str(a.sysid): xy for a in self.agents if (xy := self.coordinator.view.xy(a.sysid)) is not None}
            self._draw(now, graphs.graph, where)

    def _draw(self, now: float, graph: Graph | None, where: dict) -> None:
        """The graph's edges as lines between the vehicles at ``where`` ({id: (x, y)})."""
        self._graph = graph
        if graph is None:
            return
        height = {a.sysid: self._z[a.index] for a in self.agents}
        segments = [((*where[str(j)][:2], height[j]), (*where[str(i)][:2], height[i]))
                    for j, i, _ in graph.edges() if str(j) in where and str(i) in where]
        self.mcap.write("/topology", "foxglove.SceneUpdate", now, messages.lines(now, "topology", segments))
