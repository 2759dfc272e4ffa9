"""The link's traffic log: every frame it accepts and every frame it sends, stamped with
Unix time, as a .tlog (:class:`gcs.runlog.TlogWriter`, the format pymavlink's
``mavlogdump.py`` reads). The link's clock is monotonic; the stamps are its ``now`` plus
the offset between the Unix clock and the monotonic one, measured once, so the log's
times never jump with the Unix clock."""

from __future__ import annotations

import math
import os
from typing import BinaryIO

from gcs.runlog import TlogWriter

FLUSH_S = 1.0  #: how often (``now`` seconds) the tick pushes the log to the operating system


class TrafficLog:
    """Where a link records its traffic: ``tlog`` is a path (opened here, and closed by
    :meth:`close`), a binary file object or a :class:`gcs.runlog.TlogWriter` (flushed by
    :meth:`close`, left open); ``unix_offset_s`` is Unix time − the link's ``now``."""

    def __init__(self, tlog: str | os.PathLike | BinaryIO | TlogWriter, unix_offset_s: float) -> None:
        if isinstance(tlog, TlogWriter):
            self.writer, self._owns = tlog, False
        elif isinstance(tlog, (str, os.PathLike)):
            self.writer, self._owns = TlogWriter(tlog), True
        else:
            self.writer, self._owns = TlogWriter(tlog, owns=False), True
        self.unix_offset_s = unix_offset_s
        self._flushed = -math.inf

    def write(self, frame: bytes | bytearray, now: float) -> None:
        """Record one frame received or sent at the link's ``now``."""
        self.writer.write(frame, now + self.unix_offset_s)

    def tick(self, now: float) -> None:
        """Flush, at most every :data:`FLUSH_S`."""
        if now - self._flushed >= FLUSH_S:
            self._flushed = now
            self.writer.flush()

    def close(self) -> None:
        """Close the log if the link opened it, else flush it."""
        if self._owns:
            self.writer.close()
        else:
            self.writer.flush()
