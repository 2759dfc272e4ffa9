"""Records a run appends as it goes (its rounds, its network's events), kept on disk.

A round of a 1000-agent mission records every agent's sampled state (about 220 kB in
Python's dicts), once a second or more: kept in memory, a long run's rounds alone grew the
ground station by 13 MB a simulated minute (issue 32). A :class:`RecordLog` writes each
record as a line of JSON to a temporary file and keeps in memory only the newest records
whose lines come to at most :data:`TAIL_BYTES` (at least the newest one): what a follower
of the run reads as it goes (:mod:`gcs.record.follow`). A record before the tail is read
back from the file at its line's offset. Every record, the tail's too, is what its JSON
line reads back as (tuples become lists, numpy numbers plain ones, NaN stays NaN), so a
record reads the same wherever it is held. If the disk refuses a line, that record and
every later one stay in memory instead: nothing is lost.
"""

from __future__ import annotations

import json
import tempfile
from array import array
from collections import deque
from collections.abc import Iterator, Sequence
from typing import Any, overload

from mission.command_line import Record

#: the newest records kept in memory as well, by the length of their lines (a record in
#: Python's objects takes about four times its line): 16 rounds of a 1000-agent mission,
#: thousands of network events
TAIL_BYTES = 1 << 20


def _plain(value: Any) -> Any:  # Any: a numpy scalar or array in, a number or a list out
    """What JSON cannot write of a record's values, made plain (numpy's)."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"a run record holds {type(value).__name__}, which JSON cannot carry")


class RecordLog(Sequence[Record]):
    """A list of records that grows only on disk (the module docstring): ``append``,
    ``len``, iteration and indexing, as a list has them."""

    def __init__(self) -> None:
        self._file = tempfile.TemporaryFile(prefix="concord-records-")
        self._ends = array("q")  #: where each record written whole to the file ends, bytes
        self._in_memory: list[Record] = []  #: records after the disk refused one
        self._tail: deque[tuple[Record, int]] = deque()  #: the newest records, each with its line's length
        self._tail_bytes = 0

    def append(self, record: Record) -> None:
        """Add ``record`` at the end."""
        line = json.dumps(record, default=_plain, separators=(",", ":")).encode() + b"\n"
        kept = json.loads(line)
        if not self._in_memory:
            size = self._size()
            try:
                self._file.seek(size)
                self._file.write(line)
                self._file.flush()
                self._ends.append(size + len(line))
            except OSError:  # a full disk: this record and the rest in memory, the file as it was
                self._in_memory.append(kept)
                self._file.truncate(size)
        else:
            self._in_memory.append(kept)
        self._tail.append((kept, len(line)))
        self._tail_bytes += len(line)
        while self._tail_bytes > TAIL_BYTES and len(self._tail) > 1:
            self._tail_bytes -= self._tail.popleft()[1]

    def _size(self) -> int:
        return self._ends[-1] if self._ends else 0

    def _read(self, start: int, stop: int) -> list[Record]:
        """Records ``start`` to ``stop`` (indices from 0, ``stop`` excluded) of the file."""
        if start >= stop:
            return []
        begin = self._ends[start - 1] if start else 0
        self._file.seek(begin)
        return [json.loads(line) for line in self._file.read(self._ends[stop - 1] - begin).splitlines()]

    def __len__(self) -> int:
        return len(self._ends) + len(self._in_memory)

    def __iter__(self) -> Iterator[Record]:
        return iter([*self._read(0, len(self._ends)), *self._in_memory])

    @overload
    def __getitem__(self, index: int) -> Record: ...
    @overload
    def __getitem__(self, index: slice) -> list[Record]: ...

    def __getitem__(self, index: int | slice) -> Record | list[Record]:
        if isinstance(index, slice):
            start, stop, step = index.indices(len(self))
            if step != 1:
                return list(self)[index]
            return self._range(start, stop)
        k = index + len(self) if index < 0 else index
        if not 0 <= k < len(self):
            raise IndexError("record index out of range")
        return self._range(k, k + 1)[0]

    def _range(self, start: int, stop: int) -> list[Record]:
        """Records ``start`` to ``stop``: from the tail where it has them, else from the file
        (and the disk-refused ones in memory)."""
        first = len(self) - len(self._tail)
        if start >= first:
            return [self._tail[k - first][0] for k in range(start, stop)]
        on_disk = len(self._ends)
        later = self._in_memory[max(0, start - on_disk):max(0, stop - on_disk)]
        return [*self._read(start, min(stop, on_disk)), *later]

    def close(self) -> None:
        """Give the file back (the records are gone with it)."""
        self._file.close()
