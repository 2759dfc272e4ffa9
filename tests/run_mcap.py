"""What every run folder's ``run.mcap`` is held to (issue 33's "done when"): read with the
``mcap`` library's own reader, every message valid against the JSON schema its channel
carries (Foxglove's published one for ``foxglove.*``), one pose topic per vehicle, log
times that only grow, each topic's last pose within 1 cm of summary.json's ``final``, and
``concord.open_run`` with rows for every vehicle."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import jsonschema
from mcap.reader import make_reader

import concord
from gcs.record import messages

FOXGLOVE_SCHEMAS = ("foxglove.PoseInFrame", "foxglove.SceneUpdate", "foxglove.Log")


def check_run_mcap(folder: Path) -> dict[str, list]:
    """Hold ``folder``'s run.mcap to the module docstring; each topic's messages (decoded)."""
    summary = json.loads((folder / "summary.json").read_text())
    ids = sorted(int(i) for i in summary["final"])
    topics: dict[str, list] = defaultdict(list)
    times: dict[str, list[int]] = defaultdict(list)
    validators: dict[int, jsonschema.Draft7Validator] = {}
    with open(folder / "run.mcap", "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "concord"
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            if schema.id not in validators:
                embedded = json.loads(schema.data)
                if schema.name in FOXGLOVE_SCHEMAS:  # Foxglove's published schema, as shipped
                    assert embedded == messages.schema(schema.name)
                    assert embedded["title"] == schema.name
                validators[schema.id] = jsonschema.Draft7Validator(embedded)
            decoded = json.loads(message.data)
            validators[schema.id].validate(decoded)
            topics[channel.topic].append(decoded)
            times[channel.topic].append(message.log_time)
    assert all(a <= b for t in times.values() for a, b in zip(t, t[1:])), "log times go back"
    poses = sorted(t for t in topics if t.endswith("/pose"))
    assert poses == sorted(f"/vehicle/{i}/pose" for i in ids)
    for i in ids:
        last = topics[f"/vehicle/{i}/pose"][-1]["pose"]["position"]
        x, y = summary["final"][str(i)][:2]
        assert abs(last["x"] - x) < 0.01 and abs(last["y"] - y) < 0.01, (i, last, summary["final"][str(i)])
    run = concord.open_run(folder)
    assert run.source == "run.mcap" and run.partial == []
    assert sorted(run.positions["id"].unique()) == ids
    assert run.positions.groupby("id").size().min() > 10
    assert list(run.positions.columns) == ["t", "id", "x", "y", "z", "yaw"]
    assert not run.events.empty and run.mission is not None and run.summary["final"] == summary["final"]
    return topics
