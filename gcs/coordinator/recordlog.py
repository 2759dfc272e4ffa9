"""Records a run appends as it goes (its rounds, its network's events), kept on disk.

A round of a 1000-agent mission records every agent's sampled state (about 220 kB in
Python's dicts), once a second or more: kept in memory, a long run's rounds alone grew the
ground station by 13 MB a simulated minute (issue 32). A :class:`RecordLog` writes each
record as a line of JSON to a temporary file and keeps only the newest :data:`TAIL` in
memory; reading it (iterating, or an index before the tail) reads the file back. Every
record, the tail's too, is what its JSON line reads back as (tuples become lists, numpy
numbers plain ones, NaN stays NaN), so a record reads the same wherever it is held. If the
disk refuses a line, that record and every later one stay in memory instead: nothing is lost.
"""

from __future__ import annotations

import json
import tempfile
from collections import deque
from collections.abc import Iterator, Sequence
from typing import Any, overload

from mission.command_line import Record

TAIL = 256  #: the newest records kept in memory as well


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
        self._on_disk = 0  #: records written whole to the file...
        self._size = 0  #: ...in this many bytes
        self._in_memory: list[Record] = []  #: records after the disk refused one
        self._tail: deque[Record] = deque(maxlen=TAIL)

    def append(self, record: Record) -> None:
        """Add ``record`` at the end."""
        line = json.dumps(record, default=_plain, separators=(",", ":")).encode() + b"\n"
        kept = json.loads(line)
        if not self._in_memory:
            try:
                self._file.seek(self._size)
                self._file.write(line)
                self._file.flush()
                self._on_disk += 1
                self._size += len(line)
            except OSError:  # a full disk: this record and the rest in memory, the file as it was
                self._in_memory.append(kept)
                self._file.truncate(self._size)
        else:
            self._in_memory.append(kept)
        self._tail.append(kept)

    def __len__(self) -> int:
        return self._on_disk + len(self._in_memory)

    def __iter__(self) -> Iterator[Record]:
        self._file.seek(0)
        lines = self._file.read(self._size).splitlines()
        return iter([*(json.loads(line) for line in lines), *self._in_memory])

    @overload
    def __getitem__(self, index: int) -> Record: ...
    @overload
    def __getitem__(self, index: slice) -> list[Record]: ...

    def __getitem__(self, index: int | slice) -> Record | list[Record]:
        n, first = len(self), len(self) - len(self._tail)
        if isinstance(index, slice):
            start, stop, step = index.indices(n)
            if step == 1 and start >= first:
                return [self._tail[k - first] for k in range(start, stop)]
            return list(self)[index]
        k = index + n if index < 0 else index
        if not 0 <= k < n:
            raise IndexError("record index out of range")
        return self._tail[k - first] if k >= first else next(r for j, r in enumerate(self) if j == k)

    def close(self) -> None:
        """Give the file back (the records are gone with it)."""
        self._file.close()
