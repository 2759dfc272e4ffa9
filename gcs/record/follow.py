"""What a coordinator's run puts into ``run.mcap`` (:mod:`gcs.record.writer`), as it goes:
each record step's poses and states (the rows :class:`gcs.coordinator.recorder.Recorder`
takes, handed over as they are taken), and, at the same steps, the rounds broadcast since
the last one, their graphs, the event-triggered network's exchanges and the vehicles'
changed setpoints."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from gcs.coordinator.recorder import ROW_FIELDS
from gcs.record import messages
from gcs.record.writer import RunMcap
from mission.command_line import json_ready
from mission.vocabulary import Kind

if TYPE_CHECKING:
    from gcs.coordinator import Coordinator
    from mission.maths.graphs import Graph

#: where each field of a recorder row starts in a vehicle's floats
_AT = {}
_start = 0
for _name, _width in ROW_FIELDS:
    _AT[_name] = _start
    _start += _width
del _start, _name, _width


def vehicle_topic(agent: int, stream: str) -> str:
    """``/vehicle/<id>/<stream>``: pose, state or setpoint."""
    return f"/vehicle/{agent}/{stream}"


class RunFollower:
    """Writes ``coordinator``'s run into ``mcap`` (see the module docstring); ``now`` is the
    station's simulated time, the file's log time."""

    def __init__(self, mcap: RunMcap, coordinator: Coordinator, now: Callable[[], float]) -> None:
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
        coordinator.recorder.on_row = self.row

    def row(self, tau: float, per: np.ndarray) -> None:
        """One record step at mission time ``tau``: ``per`` (N, fields) in ROW_FIELDS order."""
        now, mcap = self.now(), self.mcap
        if not mcap.writing:
            return
        xy, z, vel, heading = _AT["xy"], _AT["z"], _AT["vel"], _AT["heading"]
        att, ref, wheels, duty = _AT["att"], _AT["ref"], _AT["wheels"], _AT["duty"]
        for a in self.agents:
            f = per[a.index]
            if not math.isfinite(f[xy]):
                continue  # not heard yet: nothing to draw
            quad = a.kind == Kind.QUAD
            yaw = f[att + 2] if quad and math.isfinite(f[att + 2]) else f[heading]
            height = f[z] if math.isfinite(f[z]) else 0.0
            self._z[a.index] = height
            pose_topic, state_topic, _ = self._topics[a.sysid]
            mcap.write(pose_topic, "foxglove.PoseInFrame", now,
                       messages.pose(now, f[xy], f[xy + 1], height, f[att], f[att + 1], yaw))
            n = messages.number
            mcap.write(state_topic, "concord.VehicleState", now, {
                "t": tau, "id": a.sysid, "kind": str(a.kind), "x": n(f[xy]), "y": n(f[xy + 1]), "z": n(f[z]),
                "vx": n(f[vel]), "vy": n(f[vel + 1]), "yaw": n(yaw), "roll": n(f[att]), "pitch": n(f[att + 1]),
                "roll_ref": n(f[ref]), "pitch_ref": n(f[ref + 1]), "wheel_left": n(f[wheels]),
                "wheel_right": n(f[wheels + 1]), "duty": [n(d) for d in f[duty:duty + 4]]})
        self._changes(now, tau)

    def finish(self) -> None:
        """What changed after the last record step (the end's states and setpoints)."""
        if self.mcap.writing:
            tau = self.coordinator.clock.t_end
            self._changes(self.now(), tau if tau is not None else 0.0)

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
                "t": tau, "id": a.sysid, "k": int(status.k), "state": status.state_name,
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
