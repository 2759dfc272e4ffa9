"""The interaction graph a coordinator has in force: the schedule's G(t_k), and that graph
among the vehicles present (a lost one is taken out, :meth:`mission.maths.graphs.Graph.without`),
with one warning per graph that keeps no directed spanning tree."""

from __future__ import annotations

from collections.abc import Iterable

from gcs.coordinator.common import Log
from mission.files.missionfile import Mission
from mission.maths.graphs import Graph


class GraphState:
    """G(t_k) of ``mission``'s schedule (:attr:`full_graph`, index :attr:`index`) and the
    graph in force among the vehicles present (:attr:`graph`)."""

    def __init__(self, mission: Mission, synchronous: bool, log: Log) -> None:
        self.schedule = mission.schedule()
        self.full_graph: Graph = self.schedule.graph(0)  #: G(t_k) of the schedule before drop-outs
        self.graph: Graph = self.full_graph  #: the graph in force among the vehicles present
        self.index = 0
        self.agents = len(mission.agents)
        self.synchronous, self.log = synchronous, log
        self._warned: set = set()

    @staticmethod
    def among(graph: Graph, present: Iterable[int]) -> Graph:
        """``graph`` without the agents not in ``present`` (system ids)."""
        keep = set(present)
        gone = [i for i in graph.ids if i not in keep]
        return graph.without(gone) if gone else graph

    def set_round(self, index: int, full: Graph, graph: Graph) -> None:
        """A new round's graph: the schedule's ``full`` (number ``index``) and ``graph`` among those present."""
        self.index, self.full_graph, self.graph = index, full, graph

    def regraph(self, now: float, present: Iterable[int]) -> None:
        """The vehicles present changed: the graph in force is the schedule's among them."""
        self.graph = self.among(self.full_graph, present)
        self.warn_no_tree(now, self.graph, self.index)

    def warn_no_tree(self, now: float, graph: Graph, index: int) -> None:
        """Warn, once per graph and index, when ``graph`` (some agents taken out) keeps no
        directed spanning tree."""
        if graph.size == self.agents or graph.size == 0 or graph.has_spanning_tree():
            return
        key = (graph.ids, index)
        if key in self._warned:
            return
        self._warned.add(key)
        name = f"G{index}" if self.synchronous else "the graph"
        self.log(now, "warning", f"no directed spanning tree remains in {name} among vehicles "
                 f"{', '.join(map(str, graph.ids))}: consensus of all of them is not guaranteed")
