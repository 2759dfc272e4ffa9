"""The coordinator's disk-backed record lists (gcs.coordinator.recordlog)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.coordinator import recordlog
from gcs.coordinator.recordlog import RecordLog


def rounds(n: int) -> list[dict]:
    return [{"k": k, "t_s": 0.5 * k, "common": (1.0, np.float64(2.5)), "positions": {"3": [float(k), math.nan]},
             "m": np.int64(k % 3)} for k in range(n)]


def test_a_record_log_is_a_list_of_what_its_json_lines_read_back_as(monkeypatch):
    """Append, len, iteration, indexing and slicing as a list's, beyond the in-memory tail;
    tuples read back as lists, numpy numbers as plain ones, NaN as NaN."""
    monkeypatch.setattr(recordlog, "TAIL_BYTES", 4 * 95)  # about four of these records' lines
    log, plain = RecordLog(), []
    for r in rounds(10):
        log.append(r)
        plain.append({**r, "common": [1.0, 2.5], "m": int(r["m"])})
    assert len(log) == 10 and bool(log) and not RecordLog()
    got = list(log)
    assert [g["k"] for g in got] == list(range(10)) and got[3]["common"] == [1.0, 2.5] and got[3]["m"] == 0
    assert math.isnan(got[5]["positions"]["3"][1]) and type(got[5]["m"]) is int
    assert log[0]["k"] == 0 and log[-1]["k"] == 9 and log[7]["k"] == 7  # the file, the tail
    assert [r["k"] for r in log[8:]] == [8, 9] and [r["k"] for r in log[2:5]] == [2, 3, 4]
    assert [r["k"] for r in log[10:]] == [] and [r["k"] for r in log[::4]] == [0, 4, 8]
    with pytest.raises(IndexError):
        log[10]
    assert list(log) == got  # reading does not move what an append writes
    log.append({"k": 10})
    assert [r["k"] for r in log] == list(range(11))


def test_a_record_log_the_disk_refuses_keeps_the_rest_in_memory(monkeypatch):
    """From the first line the disk refuses, that record and the later ones stay in memory;
    the file keeps its whole lines, and nothing is lost."""
    log = RecordLog()
    for r in rounds(3):
        log.append(r)

    def full(data: bytes) -> int:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(log._file, "write", full)
    for r in rounds(6)[3:]:
        log.append(r)
    assert [r["k"] for r in log] == list(range(6)) and len(log._ends) == 3 and len(log) == 6
    assert [r["k"] for r in log[1:5]] == [1, 2, 3, 4] and log[4]["k"] == 4  # the file's, then memory's


def test_a_record_log_s_tail_is_bounded_by_its_lines_length(monkeypatch):
    """The tail holds the newest records whose lines fit in TAIL_BYTES, never fewer than
    one: a run of large rounds holds few in memory, whatever its length."""
    monkeypatch.setattr(recordlog, "TAIL_BYTES", 1000)
    log = RecordLog()
    for k in range(200):
        log.append({"k": k, "positions": [float(k)] * 20})
    assert len(log._tail) == 1000 // 144 and log._tail_bytes <= 1000  # lines of 144 bytes
    assert [r["k"] for r in log[150:153]] == [150, 151, 152] and log[-1]["k"] == 199 and log[0]["k"] == 0
    log.append({"k": 200, "positions": [0.0] * 500})  # one line longer than the whole tail's
    assert len(log._tail) == 1 and log[-1]["k"] == 200 and log[-2]["k"] == 199


def test_a_record_log_names_what_json_cannot_carry():
    with pytest.raises(TypeError, match="object"):
        RecordLog().append({"x": object()})
