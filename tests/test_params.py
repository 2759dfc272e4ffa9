"""Vehicle parameters: validation and atomic persistence (the encoding: test_param_encoding)."""

import json

import pytest

from mission.wire.param_encoding import param_bytes
from sitl.params import INT32, REAL32, ParamDef, ParamError, ParamStore

DEFS = [
    ParamDef("MIS_TAKEOFF_ALT", 2.5, REAL32, 0.2, 100.0, "take-off altitude, m"),
    ParamDef("COM_DL_LOSS_T", 5, INT32, 1, 300, "GCS link loss time-out, s"),
    ParamDef("BAT_LOW_THR", 10.8, REAL32, 9.0, 12.6, "low battery warning, V"),
]


def test_definitions_are_checked():
    with pytest.raises(ValueError):
        ParamDef("A_NAME_LONGER_THAN_16", 0.0)
    with pytest.raises(ParamError):
        ParamDef("X", 5.0, REAL32, 0.0, 1.0)
    with pytest.raises(ValueError):
        ParamDef("X", 0.0, 99)


def test_get_set_index_and_errors():
    store = ParamStore(DEFS)
    assert len(store) == 3 and store.get("COM_DL_LOSS_T") == 5
    assert store.index("BAT_LOW_THR") == 2 and store.name_at(0) == "MIS_TAKEOFF_ALT"
    assert store.set("MIS_TAKEOFF_ALT", 1) == 1.0
    assert store.set("BAT_LOW_THR", 10.9) == pytest.approx(10.9, rel=1e-7)  # held as REAL32
    for name, value in [("MIS_TAKEOFF_ALT", 500.0), ("COM_DL_LOSS_T", 2.5), ("COM_DL_LOSS_T", float("nan")),
                        ("NOPE", 1.0), ("MIS_TAKEOFF_ALT", True), ("MIS_TAKEOFF_ALT", 1e39)]:
        with pytest.raises(ParamError):
            store.set(name, value)
    assert store.get("MIS_TAKEOFF_ALT") == 1.0 and store.get("COM_DL_LOSS_T") == 5
    with pytest.raises(ParamError):
        store.name_at(3)
    assert store.set_carried("COM_DL_LOSS_T", param_bytes(9, INT32)) == 9
    assert store.carried("COM_DL_LOSS_T") == (b"\x09\0\0\0", INT32)


def test_values_survive_a_restart_and_writes_are_atomic(tmp_path):
    store = ParamStore(DEFS, tmp_path)
    store.set("COM_DL_LOSS_T", 12)
    store.set("MIS_TAKEOFF_ALT", 1.5)
    assert json.loads((tmp_path / "params.json").read_text())["COM_DL_LOSS_T"] == 12
    assert [p.name for p in tmp_path.iterdir()] == ["params.json"]  # no temporary left behind
    again = ParamStore(DEFS, tmp_path)
    assert again.get("COM_DL_LOSS_T") == 12 and again.get("MIS_TAKEOFF_ALT") == 1.5
    assert again.load_problems == []


@pytest.mark.parametrize("content", [
    b'{"MIS_TAKEOFF_ALT": 3.0',  # truncated
    b'{"MIS_TAKEOFF_ALT": NaN}',
    b'{"MIS_TAKEOFF_ALT": "high"}',
    b'{"MIS_TAKEOFF_ALT": 1e300}',
    b'{"COM_DL_LOSS_T": 1000, "MIS_TAKEOFF_ALT": 3.0}',  # one value out of range: none is taken
    bytes(range(256)) * 2,  # random bytes
    b"[1, 2]",
    None,  # a directory where the file should be
], ids=["truncated", "nan", "string", "1e300", "out-of-range", "bytes", "not-an-object", "directory"])
def test_an_unusable_state_file_is_set_aside_and_the_store_starts_on_defaults(tmp_path, content):
    path = tmp_path / "params.json"
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    store = ParamStore(DEFS, tmp_path)
    assert store.values == {d.name: d.check(d.default) for d in DEFS}  # the defaults, as stored (float32)
    (problem,) = store.load_problems
    aside = [p.name for p in tmp_path.iterdir()]
    assert len(aside) == 1 and aside[0].startswith("params.json.corrupt-") and aside[0] in problem
    assert str(path) in problem and "starting on the defaults" in problem
    store.set("MIS_TAKEOFF_ALT", 4.0)  # and it saves anew
    assert json.loads(path.read_text())["MIS_TAKEOFF_ALT"] == 4.0


def test_a_parameter_the_store_does_not_know_is_skipped_and_said(tmp_path):
    (tmp_path / "params.json").write_text('{"GONE": 1, "MIS_TAKEOFF_ALT": 3.0}')
    store = ParamStore(DEFS, tmp_path)
    assert store.get("MIS_TAKEOFF_ALT") == 3.0
    assert store.load_problems == [f"{tmp_path / 'params.json'}: no parameter 'GONE': skipped"]
    assert [p.name for p in tmp_path.iterdir()] == ["params.json"]


def test_a_failed_write_changes_nothing(tmp_path):
    (tmp_path / "state").write_text("a file where the folder should be")
    store = ParamStore(DEFS, tmp_path / "state")
    with pytest.raises(OSError):
        store.set("COM_DL_LOSS_T", 7)
    assert store.get("COM_DL_LOSS_T") == 5
