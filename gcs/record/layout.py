"""A Foxglove layout for a run (``concord export RUN_DIR --foxglove-layout``; the one in
``docs/foxglove-layout.json`` is the embedded default mission's): the 3-D arena with every
vehicle's pose and the graph's lines, each vehicle's x and y against time, the quadrotors'
roll and pitch beside what their attitude loop was asked, the mission's states, and the log.

The file is what Foxglove's "Import layout from file" reads: panels by id in ``configById``
(``<panel type>!<name>``), arranged by the ``layout`` tree of splits.
"""

from __future__ import annotations

from collections.abc import Sequence

from gcs.record.follow import vehicle_topic
from gcs.record.messages import ARENA_FRAME

PLOTTED = 8  #: vehicles drawn in the plots at most (the first of the mission): more is a blur


def _plot(title: str, paths: list[str]) -> dict:
    return {"title": title, "paths": [{"value": p, "enabled": True, "timestampMethod": "receiveTime"} for p in paths],
            "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True, "legendDisplay": "floating",
            "isSynced": True, "xAxisVal": "timestamp"}


def foxglove_layout(agents: Sequence[tuple[int, str]]) -> dict:
    """The layout for a run of ``agents`` ((id, kind) in mission order; kind "quad" or "rover")."""
    shown = [i for i, _ in agents[:PLOTTED]]
    quads = [i for i, kind in agents[:PLOTTED] if kind == "quad"]
    topics = {vehicle_topic(i, "pose"): {"visible": True, "type": "pose", "axisScale": 0.3} for i, _ in agents}
    topics["/topology"] = {"visible": True}
    config: dict[str, dict] = {
        "3D!arena": {
            "followTf": ARENA_FRAME,
            "scene": {"transforms": {"showLabel": False}},
            "cameraState": {"distance": 6.0, "perspective": True, "phi": 50.0, "thetaOffset": 45.0,
                            "target": [0, 0, 0], "targetOffset": [0, 0, 0], "fovy": 45.0, "near": 0.01, "far": 500},
            "topics": topics,
            "layers": {"grid": {"visible": True, "frameLocked": True, "label": "Arena (1 m)", "instanceId": "grid",
                                "layerId": "foxglove.Grid", "frameId": ARENA_FRAME, "size": 10, "divisions": 10,
                                "lineWidth": 1, "color": "#248eff", "position": [0, 0, 0], "rotation": [0, 0, 0]}},
        },
        "Plot!x": _plot("x (m)", [f"{vehicle_topic(i, 'state')}.x" for i in shown]),
        "Plot!y": _plot("y (m)", [f"{vehicle_topic(i, 'state')}.y" for i in shown]),
        "StateTransitions!mission": {"paths": [{"value": "/coordinator/state.state",
                                                "timestampMethod": "receiveTime"}]},
        "RosOut!log": {"topicToRender": "/log", "minLogLevel": 1, "searchTerms": []},
    }
    plots: dict | str = {"first": "Plot!x", "second": "Plot!y", "direction": "column", "splitPercentage": 50}
    if quads:
        fields = ("roll", "roll_ref", "pitch", "pitch_ref")
        config["Plot!attitude"] = _plot("roll, pitch and their references (rad)",
                                        [f"{vehicle_topic(i, 'state')}.{f}" for i in quads for f in fields])
        plots = {"first": plots, "second": "Plot!attitude", "direction": "column", "splitPercentage": 66}
    right = {"first": plots, "second": {"first": "StateTransitions!mission", "second": "RosOut!log",
                                        "direction": "column", "splitPercentage": 25},
             "direction": "column", "splitPercentage": 65}
    return {"configById": config, "globalVariables": {}, "userNodes": {}, "linkedGlobalVariables": [],
            "playbackConfig": {"speed": 1.0}, "layout": {"first": "3D!arena", "second": right, "direction": "row",
                                                         "splitPercentage": 55}}
